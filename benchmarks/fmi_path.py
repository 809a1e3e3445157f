"""Where the FMI path's time goes: the clutch loop (step-0-10-11-0, 1 ms) in four layers, each adding
one thing, their repetitions interleaved in one process; once with the shim's fast calls and once
through pythonfmu's glue (CLUTCH_FMU_FAST_CALLS=0), each in a child process.

    plain    run_closed_loop: the model code alone                              (bench way d)
    slaves   the FMU slave classes driven in Python: + our slaves' get/set/do_step
    fmi      the FMUs through ctypes with prebuilt arguments: + the FMI calls
    master   our master on the same FMUs: + the master                          (bench way a)

Prints microseconds per 1 ms step (fastest and median of the repetitions) and the differences.
Run: .venv/bin/python benchmarks/fmi_path.py [--repeat 9] [--fmus fmus]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from closed_loop import prebuilt_steps  # benchmarks/: the script's folder is on sys.path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from clutch_fmu.python_fmus.actuator_slave import ActuatorSlave
from clutch_fmu.python_fmus.controller_slave import TripleStepSlave
from clutch_fmu.studies.bench import _loop
from clutch_fmu.studies.closed_loop import run_closed_loop
from clutch_fmu.studies.scenarios import load_scenario

SCENARIO = load_scenario("step-0-10-11-0")
STEP, STEPS = 1e-3, 1250


def plain() -> float:
    timing: dict = {}
    run_closed_loop(SCENARIO, timing=timing)
    return timing["stepping"]  # the sample loop, without building the controller (as the others)


def slaves() -> float:
    p, c = ActuatorSlave(instance_name="plant"), TripleStepSlave(instance_name="controller")
    pv = {v.name: v.value_reference for v in p.vars.values()}
    cv = {v.name: v.value_reference for v in c.vars.values()}
    ref = SCENARIO.reference
    for s in (p, c):
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
    c.set_real([cv["position_ref"]], [ref(0.0)])
    p.exit_initialization_mode()
    c.exit_initialization_mode()
    p_out, p_in = (pv["position"], pv["current"]), (pv["u"],)
    c_in, c_out = (cv["position_ref"], cv["position"], cv["current"]), (cv["u"],)
    begin = time.perf_counter()
    for i in range(STEPS):
        t = i * STEP
        position, current = p.get_real(p_out)
        c.set_real(c_in, (ref(t), position, current))
        p.set_real(p_in, c.get_real(c_out))
        p.do_step(t, STEP)
        c.do_step(t, STEP)
    return time.perf_counter() - begin


class Fmi:
    """Both FMUs instantiated once, fmi2Reset between repetitions, StepCalls as the master uses."""

    def __init__(self, fmu_dir: Path):
        self.units = {}
        for name in ("ClutchActuator", "TripleStepController"):
            md = read_model_description(str(fmu_dir / f"{name}.fmu"))
            slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_dir / f"{name}.fmu")),
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            slave.instantiate()
            self.units[name] = slave, {v.name: v.valueReference for v in md.modelVariables}
        self.runs = 0

    def __call__(self) -> float:
        (p, pv), (c, cv) = self.units["ClutchActuator"], self.units["TripleStepController"]
        for s in (p, c):
            if self.runs:
                s.reset()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
        self.runs += 1
        ref = SCENARIO.reference
        c.setReal([cv["position_ref"]], [ref(0.0)])
        p.exitInitializationMode()
        c.exitInitializationMode()
        return prebuilt_steps(p, pv, c, cv, ref, STEPS)


def layers(fmu_dir: Path, repeat: int) -> None:
    fmi = Fmi(fmu_dir)
    with _loop(fmu_dir, "python") as system:
        def master() -> float:
            return system.run(SCENARIO.stop_time, inputs={"position_ref": SCENARIO.reference},
                              record=["position"]).wall_time
        ways = {"plain": plain, "slaves": slaves, "fmi": fmi, "master": master}
        walls = {name: [] for name in ways}
        for k in range(repeat + 1):
            for name, way in ways.items():
                wall = way()
                if k:  # the first round warms up
                    walls[name].append(wall / STEPS * 1e6)
    previous = None
    for name, w in walls.items():
        added = "" if previous is None else f"   +{min(w) - previous:5.1f}"
        print(f"  {name:7} {min(w):6.1f} us/step  (median {statistics.median(w):5.1f}){added}")
        previous = min(w)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--fmus", type=Path, default=Path(__file__).resolve().parents[1] / "fmus")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        layers(args.fmus.resolve(), args.repeat)
        sys.stdout.flush()
        os._exit(0)
    from clutch_fmu.build import ensure_built

    ensure_built(args.fmus)
    for label, value in (("the shim's fast calls", "1"), ("pythonfmu's glue (CLUTCH_FMU_FAST_CALLS=0)", "0")):
        print(f"clutch loop, {label}:", flush=True)
        env = dict(os.environ, CLUTCH_FMU_FAST_CALLS=value)
        subprocess.run([sys.executable, __file__, "--child", "--repeat", str(args.repeat), "--fmus",
                        str(args.fmus)], env=env, check=True)


if __name__ == "__main__":
    main()
