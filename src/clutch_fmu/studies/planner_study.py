"""Settling against T_min with the shaping filter and with the saturation-aware planner (issue 19 item 5).

    python -m clutch_fmu.studies.planner_study [--margin 0.9] [--cases nominal,slowest,fastest]

Runs the plain-Python closed loop (`closed_loop.run_closed_loop`, battery measured) of the default
controller on the step scenarios, once with the shipped [setpoint] (the p^4/(s+p)^4 shaping) and once
with `control/planner.py` at duty margin m, on the nominal plant and on envelope corners; prints per
step T_min (`fastest.py`), both settling times, their ratio to T_min, overshoot and steady error.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from ..control.settings import load_controller
from .closed_loop import run_closed_loop
from .fastest import fastest_steps
from .metrics import segment_metrics
from .mismatch import Mismatch
from .scenarios import load_scenario

SCENARIOS = ("step-0-10-11-0", "step-1-11", "step-11-12", "full-stroke")
CASES = {
    "nominal": Mismatch(),
    # the envelope's slowest and fastest corners (models/requirements/robustness.toml)
    "slowest": Mismatch(mass=0.2, friction=0.5, battery_voltage=9.0, spring_scale=1.1, inductance=0.3,
                        resistance=0.35, inertia=0.1),
    "fastest": Mismatch(mass=-0.2, friction=-0.5, battery_voltage=16.0, spring_scale=0.9, inductance=-0.3,
                        resistance=-0.35, inertia=-0.1),
    # one knob at a time at its slow end: which mismatch the planned (fast) trajectory is sensitive to
    "mass+20": Mismatch(mass=0.2),
    "friction+50": Mismatch(friction=0.5),
    "vbat9": Mismatch(battery_voltage=9.0),
    "spring1.1": Mismatch(spring_scale=1.1),
    "inductance+30": Mismatch(inductance=0.3),
    "resistance+35": Mismatch(resistance=0.35),
    "resistance-35": Mismatch(resistance=-0.35),
    "inertia+10": Mismatch(inertia=0.1),
}


def compare(case: str, margin: float, braking_time: float, scenarios=SCENARIOS,
            oracle: bool = False, feedback: bool = False, measured: bool = True) -> list[dict]:
    """One row per step: case, scenario, step (mm), T_min [s], settling/overshoot/steady error of the
    shaping ("shaped") and of the planner ("planned"). `oracle`: the controller's model is the case's
    plant (what an identified model would give), else the nominal."""
    settings = load_controller()
    plant = CASES[case].apply(settings.plant, case)
    if oracle:
        settings = settings.with_plant(plant)
    if not measured:
        settings = replace(settings, battery=replace(settings.battery, measured=False))
    planned = replace(settings, setpoint=replace(settings.setpoint, planner=True, duty_margin=margin,
                                                 braking_time=braking_time, feedback=feedback))
    rows = []
    for name in scenarios:
        scenario = load_scenario(name)
        segments = scenario.segments()
        t_min = [f.settling_time for f in fastest_steps(plant, segments)]
        results = {}
        for label, s in (("shaped", settings), ("planned", planned)):
            out = run_closed_loop(scenario, "default", plant_params=plant, settings=s)
            results[label] = segment_metrics(out["time"], out["reference"], out["position"], out["u"],
                                             segments)
        for k, seg in enumerate(segments):
            row = {"case": case, "scenario": name, "step": f"{seg.previous * 1e3:g}->{seg.target * 1e3:g}",
                   "t_min": t_min[k]}
            for label, m in results.items():
                row[label] = m[k]
            rows.append(row)
    return rows


def _fmt(row: dict) -> str:
    t_min = row["t_min"]
    cells = [f"{row['case']:8s}", f"{row['step']:7s}", f"{t_min * 1e3:7.1f}"]
    for label in ("shaped", "planned"):
        m = row[label]
        ts = m.settling_time
        cells += [f"{ts * 1e3:7.1f}" if ts is not None else "  never",
                  f"{ts / t_min:5.2f}" if ts else "  inf", f"{m.overshoot * 1e3:6.3f}",
                  f"{m.steady_state_error * 1e3:6.3f}"]
    return " | ".join(cells)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--margin", type=float, default=0.9, help="duty margin m of the planner (1)")
    ap.add_argument("--braking-time", type=float, default=8e-3, help="T_b of the braking blend [s]")
    ap.add_argument("--oracle", action="store_true", help="the controller's model = the case's plant")
    ap.add_argument("--feedback", action="store_true", help="the planner's switch decided on the observer")
    ap.add_argument("--unmeasured", action="store_true", help="the battery voltage is not measured")
    ap.add_argument("--cases", default="nominal,slowest,fastest", help=f"of {', '.join(CASES)}")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    args = ap.parse_args(argv)
    print("case     | step    | T_min ms | shaped ms | /T_min | os mm | ss mm | planned ms | /T_min | os mm "
          "| ss mm")
    for case in args.cases.split(","):
        for row in compare(case, args.margin, args.braking_time, args.scenarios.split(","),
                           args.oracle, args.feedback, not args.unmeasured):
            print(_fmt(row), flush=True)


if __name__ == "__main__":
    main()
