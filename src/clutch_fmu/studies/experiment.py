"""One scenario through the FMUs and the cosim master: `clutch-fmu run SCENARIO`.

The clutch loop `models/systems/clutch_loop.ssd` is loaded with its two units pointed at the FMUs in
`fmus/` (built first if missing or older than the code and data they are built from); the controller
is the TripleStepController FMU with its `variant`, or the PIDController FMU swapped in (the one
home of that mapping: `controller_fmu`, `controller_start_values`, `loop_replacements`). Either unit
may be swapped for another FMU (`run_scenario(replace=...)`, verify's `--replace`). The plant
starts at rest on the scenario's first reference with the current whose thrust balances the spring
there. A mismatch perturbs only the plant's parameters (the controller keeps its nominal model); the
battery voltage reaches the controller's `battery_voltage` input when it is measured; else the
triple-step controller's `battery_measured` is false: the default variant estimates vbat online
(control/battery.py), the others assume the nominal 12 V.

`all_c=True` runs the all-C loop `models/systems/clutch_loop_c.ssd` instead (TripleStepControllerC,
SI, and ClutchActuatorC, mm and percent duty; no Python in either): the same scenario, start state,
mismatch and result columns (SI), the C plant's start values under its own names (`LoopFiles`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cosim.atomic import atomic_write_text

from ..build import ensure_built
from ..control.settings import VARIANTS
from ..datafile import models_dir
from ..errors import ParameterError
from ..plant.dynamics import ActuatorDynamics
from ..plant.parameters import load_actuator
from .closed_loop import CONTROLLERS, holding_current
from .metrics import SegmentMetrics, SineMetrics, scenario_metrics
from .mismatch import Mismatch
from .scenarios import Scenario, load_scenario
from .tables import Column, read_series, write_series

if TYPE_CHECKING:
    from cosim.master.system import Result, System

RESULT_TABLE = (
    Column("time", "s", "simulation time"),
    Column("reference", "m", "reference position y* (Controller.position_ref)"),
    Column("position", "m", "actuator position x1 (Plant.position)"),
    Column("velocity", "m/s", "actuator speed x2 (Plant.velocity)"),
    Column("current", "A", "armature current x3 (Plant.current)"),
    Column("u", "1", "PWM duty ratio in [-1, 1] (Controller.u)"),
)
"""results.csv's columns (SI) with their units and meanings, as results.json names them."""
RESULT_COLUMNS = tuple(c.name for c in RESULT_TABLE)
# the loop's variable behind each result column but time (a swapped unit may lack one: NaN)
RECORDED = {"reference": "Controller.position_ref", "position": "Plant.position",
            "velocity": "Plant.velocity", "current": "Plant.current", "u": "Controller.u"}
VARIANT_CODES = {name: code for code, name in enumerate(VARIANTS)}  # the FMU's `variant` parameter
__all__ = ["Mismatch", "Run", "run_scenario"]  # Mismatch lives in mismatch.py; imported from here too


@dataclass
class Run:
    scenario: Scenario
    controller: str
    mismatch: Mismatch
    data: np.ndarray  # RESULT_COLUMNS, SI
    metrics: list[SegmentMetrics] | SineMetrics = field(default_factory=list)

    def metrics_json(self) -> dict:
        body = (
            [m.to_mm_dict() for m in self.metrics]
            if isinstance(self.metrics, list)
            else self.metrics.to_mm_dict()
        )
        return {
            "scenario": self.scenario.name,
            "controller": self.controller,
            "mismatch": self.mismatch.label(),
            "segments" if isinstance(self.metrics, list) else "sine": body,
        }


@dataclass(frozen=True)
class LoopFiles:
    """A clutch-loop system file of `models/systems/` and the FMUs its units run: the plant, the
    triple-step controller and the PID, the variable behind each result column, and the plant's
    start-value names for its initial position [m] and current [A] (with the factor from SI to the
    FMU's unit). `pid_map`: the PID's variables for the Controller's connectors (inner -> outer) when
    its names differ, with the connectors it does not serve (`pid_drop`)."""

    system: str
    plant: str
    triple_step: str
    pid: str
    recorded: Mapping[str, str]
    position_start: tuple[str, float]
    current_start: str
    pid_map: Mapping[str, str] | None = None
    pid_drop: tuple[str, ...] = ()

    def plant_start(self, position: float, current: float) -> dict[str, float]:
        """The plant's start values for an initial position [m] and current [A]."""
        name, factor = self.position_start
        return {name: position * factor, self.current_start: current}


PYTHON_LOOP = LoopFiles("clutch_loop.ssd", "ClutchActuator", "TripleStepController", "PIDController",
                        RECORDED, ("position_start", 1.0), "current_start")
# the all-C loop: the same system connectors (SI), the C plant recorded through them; the C PID (mm,
# percent, no current input) in the Controller's place through its map
C_LOOP = LoopFiles("clutch_loop_c.ssd", "ClutchActuatorC", "TripleStepControllerC", "PIDControllerC",
                   {"reference": "Controller.position_ref", "position": "position", "velocity": "velocity",
                    "current": "current", "u": "Controller.u"},
                   ("pos_start_mm", 1e3), "current_start_A",
                   {"ref_mm": "position_ref", "pos_mm": "position", "duty_percent": "u"}, ("current",))


def loop_files(all_c: bool = False) -> LoopFiles:
    """The all-C loop (`all_c`) or the shipped one with our Python FMUs."""
    return C_LOOP if all_c else PYTHON_LOOP


def loop_system_path(all_c: bool = False) -> Path:
    """The clutch loop's system file, `models/systems/clutch_loop.ssd` (`all_c`: `clutch_loop_c.ssd`)."""
    return models_dir() / "systems" / loop_files(all_c).system


def check_controller(controller: str) -> None:
    """A ParameterError unless `controller` is one of CONTROLLERS."""
    if controller not in CONTROLLERS:
        raise ParameterError(f"unknown controller '{controller}': choose one of {', '.join(CONTROLLERS)}")


def controller_fmu(controller: str, all_c: bool = False) -> str:
    """The FMU file that runs `controller`: PIDController.fmu for pid, else TripleStepController.fmu
    (which variant: a start value, `controller_start_values`); `all_c`: TripleStepControllerC.fmu or
    PIDControllerC.fmu."""
    check_controller(controller)
    files = loop_files(all_c)
    return f"{files.pid if controller == 'pid' else files.triple_step}.fmu"


def controller_start_values(controller: str) -> dict[str, object]:
    """The start values that select `controller` in its FMU: the `variant` of a triple-step law, none for
    pid."""
    check_controller(controller)
    return {} if controller == "pid" else {"variant": VARIANT_CODES[controller]}


# a unit swapped for another FMU, as `System.load(replace=...)` takes it: the FMU, or (FMU, {inner: outer}
# [, the input connectors it does not serve])
Replacement = str | Path | tuple


def loop_replacements(controller: str, fmu_dir: Path, all_c: bool = False) -> dict[str, Replacement]:
    """The loop's units pointed at the FMUs in `fmu_dir` for `controller` (pid: the PIDController;
    `all_c`: the C FMUs of clutch_loop_c.ssd, the C PID as (FMU, map, dropped connectors))."""
    fmu_dir = Path(fmu_dir)
    files = loop_files(all_c)
    controller_path = fmu_dir / controller_fmu(controller, all_c)
    if controller == "pid" and files.pid_map is not None:
        return {"Plant": fmu_dir / f"{files.plant}.fmu",
                "Controller": (controller_path, dict(files.pid_map), files.pid_drop)}
    return {"Plant": fmu_dir / f"{files.plant}.fmu", "Controller": controller_path}


def _fmu_file(replacement: Replacement) -> Path:
    """The FMU of a replacement (a path, or a tuple with the path first)."""
    return Path(replacement[0] if isinstance(replacement, tuple) else replacement)


def loop_fmus(controller: str, replace: Mapping[str, object] | None = None, all_c: bool = False) -> list[str]:
    """The names of our FMUs the clutch loop runs for `controller`, but for the units in `replace`."""
    return [_fmu_file(r).stem for unit, r in loop_replacements(controller, Path(), all_c).items()
            if unit not in (replace or {})]


def load_loop(controller: str, fmu_dir: Path, reuse_instances: bool = False,
              replace: Mapping[str, Replacement] | None = None, all_c: bool = False) -> System:
    """The clutch loop (`all_c`: the all-C one) loaded with the FMUs for `controller` (no build), units
    in `replace` swapped for other FMUs; close it after use."""
    from cosim.master.system import System

    units: dict[str, Replacement] = {**loop_replacements(controller, fmu_dir, all_c), **(replace or {})}
    return System.load(loop_system_path(all_c), replace=units, reuse_instances=reuse_instances)


def run_scenario(
    name: str,
    controller: str = "default",
    mismatch: Mismatch | None = None,
    fmu_dir: Path | None = None,
    sensor_noise: bool = False,
    system: System | None = None,
    noise_seed: int | None = None,
    replace: Mapping[str, Replacement] | None = None,
    notes: list[str] | None = None,
    out: Path | None = None,
    all_c: bool = False,
    kernel: str | None = None,
) -> Run:
    """Simulate a scenario with a controller through the FMUs and the master at 1 ms; with
    `sensor_noise` the controller's sensors add seeded noise (2 um, 50 mA rms) before its ADC
    (`noise_seed`: its seed, default the FMU's). `system`: an already loaded clutch loop for this
    controller (`load_loop`; kept open, not rebuilt: the same results as a fresh load).

    `replace`: {unit: Replacement} swaps the Plant or the Controller for another FMU (as
    `System.load`; with `system`: the units that system was loaded with in place of ours, as a sweep
    does). A start value the swapped FMU has no variable for (after its map) is not set and
    described in `notes` (if given, each once); a result column it has no variable for is NaN.

    `out`: a CSV the master streams the result columns into while it runs (the rows computed so far
    kept if the run fails, its JSON then "incomplete"; `write_run` writes the whole table after).

    `all_c`: the all-C loop, clutch_loop_c.ssd (pid: the C PID in the Controller's place, through its
    map; `system`, if given, must be that loop).

    `kernel`: the master's stepping loop, "c" or "python" (`System.run`'s; None: its default)."""
    check_controller(controller)
    files = loop_files(all_c)
    scenario = load_scenario(name)
    mismatch = mismatch or Mismatch()
    nominal = load_actuator()
    plant = mismatch.apply(nominal, f"plant mismatch {mismatch.label()}")
    x0 = scenario.initial_position
    plant_start: dict[str, object] = files.plant_start(x0, holding_current(ActuatorDynamics(plant), x0))
    plant_start.update({k: v for k, v in plant.values().items() if v != nominal.values()[k]})
    controller_start = controller_start_values(controller)
    if sensor_noise:
        controller_start["sensor_noise"] = True
        if noise_seed is not None:
            controller_start["noise_seed"] = int(noise_seed)
    # the PID law reads no battery voltage (control/pid.py), and the C PID has no such input
    if mismatch.battery_measured and not (controller == "pid" and files.pid_map is not None):
        controller_start["battery_voltage"] = plant.battery_voltage
    elif not mismatch.battery_measured and controller != "pid":
        controller_start["battery_measured"] = False  # the default variant estimates vbat (battery.py)
    if mismatch.resistance_estimated and controller != "pid":
        controller_start["resistance_estimated"] = True  # and R with it (control/supply.py)
    start_values = {"Plant": plant_start, "Controller": controller_start}
    if system is None:
        fmu_dir = ensure_built(fmu_dir, loop_fmus(controller, replace, all_c))
        with load_loop(controller, fmu_dir, replace=replace, all_c=all_c) as loop:
            result = _run_swapped(loop, scenario, start_values, files.recorded, replace, notes, out, kernel)
    else:
        ours = loop_replacements(controller, Path(), all_c)
        expected = {unit: _fmu_file(r).name for unit, r in ours.items() if unit not in (replace or {})}
        units = system.plan.units
        loaded = {unit: units[unit].model.path.name for unit in expected if unit in units}
        if loaded != expected:
            raise ParameterError(f"run_scenario: the system given runs {loaded}, controller '{controller}' "
                                 f"needs {expected}")
        result = _run_swapped(system, scenario, start_values, files.recorded, replace, notes, out, kernel)
    raw = result.data
    data = np.full(len(raw), np.nan, dtype=[(c, float) for c in RESULT_COLUMNS])
    data["time"] = raw["time"]
    for column in files.recorded:
        if column in raw.dtype.names:
            data[column] = raw[column]
    metrics = scenario_metrics(scenario, data["time"], data["reference"], data["position"], data["u"])
    return Run(scenario, controller, mismatch, data, metrics)


def _run_swapped(system: System, scenario: Scenario, start_values: dict[str, dict[str, object]],
                 recorded: Mapping[str, str], replace: Mapping[str, Replacement] | None,
                 notes: list[str] | None, out: Path | None, kernel: str | None = None) -> Result:
    """`_run_loop` with the start values and recorded columns (`recorded`: column -> variable) of the
    swapped units (`replace`)."""
    record = dict(recorded)
    if replace:
        start_values = _swapped_start_values(system, start_values, replace, notes)
        recordable = set(system.recordable())
        record = {column: name for column, name in record.items() if name in recordable}
    return _run_loop(system, scenario, start_values, record, out, kernel)


def run_scenario_noted(*args, **kwargs) -> tuple[Run, list[str]]:
    """`run_scenario(*args, **kwargs)` and the notes it gave (what a supervised child sends back)."""
    notes: list[str] = []
    return run_scenario(*args, notes=notes, **kwargs), notes


def _swapped_start_values(system: System, start_values: dict[str, dict[str, object]],
                          replace: Mapping[str, Replacement], notes: list[str] | None) -> dict:
    """`start_values` for the loaded units; a swapped unit's under its FMU's names (its map), those it
    has no variable for left out and described in `notes`."""
    out = {}
    for unit, values in start_values.items():
        if unit not in replace:
            out[unit] = values
            continue
        plan = system.plan.units[unit]
        out[unit] = {}
        for variable, value in values.items():
            inner = plan.variable_of.get(variable, variable)
            if inner in plan.model.variables:
                out[unit][inner] = value
                continue
            note = (f"--replace {unit}: {plan.model.path.name} has no variable '{inner}'; its start "
                    f"value ({variable} = {value!r}) is not set")
            if notes is not None and note not in notes:
                notes.append(note)
    return out


def _run_loop(system: System, scenario: Scenario, start_values: dict[str, dict[str, object]],
              record: dict[str, str], out: Path | None = None, kernel: str | None = None) -> Result:
    return system.run(scenario.stop_time, inputs={"position_ref": scenario.input_signal}, record=record,
                      start_values=start_values, out=out, kernel=kernel)


def write_run(run: Run, out_dir: Path) -> None:
    """results.csv (SI) and results.json (its columns' units), metrics.json (mm, as people read),
    figure.png."""
    from .figures import scenario_figure

    out_dir.mkdir(parents=True, exist_ok=True)
    write_series(out_dir / "results.csv", run.data, RESULT_TABLE)
    atomic_write_text(out_dir / "metrics.json", json.dumps(run.metrics_json(), indent=2) + "\n")
    scenario_figure(run, out_dir / "figure.png")


def read_results(path: Path) -> np.ndarray:
    """results.csv back as a structured array with RESULT_COLUMNS (SI)."""
    return read_series(path, RESULT_COLUMNS)


def metrics_table(run: Run) -> str:
    """The metrics in mm for the terminal."""
    lines = [f"{run.scenario.name}, controller {run.controller}, plant {run.mismatch.label()}"]
    if isinstance(run.metrics, SineMetrics):
        lines.append(
            f"  sine: peak error {run.metrics.peak_error * 1e3:.3f} mm, "
            f"RMS error {run.metrics.rms_error * 1e3:.3f} mm"
        )
        return "\n".join(lines)
    lines.append(
        f"  {'step at [s]':>11} {'target [mm]':>11} {'settling [s]':>12} {'overshoot [mm]':>14} "
        f"{'steady err [mm]':>15} {'dither [1/s]':>12}"
    )
    for m in run.metrics:
        settle = "never" if m.settling_time is None else f"{m.settling_time:.3f}"
        lines.append(
            f"  {m.start:11.3f} {m.target * 1e3:11.2f} {settle:>12} {m.overshoot * 1e3:14.3f} "
            f"{m.steady_state_error * 1e3:15.3f} {m.dither:12.1f}"
        )
    return "\n".join(lines)
