"""Result tables on disk: one CSV writer and one units convention for every table the project writes.

`X.csv`: comma-separated, UTF-8, `\\n` line ends. The first line holds the column names as they are
(`time`, `position`, `Plant.position`: no units in the header); a time series has `time` [s] first. Each
further line is one row: floats by `repr` (the shortest text that reads back to the same double; `inf`,
`nan`), integers as they are, booleans `true`/`false`, None empty, text as it is (quoted by the CSV rules
only where it holds a comma, a quote or a line break). Values in SI. A numeric time series reads with
`fmpy.util.read_csv` (and plots with `fmpy.util.plot_result`), with numpy or pandas.

`X.json` beside it (the table's name with `.json` for its extension), written when the CSV is opened,
so a run that fails midway leaves both. Both are written atomically (`cosim.atomic`): the sidecar under
`X.json.partial` then renamed; the CSV streams into `X.csv.partial` and is renamed to `X.csv` when the
table is closed (the run's end, an error too), so a process killed midway leaves `X.csv.partial`,
never a half-written `X.csv`:

    {"table": "X.csv",
     "columns": [{"name": "time", "unit": "s", "description": "..."}, ...],   # in the CSV's order
     "units": {"s": {"s": 1}, "N.m": {"kg": 1, "m": 2, "s": -2}, "mm": {"m": 1, "factor": 0.001}, ...}}

`unit` is an FMI/Modelica unit name ("1": dimensionless; "": no unit: labels, flags, counts, or a unit
nobody declared); `units` defines each named unit as an FMI 2.0 BaseUnit (SI base-unit exponents kg, m, s,
A, K, mol, cd, rad, and `factor`, `offset` when not 1 and 0: value in SI = factor * value + offset).
A writer may add its own keys to the JSON (the sweep's spec and counts). `status` says whether the CSV
is whole: "running" while it is written, "complete" once closed after the last row, "incomplete" (with
`error`, the reason in one line) when the run that wrote it failed or its process died (then the
supervisor, `cosim.supervisor`, trims `X.csv.partial` to its last full row and renames it:
`finish_incomplete`).
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_write_text, partial_path
from .ssp.units import BASE, Unit

FLUSH_ROWS = 50  # a streamed table is flushed after its header, every this many rows and when closed
# (a process that dies loses at most the rows since the last flush: a write of about 5 kB per 50 rows)
Units = Mapping[str, "Unit | Mapping[str, Any] | None"]  # unit name -> its Unit or base_unit dict


@dataclass(frozen=True)
class Column:
    """A table column: its name in the header, its unit (FMI/Modelica name; "" none) and meaning."""

    name: str
    unit: str = ""
    description: str = ""


def sidecar_path(path: str | Path) -> Path:
    """The units file beside a table: X.csv -> X.json (X.parquet -> X.json; X.json -> X.json.json)."""
    path = Path(path)
    return path.with_name(path.name + ".json") if path.suffix == ".json" else path.with_suffix(".json")


def base_unit(unit: Unit) -> dict[str, float]:
    """A unit's definition as the sidecar holds it: the non-zero exponents, factor and offset if not 1, 0."""
    out: dict[str, float] = {k: e for k, e in zip(BASE, unit.exponents, strict=True) if e}
    if unit.factor != 1.0:
        out["factor"] = unit.factor
    if unit.offset != 0.0:
        out["offset"] = unit.offset
    return out


def parse_base_unit(name: str, definition: Mapping[str, Any]) -> Unit:
    """A sidecar's unit definition back as a Unit; ValueError naming the unit if it is not one."""
    if not isinstance(definition, Mapping):
        raise ValueError(f"unit '{name}': the definition is not an object")
    unknown = sorted(set(definition) - {*BASE, "factor", "offset"})
    if unknown:
        raise ValueError(f"unit '{name}': unknown key(s) {', '.join(unknown)}")
    for key in BASE:
        value = definition.get(key, 0)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"unit '{name}': exponent '{key}' must be an integer, got {value!r}")
    for key, default in (("factor", 1.0), ("offset", 0.0)):
        value = definition.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"unit '{name}': '{key}' must be a finite number, got {value!r}")
    if definition.get("factor", 1.0) == 0:
        raise ValueError(f"unit '{name}': 'factor' must not be 0")
    return Unit.from_attributes(name, dict(definition))


def sidecar_json(csv_name: str, columns: Sequence[Column], units: Units,
                 extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The JSON beside a table: its columns in order, the definitions of their units (those known in
    `units`, a Unit or its base_unit dict), then `extra` keys."""
    names = [c.name for c in columns]
    if len(set(names)) != len(names):
        raise ValueError(f"{csv_name}: a column name is repeated: {names}")
    definitions: dict[str, dict[str, float]] = {}
    for c in columns:
        known = units.get(c.unit) if c.unit else None
        if known is not None and c.unit not in definitions:
            definitions[c.unit] = base_unit(known) if isinstance(known, Unit) else dict(known)
    return {
        "table": csv_name,
        "columns": [{"name": c.name, "unit": c.unit, "description": c.description} for c in columns],
        "units": dict(sorted(definitions.items())),
        **(extra or {}),
    }


def cell(value: Any) -> str:
    """A CSV cell: floats by repr (round trip, inf, nan), booleans true/false, None empty."""
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


class TableWriter:
    """A CSV table streamed row by row into `path`.partial, its sidecar written at the start
    (`sidecar=False`: none, for a format that fixes its own files, as the FMI cross-check's); close it
    (or use it as a context): then the CSV is renamed to `path`."""

    def __init__(self, path: str | Path, columns: Sequence[Column],
                 units: Units | None = None, *,
                 extra: Mapping[str, Any] | None = None, sidecar: bool = True, quote_names: bool = False):
        self.path = Path(path)
        self.columns = list(columns)
        self.rows = 0
        self._info = sidecar_json(self.path.name, self.columns, units or {}, extra) if sidecar else None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self._info is not None:
            self._info["status"] = "running"
            _write_sidecar(self.path, self._info)
        self.partial = partial_path(self.path)
        self._file = open(self.partial, "w", encoding="utf-8", newline="")  # noqa: SIM115 - closed in close()
        self._csv = csv.writer(self._file, lineterminator="\n")
        names = [c.name for c in self.columns]
        if quote_names:
            self._file.write(",".join('"' + n.replace('"', '""') + '"' for n in names) + "\n")
        else:
            self._csv.writerow(names)
        self._file.flush()

    def write(self, values: Sequence[Any]) -> None:
        """One row, a value per column."""
        if len(values) != len(self.columns):
            raise ValueError(f"{self.path}: a row of {len(values)} values for {len(self.columns)} columns")
        self._csv.writerow([cell(v) for v in values])
        self._count()

    def write_numbers(self, values: Sequence[float]) -> None:
        """One row of numbers (the fast path of a streamed time series: no check of each value's kind)."""
        if len(values) != len(self.columns):
            raise ValueError(f"{self.path}: a row of {len(values)} values for {len(self.columns)} columns")
        self._file.write(",".join([repr(float(v)) for v in values]) + "\n")
        self._count()

    def write_rows(self, rows) -> None:
        """Rows of numbers at once (a 2-D float array, a row per line, the text `write_numbers` gives);
        flushed when they reach a multiple of FLUSH_ROWS rows, as row by row."""
        if len(rows) and len(rows[0]) != len(self.columns):
            raise ValueError(f"{self.path}: rows of {len(rows[0])} values for {len(self.columns)} columns")
        self._file.write("".join(",".join([repr(v) for v in row]) + "\n" for row in rows.tolist()))
        before, self.rows = self.rows, self.rows + len(rows)
        if self.rows // FLUSH_ROWS > before // FLUSH_ROWS:
            self._file.flush()

    def _count(self) -> None:
        self.rows += 1
        if self.rows % FLUSH_ROWS == 0:
            self._file.flush()

    def close(self, error: str | None = None) -> None:
        """Flush, close and rename the CSV onto its final name (once); the sidecar's status "complete",
        or "incomplete" with `error` (one line) when the run that wrote it failed."""
        if not self._file.closed:
            self._file.close()
            os.replace(self.partial, self.path)
            if self._info is not None:
                _write_sidecar(self.path, {**self._info, **_status(error)})

    def __enter__(self) -> TableWriter:
        return self

    def __exit__(self, kind, value, traceback) -> None:
        self.close(None if value is None else " ".join(str(value).split()) or type(value).__name__)


def _status(error: str | None) -> dict[str, str]:
    return {"status": "complete"} if error is None else {"status": "incomplete", "error": error}


def _write_sidecar(path: Path, info: Mapping[str, Any]) -> None:
    atomic_write_text(sidecar_path(path), json.dumps(info, indent=2) + "\n")


def finish_incomplete(path: str | Path, error: str) -> bool:
    """After the process streaming table `path` died: `path`.partial trimmed to its last full row
    (its last line end) and renamed to `path`, the sidecar's status "incomplete" with `error`. False if
    there was no partial file (the table was closed, or never opened)."""
    path = Path(path)
    partial = partial_path(path)
    if not partial.is_file():
        return False
    with open(partial, "r+b") as f:
        size = f.seek(0, os.SEEK_END)
        end, block = size, 65536
        while end > 0:  # back from the end to the last b"\n"
            start = max(0, end - block)
            f.seek(start)
            cut = f.read(end - start).rfind(b"\n")
            if cut >= 0:
                end = start + cut + 1
                break
            end = start
        f.truncate(end)
    os.replace(partial, path)
    sidecar = sidecar_path(path)
    try:
        info = json.loads(sidecar.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return True  # no sidecar (a table without one) or an unreadable one: nothing to mark
    if isinstance(info, dict):
        _write_sidecar(path, {**info, **_status(" ".join(error.split()))})
    return True


def write_table(path: str | Path, columns: Sequence[Column], rows: Iterable[Sequence[Any]],
                units: Units | None = None, *,
                extra: Mapping[str, Any] | None = None, sidecar: bool = True,
                quote_names: bool = False) -> Path:
    """Write a whole table (rows of values in column order) and its sidecar; the CSV's path."""
    with TableWriter(path, columns, units, extra=extra, sidecar=sidecar, quote_names=quote_names) as out:
        for row in rows:
            out.write(row)
    return out.path


def write_array(path: str | Path, data: np.ndarray, columns: Sequence[Column],
                units: Units | None = None, *,
                extra: Mapping[str, Any] | None = None, sidecar: bool = True,
                quote_names: bool = False) -> Path:
    """Write the fields of a structured array named by `columns`, in their order (a time series: the
    first is `time`)."""
    missing = [c.name for c in columns if c.name not in (data.dtype.names or ())]
    if missing:
        raise ValueError(f"{path}: the data has no field(s) {', '.join(missing)}")
    fields = [data[c.name].tolist() for c in columns]
    return write_table(path, columns, zip(*fields, strict=True), units, extra=extra, sidecar=sidecar,
                       quote_names=quote_names)


def read_columns(path: str | Path) -> list[Column]:
    """The columns of a table from its sidecar (a one-line error naming the file if it is missing or bad)."""
    json_path = sidecar_path(path)
    try:
        info = json.loads(json_path.read_text(encoding="utf-8"))
        return [Column(c["name"], c.get("unit", ""), c.get("description", "")) for c in info["columns"]]
    except FileNotFoundError:
        raise ValueError(f"{json_path}: units file not found (beside {Path(path).name})") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{json_path}: not a table's units file ({exc})") from None


def read_units(path: str | Path) -> dict[str, Unit | None]:
    """Column name -> its Unit from the sidecar of `path` (None: no unit or none defined)."""
    info = json.loads(sidecar_path(path).read_text(encoding="utf-8"))
    definitions = {n: parse_base_unit(n, d) for n, d in info.get("units", {}).items()}
    return {c.name: definitions.get(c.unit) for c in read_columns(path)}


def read_array(path: str | Path) -> np.ndarray:
    """A numeric table back as a structured array of floats, fields named as in the header."""
    path = Path(path)
    with open(path, encoding="utf-8", newline="") as handle:
        reader = csv.reader(handle)
        try:
            names = next(reader)
        except StopIteration:
            raise ValueError(f"{path}: empty file, no header") from None
        rows = []
        for line, row in enumerate(reader, start=2):
            if len(row) != len(names):
                raise ValueError(f"{path}:{line}: {len(row)} values for {len(names)} columns")
            try:
                rows.append(tuple(float(v) for v in row))
            except ValueError:
                raise ValueError(f"{path}:{line}: a value is not a number") from None
    return np.array(rows, dtype=[(n, float) for n in names])
