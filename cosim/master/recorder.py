"""Recording chosen variables at a fixed interval: in memory (numpy structured array) and streamed
to CSV, flushed every `FLUSH_ROWS` rows and when closed, so a run that fails keeps what it computed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

FLUSH_ROWS = 200


class Recorder:
    def __init__(self, names: list[str], path: Path | None = None):
        self.names = names
        self.dtype = [("time", float)] + [(n, float) for n in names]
        self.rows: list[tuple] = []
        self.count = 0
        self.path = path
        self._file = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(path, "w", encoding="utf-8", newline="\n")  # noqa: SIM115 - closed in close()
            self._file.write(",".join(["time", *names]) + "\n")

    def write(self, time: float, values: list[float]) -> None:
        self.rows.append((time, *values))
        self.count += 1
        if self._file is not None:
            self._file.write(",".join(repr(float(v)) for v in (time, *values)) + "\n")
            if self.count % FLUSH_ROWS == 0:
                self._file.flush()

    def close(self) -> np.ndarray:
        if self._file is not None:
            self._file.close()
            self._file = None
        return np.array(self.rows, dtype=self.dtype)
