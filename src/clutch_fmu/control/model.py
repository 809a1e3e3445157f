"""The controller's model of the plant, in the paper's controller form (eq. 7-10), SI.

    x2' = a2(x1, x2) + b2 x3,      a2 = -(Fs(x1) + Ff(x1, x2) + d) / m_bar,  b2 = (2 pi/h) Kt / m_bar
    x3' = a3 x2 - va(x3)/La + b3 u, a3 = -(2 pi/h) Kv / La,                  b3 = vbat / La
    B = b2 b3;  A1 = da2/dx1 = -(dFs/dx1 + dFf/dx1)/m_bar;  A2 = da2/dx2 = -(dFf/dx2)/m_bar

Friction here is the exact Coulomb-plus-viscous law (36)-(38): its partial derivatives are taken
away from x2 = 0 (dFf/dx1 = load_slope sign(x2) beyond x0, dFf/dx2 = viscous), as the paper does.
The battery voltage is an argument: the controller uses the measured one. With the armature resistance
estimated (`supply.py`), `va` is a `WindingEstimate`: the model's map plus (R_hat - R_m) x3, the shift
set at each sample, so fs (10), the observer's prediction and the planner all see the estimate.
"""

from __future__ import annotations

from ..plant.dynamics import ActuatorDynamics
from ..plant.parameters import ActuatorParameters
from ..plant.voltage_map import VoltageMap


class WindingEstimate:
    """va(x3) [V] at an estimated armature resistance: the model's map `table` (at its resistance R_m)
    plus `shift` x3, shift = R_hat - R_m [Ohm] (voltage_map.py: the resistance moves the ohmic part,
    the brush drop stays). The interface of `VoltageMap` that the controller uses."""

    def __init__(self, table: VoltageMap):
        self.table = table
        self.shift = 0.0

    def __call__(self, i: float) -> tuple[float, float]:
        """(va [V], dva/di [V/A]) at current i [A]: the table's plus (shift i, shift)."""
        v, dv = self.table(i)
        return v + self.shift * i, dv + self.shift

    def value(self, i: float) -> float:
        return self.table.value(i) + self.shift * i


class ControllerModel:
    """A1, A2, B, fs and the model acceleration for one (controller-side) parameter set."""

    def __init__(self, params: ActuatorParameters):
        self.plant = ActuatorDynamics(params)
        p = self.plant
        self.mass = p.equivalent_mass                            # kg, m_bar (6a)
        self.b2 = p.thrust_per_ampere / p.equivalent_mass         # m/(A s^2)
        self.a3 = -p.emf_per_speed / p.inductance                 # A/m
        self.inductance = p.inductance
        self.spring = p.spring
        self.friction = p.friction
        self.va: VoltageMap | WindingEstimate = p.va
        self.resistance = params.armature_resistance          # Ohm, R_m of the map

    def estimate_resistance(self) -> WindingEstimate:
        """From now on va is the model's map at an estimated resistance (shift 0 until it is set)."""
        if not isinstance(self.va, WindingEstimate):
            self.va = WindingEstimate(self.va)
        return self.va

    def b3(self, vbat: float) -> float:
        """vbat / La [A/s per unit duty]."""
        return vbat / self.inductance

    def gain(self, vbat: float) -> float:
        """B = b2 b3 [m/s^3 per unit duty]."""
        return self.b2 * vbat / self.inductance

    def a1(self, x1: float, x2: float) -> float:
        """A1 = da2/dx1 [1/s^2] (eq. 35 for dFs/dx)."""
        fr = self.friction
        dff = fr.load_slope * (1.0 if x2 >= 0.0 else -1.0) if x1 > fr.x0 else 0.0
        return -(self.spring.stiffness(x1) + dff) / self.mass

    def a2(self) -> float:
        """A2 = da2/dx2 [1/s] (eq. 38)."""
        return -self.friction.viscous / self.mass

    def steady_state_part(self, x2: float, x3: float, vbat: float) -> float:
        """fs(x) = -a3 x2 / b3 + va(x3) / (La b3) [1], eq. (10): the duty that holds x3' = 0."""
        return (-self.a3 * x2 * self.inductance + self.va(x3)[0]) / vbat

    def acceleration(self, x1: float, x2: float, x3: float, d: float = 0.0) -> float:
        """x2' = a2 + b2 x3 [m/s^2] with Coulomb friction sign(x2) (0 at rest) and axial force d [N]."""
        ff = self.friction.exact(x1, x2)
        return (self.plant.thrust_per_ampere * x3 - self.spring.force(x1) - ff - d) / self.mass
