"""Recording chosen variables at a fixed interval: streamed to CSV through `cosim.results` (header
`time` and the recorded names, the units in the JSON beside it), flushed every `FLUSH_ROWS` rows and
when closed, so a run that fails keeps what it computed; and, unless `keep=False`, kept in memory.

Kept rows cost 8 bytes a value: they are gathered `CHUNK_ROWS` at a time and copied into the float64
structured array that `close` returns, grown in place (realloc) by a quarter when full and cut to the
rows at the end: the values and dtype a list of row tuples would give, bit for bit, without a second
copy of the rows. With `keep=False` nothing but the row count and the last time stays in memory,
so a long run streamed to CSV records in bounded memory.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import CosimError
from ..results import FLUSH_ROWS, Column, TableWriter
from ..ssp.units import Unit

__all__ = ["CHUNK_ROWS", "FLUSH_ROWS", "Recorder"]

TIME = Column("time", "s", "simulation time")
SECOND = Unit.from_attributes("s", {"s": 1})
CHUNK_ROWS = 4096  # kept rows are converted into the float64 buffer this many at a time


class Recorder:
    """`names` recorded; `units`: per name (unit name or "" , its definition or None); `path`: the CSV;
    `keep`: hold the rows in memory for `close` (else only `count` and `last_time`; needs `path`)."""

    def __init__(self, names: list[str], path: Path | None = None,
                 units: Sequence[tuple[str, Unit | None]] | None = None,
                 descriptions: Sequence[str] | None = None, keep: bool = True):
        if not keep and path is None:
            raise CosimError("nothing would be recorded: keep_data=False needs out, a CSV to stream the "
                             "rows into")
        self.names = names
        self.dtype = [("time", float)] + [(n, float) for n in names]
        self.keep = keep
        self.width = 1 + len(names)
        self.pending: list[tuple] = []  # at most CHUNK_ROWS rows not yet in the buffer
        self.buffer = np.empty(0, dtype=np.dtype(self.dtype))  # rows [0, stored) filled
        self.stored = 0
        self.count = 0
        self.last_time = math.nan
        self._data: np.ndarray | None = None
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
        row = (time, *values)
        self.count += 1
        self.last_time = time
        if self.keep:
            self.pending.append(row)
            if len(self.pending) >= CHUNK_ROWS:
                self._store()
        if self._table is not None:
            self._table.write_numbers(row)

    def write_rows(self, rows: np.ndarray) -> None:
        """A block of rows at once (float64, `width` a row: time, then the values), as `write` of each row
        would (the C kernel's way in: `cosim.master.kernel`)."""
        if not len(rows):
            return
        self.count += len(rows)
        self.last_time = float(rows[-1, 0])
        if self.keep:
            self._store()
            self._append(rows)
        if self._table is not None:
            self._table.write_rows(rows)

    def _store(self) -> None:
        """Move the pending rows into the buffer (grown by a quarter in place when full)."""
        if not self.pending:
            return
        self._append(np.array(self.pending, dtype=float).reshape(len(self.pending), self.width))
        self.pending = []

    def _append(self, block: np.ndarray) -> None:
        """Copy rows into the buffer after the stored ones (grown by a quarter in place when full)."""
        end = self.stored + len(block)
        if end > len(self.buffer):  # no view of the buffer is alive here: resize may move it
            grown = max(end, len(self.buffer) + len(self.buffer) // 4 + CHUNK_ROWS)
            self.buffer.resize(grown, refcheck=False)
        self.buffer.view(np.float64).reshape(len(self.buffer), self.width)[self.stored : end] = block
        self.stored = end

    def close(self, error: str | None = None) -> np.ndarray:
        """Close the CSV ("incomplete" with `error` if the run failed); the kept rows as a structured
        array (`time` [s] and a field per name; empty with those fields when not kept)."""
        if self._table is not None:
            self._table.close(error)
            self._table = None
        if self._data is None:
            self._store()
            self.buffer.resize(self.stored, refcheck=False)
            self._data, self.buffer = self.buffer, np.empty(0, dtype=self.buffer.dtype)
        return self._data
