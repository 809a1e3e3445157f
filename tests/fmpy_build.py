"""fmpy's source build of an FMU (`fmpy.build.build_platform_binary`, what `fmpy compile` runs), and
why it cannot run here (the `hosts("cmake")` mark of tests/conftest.py).

It runs CMake (the `cmake` pip package, a dependency of fmpy, in the venv's bin/) with its Makefile
generator (make) on fmpy's CMakeLists.txt, whose project() enables C and C++: it needs make and a C++
compiler beside gcc (`apt-get install make g++`, which .ci/run installs).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from fmpy import extract
from fmpy.build import build_platform_binary

BUILD_INSTALL = "apt-get install make g++"


def build_path() -> str:
    """PATH with the venv's bin/ (where pip puts cmake) first."""
    return str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", "")


def source_build_problem() -> str | None:
    """Why fmpy's source build cannot run here, or None."""
    missing = [tool for tool in ("cmake", "make", "c++") if shutil.which(tool, path=build_path()) is None]
    if not missing:
        return None
    hint = "pip install cmake" if missing == ["cmake"] else BUILD_INSTALL
    return f"fmpy's source build needs {', '.join(missing)}, not found on PATH: {hint}"


def fmpy_source_build(fmu: Path, folder: Path, cmake_options: dict[str, str] | None = None) -> Path:
    """`fmu` extracted into `folder` without its binaries, then binaries/<platform> built by fmpy from
    sources/ alone (all warnings, as errors; `cmake_options` added); `folder`."""
    extract(str(fmu), unzipdir=str(folder))
    shutil.rmtree(folder / "binaries")
    build_dir = folder.parent / f"{folder.name}-cmake"
    build_dir.mkdir()
    old = os.environ.get("PATH", "")
    os.environ["PATH"] = build_path()
    try:
        build_platform_binary(folder, build_dir=build_dir, all_warnings=True,
                              cmake_options={"CMAKE_COMPILE_WARNING_AS_ERROR:BOOL": "ON",
                                             **(cmake_options or {})})
    finally:
        os.environ["PATH"] = old
    return folder
