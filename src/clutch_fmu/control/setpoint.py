"""Set-point generator: y*, y*', y*'', y*''' for the control law
(docs/paper-findings.md#observer-based-default).

The reference r is split into a jump part J and a smooth part S, r = J + S. At each sample the change
d = r_k - r_(k-1) goes to J if |d| > jump_threshold [m] (a set-point jump), otherwise to S.
- J is shaped by the rest-to-rest filter p^4 / (s + p)^4, discretized exactly under zero-order hold
  (exact for the piecewise-constant J); its state (z, z', z'', z''') is output at t_k, before J_k acts.
- S is passed through; its derivatives are backward differences: S'_k = (S_k - S_(k-1)) / Ts, so
  S'_k = d / Ts on a smooth sample and 0 on a jump sample, and S''_k, S'''_k likewise from S'_k, S''_k.
The outputs are the sums: y* = z + S, y*' = z' + S', y*'' = z'' + S'', y*''' = z''' + S'''.

Convention after reset(value): at rest on value, S = value, J = 0, z = 0, the previous sample r_(-1) =
value and S', S'' history zero; the first update(r_0) classifies d = r_0 - value like any other.

Implementation: the filter runs in deviation coordinates w = z - J (J_k, after the jump of sample k),
so y*_k = r_k + w_k[0] with no J or S kept: rest (w = 0) and pass-through are then exact, a jump d only
sets w[0] -= d, and a settled w (all below TINY) is flushed to exact rest.
Note: on a jump sample S stays put, so a smooth part running through the jump loses that sample's
increment to J (a one-sample dent in S', hence spikes of about S'/Ts in S'' and S''').

Units: r and y* in metres, derivatives in m/s^n, Ts in seconds, p in rad/s.
"""

from __future__ import annotations

import math

from ..errors import ClutchFmuError
from .zoh import companion_zoh

_REST = (0.0, 0.0, 0.0, 0.0)
# Deviations below this (in SI units) are flushed to exactly 0: otherwise the decaying state ends in a
# subnormal fixed point (e.g. 9e-322) on which every float operation is several times slower.
TINY = 1e-250


def _check(name: str, value: float, allow_zero: bool = False) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ClutchFmuError(f"SetpointGenerator: {name} must be finite and {bound}, got {value!r}")
    return value


class SetpointGenerator:
    """Jumps of r shaped by p^4 / (s + p)^4, the smooth rest passed through, at sample time Ts [s].

    `update(r_k)` returns (y*_k, y*'_k, y*''_k, y*'''_k), see the module doc for the split.
    """

    __slots__ = ("pole", "sample_time", "jump_threshold", "_ad", "_r", "_w", "_s1", "_s2")

    def __init__(self, pole: float, sample_time: float, jump_threshold: float) -> None:
        self.pole = _check("pole", pole)  # p [rad/s], 4-fold real pole
        self.sample_time = _check("sample_time", sample_time)  # Ts [s]
        self.jump_threshold = _check("jump_threshold", jump_threshold, allow_zero=True)  # [m]
        p, ts = self.pole, self.sample_time
        # z'''' = p^4 (J - z) - 4 p^3 z' - 6 p^2 z'' - 4 p z''', (s + p)^4 expanded: q = (sigma + 1)^4 at
        # sigma = s / p. Exact ZOH with J held: w_(k+1) = Ad w_k (Ad e1 + Bd = e1).
        self._ad = tuple(x for row in companion_zoh((1.0, 4.0, 6.0, 4.0), p, ts) for x in row)
        self.reset(0.0)

    def reset(self, value: float = 0.0) -> None:
        """At rest on `value` [m]: S = value, J = 0, all derivatives 0 (module doc)."""
        self._r = float(value)
        self._w = _REST
        self._s1 = 0.0
        self._s2 = 0.0

    def update(self, r: float) -> tuple[float, float, float, float]:
        """Take the sample r_k [m] (float, finite); return (y*, y*', y*'', y*''') at t_k [m, m/s^n]."""
        ts = self.sample_time
        d = r - self._r
        self._r = r
        w0, w1, w2, w3 = self._w
        if d > self.jump_threshold or d < -self.jump_threshold:
            w0 -= d  # jump: J += d, z unchanged
            s1 = 0.0  # S unchanged
        else:
            s1 = d / ts  # S += d, backward difference
        s2 = (s1 - self._s1) / ts
        s3 = (s2 - self._s2) / ts
        self._s1 = s1
        self._s2 = s2
        if w0 or w1 or w2 or w3:  # a jump is being shaped (at rest, Ad 0 = 0: skipped)
            a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23, a30, a31, a32, a33 = self._ad
            n0 = a00 * w0 + a01 * w1 + a02 * w2 + a03 * w3  # exact ZOH step to t_(k+1)
            n1 = a10 * w0 + a11 * w1 + a12 * w2 + a13 * w3
            n2 = a20 * w0 + a21 * w1 + a22 * w2 + a23 * w3
            n3 = a30 * w0 + a31 * w1 + a32 * w2 + a33 * w3
            if -TINY < n0 < TINY and -TINY < n3 < TINY and -TINY < n1 < TINY and -TINY < n2 < TINY:
                self._w = _REST  # settled (see TINY)
            else:
                self._w = (n0, n1, n2, n3)
        return r + w0, w1 + s1, w2 + s2, w3 + s3  # y* = z + S = r + (z - J)

    def snapshot(self) -> tuple[float, ...]:
        """The full state (r_(k-1), w0..w3, S'_(k-1), S''_(k-1)); `restore` continues bit-identically."""
        return (self._r, *self._w, self._s1, self._s2)

    def restore(self, snap: tuple[float, ...]) -> None:
        """Set the state from a `snapshot` of a generator with the same parameters."""
        if len(snap) != 7:
            raise ClutchFmuError(f"SetpointGenerator.restore: expected 7 values, got {len(snap)}")
        values = tuple(float(x) for x in snap)
        self._r = values[0]
        self._w = values[1:5]
        self._s1, self._s2 = values[5], values[6]
