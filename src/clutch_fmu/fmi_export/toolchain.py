"""The C toolchain both kinds of FMU are built with: the compiler, fmpy's FMI 2.0 headers, and the
optional mingw-w64 cross compiler of the C FMUs' win64 binaries."""

from __future__ import annotations

import functools
import shutil
import sys
from pathlib import Path

import fmpy

from ..errors import BuildError

FMI2_HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"  # fmi2Functions.h and the rest


def c_compiler(purpose: str) -> str:
    """The system's C compiler (gcc or cc), or a BuildError saying what it is needed for."""
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise BuildError(f"no C compiler (gcc or cc) on PATH: it is needed for {purpose}; "
                         "install one (Debian: apt-get install gcc)")
    return gcc


MINGW_GCC = "x86_64-w64-mingw32-gcc"  # Debian: gcc-mingw-w64-x86-64 (or its -win32 flavour alone)
MINGW_INSTALL = "apt-get install gcc-mingw-w64-x86-64"


def win64_compiler() -> str | None:
    """The mingw-w64 cross compiler on PATH (MINGW_GCC), or None after one line on stderr (once per
    process) saying that the C FMUs get no win64 binary and how to install it."""
    found = shutil.which(MINGW_GCC)
    if found is None:
        _say_no_win64(MINGW_GCC)
    return found


@functools.cache
def _say_no_win64(name: str) -> None:
    print(f"clutch-fmu: {name} not found on PATH: the C FMUs are built for linux64 only, without their "
          f"win64 binary (install: {MINGW_INSTALL})", file=sys.stderr, flush=True)
