"""The C toolchain both kinds of FMU are built with: the compiler and fmpy's FMI 2.0 headers."""

from __future__ import annotations

import shutil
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
