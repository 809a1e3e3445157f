"""The closed loop in plain Python, no FMI: sampled controller, zero-order hold, variable-step plant.

The monolithic reference the FMU loop is checked against. At each sample instant t_k = k Ts the
controller reads the reference and the measured position and current (its sensors add the optional
seeded noise, its ADC quantizes) and the battery voltage, and its duty is held over [t_k, t_k+1)
while the plant integrates (`ActuatorPlant.advance`). The plant starts at rest on the scenario's
initial position with the current whose thrust balances the spring there.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..control.pid import PidController
from ..control.sensors import PAPER_NOISE, SensorNoise  # noqa: F401  (PAPER_NOISE: re-exported)
from ..control.settings import VARIANTS, ControllerSettings, load_controller
from ..control.triple_step import TripleStepController
from ..errors import ParameterError
from ..plant.actuator import DEFAULT_TOLERANCES, REGULARIZED, ActuatorPlant, SolverTolerances
from ..plant.dynamics import ActuatorDynamics
from ..plant.parameters import ActuatorParameters
from .scenarios import Scenario

CONTROLLERS = (*VARIANTS, "pid")
LOOP_FIELDS = ("time", "reference", "position", "velocity", "current", "u")


def make_controller(settings: ControllerSettings, name: str, noise: SensorNoise | None = None):
    """A `TripleStepController` of a variant or the `PidController`, by name, with its sensors."""
    if name == "pid":
        return PidController(settings, noise)
    if name not in VARIANTS:
        raise ParameterError(f"unknown controller '{name}': choose one of {', '.join(CONTROLLERS)}")
    return TripleStepController(settings, name, noise=noise)


def holding_current(model: ActuatorDynamics, position: float) -> float:
    """Current [A] whose thrust equals the spring force at `position` [m] (at rest, no load)."""
    return model.spring.force(position) / model.thrust_per_ampere


def run_closed_loop(
    scenario: Scenario,
    controller: str = "default",
    plant_params: ActuatorParameters | None = None,
    settings: ControllerSettings | None = None,
    noise: SensorNoise | None = None,
    measured_battery: bool = True,
    friction_model: str = REGULARIZED,
    tolerances: SolverTolerances | None = None,
    stop_time: float | None = None,
    plant: ActuatorPlant | None = None,
    timing: dict | None = None,
) -> np.ndarray:
    """Simulate a scenario; returns a structured array of LOOP_FIELDS (SI), one row per sample.

    `plant_params` default to the controller's own plant data (no mismatch). With
    `measured_battery` the controller sees the plant's battery voltage, else it does not read it
    (`settings.battery.measured` off: the default variant estimates it, the others assume the nominal).
    `plant`: a prepared plant to run (its solver counters can be read afterwards); it overrides
    `plant_params`, `friction_model` and `tolerances`. `timing`: gets "stepping", the wall seconds
    of the sample loop alone (without building the controller: what a master's stepping is).
    """
    settings = settings or load_controller()
    if not measured_battery and settings.battery.measured:
        settings = replace(settings, battery=replace(settings.battery, measured=False))
    ctrl = make_controller(settings, controller, noise)
    if plant is None:
        plant = ActuatorPlant(plant_params or settings.plant, friction_model,
                              tolerances or DEFAULT_TOLERANCES)
    plant_params = plant.model.params
    ts = settings.sample_time
    x0 = scenario.initial_position
    plant.reset(x0, 0.0, holding_current(plant.model, x0))
    vbat = plant_params.battery_voltage if measured_battery else settings.plant.battery_voltage
    n = int(round((stop_time if stop_time is not None else scenario.stop_time) / ts))
    out = np.zeros(n + 1, dtype=[(f, float) for f in LOOP_FIELDS])
    ctrl.reset(scenario.reference(0.0), plant.y[0], plant.y[2])
    begin = time.perf_counter()
    for k in range(n + 1):
        t = k * ts
        x1, x2, x3 = plant.y
        r = scenario.reference(t)
        u = ctrl.sample(r, x1, x3, vbat)
        out[k] = (t, r, x1, x2, x3, u)
        if k < n:
            plant.time = t
            plant.advance(u, 0.0, ts)
    if timing is not None:
        timing["stepping"] = time.perf_counter() - begin
    return out


def timed_repetitions(name: str):
    """The plain loop of scenario `name` with the default controller again and again (`clutch-fmu bench`'s
    d): each time (wall seconds of the sample loop per simulated second, the plant's solver work and the
    final position); the controller's setup (its Kalman gain) not timed, as the master's is not."""
    from .scenarios import load_scenario

    scenario = load_scenario(name)
    settings = load_controller()
    while True:
        plant = ActuatorPlant(settings.plant, REGULARIZED, DEFAULT_TOLERANCES)
        timing: dict = {}
        data = run_closed_loop(scenario, "default", settings=settings, plant=plant, timing=timing)
        s = plant.stats
        yield timing["stepping"] / scenario.stop_time, {
            "solver_steps_per_s": s.steps / scenario.stop_time,
            "rejected_steps_per_s": s.rejected / scenario.stop_time,
            "rhs_evaluations_per_s": s.rhs_evaluations / scenario.stop_time,
            "jacobian_evaluations_per_s": s.jacobian_evaluations / scenario.stop_time,
            "final_position": float(data["position"][-1])}
