"""Recording chosen variables at a fixed interval: in memory (numpy structured array) and streamed
to CSV through `cosim.results` (header `time` and the recorded names, the units in the JSON beside it),
flushed every `FLUSH_ROWS` rows and when closed, so a run that fails keeps what it computed."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..results import FLUSH_ROWS, Column, TableWriter
from ..ssp.units import Unit

__all__ = ["FLUSH_ROWS", "Recorder"]

TIME = Column("time", "s", "simulation time")
SECOND = Unit.from_attributes("s", {"s": 1})


class Recorder:
    """`names` recorded; `units`: per name (unit name or "" , its definition or None); `path`: the CSV."""

    def __init__(self, names: list[str], path: Path | None = None,
                 units: Sequence[tuple[str, Unit | None]] | None = None,
                 descriptions: Sequence[str] | None = None):
        self.names = names
        self.dtype = [("time", float)] + [(n, float) for n in names]
        self.rows: list[tuple] = []
        self.count = 0
        self.path = path
        self._table: TableWriter | None = None
        if path is not None:
            units = list(units) if units is not None else [("", None)] * len(names)
            descriptions = list(descriptions) if descriptions is not None else [""] * len(names)
            columns = [TIME, *(Column(n, u, d)
                               for n, (u, _), d in zip(names, units, descriptions, strict=True))]
            definitions = {"s": SECOND, **{u: d for u, d in units if u and d is not None}}
            self._table = TableWriter(path, columns, definitions)

    def write(self, time: float, values: list[float]) -> None:
        self.rows.append((time, *values))
        self.count += 1
        if self._table is not None:
            self._table.write_numbers((time, *values))

    def close(self, error: str | None = None) -> np.ndarray:
        """The rows recorded; the CSV closed, "incomplete" with `error` if the run failed."""
        if self._table is not None:
            self._table.close(error)
            self._table = None
        return np.array(self.rows, dtype=self.dtype)
