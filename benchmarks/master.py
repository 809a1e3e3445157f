"""Benchmark: the cosim master's overhead on the clutch loop (plant and triple-step controller FMUs,
1 ms), against a plain hand-written fmpy FMU2Slave loop on the same FMUs, and libcosimpy running them.
Prints wall seconds of the stepping (fastest of repetitions) and the ratios. Asserts nothing.

    .venv/bin/python benchmarks/master.py [--stop 1.25] [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the test hosts: cosim_systems, fmi_host, libcosim_host

from cosim_systems import clutch_loop  # noqa: E402
from libcosim_host import time_libcosim  # noqa: E402

from clutch_fmu.build import build_all  # noqa: E402
from cosim.master.step_calls import StepCalls  # noqa: E402
from cosim.master.system import System  # noqa: E402

from fmi_host import Host  # noqa: E402

STEP, REFERENCE = 1e-3, 5e-3


def plain_loop(fmu_dir: Path, stop: float, prebuilt: bool) -> float:
    """Gauss-Seidel by hand: plant outputs -> controller, controller u -> plant, step both."""
    plant, ctrl = (
        Host(fmu_dir / "ClutchActuator.fmu", "plant"),
        Host(fmu_dir / "TripleStepController.fmu", "c"),
    )
    plant.initialize(position_start=1e-3)
    ctrl.slave.setupExperiment(startTime=0.0)
    ctrl.set(position_ref=REFERENCE, position=1e-3, current=0.0)
    ctrl.slave.enterInitializationMode()
    ctrl.slave.exitInitializationMode()
    n = round(stop / STEP)
    p, c = plant.slave, ctrl.slave
    pv, cv = plant.vr, ctrl.vr
    start = time.perf_counter()
    if prebuilt:
        pc = StepCalls(p, [pv["u"]], [pv["position"], pv["current"]])
        cc = StepCalls(c, [cv["position_ref"], cv["position"], cv["current"]], [cv["u"]])
        for k in range(n):
            t = k * STEP
            pc.get_outputs()
            cc.input_values[0], cc.input_values[1], cc.input_values[2] = REFERENCE, *pc.output_values
            cc.set_inputs()
            cc.get_outputs()
            pc.input_values[0] = cc.output_values[0]
            pc.set_inputs()
            pc.do_step(t, STEP)
            cc.do_step(t, STEP)
    else:
        outs, ins, u_ref = (
            [pv["position"], pv["current"]],
            [cv["position_ref"], cv["position"], cv["current"]],
            [cv["u"]],
        )
        for k in range(n):
            t = k * STEP
            position, current = p.getReal(outs)
            c.setReal(ins, [REFERENCE, position, current])
            p.setReal([pv["u"]], c.getReal(u_ref))
            p.doStep(t, STEP)
            c.doStep(t, STEP)
    wall = time.perf_counter() - start
    plant.close()
    ctrl.close()
    return wall


def master_loop(system_file: Path, stop: float, algorithm: str) -> float:
    with System.load(system_file) as system:
        result = system.run(
            stop,
            inputs={"position_ref": REFERENCE},
            algorithm=algorithm,
            record=["position"],
            start_values={"Plant": {"position_start": 1e-3}},
        )
    return result.wall_time


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop", type=float, default=1.25)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp)
        build_all(fmu_dir, ["ClutchActuator", "TripleStepController"])
        system_file = fmu_dir / "loop.ssd"
        system_file.write_text(clutch_loop(fmu_dir))
        fmus = {"plant": fmu_dir / "ClutchActuator.fmu", "ctrl": fmu_dir / "TripleStepController.fmu"}
        connections = [
            ("plant", "position", "ctrl", "position"),
            ("plant", "current", "ctrl", "current"),
            ("ctrl", "u", "plant", "u"),
        ]
        start = {("plant", "position_start"): 1e-3, ("ctrl", "position_ref"): REFERENCE}
        runs = {
            "plain FMU2Slave loop (fmpy setReal/getReal)": lambda: plain_loop(fmu_dir, args.stop, False),
            "plain loop, prebuilt ctypes calls": lambda: plain_loop(fmu_dir, args.stop, True),
            "cosim master, gauss-seidel": lambda: master_loop(system_file, args.stop, "gauss-seidel"),
            "cosim master, jacobi": lambda: master_loop(system_file, args.stop, "jacobi"),
            "libcosimpy (init + stepping, child process)": lambda: time_libcosim(
                fmus, connections, start, STEP, args.stop
            ),
        }
        walls = {label: min(run() for _ in range(args.repeat)) for label, run in runs.items()}
    print(f"clutch loop, {args.stop:g} s at 1 ms, wall seconds of the stepping, fastest of {args.repeat}:")
    for label, wall in walls.items():
        print(f"  {label:<46}: {wall:.4f}  ({wall / args.stop:.4f} s per simulated s)")
    plain = walls["plain FMU2Slave loop (fmpy setReal/getReal)"]
    lean = walls["plain loop, prebuilt ctypes calls"]
    for label in ("cosim master, gauss-seidel", "cosim master, jacobi"):
        print(
            f"  overhead {label}: {walls[label] / plain:.3f} x the fmpy loop, {walls[label] / lean:.3f} x "
            f"the prebuilt loop (aim <= 1.1)"
        )
    libcosim = walls["libcosimpy (init + stepping, child process)"]
    print(
        f"  libcosimpy / cosim gauss-seidel: {libcosim / walls['cosim master, gauss-seidel']:.2f} "
        "(> 1: cosim is faster)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
