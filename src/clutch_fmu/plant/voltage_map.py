"""Resistive voltage of the winding va(x3) [V] against armature current x3 [A] (paper Fig. 6).

A table of measured or assumed points, interpolated by a monotone cubic (PCHIP: C1, no overshoot
between points) and extrapolated linearly with the end slopes. The slopes at the knots come from
scipy's PchipInterpolator once at load; evaluation is scalar pure Python because it runs inside the
plant's right-hand side tens of thousands of times per simulated second.

The armature resistance R is a parameter of its own (issue 19 item 3): the table describes a winding of
resistance R_table, its own resistance read from the table as the mean of its two end slopes (at large
|x3| the brush drop has saturated and va rises as R x3 alone). A plant with resistance R uses

    va(x3) = va_table(x3) + (R - R_table) x3                                  (5c), Fig. 6

i.e. the winding's ohmic part changes and the nonlinear part near zero current (the brush drop, a
contact voltage that does not scale with the copper's resistance) stays. Scaling the whole table by
R / R_table instead would scale the brush drop with the copper, which a warm winding does not do.
`with_resistance` shifts the knot values by (R - R_table) x_k and the knot slopes by (R - R_table):
the Hermite cubic reproduces a linear function exactly, so the shifted map is va_table + (R - R_table) x3
to rounding everywhere (between the knots and in the linear extrapolation), without a new PCHIP fit.
At R = R_table the map is the table itself, bit for bit.
"""

from __future__ import annotations

import csv
import math
from bisect import bisect_right
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from ..errors import ParameterError

CURRENT_HEADER = "current [A]"
VOLTAGE_HEADER = "voltage [V]"


@dataclass(frozen=True)
class VoltageMap:
    """va(i): knots `current` [A] strictly increasing, `voltage` [V], PCHIP `slope` [V/A] at each knot;
    `resistance` [Ohm] the winding resistance it describes (a table's: the mean of its end slopes)."""

    current: tuple[float, ...]
    voltage: tuple[float, ...]
    slope: tuple[float, ...]
    resistance: float
    table: VoltageMap | None = field(default=None, compare=False, repr=False)  # shifted from: that table

    @classmethod
    def from_points(cls, current, voltage, origin: str = "voltage map") -> VoltageMap:
        """Build from points; raise ParameterError if they are too few, not increasing or not finite."""
        i = np.asarray(current, dtype=float)
        v = np.asarray(voltage, dtype=float)
        if i.ndim != 1 or i.shape != v.shape or i.size < 2:
            raise ParameterError(f"{origin}: needs at least two (current, voltage) points")
        if not (np.all(np.isfinite(i)) and np.all(np.isfinite(v))):
            raise ParameterError(f"{origin}: values must be finite")
        if np.any(np.diff(i) <= 0):
            raise ParameterError(f"{origin}: current must be strictly increasing")
        if np.any(np.diff(v) < 0):
            raise ParameterError(f"{origin}: voltage must not decrease with current (a resistive map)")
        slope = PchipInterpolator(i, v).derivative()(i)
        resistance = 0.5 * (float(slope[0]) + float(slope[-1]))
        if not resistance > 0.0:
            raise ParameterError(f"{origin}: the end slopes (the winding's resistance R_table) must be > 0 "
                                 f"V/A, got {float(slope[0]):g} and {float(slope[-1]):g}")
        return cls(tuple(i.tolist()), tuple(v.tolist()), tuple(float(s) for s in slope), resistance)

    def with_resistance(self, resistance: float, origin: str = "voltage map") -> VoltageMap:
        """The map of a winding with resistance R [Ohm]: the table's va(i) + (R - R_table) i (module
        text), always shifted from the table itself (a shifted map's `table`), so every path to R gives
        the same bits; the table if R is its own. ParameterError if the shifted map would decrease
        somewhere (R far below the table's)."""
        table = self.table or self
        shift = resistance - table.resistance
        if shift == 0.0:
            return table
        x = table.current
        shifted = VoltageMap(x, tuple(v + shift * i for v, i in zip(table.voltage, x, strict=True)),
                             tuple(s + shift for s in table.slope), resistance, table)
        if shifted.min_slope() < 0.0:
            raise ParameterError(f"{origin}: [armature_resistance] {resistance:g} Ohm makes va(x3) decrease "
                                 f"(the table's own resistance is {table.resistance:g} Ohm, its smallest "
                                 f"slope {table.min_slope():g} V/A)")
        return shifted

    def min_slope(self) -> float:
        """The smallest dva/di [V/A] anywhere: per interval the quadratic (m_k + t (2 c2 + 3 c3 t)) / h_k
        at t = 0, 1 and its vertex; outside the knots the end slopes."""
        lows = [self.slope[0], self.slope[-1]]
        for _xk, h, _y0, m0, c2, c3, _d2, _d3 in self._pieces:
            ts = [0.0, 1.0] + ([-c2 / (3.0 * c3)] if c3 > 0.0 and 0.0 < -c2 / (3.0 * c3) < 1.0 else [])
            lows += [(m0 + t * (2.0 * c2 + 3.0 * c3 * t)) / h for t in ts]
        return min(lows)

    def __post_init__(self) -> None:
        # per interval k the cubic in power form of t = (i - x_k) / h_k, computed once:
        #   va = y_k + t (m_k + t (c2 + t c3)),  dva/di = (m_k + t (2 c2 + 3 c3 t)) / h_k
        # with m = slope h (the Hermite tangents), c2 = 3 (y_k+1 - y_k) - 2 m_k - m_k+1,
        # c3 = 2 (y_k - y_k+1) + m_k + m_k+1: the Hermite cubic, in 6 operations instead of 20.
        x, y, s = self.current, self.voltage, self.slope
        pieces = []
        for k in range(len(x) - 1):
            h = x[k + 1] - x[k]
            m0, m1 = s[k] * h, s[k + 1] * h
            c2 = 3.0 * (y[k + 1] - y[k]) - 2.0 * m0 - m1
            c3 = 2.0 * (y[k] - y[k + 1]) + m0 + m1
            pieces.append((x[k], h, y[k], m0, c2, c3, 2.0 * c2, 3.0 * c3))
        object.__setattr__(self, "_pieces", tuple(pieces))
        object.__setattr__(self, "_last", len(x) - 1)

    @property
    def pieces(self) -> tuple[tuple[float, ...], tuple[tuple[float, ...], ...], int]:
        """(knots, per-interval (x_k, h_k, y_k, m_k, c2, c3, 2 c2, 3 c3), number of intervals): for a
        hot loop that evaluates `__call__` inline (the observer's prediction) with the same arithmetic.
        Outside [x_0, x_last] call the map itself."""
        return self.current, self._pieces, self._last

    def __call__(self, i: float) -> tuple[float, float]:
        """Return (va [V], dva/di [V/A]) at current i [A]."""
        x = self.current
        k = bisect_right(x, i) - 1
        if k < 0:
            return self.voltage[0] + self.slope[0] * (i - x[0]), self.slope[0]
        if k >= self._last:
            return self.voltage[-1] + self.slope[-1] * (i - x[-1]), self.slope[-1]
        xk, h, y0, m0, c2, c3, d2, d3 = self._pieces[k]
        t = (i - xk) / h
        return y0 + t * (m0 + t * (c2 + t * c3)), (m0 + t * (d2 + t * d3)) / h

    def value(self, i: float) -> float:
        """va [V] at current i [A]: the value of `__call__`, the same arithmetic, without the slope
        (the plant's right-hand side needs only this)."""
        x = self.current
        k = bisect_right(x, i) - 1
        if k < 0:
            return self.voltage[0] + self.slope[0] * (i - x[0])
        if k >= self._last:
            return self.voltage[-1] + self.slope[-1] * (i - x[-1])
        xk, h, y0, m0, c2, c3, _, _ = self._pieces[k]
        t = (i - xk) / h
        return y0 + t * (m0 + t * (c2 + t * c3))

    def inverse(self, v: float) -> float:
        """Current i [A] with va(i) = v (bisection on the monotone map; for tests and initialization)."""
        lo, hi = -1.0, 1.0
        while self(lo)[0] > v:
            lo *= 2.0
        while self(hi)[0] < v:
            hi *= 2.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if self(mid)[0] < v:
                lo = mid
            else:
                hi = mid
            if hi - lo <= 1e-15 * max(1.0, abs(mid)):
                break
        return 0.5 * (lo + hi)


def load_voltage_map(path: str | Path) -> VoltageMap:
    """Read a CSV with header `current [A],voltage [V]` ('#' lines are comments)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParameterError(f"{path}: voltage map file not found") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    rows = list(csv.reader(lines))
    if not rows or [c.strip() for c in rows[0]] != [CURRENT_HEADER, VOLTAGE_HEADER]:
        raise ParameterError(f"{path}: header must be '{CURRENT_HEADER},{VOLTAGE_HEADER}'")
    current, voltage = [], []
    for n, row in enumerate(rows[1:], start=2):
        try:
            a, b = (float(c) for c in row)
        except ValueError:
            raise ParameterError(f"{path}: data row {n}: expected two numbers, got {row}") from None
        if not (math.isfinite(a) and math.isfinite(b)):
            raise ParameterError(f"{path}: data row {n}: values must be finite")
        current.append(a)
        voltage.append(b)
    return VoltageMap.from_points(current, voltage, str(path))
