"""State equations of the clutch actuator, paper eq. (1)-(6), in SI.

States x1 position [m] (grows as the clutch is released), x2 speed [m/s], x3 armature current [A];
inputs u PWM duty ratio [1] in [-1, 1] (clipped), F_load external axial load [N] (positive, like the
spring, pushes towards smaller positions).

    x1' = x2                                                              (5a)
    x2' = ((2 pi/h) Kt x3 - Fs(x1) - Ff(x1, x2) - F_load) / m_bar           (5b)
    x3' = (-(2 pi/h) Kv x2 - va(x3) + vbat u) / La                          (5c)
    m_bar = m + (2 pi/h)^2 Jm                                             (6a)

`ActuatorDynamics` gives the right-hand side with regularized friction, its Jacobian and a solver for
the Rosenbrock matrix (I/(h gamma) - J), which is tridiagonal here. It knows nothing of FMI.
With `external_spring` the plant leaves Fs(x1) out of (5b): the diaphragm spring belongs to a clutch
model that delivers its force through F_load (a vehicle driveline's release force); the contact
point x0 still shapes the friction level (37).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from .friction import Friction
from .parameters import ActuatorParameters
from .spring import SpringLoad

State = tuple[float, float, float]  # (x1 [m], x2 [m/s], x3 [A]), or their time derivatives


def clip_duty(u: float) -> float:
    """Duty ratio clipped to the bridge's range [-1, 1]."""
    return -1.0 if u < -1.0 else 1.0 if u > 1.0 else u


@dataclass(frozen=True)
class DrivingForces:
    """Forces on the translating parts at one state [N]: motor thrust, spring, external load."""

    motor: float
    spring: float
    load: float

    @property
    def net(self) -> float:
        """Driving force without friction: motor - spring - load [N]."""
        return self.motor - self.spring - self.load


class ActuatorDynamics:
    """The state equations (5)-(6) for one parameter set: right-hand side, Jacobian, Rosenbrock solve;
    no state of their own (`plant.actuator.ActuatorPlant` holds the state and steps it). All methods
    are scalar and FMI-free."""

    def __init__(self, params: ActuatorParameters, external_spring: bool = False):
        self.params = params
        spring = SpringLoad.from_parameters(params)
        self.friction = Friction.from_parameters(params, spring.x0)
        self.external_spring = external_spring
        # an external spring: Fs = 0 and dFs/dx1 = 0 here, x0 kept for the friction
        self.spring = SpringLoad(0.0, 0.0, 0.0, 0.0, spring.x0) if external_spring else spring
        self.va = params.voltage_map
        lead_ratio = 2.0 * math.pi / params.screw_lead                       # rad/m
        self.thrust_per_ampere = lead_ratio * params.torque_constant          # N/A, (2 pi/h) Kt
        self.emf_per_speed = lead_ratio * params.back_emf_constant            # V.s/m, (2 pi/h) Kv
        self.equivalent_mass = params.mass + lead_ratio**2 * params.rotor_inertia  # kg, (6a)
        self.battery_voltage = params.battery_voltage
        self.inductance = params.inductance
        sp, fr = self.spring, self.friction
        self._rhs_data = (sp.c0, sp.c1, sp.c2, sp.c3, sp.x0, fr.coulomb, fr.load_slope, fr.x0, fr.v_eps,
                          fr.viscous, self.va.value, self.thrust_per_ampere, self.emf_per_speed,
                          self.equivalent_mass, self.battery_voltage, self.inductance)

    # -- forces ---------------------------------------------------------------------------------
    def driving_forces(self, x1: float, x3: float, load: float) -> DrivingForces:
        return DrivingForces(self.thrust_per_ampere * x3, self.spring.force(x1), load)

    # -- regularized right-hand side --------------------------------------------------------------
    def rhs(self, u: float, load: float) -> Callable[[State], State]:
        """y -> `derivatives(y, u, load)` with u and load held (what the solver calls over a step): the
        same arithmetic, with the model's data bound once instead of looked up at every call."""
        c0, c1, c2, c3, xs, coulomb, slope, xf, v_eps, viscous, va, kt, kv, m, vbat, la = self._rhs_data
        tanh = math.tanh
        drive = vbat * u

        def f(y: State) -> State:
            x1, x2, x3 = y
            fs = 0.0 if x1 < xs else ((c3 * x1 + c2) * x1 + c1) * x1 + c0
            level = coulomb + slope * (x1 - xf) if x1 > xf else coulomb
            ff = level * tanh(x2 / v_eps) + viscous * x2
            return (x2, (kt * x3 - fs - ff - load) / m, (drive - kv * x2 - va(x3)) / la)

        return f

    def derivatives(self, y: tuple[float, float, float], u: float, load: float) -> tuple[float, float, float]:
        """(x1', x2', x3') of (5) with tanh-regularized friction; u is taken as given (clip first)."""
        return self.rhs(u, load)(y)

    def jacobian(self, y: tuple[float, float, float]) -> tuple[float, float, float, float]:
        """The non-trivial entries (J21, J22, J23, J32, J33) of d(5)/dx with regularized friction.

        J11 = J13 = J31 = 0 and J12 = 1: the matrix is tridiagonal. Returned as
        (J21, J22, J23, J32, J33) in SI (1/s^2, 1/s, m/(A s^2), A s/m per s, 1/s).
        """
        x1, x2, x3 = y
        fr = self.friction
        th = math.tanh(x2 / fr.v_eps)
        if x1 > fr.x0:
            level = fr.coulomb + fr.load_slope * (x1 - fr.x0)
            dlevel = fr.load_slope
        else:
            level, dlevel = fr.coulomb, 0.0
        m = self.equivalent_mass
        j21 = -(self.spring.stiffness(x1) + dlevel * th) / m
        j22 = -(level * (1.0 - th * th) / fr.v_eps + fr.viscous) / m
        j23 = self.thrust_per_ampere / m
        j32 = -self.emf_per_speed / self.inductance
        j33 = -self.va(x3)[1] / self.inductance
        return (j21, j22, j23, j32, j33)

    def rosenbrock_solver(self, y: tuple[float, float, float], inv_hg: float):
        """A function k = (I*inv_hg - J(y))^-1 r, by the tridiagonal (Thomas) elimination.

        Returns None if a pivot is not positive (the step is then rejected and shortened).
        """
        j21, j22, j23, j32, j33 = self.jacobian(y)
        # M = [[a, -1, 0], [-j21, a - j22, -j23], [0, -j32, a - j33]], a = inv_hg
        a = inv_hg
        d1 = a
        l2 = -j21 / d1
        d2 = (a - j22) + l2  # (a - j22) - l2 * (-1)
        if not d2 > 0.0:
            return None
        l3 = -j32 / d2
        d3 = (a - j33) - l3 * (-j23)
        if not d3 > 0.0:
            return None

        def solve(r: tuple[float, float, float]) -> tuple[float, float, float]:
            z1 = r[0]
            z2 = r[1] - l2 * z1
            z3 = r[2] - l3 * z2
            k3 = z3 / d3
            k2 = (z2 + j23 * k3) / d2
            k1 = (z1 + k2) / d1
            return (k1, k2, k3)

        return solve

    # -- outputs --------------------------------------------------------------------------------
    def friction_force(self, y: tuple[float, float, float]) -> float:
        """Regularized friction force Ff [N] at a state (positive opposes positive speed)."""
        return self.friction.regularized(y[0], y[1])

    def steady_current(self, u: float, x2: float = 0.0) -> float:
        """Current [A] at which x3' = 0 for duty u and speed x2 (the current law of (5c))."""
        return self.va.inverse(self.battery_voltage * clip_duty(u) - self.emf_per_speed * x2)
