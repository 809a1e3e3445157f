"""End stops at both ends of the stroke (issue 19 item 1): contact mode, impact law, stop force.

The translating parts travel between `lower` and `upper` [m] (models/actuator.toml). The solver
locates the instant the position reaches a stop (`rodas.Rodas3.integrate_bounded`, or a terminal
event of `stickslip.advance_exact`) and the impact law applies there:

    v+ = -e v-                  if e > 0 and |v-| >= v_rest   (a bounce: free again, moving away)
    v+ = 0                      else                          (inelastic: at rest at the stop)

At rest at a stop with the driving force F = (2 pi/h) Kt x3 - Fs(x1) - F_load (5b) pushing into it
(F > 0 at the upper stop, F < 0 at the lower), the plant is in contact: x1 = stop, x2 = 0, only
the current evolves, x3' = (vbat u - va(x3)) / La (5c at x2 = 0), no friction acts and the stop
force is F_stop = -F [N] (positive pushes towards larger positions). Contact ends when F changes
sign, i.e. when x3 crosses the release current (Fs(stop) + F_load) / ((2 pi/h) Kt); that crossing
is located like an impact. Modes: CONTACT_UPPER = 2, CONTACT_LOWER = -2 beside the stick/slip
modes of `stickslip` (0, +1, -1), so `ActuatorPlant.mode` and its snapshot carry the contact too.
"""

from __future__ import annotations

from dataclasses import dataclass

from .dynamics import ActuatorDynamics

CONTACT_UPPER, CONTACT_LOWER = 2, -2
MAX_STOP_EVENTS = 1000  # per communication step: more means the contact logic chatters (a bug)


@dataclass(frozen=True)
class EndStops:
    """Stop positions `lower` < `upper` [m], restitution `restitution` [1] in [0, 1] and the impact
    speed `rest_speed` [m/s] below which an impact is inelastic (so bounces end)."""

    lower: float
    upper: float
    restitution: float
    rest_speed: float

    @classmethod
    def from_parameters(cls, p) -> EndStops:
        return cls(p.stop_lower_position, p.stop_upper_position, p.stop_restitution, p.stop_rest_speed)

    def position(self, side: int) -> float:
        """The stop on `side` (+1 upper, -1 lower) [m]."""
        return self.upper if side > 0 else self.lower

    def side_at(self, x1: float) -> int:
        """+1 if x1 is the upper stop, -1 the lower, else 0."""
        return 1 if x1 == self.upper else -1 if x1 == self.lower else 0


def contact_side(mode: int) -> int:
    """+1 in contact with the upper stop, -1 with the lower, 0 free."""
    return 1 if mode == CONTACT_UPPER else -1 if mode == CONTACT_LOWER else 0


def driving_force(model: ActuatorDynamics, x1: float, x3: float, load: float) -> float:
    """F = (2 pi/h) Kt x3 - Fs(x1) - F_load [N], (5b) without friction."""
    return model.thrust_per_ampere * x3 - model.spring.force(x1) - load


def release_current(model: ActuatorDynamics, x1: float, load: float) -> float:
    """The current [A] at which the driving force at x1 is zero: where a contact ends."""
    return (model.spring.force(x1) + load) / model.thrust_per_ampere


def pushes_into(model: ActuatorDynamics, side: int, x1: float, x3: float, load: float) -> bool:
    """True if the driving force pushes into the stop on `side`."""
    return side * driving_force(model, x1, x3, load) > 0.0


State = tuple[float, float, float]


def impact(stops: EndStops, side: int, y: State) -> tuple[State, bool]:
    """The impact law at the stop on `side` for the state y reaching it: (state after, bounced)."""
    v = y[1]
    x = stops.position(side)
    if stops.restitution > 0.0 and abs(v) >= stops.rest_speed:
        return (x, -stops.restitution * v, y[2]), True
    return (x, 0.0, y[2]), False


def contact_rhs(model: ActuatorDynamics, u: float):
    """y -> y' in contact: x1, x2 frozen, x3' = (vbat u - va(x3)) / La (5c with x2 = 0)."""
    va, la, drive = model.va.value, model.inductance, model.battery_voltage * u

    def f(y):
        return (0.0, 0.0, (drive - va(y[2])) / la)

    return f


def contact_solver(model: ActuatorDynamics):
    """The Rosenbrock solve of `contact_rhs`: (I a - J)^-1 r with J = diag(0, 0, -va'(x3)/La)."""
    va, la = model.va, model.inductance

    def linear_solver(y, inv_hg: float):
        d3 = inv_hg + va(y[2])[1] / la
        if not d3 > 0.0:
            return None

        def solve(r):
            return (r[0] / inv_hg, r[1] / inv_hg, r[2] / d3)

        return solve

    return linear_solver
