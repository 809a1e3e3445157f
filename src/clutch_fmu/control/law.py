"""The triple-step law, eq. (31)-(33) and its implemented form (39)-(40), with anti-windup.

    u = fs(x) + ff + u2                                                        (31)
    fs = -a3 x2 / b3 + va(x3) / (La b3)                 steady-state-like part  (10)
    ff = y*'''/B - A1 y*'/B - A2 y*''/B                 reference feedforward   (14)
    u2 = fP e1 + fI chi + fD e1' + fDD e1'', e1 = y* - y, chi = int e1 dt       (32)
    fP = -(k0 + k1 k3)/B, fI = -k0 k3/B, fD = -(k1 - A1 + k2 k3)/B, fDD = -(k2 - A2 - k3)/B   (33)

The implemented law (39)-(40) drops y*''' from ff and the fDD e1'' term (`full=False`). Units: u is
the duty ratio [1]; e1 [m], e1' [m/s], e1'' [m/s^2], chi [m s]; B [m/s^3].

Anti-windup (not in the paper, docs/paper-findings.md#anti-windup): back-calculation. The integral
part fI chi is driven back towards what the saturation lets through with tracking time Tt:
    d(fI chi)/dt = fI e1 + (sat(u) - u) / Tt   =>   chi' = e1 + (sat(u) - u) / (fI Tt)
integrated by forward Euler at the sample time.
"""

from __future__ import annotations

from typing import NamedTuple

from .model import ControllerModel
from .settings import LawGains


class LawTerms(NamedTuple):
    """The parts of u [1] at one sample, each as the paper names it (a named tuple: made at every
    sample, four times cheaper than a frozen dataclass)."""

    steady: float            # fs (10)
    feedforward: float       # ff (14), or its truncation in (39)
    proportional: float      # fP e1
    integral: float          # fI chi
    derivative: float        # fD e1'
    second_derivative: float  # fDD e1'' (0 in the implemented law)

    @property
    def total(self) -> float:
        return (self.steady + self.feedforward + self.proportional + self.integral + self.derivative
                + self.second_derivative)


def coefficients(gains: LawGains, a1: float, a2: float, b: float) -> tuple[float, float, float, float]:
    """(fP, fI, fD, fDD) of eq. (33) at A1 [1/s^2], A2 [1/s] and B [m/s^3]."""
    k0, k1, k2, k3 = gains.k0, gains.k1, gains.k2, gains.k3
    return (-(k0 + k1 * k3) / b, -k0 * k3 / b, -(k1 - a1 + k2 * k3) / b, -(k2 - a2 - k3) / b)


class TripleStepLaw:
    """u from the state (x1, x2, x3), the reference derivatives and the tracking errors.

    `full=True` is (31)-(32) with y*''' and fDD e1''; `full=False` is (39)-(40) as printed.
    """

    def __init__(self, gains: LawGains, model: ControllerModel, full: bool):
        self.gains = gains
        self.model = model
        self.full = full

    def terms(self, x: tuple[float, float, float], reference: tuple[float, float, float, float],
              errors: tuple[float, float, float], chi: float, vbat: float) -> LawTerms:
        """The parts of u. x = (x1 [m], x2 [m/s], x3 [A]) for fs, A1, A2; reference = (y*, y*', y*'',
        y*''') [m, m/s, m/s^2, m/s^3]; errors = (e1, e1', e1''); chi [m s]; vbat [V]."""
        model = self.model
        a1, a2, b = model.a1(x[0], x[1]), model.a2(), model.gain(vbat)
        fp, fi, fd, fdd = coefficients(self.gains, a1, a2, b)
        _, r1, r2, r3 = reference
        e1, de1, dde1 = errors
        ff = (-a1 * r1 - a2 * r2) / b                      # (39): -A1 y*'/B - A2 y*''/B
        if self.full:
            ff += r3 / b                                   # (14): + y*'''/B
        return LawTerms(
            steady=model.steady_state_part(x[1], x[2], vbat),
            feedforward=ff,
            proportional=fp * e1,
            integral=fi * chi,
            derivative=fd * de1,
            second_derivative=fdd * dde1 if self.full else 0.0,
        )

    def integral_gain(self, vbat: float) -> float:
        """fI [1/(m s)] of (33); independent of the state."""
        return -self.gains.k0 * self.gains.k3 / self.model.gain(vbat)


def back_calculation(chi: float, error: float, u: float, u_applied: float, integral_gain: float,
                     tracking_time: float, sample_time: float) -> float:
    """The next integral state chi [m s]: forward Euler of chi' = e + (sat(u) - u) / (fI Tt)."""
    return chi + sample_time * (error + (u_applied - u) / (integral_gain * tracking_time))
