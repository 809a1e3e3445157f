"""The studies' result tables on disk through `cosim.results`: X.csv with plain column names (SI
values; a time series has `time` first) and X.json beside it naming each column's unit, the units
defined as the FMUs define them (`fmi_export.units`)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.results import Column, read_array, write_array, write_table

from ..errors import ParameterError
from ..fmi_export.units import base_unit

__all__ = ["Column", "read_series", "si_units", "write_rows", "write_series"]


def si_units(columns: Sequence[Column]) -> dict[str, dict[str, float]]:
    """The BaseUnit definitions of the columns' units (unit name -> exponents and factor)."""
    return {c.unit: base_unit(c.unit) for c in columns if c.unit}


def write_series(path: Path, data: np.ndarray, columns: Sequence[Column]) -> Path:
    """A recorded time series (structured array with the columns' fields, `time` first) and its units."""
    if columns[0].name != "time":
        raise ValueError(f"{path}: a time series has 'time' as its first column, not '{columns[0].name}'")
    return write_array(path, data, columns, si_units(columns))


def write_rows(path: Path, columns: Sequence[Column], rows: Iterable[Mapping[str, Any]],
               extra: Mapping[str, Any] | None = None) -> Path:
    """A table of rows (dicts by column name; a missing value is an empty cell) and its units, with
    `extra` keys in the units file."""
    names = [c.name for c in columns]
    return write_table(path, columns, ([row.get(n) for n in names] for row in rows), si_units(columns),
                       extra=extra)


def read_series(path: Path, names: Sequence[str]) -> np.ndarray:
    """A time series written by `write_series` back as a structured array; ParameterError naming the
    file if its columns are not `names`."""
    try:
        data = read_array(path)
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read the results ({exc.strerror})") from None
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    if tuple(data.dtype.names) != tuple(names):
        raise ParameterError(f"{path}: columns {', '.join(data.dtype.names)}; expected {', '.join(names)}")
    return data
