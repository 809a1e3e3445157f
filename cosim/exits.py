"""One command-line convention for `cosim` and `clutch-fmu`: exit statuses, streams, error lines.

Exit status 0 success; 1 a simulation, check or requirement failed; 2 a usage or input error (a bad
option, an unknown name, a missing or malformed file, an FMU that does not fit). Results go to stdout;
progress, notes, warnings and errors to stderr, an error as one line `PROG: error: REASON`.
"""

from __future__ import annotations

import argparse
import sys
from importlib import metadata

from .errors import CosimError, SimulationError

OK = 0
FAILED = 1  # a simulation, a check or a requirement failed
USAGE = 2  # a usage or input error

DISTRIBUTION = "clutch-fmu"  # the distribution both commands ship in: one version


def version() -> str:
    """The installed distribution's version (its metadata: one source for both commands)."""
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def status_of(exc: BaseException) -> int:
    """FAILED for an FMU that failed during a run and for other runtime failures (a build that does
    not compile, a solver that gives up); USAGE for what the user gave: the master's refusals of a
    system or option, bad parameter data, files that cannot be read."""
    if isinstance(exc, SimulationError):
        return FAILED
    if isinstance(exc, RuntimeError) and not isinstance(exc, CosimError):
        return FAILED
    return USAGE


def error(prog: str, message: object, status: int = USAGE) -> int:
    """Print `PROG: error: MESSAGE` (one line) on stderr; return status."""
    text = " ".join(str(message).split("\n"))
    print(f"{prog}: error: {text}", file=sys.stderr, flush=True)
    return status


def fail(prog: str, exc: BaseException) -> int:
    """`error` for an exception, with its status (`status_of`)."""
    return error(prog, exc, status_of(exc))


def warning(prog: str, message: str) -> None:
    print(f"{prog}: warning: {message}", file=sys.stderr, flush=True)


class Parser(argparse.ArgumentParser):
    """argparse with the convention's one-line usage error (status 2) instead of usage text + error;
    subcommand parsers inherit it."""

    def error(self, message: str):  # type: ignore[override]
        root = self.prog.split()[0]
        self.exit(USAGE, f"{root}: error: {message} (see `{self.prog} --help`)\n")
