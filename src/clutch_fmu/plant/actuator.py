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
from .rodas import Rodas3, RodasState, RodasStats
from .stickslip import STICK, advance_exact, choose_mode, holding_force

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
        """Set the initial state; the exact model starts sticking if at rest within the break-away force."""
        self.time = time
        self.y = (position, velocity, current)
        self.solver_state = RodasState()
        if velocity > 0.0:
            self.mode = 1
        elif velocity < 0.0:
            self.mode = -1
        else:
            self.mode = choose_mode(self.model, position, current, self.load, clip_duty(self.u))

    def advance(self, u: float, load: float, span: float) -> None:
        """Integrate over `span` s with duty u (clipped to [-1, 1]) and load [N] held."""
        if not (math.isfinite(u) and math.isfinite(load)):
            raise ClutchFmuError(f"inputs must be finite, got u={u}, load_force={load}")
        self.u, self.load = u, load
        duty = clip_duty(u)
        model = self.model
        if self.friction_model == REGULARIZED:
            self.y = self.solver.integrate(
                model.rhs(duty, load), model.linear_solver(load), self.y, span,
                self.solver_state)
        else:
            tol = self.tolerances
            self.y, self.mode, nfev, _ = advance_exact(model, self.y, self.mode, duty, load, span,
                                                       tol.rtol, tol.atol)
            self.solver_state.stats.rhs_evaluations += nfev
        x1, x2, x3 = self.y
        if not (math.isfinite(x1) and math.isfinite(x2) and math.isfinite(x3)):
            raise IntegrationError(f"state became non-finite at t={self.time + span:.6g} s: {self.y}")
        self.time += span

    # -- outputs ------------------------------------------------------------------------------
    @property
    def spring_force(self) -> float:
        """Fs(x1) [N]."""
        return self.model.spring.force(self.y[0])

    @property
    def friction_force(self) -> float:
        """Ff [N], positive opposing positive speed; while sticking, the force that holds."""
        if self.friction_model == REGULARIZED:
            return self.model.friction_force(self.y, self.load)
        if self.mode == STICK:
            return holding_force(self.model, self.y, self.load)
        return self.model.friction.exact(self.y[0], self.y[1]) if self.y[1] != 0.0 else (
            self.mode * self.model.friction.level(self.y[0]))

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
