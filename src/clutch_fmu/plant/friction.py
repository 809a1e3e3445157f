"""Friction force Ff(x1, x2) [N] on the translating parts, paper eq. (36)-(38) with (6b).

    Ff = Fc(x1) * sign(x2) + b * x2
    Fc(x1) = F_coulomb + (2 pi / h) * Tmf + k_load * max(x1 - x0, 0)

Fc is the Coulomb level: the nut's friction, the motor friction torque seen at the nut (6b), and a
part that grows with the spring load (37). b is the viscous coefficient (38). Positive Ff opposes
positive speed. Two treatments of sign(x2):
- exact stick/slip (Karnopp): at x2 = 0 the mechanism sticks while the driving force stays within
  +-Fc(x1); `clutch_fmu.plant.stickslip` switches modes with solver events. The accuracy reference.
- regularized: sign(x2) ~ tanh(x2 / v_eps), smooth, for speed (`clutch_fmu.plant.dynamics`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Friction:
    """Friction data: Coulomb level at zero load `coulomb` [N], `load_slope` [N/m] beyond `x0` [m],
    `viscous` [N.s/m] and the regularization speed `v_eps` [m/s]."""

    coulomb: float
    load_slope: float
    x0: float
    viscous: float
    v_eps: float

    @classmethod
    def from_parameters(cls, p, x0: float) -> Friction:
        lead_ratio = 2.0 * math.pi / p.screw_lead  # rad/m
        return cls(
            coulomb=p.coulomb_friction + lead_ratio * p.motor_friction_torque,  # (6b)
            load_slope=p.load_friction_slope,
            x0=x0,
            viscous=p.viscous_friction,
            v_eps=p.friction_velocity_scale,
        )

    def level(self, x1: float) -> float:
        """Coulomb level Fc(x1) [N] (36)-(37): also the break-away force of the exact model."""
        if x1 > self.x0:
            return self.coulomb + self.load_slope * (x1 - self.x0)
        return self.coulomb

    def exact(self, x1: float, x2: float) -> float:
        """Ff [N] with sign(x2) (0 at x2 = 0, where the stick/slip logic decides)."""
        if x2 > 0.0:
            return self.level(x1) + self.viscous * x2
        if x2 < 0.0:
            return -self.level(x1) + self.viscous * x2
        return 0.0

    def regularized(self, x1: float, x2: float) -> float:
        """Ff [N] with sign(x2) replaced by tanh(x2 / v_eps)."""
        return self.level(x1) * math.tanh(x2 / self.v_eps) + self.viscous * x2
