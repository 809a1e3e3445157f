"""A module of this package run in a child Python, for the checks that must survive the FMU they run.

`run_module("cosim.conformance.dynamic", [...], timeout)` runs `python -X faulthandler -m MODULE
ARGS` with this checkout first on PYTHONPATH (the child imports the same cosim as the parent, from
any working folder) and returns its exit status and output: a crash (a negative status, faulthandler's
traceback on stderr) or a hang (no status: killed after `timeout` seconds) is the caller's to report,
with `exit_reason` and `stderr_summary` for the words. The dynamic rules, the host comparison and the
cross-check runs use it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the folder that holds the cosim package


@dataclass(frozen=True)
class ChildRun:
    """What a child did: `returncode` None if it was killed at the timeout; its output as text (bytes
    that are not UTF-8 replaced), what it wrote before the kill included."""

    returncode: int | None
    stdout: str
    stderr: str


def _text(data: bytes | str | None) -> str:
    if isinstance(data, bytes):
        return data.decode("utf-8", "replace")
    return data or ""


def run_module(module: str, args: Sequence[str], timeout: float, *, stdin: bytes | None = None,
               cwd: Path | None = None) -> ChildRun:
    """`python -X faulthandler -m MODULE ARGS` in a child, `stdin` its input, at most `timeout` s."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    cmd = [sys.executable, "-X", "faulthandler", "-m", module, *args]
    try:
        done = subprocess.run(cmd, input=stdin, capture_output=True, env=env, cwd=cwd, timeout=timeout,
                              check=False)
    except subprocess.TimeoutExpired as exc:
        return ChildRun(None, _text(exc.stdout), _text(exc.stderr))
    return ChildRun(done.returncode, _text(done.stdout), _text(done.stderr))


def stderr_summary(text: str) -> str:
    """The gist of a dying child's stderr: faulthandler's fatal error and innermost frames, or the last
    lines."""
    lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
    fatal = next((line for line in lines if line.startswith("Fatal Python error")), None)
    if fatal is None:
        return " | ".join(lines[-3:])
    frames = [line for line in lines if line.startswith("File ")][:2]
    return "; ".join([fatal, *(f"in {frame[5:]}" for frame in frames)])


def exit_reason(returncode: int | None, timeout: float) -> str:
    """Why a child ended, in words: a hang (no status), a crash (a signal) or its exit status."""
    if returncode is None:
        return f"the FMU hung: no result within {timeout:g} s"
    if returncode < 0:
        try:
            return f"the host process crashed ({signal.Signals(-returncode).name})"
        except ValueError:
            return f"the host process was killed by signal {-returncode}"
    return f"the host process exited with status {returncode}"
