"""Input-shaping filter of the paper, eq. (34): G(s) = wn^2 / (s^2 + 2 xi wn s + wn^2).

Discretized exactly under zero-order hold of its input: the input r_k is held constant on
[t_k, t_(k+1)), t_k = k * Ts, so the sampled state equals the continuous filter's state at the sample
instants for a sampled-and-held input (the signal a 1 ms controller actually applies). The transition
matrix is computed once at construction (`zoh.companion_zoh`); `update` is plain-float arithmetic.

Units: r and y in the input's unit (metres for a position), derivatives per second^n, times in
seconds, wn in rad/s.
"""

from __future__ import annotations

import math

from ..errors import ClutchFmuError
from .zoh import companion_zoh

# Deviations below this (in SI units) are flushed to exactly 0: otherwise the decaying state ends in a
# subnormal fixed point (e.g. 5e-324) on which every float operation is several times slower.
TINY = 1e-250


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ClutchFmuError(f"InputShapingFilter: {name} must be finite and > 0, got {value!r}")
    return value


class InputShapingFilter:
    """y'' = wn^2 (r - y) - 2 xi wn y'  (34), state (y, y') advanced by exact ZOH steps of Ts [s].

    `update(r_k)` returns (y_k, y'_k, y''_k, y'''_k):
    - y_k, y'_k: the state at t_k, before r_k acts (they depend on r up to r_(k-1));
    - y''_k = wn^2 (r_k - y_k) - 2 xi wn y'_k: the acceleration just after t_k, r_k applied (34);
    - y'''_k = -wn^2 y'_k - 2 xi wn y''_k: the jerk just after t_k with r_k held;
    then advances the state to t_(k+1) with r_k held.
    """

    __slots__ = ("omega_n", "xi", "sample_time", "_w2", "_c1", "_a00", "_a01", "_a10", "_a11",
                 "_y", "_v")

    def __init__(self, omega_n: float, xi: float, sample_time: float) -> None:
        self.omega_n = _check_positive("omega_n", omega_n)  # [rad/s]
        self.xi = _check_positive("xi", xi)  # damping ratio [-]
        self.sample_time = _check_positive("sample_time", sample_time)  # Ts [s]
        wn, ts = self.omega_n, self.sample_time
        self._w2 = wn * wn
        self._c1 = 2.0 * self.xi * wn
        # Error coordinates e = y - r (r held): e' = A e with A the (34) companion matrix, wn^2 times
        # sigma^2 + 2 xi sigma + 1 at sigma = s / wn. Exact ZOH: x_(k+1) = Ad x_k + Bd r_k with
        # Ad e1 + Bd = e1 (DC gain 1), hence the update below.
        (self._a00, self._a01), (self._a10, self._a11) = companion_zoh((1.0, 2.0 * self.xi), wn, ts)
        self._y = 0.0
        self._v = 0.0

    @property
    def group_delay(self) -> float:
        """Low-frequency group delay 2 xi / wn [s] of (34)."""
        return 2.0 * self.xi / self.omega_n

    def reset(self, value: float = 0.0) -> None:
        """At rest on `value`: y = value, y' = 0."""
        self._y = float(value)
        self._v = 0.0

    def update(self, r: float) -> tuple[float, float, float, float]:
        """Take the sample r_k (float, finite); return (y_k, y'_k, y''_k, y'''_k), see the class doc."""
        y = self._y
        v = self._v
        e = y - r
        acc = -self._w2 * e - self._c1 * v  # (34) with r_k applied
        jerk = -self._w2 * v - self._c1 * acc  # d/dt of (34), r_k held
        e_next = self._a00 * e + self._a01 * v  # exact ZOH step to t_(k+1)
        v_next = self._a10 * e + self._a11 * v
        if -TINY < e_next < TINY and -TINY < v_next < TINY:
            e_next = v_next = 0.0  # at rest on r (see TINY)
        self._y = r + e_next
        self._v = v_next
        return y, v, acc, jerk

    def snapshot(self) -> tuple[float, ...]:
        """The full state (y, y'); `restore` of it continues bit-identically."""
        return (self._y, self._v)

    def restore(self, snap: tuple[float, ...]) -> None:
        """Set the state from a `snapshot` of a filter with the same parameters."""
        if len(snap) != 2:
            raise ClutchFmuError(f"InputShapingFilter.restore: expected 2 values, got {len(snap)}")
        self._y = float(snap[0])
        self._v = float(snap[1])
