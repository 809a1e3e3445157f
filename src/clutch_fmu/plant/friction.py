"""Friction force Ff [N] on the translating parts, paper eq. (36)-(38) with (6b).

    Ff = Fc(x1) * sign(x2) + b * x2   while slipping
    Fc(x1) = F_coulomb + (2 pi / h) * Tmf + k_load * max(x1 - x0, 0)

Fc is the Coulomb level: the nut's friction, the motor friction torque seen at the nut (6b), and a
part that grows with the spring load (37); it is also the break-away force. b is the viscous
coefficient (38). Positive Ff opposes positive speed. F_net = motor - spring - load [N] is the
driving force without friction. Two treatments of sign(x2):

- exact stick/slip (Karnopp): at x2 = 0 the mechanism sticks while |F_net| <= Fc(x1);
  `clutch_fmu.plant.stickslip` switches modes with solver events. The accuracy reference.
- regularized, the default (`clutch_fmu.plant.dynamics`): a stick damper saturated at the
  break-away level,

      Ff = sat(F_net + (Fc(x1) / v_eps) * x2, Fc(x1)) + b * x2,   sat(s, L) = max(-L, min(L, s)).

  Inside the saturation (stick) Ff cancels F_net and x2' = -(Fc/v_eps + b) x2 / m_bar: the speed
  decays to exactly 0 (time constant m_bar v_eps / Fc, 0.15 ms at 8 mm) and the actuator holds under
  any |F_net| < Fc; at rest it breaks away exactly at |F_net| = Fc. Outside it is the Coulomb law,
  except over speeds below (|F_net| + Fc) v_eps / Fc, crossed in m_bar v_eps / Fc seconds. Three
  states, no events: Rodas3 integrates it with the branch's exact Jacobian.

  Why this is the default (docs/paper-findings.md#regularized-friction has the numbers): it holds
  (0 um in 10 s at 0.9 Fc, where tanh(x2/v_eps), the default until issue 19, crept 575 um) for
  4-7 % more closed-loop work (instructions), and agrees with the exact model to 0.7 um where tanh
  did to 5.1 um; tanh holds to 1 um only at v_eps = 1e-8 m/s, at 3.9x the time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Friction:
    """Friction data: Coulomb level at zero load `coulomb` [N], `load_slope` [N/m] beyond `x0` [m],
    `viscous` [N.s/m] and the stick speed scale `v_eps` [m/s] of the regularized law."""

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
        """Coulomb level Fc(x1) [N] (36)-(37): also the break-away force of both models."""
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

    def regularized(self, x1: float, x2: float, net: float) -> float:
        """Ff [N] of the saturated stick damper, with the driving force `net` = F_net [N]."""
        level = self.level(x1)
        s = net + level / self.v_eps * x2
        return (level if s > level else -level if s < -level else s) + self.viscous * x2
