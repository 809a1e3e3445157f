"""Benchmark: the ClutchActuator FMU stepped at 1 ms under fmpy vs the same plant in a plain Python
loop (no FMI). Prints wall seconds per simulated second (median and range of repetitions), the ratios of
the fastest runs (the least disturbed by other load: timeit's rule) and of the medians, and
the solver's steps and right-hand-side evaluations per simulated second. Asserts nothing.

    .venv/bin/python benchmarks/plant_fmu.py [--seconds 2] [--repeat 5]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from ctypes import c_double, c_uint
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from clutch_fmu.build import build_all
from clutch_fmu.plant.actuator import ActuatorPlant
from clutch_fmu.plant.parameters import load_actuator
from clutch_fmu.python_fmus.actuator_slave import DEFAULT_TOLERANCES
from cosim.master.step_calls import StepCalls

STEP = 1e-3


def duty(k: int) -> float:
    """Closed-loop-like duty: saturated travel, reversal, then small corrections every ms."""
    k %= 1000
    if k < 60:
        return 1.0
    if k < 110:
        return -0.3
    return 0.12 + 0.01 * math.sin(0.37 * k) + 0.004 * ((k * 7919) % 13 - 6) / 6


def plain_loop(n: int) -> tuple[float, ActuatorPlant]:
    plant = ActuatorPlant(load_actuator(), tolerances=DEFAULT_TOLERANCES)
    start = time.perf_counter()
    for k in range(n):
        plant.time = k * STEP
        plant.advance(duty(k), 0.0, STEP)
        _ = (plant.y, plant.spring_force, plant.friction_force)
    return time.perf_counter() - start, plant


def fmu_loop(fmu: Path, unzip: str, n: int, calls: str) -> tuple[float, int, int]:
    """The FMU loaded by fmpy's FMU2Slave, stepped through: `convenience` its list-converting
    setReal/getReal (as simulate_fmu does), `wrappers` its fmi2* functions with preallocated ctypes
    arrays, `prebuilt` cosim.master.step_calls.StepCalls (arguments converted once, as the cosim master
    does)."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [vr[n] for n in ("position", "velocity", "current", "spring_force", "friction_force")]
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="ClutchActuator", instanceName="b")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    inputs = [vr["u"], vr["load_force"]]
    start = time.perf_counter()
    if calls == "prebuilt":
        step_calls = StepCalls(slave, inputs, outputs)
        in_values = step_calls.input_values
        for k in range(n):
            in_values[0] = duty(k)
            step_calls.set_inputs()
            step_calls.do_step(k * STEP, STEP)
            step_calls.get_outputs()
    elif calls == "wrappers":
        in_refs, in_values = (c_uint * 2)(*inputs), (c_double * 2)()
        out_refs, out_values = (c_uint * len(outputs))(*outputs), (c_double * len(outputs))()
        component, set_real, get_real, do_step = (slave.component, slave.fmi2SetReal, slave.fmi2GetReal,
                                                  slave.fmi2DoStep)
        for k in range(n):
            in_values[0] = duty(k)
            set_real(component, in_refs, 2, in_values)
            do_step(component, k * STEP, STEP, 1)
            get_real(component, out_refs, len(outputs), out_values)
    else:
        for k in range(n):
            slave.setReal(inputs, [duty(k), 0.0])
            slave.doStep(k * STEP, STEP)
            slave.getReal(outputs)
    wall = time.perf_counter() - start
    steps, rhs = slave.getInteger([vr["solver_steps"], vr["rhs_evaluations"]])
    slave.terminate()
    slave.freeInstance()
    return wall, steps, rhs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    n = int(round(args.seconds / STEP))
    with tempfile.TemporaryDirectory() as tmp:
        fmu = build_all(tmp, ["ClutchActuator"])[0]
        unzip = extract(str(fmu), str(Path(tmp) / "unzipped"))
        walls: dict[str, list[float]] = {"plain": [], "convenience": [], "wrappers": [], "prebuilt": []}
        for _ in range(args.repeat):
            wall, plant = plain_loop(n)
            walls["plain"].append(wall / args.seconds)
            for calls in ("convenience", "wrappers", "prebuilt"):
                wall, steps, rhs = fmu_loop(fmu, unzip, n, calls)
                walls[calls].append(wall / args.seconds)
    stats = plant.stats
    print(f"ClutchActuator, {args.seconds:g} s simulated at 1 ms, median of {args.repeat} "
          f"(min..max), wall s per simulated s")
    median = statistics.median

    def line(label, values):
        print(f"  {label:<40}: {median(values):.4f}  ({min(values):.4f}..{max(values):.4f})")

    line("FMU, fmpy FMU2Slave.setReal/getReal", walls["convenience"])
    line("FMU, fmpy fmi2* wrappers, preallocated", walls["wrappers"])
    line("FMU, cosim StepCalls (prebuilt ctypes)", walls["prebuilt"])
    line("plain Python loop, no FMI", walls["plain"])
    for label, pick in (("fastest", min), ("median", median)):
        plain = pick(walls["plain"])
        print(f"  ratio FMU / plain, {label:<7}: " + ", ".join(
            f"{pick(walls[c]) / plain:.3f} ({c})" for c in ("convenience", "wrappers", "prebuilt"))
            + "; aim <= 1.3")
    print(f"  solver steps per sim s   : {stats.steps / args.seconds:.0f} accepted, "
          f"{stats.rejected / args.seconds:.0f} rejected (FMU: {steps / args.seconds:.0f})")
    print(f"  RHS evaluations per sim s: {stats.rhs_evaluations / args.seconds:.0f} "
          f"(FMU: {rhs / args.seconds:.0f}); Jacobians {stats.jacobian_evaluations / args.seconds:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
