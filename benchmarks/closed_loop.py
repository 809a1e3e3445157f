"""Benchmark: the closed loop of the ClutchActuator and TripleStepController FMUs at 1 ms under fmpy,
next to the plain-Python closed loop of the same code, and the controllers' own cost per sample.
Prints wall seconds per simulated second (fastest and median of repetitions) and ratios. Asserts
nothing.

    .venv/bin/python benchmarks/closed_loop.py [--scenario step-1-11] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import timeit
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from clutch_fmu.build import build_all
from clutch_fmu.control.settings import load_controller
from clutch_fmu.plant.dynamics import ActuatorDynamics
from clutch_fmu.studies.closed_loop import CONTROLLERS, holding_current, make_controller, run_closed_loop
from clutch_fmu.studies.scenarios import load_scenario
from cosim.master.step_calls import StepCalls

STEP = 1e-3


def _instance(fmu: Path, unzip: str, name: str, parameters: dict[str, float]) -> tuple[FMU2Slave, dict]:
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.setReal([vr[k] for k in parameters], list(parameters.values()))
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave, vr


def prebuilt_steps(plant, pvr: dict, ctrl, cvr: dict, reference, n: int) -> float:
    """n steps of the clutch loop (plant first, 1 ms) through StepCalls, the master's prebuilt ctypes
    calls, on two initialized FMU2Slave instances; returns the wall seconds."""
    pc = StepCalls(plant, [pvr["u"]], [pvr["position"], pvr["current"]])
    cc = StepCalls(ctrl, [cvr["position_ref"], cvr["position"], cvr["current"]], [cvr["u"]])
    pin, pout, cin, cout = pc.input_values, pc.output_values, cc.input_values, cc.output_values
    begin = time.perf_counter()
    for k in range(n):
        t = k * STEP
        pc.get_outputs()
        cin[0], cin[1], cin[2] = reference(t), pout[0], pout[1]
        cc.set_inputs()
        cc.get_outputs()
        pin[0] = cout[0]
        pc.set_inputs()
        pc.do_step(t, STEP)
        cc.do_step(t, STEP)
    return time.perf_counter() - begin


def fmu_loop(fmus: dict[str, tuple[Path, str]], scenario, prebuilt: bool) -> float:
    """Wall seconds of one scenario through the two FMUs (default variant; Gauss-Seidel, plant first)."""
    x0 = scenario.initial_position
    i0 = holding_current(ActuatorDynamics(load_controller().plant), x0)
    plant, pvr = _instance(*fmus["ClutchActuator"], "plant", {"position_start": x0, "current_start": i0})
    ctrl, cvr = _instance(*fmus["TripleStepController"], "ctrl",
                          {"position_ref": scenario.reference(0.0), "position": x0, "current": i0})
    n = int(round(scenario.stop_time / STEP))
    reference = scenario.reference
    start = time.perf_counter()
    if prebuilt:
        prebuilt_steps(plant, pvr, ctrl, cvr, reference, n)
    else:
        outs, ins, u_ref = [pvr["position"], pvr["current"]], [cvr["position_ref"], cvr["position"],
                                                                cvr["current"]], [cvr["u"]]
        for k in range(n):
            t = k * STEP
            position, current = plant.getReal(outs)
            ctrl.setReal(ins, [reference(t), position, current])
            plant.setReal([pvr["u"]], ctrl.getReal(u_ref))
            plant.doStep(t, STEP)
            ctrl.doStep(t, STEP)
    wall = time.perf_counter() - start
    for slave in (plant, ctrl):
        slave.terminate()
        slave.freeInstance()
    return wall


def controller_cost(name: str, samples: int = 5000) -> float:
    """Seconds per `sample()` call of a controller in plain Python, tracking a moving measurement."""
    ctrl = make_controller(load_controller(), name)
    ctrl.reset(0.0, 0.0, 0.0)
    state = {"k": 0}

    def one():
        k = state["k"] = state["k"] + 1
        ctrl.sample(0.005, 0.005 * (1.0 - 0.999**k), 5.0, 12.0)

    return min(timeit.repeat(one, number=samples, repeat=3)) / samples


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="step-1-11")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    seconds = scenario.stop_time
    with tempfile.TemporaryDirectory() as tmp:
        paths = build_all(tmp, ["ClutchActuator", "TripleStepController"])
        fmus = {p.stem: (p, extract(str(p), str(Path(tmp) / p.stem))) for p in paths}
        walls: dict[str, list[float]] = {"plain": [], "fmpy": [], "prebuilt": []}
        for _ in range(args.repeat):
            start = time.perf_counter()
            run_closed_loop(scenario, "default")
            walls["plain"].append((time.perf_counter() - start) / seconds)
            walls["fmpy"].append(fmu_loop(fmus, scenario, prebuilt=False) / seconds)
            walls["prebuilt"].append(fmu_loop(fmus, scenario, prebuilt=True) / seconds)
    print(f"closed loop, default triple-step controller, scenario {scenario.name} ({seconds:g} s) at 1 ms; "
          f"wall s per simulated s, fastest (median) of {args.repeat}")
    labels = {"plain": "plain Python loop, no FMI", "fmpy": "two FMUs, fmpy FMU2Slave setReal/getReal",
              "prebuilt": "two FMUs, cosim StepCalls (prebuilt ctypes)"}
    for key, label in labels.items():
        print(f"  {label:<46}: {min(walls[key]):.4f} ({statistics.median(walls[key]):.4f})")
    for key in ("fmpy", "prebuilt"):
        print(f"  ratio {key} / plain: {min(walls[key]) / min(walls['plain']):.3f}")
    print("controller cost per sample (plain Python, includes the ADC model; sample time 1 ms):")
    for name in CONTROLLERS:
        cost = controller_cost(name)
        print(f"  {name:<9}: {cost * 1e6:7.1f} us  ({cost / 1e-3 * 100:.1f} % of the sample time)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
