"""The FMI cross-check experiment of each clutch FMU: its input signals and _ref.opt settings.

`clutch-fmu build --cross-check DIR` writes, per FMU, DIR/<Model>/<Model>_in.csv, _ref.opt and
_ref.csv through `cosim.conformance.crosscheck.write_artefacts`; `clutch-fmu check --reference DIR` runs
the FMUs again on them. The signals are piecewise linear and deterministic (no noise: the controllers'
`sensor_noise` stays off), and every step lies on a communication point (multiples of the 1 ms step),
where a repeated time row switches the value for the step that starts there.

ClutchActuator        u steps 0 -> 0.3 at 20 ms -> -0.3 at 300 ms, no load, 0.6 s: the actuator
                      releases about 9 mm and travels back onto the lower end stop (-2 mm, from
                      0.51 s), so every output moves, the stop force too.
TripleStepController, position_ref steps 0 -> 8 mm at 10 ms while the measured position ramps to 4 mm
TripleStepControllerC at 110 ms and 8 mm at 210 ms and the current ramps to 10 A, then back to 2 A;
PIDController         12 V battery (13 V at the end, from 210 ms), 0.3 s: u saturates, then falls as
                      the error closes (both controllers), the observer's velocity and force estimates
                      and battery_voltage_estimate (the measured voltage) move (triple-step).
ClutchActuatorC,      the signals of their Python peers in their own names and units (percent duty,
PIDControllerC        mm).
VehicleDriveline      first gear, the clutch released (11 mm), throttle 0 -> 0.4 over 0.1-0.5 s, the
                      bearing ramped to 1 mm from 0.3... 1.3 s: the engine flares, the clutch slips
                      and locks, the car drives off, 2 s.
"""

from __future__ import annotations

from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.conformance.crosscheck import Artefacts, Experiment, write_artefacts

from ..errors import BuildError
from ..plant.actuator import DEFAULT_TOLERANCES

STEP = 1e-3  # the FMUs' default step and the controllers' sample time


@dataclass(frozen=True)
class CrossCheckCase:
    experiment: Experiment
    columns: tuple[str, ...]
    points: tuple[tuple[float, ...], ...]  # (time, *columns); a repeated time is a step

    def inputs(self) -> np.ndarray:
        dtype = [("time", float), *((name, int if name == "gear" else float) for name in self.columns)]
        return np.array(list(self.points), dtype=dtype)


# RelTol: the actuator's own solver tolerance (its `rtol` parameter, which the FMU uses; fmpy passes
# RelTol to fmi2SetupExperiment, which the FMUs ignore). The controllers integrate nothing but the
# observer's fixed substeps; the same value is written for them.
RELTOL = DEFAULT_TOLERANCES.rtol

PLANT = CrossCheckCase(
    Experiment(0.0, 0.6, STEP, RELTOL),
    ("u", "load_force"),
    ((0.0, 0.0, 0.0), (0.02, 0.0, 0.0), (0.02, 0.3, 0.0), (0.3, 0.3, 0.0), (0.3, -0.3, 0.0),
     (0.6, -0.3, 0.0)),
)

MM = 1e-3
CONTROLLER = CrossCheckCase(
    Experiment(0.0, 0.3, STEP, RELTOL),
    ("position_ref", "position", "current", "battery_voltage"),
    ((0.0, 0.0, 0.0, 0.0, 12.0), (0.01, 0.0, 0.0, 0.0, 12.0), (0.01, 8 * MM, 0.0, 0.0, 12.0),
     (0.11, 8 * MM, 4 * MM, 10.0, 12.0), (0.21, 8 * MM, 8 * MM, 2.0, 12.0), (0.3, 8 * MM, 8 * MM, 2.0, 13.0)),
)

# The C FMUs, in their own names and units (percent, mm): the same signals as their Python peers.
PLANT_C = CrossCheckCase(
    Experiment(0.0, 0.6, STEP, RELTOL),
    ("duty_percent", "load_force_N"),
    tuple((t, 100.0 * u, load) for t, u, load in PLANT.points),
)
PID_C = CrossCheckCase(
    Experiment(0.0, 0.3, STEP, RELTOL),
    ("ref_mm", "pos_mm"),
    tuple((t, ref / MM, pos / MM) for t, ref, pos, _current, _vbat in CONTROLLER.points),
)
DRIVELINE = CrossCheckCase(
    Experiment(0.0, 2.0, STEP, RELTOL),
    ("clutch_position_mm", "throttle", "gear"),
    ((0.0, 11.0, 0.0, 1), (0.1, 11.0, 0.0, 1), (0.5, 11.0, 0.4, 1), (1.3, 1.0, 0.4, 1), (2.0, 1.0, 0.4, 1)),
)

CASES: dict[str, CrossCheckCase] = {
    "ClutchActuator": PLANT,
    "TripleStepController": CONTROLLER,
    "PIDController": CONTROLLER,
    "ClutchActuatorC": PLANT_C,
    "PIDControllerC": PID_C,
    "TripleStepControllerC": CONTROLLER,
    "VehicleDriveline": DRIVELINE,
}


def write_cross_check(fmus: Iterable[str | Path], out_dir: str | Path, jobs: int = 3) -> list[Artefacts]:
    """The cross-check artefacts of the built `fmus` (named <Model>.fmu) into out_dir/<Model>/."""
    fmus = [Path(p) for p in fmus]
    unknown = [p.name for p in fmus if p.stem not in CASES]
    if unknown:
        raise BuildError(f"no cross-check case for {', '.join(unknown)}; known: {', '.join(CASES)}")

    def write(fmu: Path) -> Artefacts:
        case = CASES[fmu.stem]
        return write_artefacts(fmu, out_dir, case.experiment, case.inputs())

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        return list(pool.map(write, fmus))
