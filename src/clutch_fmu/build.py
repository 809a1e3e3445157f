"""Every FMU the project builds, Python and C: `clutch-fmu build [--out DIR]`, and the staleness check."""

from __future__ import annotations

from pathlib import Path

from .c_fmus import c_fmus
from .datafile import models_dir
from .fmi_export.toolchain import BuildError
from .python_fmus.build import FMUS, PACKAGE_DIR, SHIM_SOURCE, python_files


def all_specs() -> dict:
    """Name -> spec of every FMU the project builds: the Python ones (FMUS), then the C ones."""
    return {**FMUS, **c_fmus()}


def build_all(out_dir: str | Path = "fmus", names: list[str] | None = None) -> list[Path]:
    """Build the named FMUs (default all) into out_dir."""
    specs = all_specs()
    names = names or list(specs)
    unknown = [n for n in names if n not in specs]
    if unknown:
        raise BuildError(f"unknown FMU(s) {', '.join(unknown)}; known: {', '.join(specs)}")
    return [specs[n].build(Path(out_dir)) for n in names]


def _newest_source() -> float:
    """mtime of the newest file an FMU is built from: this package's code and C sources, the shim,
    the model data."""
    files = [*python_files(PACKAGE_DIR), SHIM_SOURCE, *sorted((PACKAGE_DIR / "c_fmus").rglob("*.[ch]"))]
    files += [models_dir() / name for spec in all_specs().values() for name in spec.data_files]
    return max(p.stat().st_mtime for p in files if p.is_file())


def ensure_built(out_dir: str | Path = "fmus") -> Path:
    """Build the FMUs into out_dir if any is missing or older than its sources; return out_dir."""
    out_dir = Path(out_dir)
    newest = _newest_source()
    stale = [n for n in all_specs() if not (out_dir / f"{n}.fmu").is_file() or
             (out_dir / f"{n}.fmu").stat().st_mtime < newest]
    if stale:
        print(f"building {', '.join(stale)} into {out_dir}/")
        build_all(out_dir, stale)
    return out_dir
