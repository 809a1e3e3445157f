"""Functions the supervisor tests run in a supervised child (module level: pickled by reference)."""

from __future__ import annotations

import os
import signal
import tempfile
import time
import warnings
from pathlib import Path

from cosim.errors import SystemFileError
from cosim.master import progress
from cosim.results import Column, TableWriter


def add(a: float, b: float) -> float:
    return a + b


def pid() -> int:
    return os.getpid()


def temp_root() -> str:
    """The child's temporary folder (where System.load extracts FMUs)."""
    return tempfile.gettempdir()


def refuse(path: str) -> None:
    raise SystemFileError(path, "no such unit", element="Component", line=7)


def warn_then_add(a: float, b: float) -> float:
    warnings.warn("a system file's note", UserWarning, stacklevel=1)
    return a + b


def die(how: str, unit: str = "Plant", call: str = "fmi2DoStep", time_s: float | None = 0.25) -> None:
    """Say where the run is (as the master does), then die: segv, abort, exit0, exit3, hang."""
    if unit:
        progress.current().at(unit, call, time_s)
    if how == "segv":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif how == "abort":
        os.abort()
    elif how.startswith("exit"):
        os._exit(int(how[4:]))
    elif how == "hang":
        while True:
            time.sleep(0.05)
    time.sleep(5)


def stream_then_die(path: str, rows: int, how: str) -> None:
    """Stream `rows` rows of (time, x) into the table `path`, leave half a row in it, then die."""
    table = TableWriter(Path(path), [Column("time", "s"), Column("x", "m")])
    for k in range(rows):
        table.write_numbers((k * 1e-3, k * 0.5))
    table._file.write("0.123,4")  # a row cut in the middle, as a kill leaves it
    table._file.flush()
    die(how, time_s=rows * 1e-3)
