"""The actuator as a stepping object: state, inputs held over a step, outputs. FMI-free.

`ActuatorPlant` is what the ClutchActuator FMU adapts and what the plain-Python reference loop
drives: `advance(u, load, span)` integrates the plant equations (`plant.py`) from the current time
over `span` seconds with the inputs held, restarting the integrator (the inputs jump at every
communication point) but keeping its step-size estimate. `snapshot()`/`restore()` capture every
number that determines the future, so a restored plant continues bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ClutchFmuError, IntegrationError
from .dynamics import ActuatorDynamics, clip_duty
from .parameters import ActuatorParameters
from .rodas import INF, Rodas3, RodasState, RodasStats
from .stickslip import STICK, advance_exact, choose_mode, holding_force
from .stops import (
    MAX_STOP_EVENTS,
    EndStops,
    contact_rhs,
    contact_side,
    contact_solver,
    driving_force,
    impact,
    pushes_into,
    release_current,
)

REGULARIZED, EXACT = "regularized", "exact"
FRICTION_MODELS = (REGULARIZED, EXACT)


@dataclass(frozen=True)
class SolverTolerances:
    """Error tolerances of the variable-step solver: relative, and absolute per state (SI)."""

    rtol: float = 1e-6
    atol_position: float = 1e-9   # m
    atol_velocity: float = 1e-6   # m/s
    atol_current: float = 1e-4    # A

    @property
    def atol(self) -> tuple[float, float, float]:
        return (self.atol_position, self.atol_velocity, self.atol_current)


# The FMU's defaults (and the closed loop's), against what the controller's 12-bit ADC resolves:
# position to 10 nm (the step is 4.9 um), current to 3 mA (the step is 39 mA). Global errors over
# 0.3 s of duty steps: 0.65 um, 1.2e-5 m/s, 5 mA (tests/plant/test_solver.py bounds them at 1 um, 1e-4 m/s,
# 0.05 A). A current tolerance of 1 mA (until 2026-12-14) gave the same errors with 1.7x the steps
# in the closed loop (2.9 instead of 1.7 Rodas3 steps per millisecond, 0.5 of them rejected).
DEFAULT_TOLERANCES = SolverTolerances(rtol=1e-5, atol_position=1e-8, atol_velocity=1e-5, atol_current=3e-3)


class ActuatorPlant:
    """Plant state x = (position [m], velocity [m/s], current [A]) and its integration in time."""

    def __init__(self, params: ActuatorParameters, friction_model: str = REGULARIZED,
                 tolerances: SolverTolerances | None = None, external_spring: bool = False):
        if friction_model not in FRICTION_MODELS:
            raise ClutchFmuError(f"friction model must be one of {FRICTION_MODELS}, got {friction_model!r}")
        self.model = ActuatorDynamics(params, external_spring)
        self.stops = EndStops.from_parameters(params)
        self._bounds = (self.stops.lower, self.stops.upper)  # x1's, for the solver
        self.friction_model = friction_model
        self.tolerances = tolerances or SolverTolerances()
        self.solver = Rodas3(rtol=self.tolerances.rtol, atol=self.tolerances.atol)
        self.solver_state = RodasState()
        self.time = 0.0
        self.y = (0.0, 0.0, 0.0)
        self.mode = STICK
        self.u = 0.0
        self.load = 0.0
        self.reset(0.0, 0.0, 0.0)

    def reset(self, position: float, velocity: float, current: float, time: float = 0.0) -> None:
        """Set the initial state; the exact model starts sticking if at rest within the break-away force;
        at rest on an end stop with the driving force pushing into it, the plant starts in contact."""
        stops = self.stops
        if not stops.lower <= position <= stops.upper:
            raise ClutchFmuError(f"initial position {position} m outside the end stops "
                                 f"[{stops.lower}, {stops.upper}] m")
        self.time = time
        self.y = (position, velocity, current)
        self.solver_state = RodasState()
        if velocity > 0.0:
            self.mode = 1
        elif velocity < 0.0:
            self.mode = -1
        else:
            self.mode = choose_mode(self.model, position, current, self.load, clip_duty(self.u))
        self._settle()

    def _settle(self) -> None:
        """Contact as the inputs now are: at rest on a stop, contact while the driving force pushes
        into it; a contact ends when it pulls away (the mode then as at rest)."""
        x1, x2, x3 = self.y
        side = contact_side(self.mode)
        if side and not pushes_into(self.model, side, x1, x3, self.load):
            self.mode = choose_mode(self.model, x1, x3, self.load, clip_duty(self.u))
        elif not side and x2 == 0.0:
            side = self.stops.side_at(x1)
            if side and pushes_into(self.model, side, x1, x3, self.load):
                self.mode = 2 * side

    def advance(self, u: float, load: float, span: float) -> None:
        """Integrate over `span` s with duty u (clipped to [-1, 1]) and load [N] held."""
        if not (math.isfinite(u) and math.isfinite(load)):
            raise ClutchFmuError(f"inputs must be finite, got u={u}, load_force={load}")
        self.u, self.load = u, load
        duty = clip_duty(u)
        model = self.model
        mode = self.mode
        if mode > 1 or mode < -1 or self.y[1] == 0.0:  # in contact, or at rest: on a stop?
            self._settle()
            mode = self.mode
        if self.friction_model == REGULARIZED:
            if -1 <= mode <= 1:  # free, the common case: the stops are the solver's bounds on x1
                y, dt, hit = self.solver.integrate_bounded(
                    model.rhs(duty, load), model.linear_solver(load), self.y, span, self.solver_state,
                    0, *self._bounds)
                if hit:
                    self._after_stop_event(duty, load, span, y, dt, hit)
                else:
                    self.y = y
            else:
                self._after_stop_event(duty, load, span, self.y, 0.0, 0)
        else:
            tol = self.tolerances
            self.y, self.mode, nfev, _ = advance_exact(model, self.y, self.mode, duty, load, span,
                                                       tol.rtol, tol.atol, self.stops)
            self.solver_state.stats.rhs_evaluations += nfev
        x1, x2, x3 = self.y
        if not (math.isfinite(x1) and math.isfinite(x2) and math.isfinite(x3)):
            raise IntegrationError(f"state became non-finite at t={self.time + span:.6g} s: {self.y}")
        self.time += span

    def _after_stop_event(self, duty: float, load: float, span: float, y, t: float, hit: int) -> None:
        """The regularized model's step from the state y at t [s] into it, where the solver stopped on
        a stop (hit = +-1) or which starts in contact (hit = 0): the impact law or the end of the
        contact, then Rodas3 on, free or in contact, the stops as events (`stops.py`)."""
        model, stops, solver, state = self.model, self.stops, self.solver, self.solver_state
        mode = self.mode
        for _ in range(MAX_STOP_EVENTS):
            side = contact_side(mode)
            if hit and not side:  # reached a stop: the impact law
                y, bounced = impact(stops, hit, y)
                mode = -hit if bounced else 2 * hit if pushes_into(model, hit, y[0], y[2], load) else \
                    choose_mode(model, y[0], y[2], load, duty)
            elif hit:  # the driving force pulls away: free, at rest at the stop
                y = (y[0], 0.0, y[2])
                mode = choose_mode(model, y[0], y[2], load, duty)
            side = contact_side(mode)
            if not side:
                y, dt, hit = solver.integrate_bounded(model.rhs(duty, load), model.linear_solver(load), y,
                                                      span - t, state, 0, stops.lower, stops.upper)
            else:  # in contact: the event is the current crossing the release current
                i_release = release_current(model, y[0], load)
                y, dt, hit = solver.integrate_bounded(
                    contact_rhs(model, duty), contact_solver(model), y, span - t, state, 2,
                    i_release if side > 0 else -INF, INF if side > 0 else i_release)
            if not hit:
                self.y, self.mode = y, mode
                return
            t += dt
        self.y, self.mode = y, mode
        raise IntegrationError(f"more than {MAX_STOP_EVENTS} end-stop events in one step")

    # -- outputs ------------------------------------------------------------------------------
    @property
    def spring_force(self) -> float:
        """Fs(x1) [N]."""
        return self.model.spring.force(self.y[0])

    @property
    def friction_force(self) -> float:
        """Ff [N], positive opposing positive speed; while sticking, the force that holds; 0 while
        resting on an end stop (the stop takes the driving force)."""
        if contact_side(self.mode):
            return 0.0
        if self.friction_model == REGULARIZED:
            return self.model.friction_force(self.y, self.load)
        if self.mode == STICK:
            return holding_force(self.model, self.y, self.load)
        return self.model.friction.exact(self.y[0], self.y[1]) if self.y[1] != 0.0 else (
            self.mode * self.model.friction.level(self.y[0]))

    @property
    def stop_force(self) -> float:
        """Force of the end stops on the translating parts [N], positive towards larger positions: in
        contact, while the driving force F pushes into the stop, it balances it (F_stop = -F), else 0."""
        side = contact_side(self.mode)
        if side and pushes_into(self.model, side, self.y[0], self.y[2], self.load):
            return -driving_force(self.model, self.y[0], self.y[2], self.load)
        return 0.0

    @property
    def contact(self) -> int:
        """+1 resting on the upper stop, -1 on the lower, 0 free."""
        return contact_side(self.mode)

    @property
    def stats(self) -> RodasStats:
        return self.solver_state.stats

    # -- state capture ---------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """Everything that determines the future, as plain JSON-able values."""
        s = self.solver_state
        return {
            "time": self.time, "y": list(self.y), "mode": self.mode, "u": self.u, "load": self.load,
            "next_step": s.next_step,
            "stats": [s.stats.steps, s.stats.rejected, s.stats.rhs_evaluations, s.stats.jacobian_evaluations],
        }

    def restore(self, snap: dict) -> None:
        self.time = snap["time"]
        self.y = tuple(snap["y"])
        self.mode = snap["mode"]
        self.u, self.load = snap["u"], snap["load"]
        self.solver_state = RodasState(snap["next_step"], RodasStats(*snap["stats"]))
