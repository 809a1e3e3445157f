"""State equations of the clutch actuator, paper eq. (1)-(6), in SI.

States x1 position [m] (grows as the clutch is released), x2 speed [m/s], x3 armature current [A];
inputs u PWM duty ratio [1] in [-1, 1] (clipped), F_load external axial load [N] (positive, like the
spring, pushes towards smaller positions).

    x1' = x2                                                              (5a)
    x2' = ((2 pi/h) Kt x3 - Fs(x1) - Ff - F_load) / m_bar                   (5b)
    x3' = (-(2 pi/h) Kv x2 - va(x3) + vbat u) / La                          (5c)
    m_bar = m + (2 pi/h)^2 Jm                                             (6a)

`ActuatorDynamics` gives the right-hand side with the regularized friction (`friction.py`: a stick
damper saturated at the break-away level, so Ff depends on x1, x2 and, through the driving force, on x3
and F_load), its Jacobian and a solver for the Rosenbrock matrix (I/(h gamma) - J), tridiagonal here.
It knows nothing of FMI.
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
        drive = vbat * u

        def f(y: State) -> State:
            x1, x2, x3 = y
            fs = 0.0 if x1 < xs else ((c3 * x1 + c2) * x1 + c1) * x1 + c0
            level = coulomb + slope * (x1 - xf) if x1 > xf else coulomb
            net = kt * x3 - fs - load                      # driving force without friction
            damping = level / v_eps                        # stick damper Fc / v_eps [N.s/m]
            s = net + damping * x2
            if s > level:                                  # slip forward, Ff = Fc + b x2 (36)
                a = (net - level - viscous * x2) / m
            elif s < -level:                               # slip backward, Ff = -Fc + b x2
                a = (net + level - viscous * x2) / m
            else:                                          # stick: Ff = F_net + (Fc/v_eps + b) x2
                a = -(damping + viscous) * x2 / m
            return (x2, a, (drive - kv * x2 - va(x3)) / la)

        return f

    def derivatives(self, y: tuple[float, float, float], u: float, load: float) -> tuple[float, float, float]:
        """(x1', x2', x3') of (5) with the regularized friction; u is taken as given (clip first)."""
        return self.rhs(u, load)(y)

    def jacobian(self, y: tuple[float, float, float], load: float = 0.0) -> tuple[float, float, float, float]:
        """The non-trivial entries (J21, J22, J23, J32, J33) of d(5)/dx with regularized friction, on
        the branch (slip forward, backward, stick) that `rhs` takes at y with this load [N].

        J11 = J13 = J31 = 0 and J12 = 1: the matrix is tridiagonal. Returned as
        (J21, J22, J23, J32, J33) in SI (1/s^2, 1/s, m/(A s^2), A s/m per s, 1/s).
        """
        return self.jacobian_at(load)(y)

    def jacobian_at(self, load: float) -> Callable[[State], tuple[float, float, float, float, float]]:
        """y -> `jacobian(y, load)` with the load held, the model's data bound once (as `rhs`)."""
        c0, c1, c2, c3, xs, coulomb, slope, xf, v_eps, viscous, _, kt, kv, m, _, la = self._rhs_data
        va = self.va  # (value, slope)
        j32 = -kv / la
        slip_j23 = kt / m
        slip_j22 = -viscous / m

        def jac(y: State) -> tuple[float, float, float, float, float]:
            x1, x2, x3 = y
            if x1 < xs:
                fs = stiffness = 0.0
            else:
                fs = ((c3 * x1 + c2) * x1 + c1) * x1 + c0
                stiffness = (3.0 * c3 * x1 + 2.0 * c2) * x1 + c1           # (35)
            if x1 > xf:
                level, dlevel = coulomb + slope * (x1 - xf), slope          # (37)
            else:
                level, dlevel = coulomb, 0.0
            damping = level / v_eps
            net = kt * x3 - fs - load
            s = net + damping * x2
            if s > level:      # slip forward: Ff = Fc(x1) + b x2
                j21, j22, j23 = -(stiffness + dlevel) / m, slip_j22, slip_j23
            elif s < -level:   # slip backward: Ff = -Fc(x1) + b x2
                j21, j22, j23 = -(stiffness - dlevel) / m, slip_j22, slip_j23
            else:              # stick: x2' = -(Fc(x1)/v_eps + b) x2 / m
                j21, j22, j23 = -(dlevel / v_eps * x2) / m, -(damping + viscous) / m, 0.0
            return (j21, j22, j23, j32, -va(x3)[1] / la)

        return jac

    def rosenbrock_solver(self, y: tuple[float, float, float], inv_hg: float, load: float = 0.0):
        """A function k = (I*inv_hg - J(y))^-1 r, by the tridiagonal (Thomas) elimination.

        Returns None if a pivot is not positive (the step is then rejected and shortened).
        """
        return self.linear_solver(load)(y, inv_hg)

    def linear_solver(self, load: float):
        """(y, inv_hg) -> `rosenbrock_solver(y, inv_hg, load)` with the load [N] held over a step:
        what `Rodas3.integrate` calls."""
        jac = self.jacobian_at(load)

        def factor(y: State, inv_hg: float):
            j21, j22, j23, j32, j33 = jac(y)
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

        return factor

    # -- outputs --------------------------------------------------------------------------------
    def friction_force(self, y: tuple[float, float, float], load: float = 0.0) -> float:
        """Regularized friction force Ff [N] at a state (positive opposes positive speed)."""
        x1, x3 = y[0], y[2]
        return self.friction.regularized(x1, y[1], self.thrust_per_ampere * x3 - self.spring.force(x1) - load)

    def steady_current(self, u: float, x2: float = 0.0) -> float:
        """Current [A] at which x3' = 0 for duty u and speed x2 (the current law of (5c))."""
        return self.va.inverse(self.battery_voltage * clip_duty(u) - self.emf_per_speed * x2)
