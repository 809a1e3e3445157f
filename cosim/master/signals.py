"""Signals for a system's input connectors: piecewise constant (`hold`) or piecewise linear in time,
from a CSV file (a `time` column in seconds, one column per input connector) or Python callables."""

from __future__ import annotations

import csv
import math
from bisect import bisect_right
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import SystemFileError

INTERPOLATIONS = ("hold", "linear")


class Signal:
    """value(t): `hold` keeps each sample until the next time (right-continuous), `linear` joins them;
    before the first time the first value, after the last the last value."""

    def __init__(self, times: list[float], values: list[float], interpolation: str = "hold", name: str = ""):
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got '{interpolation}'")
        if not times or len(times) != len(values):
            raise ValueError(f"signal '{name}': needs as many values as times, at least one")
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise ValueError(f"signal '{name}': times must increase strictly")
        self.times, self.values, self.interpolation, self.name = (
            list(times),
            list(values),
            interpolation,
            name,
        )

    def __call__(self, t: float) -> float:
        times = self.times
        k = bisect_right(times, t + 1e-12) - 1
        if k < 0:
            return self.values[0]
        if self.interpolation == "hold" or k >= len(times) - 1:
            return self.values[k]
        t0, t1 = times[k], times[k + 1]
        return self.values[k] + (self.values[k + 1] - self.values[k]) * (t - t0) / (t1 - t0)


    def values_at(self, times: np.ndarray) -> np.ndarray:
        """value(t) at each of `times` [s] at once, bit for bit what calling it at each time gives (the same
        operations in the same order, elementwise; the C kernel samples its inputs so, a block at a time)."""
        t = np.asarray(times, dtype=float)
        knots = np.array(self.times, dtype=float)
        values = np.array(self.values, dtype=float)
        k = np.searchsorted(knots, t + 1e-12, side="right") - 1
        held = values[np.clip(k, 0, len(values) - 1)]
        if self.interpolation == "hold" or len(knots) < 2:
            return held
        j = np.clip(k, 0, len(knots) - 2)
        t0, t1 = knots[j], knots[j + 1]
        linear = values[j] + (values[j + 1] - values[j]) * (t - t0) / (t1 - t0)
        return np.where((k >= 0) & (k < len(knots) - 1), linear, held)


def read_csv(path: str | Path, interpolation: str = "hold") -> dict[str, Signal]:
    """Signals by column name from a CSV with a `time` column [s]."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except FileNotFoundError:
        raise SystemFileError(path, "input file not found") from None
    if not rows or not rows[0] or rows[0][0].strip() != "time":
        raise SystemFileError(path, "the first column of the header must be 'time' (seconds)", line=1)
    names = [n.strip() for n in rows[0][1:]]
    columns: list[list[float]] = [[] for _ in range(len(names) + 1)]
    for number, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(names) + 1:
            raise SystemFileError(path, f"{len(row)} fields, the header has {len(names) + 1}", line=number)
        for column, text in zip(columns, row, strict=True):
            try:
                value = float(text)
            except ValueError:
                raise SystemFileError(path, f"'{text}' is not a number", line=number) from None
            if not math.isfinite(value):
                raise SystemFileError(path, f"'{text}' is not a finite number", line=number)
            column.append(value)
    try:
        return {name: Signal(columns[0], columns[i + 1], interpolation, name) for i, name in enumerate(names)}
    except ValueError as exc:
        raise SystemFileError(path, str(exc)) from None


def as_signal(value: float | Callable[[float], float] | Signal) -> Callable[[float], float]:
    """A callable of time from a constant, a callable or a Signal."""
    if callable(value):
        return value
    constant = float(value)
    return lambda _t: constant
