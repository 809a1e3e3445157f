"""The joint estimate of battery voltage and armature resistance (control/supply.py) measured: the
plain-Python closed loop (ideal sensors, battery unmeasured) at resistance -35/0/+35 % x battery
9/12/16 V and the envelope's corner 85, on the four step scenarios, with the shaping set-point and the
planner, the resistance estimated or not (vbat alone, battery.py).

    python -m clutch_fmu.studies.supply_study [--quick] [--feedback] [--estimated-only] [--set KEY=VALUE]

Per run: the worst settling time [s] and its ratio to T_min (studies/fastest.py), overshoot and steady
error [mm], the estimates' errors at the end of each step (the worst) and at the end of the run, and the
resistance's relative error at the end of the first step of 5 mm or more.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace

import numpy as np

from ..control.settings import ControllerSettings, load_controller
from ..control.triple_step import TripleStepController
from ..plant.actuator import DEFAULT_TOLERANCES, REGULARIZED, ActuatorPlant
from ..plant.parameters import ActuatorParameters
from .closed_loop import holding_current
from .fastest import fastest_steps
from .metrics import segment_metrics
from .mismatch import Mismatch
from .scenarios import Scenario, load_scenario

STEP_SCENARIOS = ("step-0-10-11-0", "step-1-11", "step-11-12", "full-stroke")
LARGE_STEP = 5e-3  # m: "the first large step"


def settings_for(estimated: bool, planner: bool, settings: ControllerSettings | None = None,
                 feedback: bool = False, **battery: float) -> ControllerSettings:
    """The shipped controller with the battery unmeasured, the resistance estimated or not, the planner on
    or off (`feedback`: its switch decided on the observer's state), `battery`: other [battery] values."""
    s = settings or load_controller()
    s = replace(s, battery=replace(s.battery, measured=False, resistance_estimated=estimated, **battery))
    return replace(s, setpoint=replace(s.setpoint, planner=planner, feedback=planner and feedback))


def run_estimating(scenario: Scenario, settings: ControllerSettings, plant_params: ActuatorParameters
                   ) -> np.ndarray:
    """The closed loop of `closed_loop.run_closed_loop` (default variant, ideal sensors, the battery's
    input not read), recording also the estimates vbat [V] and R [Ohm] the controller used."""
    ctrl = TripleStepController(settings)
    plant = ActuatorPlant(plant_params, REGULARIZED, DEFAULT_TOLERANCES)
    ts, x0 = settings.sample_time, scenario.initial_position
    plant.reset(x0, 0.0, holding_current(plant.model, x0))
    n = int(round(scenario.stop_time / ts))
    out = np.zeros(n + 1, dtype=[(f, float) for f in ("time", "reference", "position", "u", "vbat", "R")])
    ctrl.reset(scenario.reference(0.0), plant.y[0], plant.y[2])
    for k in range(n + 1):
        t = k * ts
        x1, _, x3 = plant.y
        r = scenario.reference(t)
        u = ctrl.sample(r, x1, x3, float("nan"))  # unmeasured: not read
        out[k] = (t, r, x1, u, ctrl.vbat, ctrl.resistance)
        if k < n:
            plant.time = t
            plant.advance(u, 0.0, ts)
    return out


@dataclass(frozen=True)
class Outcome:
    settling: float         # s, worst over the steps (inf: one never settles)
    settling_ratio: float   # worst settling / T_min
    overshoot: float        # m
    steady_error: float     # m
    voltage_error: float    # V, worst |vbat_hat - vbat| at the end of a step
    resistance_error: float  # 1, worst |R_hat / R - 1| at the end of a step
    first_resistance_error: float  # 1, at the end of the first step >= LARGE_STEP (nan: none)
    final_voltage_error: float  # V, at the end of the run
    final_resistance_error: float  # 1


def measure(scenario_name: str, mismatch: Mismatch, estimated: bool, planner: bool, feedback: bool = False,
            **battery: float) -> Outcome:
    scenario = load_scenario(scenario_name)
    settings = settings_for(estimated, planner, feedback=feedback, **battery)
    params = mismatch.apply(settings.plant)
    rec = run_estimating(scenario, settings, params)
    t = rec["time"]
    segments = scenario.segments()
    metrics = segment_metrics(t, rec["reference"], rec["position"], rec["u"], segments)
    fastest = fastest_steps(params, segments)
    settling = [math.inf if m.settling_time is None else m.settling_time for m in metrics]
    ratios = [s / f.settling_time if f.settling_time > 0.0 else 1.0
              for s, f in zip(settling, fastest, strict=True)]
    vbat, resistance = params.battery_voltage, params.armature_resistance
    ends = [min(int(round(seg.end / settings.sample_time)), len(rec) - 1) for seg in segments]
    v_err = [abs(rec["vbat"][k] - vbat) for k in ends]
    r_err = [abs(rec["R"][k] / resistance - 1.0) for k in ends]
    large = [e for seg, e in zip(segments, r_err, strict=True)
             if abs(seg.target - seg.previous) >= LARGE_STEP]
    return Outcome(max(settling), max(ratios), max(m.overshoot for m in metrics),
                   max(m.steady_state_error for m in metrics), max(v_err), max(r_err),
                   large[0] if large else math.nan, abs(rec["vbat"][-1] - vbat),
                   abs(rec["R"][-1] / resistance - 1.0))


def worst(outcomes: list[Outcome]) -> Outcome:
    """The worst of each field over `outcomes` (nan-aware)."""
    return Outcome(*(float(np.nanmax([getattr(o, f) for o in outcomes]))
                     for f in Outcome.__dataclass_fields__))


def cases(quick: bool = False) -> list[tuple[str, Mismatch]]:
    """(label, mismatch): resistance x battery, then the envelope's corner 85."""
    from .requirements import load_requirements
    out = [(f"R {r:+.0%} vbat {v:g} V", Mismatch(resistance=r, battery_voltage=v, battery_measured=False))
           for r in (-0.35, 0.0, 0.35) for v in ((12.0,) if quick else (9.0, 12.0, 16.0))]
    corner = load_requirements("robustness").envelope.cases()[85]
    return [*out, ("corner 85", corner.mismatch)]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="12 V only")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a [battery] value of controller.toml, SI (a tuning study)")
    parser.add_argument("--estimated-only", action="store_true", help="only the runs with R estimated")
    parser.add_argument("--feedback", action="store_true",
                        help="the planner's feedback switch ([setpoint] feedback = true) when it is on")
    args = parser.parse_args(argv)
    battery = {k: float(v) for k, v in (item.split("=", 1) for item in args.set)}
    print("| case | set-point | R estimated | settling [s] | /T_min | overshoot [mm] | steady [mm] | "
          "vbat err end-of-step [V] | R err end-of-step | R err 1st large step | vbat err end [V] | "
          "R err end |")
    print("|" + "---|" * 12)
    for label, mismatch in cases(args.quick):
        for planner in (False, True):
            for estimated in (True,) if args.estimated_only else (False, True):
                o = worst([measure(s, mismatch, estimated, planner, args.feedback, **battery)
                           for s in STEP_SCENARIOS])
                print(f"| {label} | {'planner' if planner else 'shaping'} | {'yes' if estimated else 'no'} | "
                      f"{o.settling:.3f} | {o.settling_ratio:.2f} | {o.overshoot * 1e3:.3f} | "
                      f"{o.steady_error * 1e3:.3f} | {o.voltage_error:.2f} | {o.resistance_error:.1%} | "
                      f"{o.first_resistance_error:.1%} | {o.final_voltage_error:.2f} | "
                      f"{o.final_resistance_error:.1%} |", flush=True)


if __name__ == "__main__":
    main()
