"""Benchmark: the cost of Python in the plant. The clutch loop (models/systems/clutch_loop.ssd,
triple-step controller FMU, step-0-10-11-0 scenario, 1 ms) through the cosim master, once with the
Python ClutchActuator FMU and once with the C ClutchActuatorC swapped in by --replace/--map (same
equations, same Rosenbrock solver). Prints wall seconds per simulated second (median, min, max of
the repetitions) and the ratio. Asserts nothing.

    .venv/bin/python benchmarks/c_plant.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from clutch_fmu.build import build_all
from clutch_fmu.datafile import models_dir
from clutch_fmu.studies.scenarios import load_scenario
from cosim.master.system import System

C_PLANT_MAP = {"duty_percent": "u", "pos_mm": "position", "current_A": "current"}
SCENARIO = "step-0-10-11-0"


def time_loop(fmu_dir: Path, plant: str, repeat: int) -> tuple[list[float], float]:
    """Wall seconds per simulated second of each repetition and the final position [m]."""
    scenario = load_scenario(SCENARIO)
    fmu = fmu_dir / f"{plant}.fmu"
    replace = {"Controller": fmu_dir / "TripleStepController.fmu",
               "Plant": (fmu, C_PLANT_MAP) if plant == "ClutchActuatorC" else fmu}
    walls, position = [], 0.0
    for _ in range(repeat):
        with System.load(models_dir() / "systems" / "clutch_loop.ssd", replace=replace) as system:
            result = system.run(scenario.stop_time, inputs={"position_ref": scenario.reference},
                                record=["position"])
            walls.append(result.wall_time / scenario.stop_time)  # the stepping, not instantiation
        position = float(result.data["position"][-1])
    return walls, position


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp)
        build_all(fmu_dir, ["ClutchActuator", "TripleStepController", "ClutchActuatorC"])
        rows = {plant: time_loop(fmu_dir, plant, args.repeat)
                for plant in ("ClutchActuator", "ClutchActuatorC")}
    print(f"clutch loop {SCENARIO}, 1 ms, cosim master, {args.repeat} repetitions")
    print(f"  {'plant':16} {'median':>9} {'min':>9} {'max':>9}  [wall s per simulated s]")
    for plant, (walls, position) in rows.items():
        print(f"  {plant:16} {statistics.median(walls):9.4f} {min(walls):9.4f} {max(walls):9.4f}  "
              f"final position {position * 1e3:.4f} mm")
    python, c = (statistics.median(rows[p][0]) for p in ("ClutchActuator", "ClutchActuatorC"))
    print(f"  ratio Python plant / C plant (the cost of Python in the loop): {python / c:.2f}")


if __name__ == "__main__":
    main()
