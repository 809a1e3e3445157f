"""Plain-Python simulations without FMI: the references the FMUs are checked and timed against."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .actuator import ActuatorPlant

RESULT_FIELDS = ("time", "u", "load_force", "position", "velocity", "current", "spring_force",
                 "friction_force", "stop_force")


def run_open_loop(
    plant: ActuatorPlant,
    duty: Callable[[float], float],
    stop_time: float,
    step: float,
    load: Callable[[float], float] = lambda t: 0.0,
) -> np.ndarray:
    """Step `plant` at a fixed communication step with inputs sampled at each step's start.

    Returns a structured array with RESULT_FIELDS (SI), one row per communication point, the
    first at the initial state. The step count is round(stop_time / step); times are k * step.
    """
    n = int(round(stop_time / step))
    rows = np.zeros(n + 1, dtype=[(name, float) for name in RESULT_FIELDS])
    t0 = plant.time

    def record(k: int, u: float, f: float) -> None:
        rows[k] = (t0 + k * step, u, f, *plant.y, plant.spring_force, plant.friction_force, plant.stop_force)

    u, f = duty(t0), load(t0)
    record(0, u, f)
    for k in range(n):
        t = t0 + k * step
        u, f = duty(t), load(t)
        plant.time = t
        plant.advance(u, f, step)
        record(k + 1, u, f)
    return rows


def duty_step(before: float, after: float, at: float) -> Callable[[float], float]:
    """u(t) = before for t < at, after from then on (comparison with a small tolerance on `at`)."""
    return lambda t: after if t >= at - 1e-12 else before
