"""The tools of the win64 tests: the mingw-w64 cross compiler and wine (64-bit) with its prefix.

Both are Debian packages (`apt-get install gcc-mingw-w64-x86-64 wine64 wine`, which .ci/run installs).
wine runs in its own prefix, `${XDG_CACHE_HOME:-~/.cache}/clutch-fmu/wine64`: created by the first run
(about 10 s and 0.7 GB here), then each start costs about 0.5 s. WINEDEBUG=-all keeps wine's own
messages off the host's stderr. CLUTCH_FMU_WINE names the 64-bit wine loader to use instead of the one
found (wine64 on PATH, else Debian's /usr/lib/wine/wine64): for a wine installed elsewhere, or, in
tests/c_fmus/test_wine_unavailable.py, a wine that is not there.
"""

from __future__ import annotations

import fcntl
import functools
import os
import shutil
import subprocess
from pathlib import Path

MINGW_GCC = "x86_64-w64-mingw32-gcc"
WINE_INSTALL = "apt-get install wine64 wine"
MINGW_INSTALL = "apt-get install gcc-mingw-w64-x86-64"
WINE64_DEBIAN = Path("/usr/lib/wine/wine64")  # Debian's wine64 package puts it here, not on PATH
WINE_VARIABLE = "CLUTCH_FMU_WINE"  # the wine loader to use, overriding the search


def wine_command() -> str | None:
    """The 64-bit wine loader: $CLUTCH_FMU_WINE if set (None if it is not an executable file), else
    wine64 on PATH, Debian's /usr/lib/wine/wine64, or None."""
    chosen = os.environ.get(WINE_VARIABLE)
    if chosen:
        return chosen if os.path.isfile(chosen) and os.access(chosen, os.X_OK) else None
    found = shutil.which("wine64")
    if found:
        return found
    return str(WINE64_DEBIAN) if WINE64_DEBIAN.is_file() and os.access(WINE64_DEBIAN, os.X_OK) else None


def wine_environment() -> dict[str, str]:
    """This process's environment with the project's wine prefix and wine's messages off."""
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    prefix = cache / "clutch-fmu" / "wine64"
    prefix.parent.mkdir(parents=True, exist_ok=True)
    return {**os.environ, "WINEPREFIX": str(prefix), "WINEDEBUG": "-all"}


def windows_path(path: Path) -> str:
    """`path` as wine's default Z: drive (the Unix root) names it."""
    return "Z:" + str(Path(path).resolve()).replace("/", "\\")


def mingw_problem() -> str | None:
    """Why win64 binaries cannot be built here, or None."""
    if shutil.which(MINGW_GCC) is None:
        return f"{MINGW_GCC} not found on PATH: {MINGW_INSTALL}"
    return None


@functools.cache
def wine_problem() -> str | None:
    """Why a win64 program cannot run under wine here (not installed, or it cannot start), or None."""
    wine = wine_command()
    if wine is None:
        if os.environ.get(WINE_VARIABLE):
            return f"{WINE_VARIABLE}={os.environ[WINE_VARIABLE]} is not an executable wine64: {WINE_INSTALL}"
        return f"wine64 not found (on PATH or at {WINE64_DEBIAN}): {WINE_INSTALL}"
    env = wine_environment()
    # the first start creates the prefix: test workers (pytest -n) take turns at it, under a lock
    with open(Path(env["WINEPREFIX"]).with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            done = subprocess.run([wine, "cmd", "/c", "echo", "wine-ok"], capture_output=True, text=True,
                                  env=env, timeout=300, check=False)
        except subprocess.TimeoutExpired:
            return f"{wine} cmd /c echo did not end within 300 s: wine cannot start on this machine"
    if done.returncode != 0 or "wine-ok" not in done.stdout:
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        return f"{wine} cannot start on this machine (exit {done.returncode}: {last})"
    return None
