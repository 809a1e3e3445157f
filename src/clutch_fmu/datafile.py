"""Reading the project's TOML data files: every entry is `{value, unit, source}`, checked on load.

One-line errors name the file, the entry (`[section] key`) and the reason, as `ParameterError`.
"""

from __future__ import annotations

import contextlib
import math
import os
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .errors import ParameterError

RULES = ("any", "positive", "nonnegative", "negative")
MODELS_ENV = "CLUTCH_FMU_MODELS"  # a folder laid out as models/: the user's own copy of the data
PACKAGE_DIR = Path(__file__).resolve().parent  # the clutch_fmu package


def shipped_models_dir() -> Path:
    """The data that came with the package: `clutch_fmu/models/` of an installed wheel (copied there
    from the repository's `models/` when the wheel is built), else the source checkout's `models/`."""
    packaged = PACKAGE_DIR / "models"
    return packaged if packaged.is_dir() else PACKAGE_DIR.parents[1] / "models"


def models_dir() -> Path:
    """The folder of parameter and system files: `$CLUTCH_FMU_MODELS` (`clutch-fmu --models DIR`
    sets it), else the shipped data (`shipped_models_dir`)."""
    override = os.environ.get(MODELS_ENV)
    return Path(override) if override else shipped_models_dir()


@contextlib.contextmanager
def using_models_dir(folder: str | Path | None) -> Iterator[None]:
    """Within the block, `models_dir()` is `folder` (None: unchanged), here and in the child processes
    started meanwhile (the variable is inherited); a folder that does not exist is a ParameterError."""
    if folder is None:
        yield
        return
    path = Path(folder)
    if not path.is_dir():
        raise ParameterError(f"{path}: models folder not found")
    before = os.environ.get(MODELS_ENV)
    os.environ[MODELS_ENV] = str(path.resolve())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(MODELS_ENV, None)
        else:
            os.environ[MODELS_ENV] = before


def read_toml(path: Path, kind: str = "parameter") -> dict[str, Any]:
    """The parsed file, or a ParameterError naming it (missing, unreadable, not TOML); `kind` names
    the sort of file in the not-found message."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"{path}: {kind} file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML: {exc}") from None


def named_files(folder: Path) -> list[str]:
    """The stems of the TOML files in `folder`, sorted: the names a user may give for them."""
    return sorted(p.stem for p in folder.glob("*.toml"))


def resolve_named(name_or_path: str | Path, folder: Path, kind: str) -> Path:
    """A path as given (a Path, or text with a '/' or ending in .toml), or a bare name looked up as
    `folder/NAME.toml`: an unknown name is a ParameterError that lists the valid ones. (A path that
    does not exist is left to `read_toml`, which names it.)"""
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or "/" in text or text.endswith(".toml"):
        return Path(name_or_path)
    path = folder / f"{text}.toml"
    if not path.is_file():
        valid = ", ".join(named_files(folder))
        raise ParameterError(f"{folder}: unknown {kind} '{text}'; valid names: {valid}")
    return path


def section(data: dict[str, Any], name: str, path: Path) -> dict[str, Any]:
    """A table of the file (dotted names for nested tables), or a ParameterError if absent."""
    table: Any = data
    for part in name.split("."):
        table = table.get(part) if isinstance(table, dict) else None
        if table is None:
            raise ParameterError(f"{path}: missing table [{name}]")
    if not isinstance(table, dict):
        raise ParameterError(f"{path}: [{name}] must be a table")
    return table


def check_number(value: Any, rule: str, where: str, unit: str = "") -> float:
    """A finite number obeying the sign rule, as float; else a ParameterError naming `where`."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{where} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{where} must be finite, got {value}")
    bound = {"positive": value > 0.0, "nonnegative": value >= 0.0, "negative": value < 0.0}.get(rule, True)
    if not bound:
        relation = {"positive": "> 0", "nonnegative": ">= 0", "negative": "< 0"}[rule]
        raise ParameterError(f"{where} must be {relation}{' ' + unit if unit else ''}, got {value}")
    return value


def entry(table: dict[str, Any], key: str, unit: str, where: str, kind: type = float,
          rule: str = "any") -> Any:
    """The checked value of `table[key]` = {value, unit, source}; `where` names file and table."""
    value = _value(table, key, unit, where)
    if kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{where} {key}: value must be true or false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"{where} {key}: value must be an integer, got {value!r}")
        check_number(value, rule, f"{where} {key}", unit)
        return value
    return check_number(value, rule, f"{where} {key}", unit)


def reject_unknown(table: dict[str, Any], known: set[str], where: str, prefix: str = "") -> None:
    """A ParameterError if `table` has a key not in `known`: `WHERE: unknown key(s) ...; valid: ...`,
    every key shown with `prefix` (the dotted path of a nested table, `reference.`)."""
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise ParameterError(f"{where}: unknown key(s) {', '.join(prefix + k for k in unknown)}; "
                             f"valid: {', '.join(prefix + k for k in sorted(known))}")


def _value(table: dict[str, Any], key: str, unit: str, where: str) -> Any:
    """`table[key]["value"]` once the entry exists with a value and the expected unit."""
    item = table.get(key)
    if item is None:
        raise ParameterError(f"{where}: missing key '{key}'")
    if not isinstance(item, dict) or "value" not in item or "unit" not in item:
        raise ParameterError(f"{where} {key}: needs 'value' and 'unit'")
    if item["unit"] != unit:
        raise ParameterError(f"{where} {key}: unit must be '{unit}', got '{item['unit']}'")
    return item["value"]


def entry_list(table: dict[str, Any], key: str, unit: str, where: str,
               rule: str = "any") -> tuple[float, ...]:
    """The checked values of a table entry {value = [numbers], unit, source} (each by `rule`)."""
    value = _value(table, key, unit, where)
    if not isinstance(value, list) or not value:
        raise ParameterError(f"{where} {key}: value must be a non-empty list of numbers")
    return tuple(check_number(x, rule, f"{where} {key}[{k}]", unit) for k, x in enumerate(value))
