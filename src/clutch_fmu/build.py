"""Every FMU the project builds, Python and C: `clutch-fmu build [--out DIR]`; where they are built by
default; and the FMU folders the commands run from.

Two kinds of folder: the project's own build folder (`default_fmu_dir`), which `ensure_built` fills
and rebuilds when an FMU is missing or older than its sources, and a folder the user names with
`--fmus DIR`, which is used as it is: never created, never written; a missing FMU is an error naming
it, a stale one a warning on stderr.
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Iterable
from pathlib import Path

from . import __version__
from .c_fmus import c_fmus
from .datafile import PACKAGE_DIR, models_dir, shipped_models_dir
from .errors import ClutchFmuError
from .python_fmus.build import FMUS, SHIM_SOURCE, python_files

FMUS_ENV = "CLUTCH_FMU_FMUS"  # the project's build folder, instead of the default below
FMUS_HELP = "folder of the FMUs, used as it is (default: the project's build folder, built when stale)"


class FmuFolderError(ClutchFmuError):
    """An FMU folder, or an FMU in it, is missing, or an FMU name is unknown: the message names them."""


def all_specs() -> dict:
    """Name -> spec of every FMU the project builds: the Python ones (FMUS), then the C ones."""
    return {**FMUS, **c_fmus()}


def known_names(names: Iterable[str] | None) -> list[str]:
    """The names (None: every FMU), or FmuFolderError naming the unknown ones and the known."""
    specs = all_specs()
    names = list(specs) if names is None else list(names)
    unknown = [n for n in names if n not in specs]
    if unknown:
        raise FmuFolderError(f"unknown FMU(s) {', '.join(unknown)}; known: {', '.join(specs)}")
    return names


def build_all(out_dir: str | Path, names: Iterable[str] | None = None) -> list[Path]:
    """Build the named FMUs (default all) into out_dir (created if needed)."""
    specs = all_specs()
    return [specs[n].build(Path(out_dir)) for n in known_names(names)]


def checkout_root() -> Path | None:
    """The repository when this package runs from a source checkout (`src/clutch_fmu/` beside
    `pyproject.toml` and `models/`), else None (an installed wheel)."""
    root = PACKAGE_DIR.parents[1]
    checkout = PACKAGE_DIR.parent.name == "src" and (root / "pyproject.toml").is_file()
    return root if checkout and (root / "models").is_dir() else None


def default_fmu_dir() -> Path:
    """The project's own build folder: `$CLUTCH_FMU_FMUS`; else `fmus/` of a source checkout built from
    its `models/`; else a folder per version under the user's cache,
    `${XDG_CACHE_HOME:-~/.cache}/clutch-fmu/VERSION/fmus`, with a suffix per models folder when the
    data is not the shipped one (FMUs carry their data: two data sets never share a folder)."""
    override = os.environ.get(FMUS_ENV)
    if override:
        return Path(override)
    models = models_dir().resolve()
    root = checkout_root()
    if root is not None and models == (root / "models").resolve():
        return root / "fmus"
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    base = cache / "clutch-fmu" / __version__
    if models == shipped_models_dir().resolve():
        return base / "fmus"
    return base / f"fmus-{hashlib.sha256(str(models).encode()).hexdigest()[:12]}"


def _newest_source() -> float:
    """mtime of the newest file an FMU is built from: this package's code and C sources, the shim,
    the model data."""
    files = [*python_files(PACKAGE_DIR), SHIM_SOURCE, *sorted((PACKAGE_DIR / "c_fmus").rglob("*.[ch]"))]
    files += [models_dir() / name for spec in all_specs().values() for name in spec.data_files]
    return max(p.stat().st_mtime for p in files if p.is_file())


def _stale(folder: Path, names: list[str]) -> tuple[list[str], list[str]]:
    """(missing, older than the sources) of the named FMUs in folder."""
    newest = _newest_source()
    missing = [n for n in names if not (folder / f"{n}.fmu").is_file()]
    old = [n for n in names if n not in missing and (folder / f"{n}.fmu").stat().st_mtime < newest]
    return missing, old


def ensure_built(fmu_dir: str | Path | None = None, names: Iterable[str] | None = None) -> Path:
    """The folder to run the named FMUs (default all) from.

    None (or the project's build folder by name): `default_fmu_dir()`, where the missing and stale
    ones are built first (a progress line on stderr). A folder the user named is used as it is: it
    must exist and hold the FMUs (else FmuFolderError naming them); FMUs older than the package
    sources get one warning line on stderr and are not rebuilt.
    """
    names = known_names(names)
    own = default_fmu_dir()
    folder = own if fmu_dir is None else Path(fmu_dir)
    if folder.resolve() == own.resolve():
        missing, old = _stale(own, names)
        if missing or old:
            print(f"building {', '.join(missing + old)} into {own}/", file=sys.stderr, flush=True)
            build_all(own, [n for n in names if n in missing or n in old])
        return own
    if not folder.is_dir():
        raise FmuFolderError(f"{folder}: FMU folder not found (build one with `clutch-fmu build --out "
                             f"{folder}`, or leave out --fmus for the project's own build)")
    missing, old = _stale(folder, names)
    if missing:
        raise FmuFolderError(f"{folder}: no {', '.join(f'{n}.fmu' for n in missing)} (build with "
                             f"`clutch-fmu build --out {folder} {' '.join(missing)}`)")
    if old:
        print(f"clutch-fmu: warning: {folder}: {', '.join(f'{n}.fmu' for n in old)} older than the package "
              f"sources, used as they are (rebuild: clutch-fmu build --out {folder} {' '.join(old)})",
              file=sys.stderr, flush=True)
    return folder
