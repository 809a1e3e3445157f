"""A vehicle launch through the FMUs and the master: `clutch-fmu run launch`.

`models/systems/launch.ssd` links the triple-step controller, the actuator plant and the C vehicle
driveline (its release force back as the plant's load, the plant's own spring left out). A launch
file in `models/launches/` gives the clutch-position reference and the throttle (both linear
between points, in mm and 1), the gear and the stop time; the actuator starts at rest on the first
reference, the engine at idle, the vehicle at standstill.

Metrics (SI; the table shows rpm, km/h, mm): lock-up time (the clutch slips no more from then on),
slip energy dissipated in the clutch (the driveline's clutch_heat, checked against the recorded
torque times slip), vehicle speed at 3 s, and whether and when the engine stalled (its speed fell
below the driveline's stall speed). `models/systems/launch_c.ssd` is the same launch of C FMUs only
(`run_launch(all_c=True)`, `clutch-fmu run launch --all-c`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.atomic import atomic_write_text

from ..build import ensure_built
from ..datafile import models_dir, named_files, read_toml, reject_unknown, resolve_named
from ..errors import ParameterError
from ..plant.dynamics import ActuatorDynamics
from ..plant.parameters import load_actuator
from .closed_loop import holding_current
from .scenarios import _number, _numbers, _string
from .tables import Column, write_series

M_PER_MM = 1e-3
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
LOCKED_SLIP = 1e-9  # rad/s: the driveline sets the slip to exactly 0 while locked
SPEED_AT = 3.0  # s: the vehicle speed reported
RECORD = {  # result column -> recorded variable
    "clutch_ref": "Controller.position_ref",
    "position": "Plant.position",
    "current": "Plant.current",
    "u": "Controller.u",
    "throttle": "Driveline.throttle",
    "engine_speed": "Driveline.engine_speed",
    "vehicle_speed": "Driveline.vehicle_speed",
    "slip_speed": "Driveline.clutch_slip_speed",
    "clutch_torque": "Driveline.clutch_torque",
    "clutch_capacity": "Driveline.clutch_capacity",
    "release_force": "Driveline.release_force",
    "clutch_heat": "Driveline.clutch_heat",
}
UNITS = {  # SI unit of each result column
    "clutch_ref": "m", "position": "m", "current": "A", "u": "1", "throttle": "1", "engine_speed": "rad/s",
    "vehicle_speed": "m/s", "slip_speed": "rad/s", "clutch_torque": "N.m", "clutch_capacity": "N.m",
    "release_force": "N", "clutch_heat": "J",
}
RESULT_TABLE = (Column("time", "s", "simulation time"),
                *(Column(name, UNITS[name], f"recorded {variable}") for name, variable in RECORD.items()))
"""results.csv's columns (SI) with their units, as results.json names them."""
_KEYS = {"name", "description", "stop_time", "gear", "initial_position", "clutch_reference", "throttle"}


@dataclass(frozen=True)
class Profile:
    """Points joined linearly in time; the first value before the first time, the last after."""

    times: tuple[float, ...]  # s
    values: tuple[float, ...]  # SI

    def __call__(self, t: float) -> float:
        return float(np.interp(t, self.times, self.values))


@dataclass(frozen=True)
class Launch:
    """A launch file in SI: clutch reference [m] and throttle [1] profiles, gear, stop time [s]."""

    name: str
    description: str
    stop_time: float
    gear: int
    initial_position: float  # m
    clutch_reference: Profile
    throttle: Profile


@dataclass(frozen=True)
class LaunchMetrics:
    """What a launch achieved, SI (speeds rad/s and m/s, energy J, times s)."""

    lockup_time: float | None  # from then on the clutch did not slip; None: it never locked
    slip_energy: float  # J, dissipated in the clutch (the driveline's own integral)
    slip_energy_recorded: float  # J, the trapezoidal integral of |torque * slip| of the recording
    vehicle_speed_at_3s: float | None  # m/s; None if the run is shorter than 3 s
    engine_stalled: bool
    stall_time: float | None  # s
    min_engine_speed: float  # rad/s

    def to_json_dict(self, stall_speed: float) -> dict[str, float | bool | None]:
        """JSON-ready values, SI, each key ending in its unit (`_s`, `_J`, `_m_per_s`, `_rad_per_s`);
        `stall_speed` [rad/s]: the driveline's, the threshold of `engine_stalled`."""
        return {
            "lockup_time_s": self.lockup_time,
            "slip_energy_J": self.slip_energy,
            "slip_energy_recorded_J": self.slip_energy_recorded,
            "vehicle_speed_at_3s_m_per_s": self.vehicle_speed_at_3s,
            "engine_stalled": self.engine_stalled,
            "stall_time_s": self.stall_time,
            "min_engine_speed_rad_per_s": self.min_engine_speed,
            "stall_speed_rad_per_s": stall_speed,
        }


@dataclass
class LaunchRun:
    launch: Launch
    data: np.ndarray  # columns time, then RECORD's
    metrics: LaunchMetrics
    stall_speed: float  # rad/s, the driveline's


def launches_dir() -> Path:
    return models_dir() / "launches"


def launch_names() -> list[str]:
    return named_files(launches_dir())


def load_launch(name_or_path: str | Path) -> Launch:
    """A launch by name (a file in models/launches/) or path, validated, in SI."""
    path = resolve_named(name_or_path, launches_dir(), "launch")
    data = read_toml(path, "launch")
    reject_unknown(data, _KEYS, str(path))
    name = _string(path, data, "name")
    if name != path.stem:
        raise ParameterError(f"{path}: key 'name' must match the file name '{path.stem}', got '{name}'")
    stop_time = _number(path, data, "stop_time")
    if not stop_time > 0.0:
        raise ParameterError(f"{path}: key 'stop_time' must be > 0 s, got {stop_time}")
    gear = data.get("gear")
    if isinstance(gear, bool) or not isinstance(gear, int) or gear < 0:
        raise ParameterError(f"{path}: key 'gear' must be an integer >= 0, got {gear!r}")
    reference = _profile(path, data, "clutch_reference", "mm", M_PER_MM)
    return Launch(name, _string(path, data, "description"), stop_time, gear,
                  _number(path, data, "initial_position") * M_PER_MM, reference,
                  _profile(path, data, "throttle", "1", 1.0))


def _profile(path: Path, data: dict[str, Any], key: str, unit: str, scale: float) -> Profile:
    table = data.get(key)
    if not isinstance(table, dict):
        raise ParameterError(f"{path}: missing table [{key}]")
    reject_unknown(table, {"unit", "times", "values"}, str(path), f"{key}.")
    if table.get("unit") != unit:
        raise ParameterError(f"{path}: key '{key}.unit' must be '{unit}', got {table.get('unit')!r}")
    times = _numbers(path, table, "times", f"{key}.")
    values = _numbers(path, table, "values", f"{key}.")
    if len(times) != len(values):
        raise ParameterError(f"{path}: key '{key}.values' needs one value per time: {len(values)} values, "
                             f"{len(times)} times")
    if times[0] != 0.0 or any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise ParameterError(f"{path}: key '{key}.times' must start at 0 s and increase strictly, "
                             f"got {times}")
    return Profile(tuple(times), tuple(v * scale for v in values))


# the launch system's units and the FMUs they run
LAUNCH_UNITS = (("Controller", "TripleStepController"), ("Plant", "ClutchActuator"),
                ("Driveline", "VehicleDriveline"))
# the all-C launch, launch_c.ssd: the C twins (the driveline is C in both)
LAUNCH_C_UNITS = (("Controller", "TripleStepControllerC"), ("Plant", "ClutchActuatorC"),
                  ("Driveline", "VehicleDriveline"))
RECORD_C = {**RECORD, "position": "position", "current": "Plant.current_A"}  # the position: SI connector


def launch_system(all_c: bool = False) -> tuple[Path, tuple[tuple[str, str], ...], dict[str, str]]:
    """(system file, its units and their FMUs, result column -> recorded variable) of the launch
    (`all_c`: the all-C one, models/systems/launch_c.ssd)."""
    systems = models_dir() / "systems"
    if all_c:
        return systems / "launch_c.ssd", LAUNCH_C_UNITS, RECORD_C
    return systems / "launch.ssd", LAUNCH_UNITS, RECORD


def run_launch(name: str, fmu_dir: Path | None = None, controller_start: dict | None = None,
               out: Path | None = None, all_c: bool = False, kernel: str | None = None) -> LaunchRun:
    """Simulate a launch through the FMUs and the master at 1 ms (the FMUs built first if stale);
    `out`: a CSV the master streams the result columns into while it runs (kept if the run fails);
    `all_c`: through launch_c.ssd, the C FMUs only; `kernel`: the master's stepping loop (`System.run`'s)."""
    from cosim.master.system import System

    from ..c_fmus.driveline import driveline_variables
    from .experiment import loop_files

    launch = load_launch(name)
    path, units, record = launch_system(all_c)
    fmu_dir = ensure_built(fmu_dir, [fmu for _, fmu in units])
    plant = load_actuator()
    x0 = launch.initial_position
    # at rest on the first reference: the thrust balances the driveline's spring force there
    plant_start = loop_files(all_c).plant_start(x0, holding_current(ActuatorDynamics(plant), x0))
    stall_speed = next(v.start for v in driveline_variables() if v.name == "stall_speed")
    with System.load(path, replace={name: fmu_dir / f"{fmu}.fmu" for name, fmu in units}) as system:
        result = system.run(
            launch.stop_time,
            inputs={"clutch_ref": launch.clutch_reference, "throttle": launch.throttle},
            record=record,
            start_values={"Plant": plant_start, "Controller": dict(controller_start or {}),
                          "Driveline": {"gear": launch.gear}},
            out=out,
            kernel=kernel,
        )
    data = result.data
    return LaunchRun(launch, data, launch_metrics(data, stall_speed), stall_speed)


def launch_metrics(data: np.ndarray, stall_speed: float) -> LaunchMetrics:
    """The metrics of a recorded launch (columns as `run_launch` gives them)."""
    t, slip = data["time"], data["slip_speed"]
    slipping = np.flatnonzero(np.abs(slip) > LOCKED_SLIP)
    if len(slipping) == 0:
        lockup = float(t[0])
    elif slipping[-1] + 1 < len(t):
        lockup = float(t[slipping[-1] + 1])
    else:
        lockup = None
    power = np.abs(data["clutch_torque"] * slip)
    recorded = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))
    below = np.flatnonzero(data["engine_speed"] < stall_speed)
    speed_3s = float(np.interp(SPEED_AT, t, data["vehicle_speed"])) if t[-1] >= SPEED_AT - 1e-9 else None
    return LaunchMetrics(
        lockup_time=lockup,
        slip_energy=float(data["clutch_heat"][-1]),
        slip_energy_recorded=recorded,
        vehicle_speed_at_3s=speed_3s,
        engine_stalled=bool(len(below)),
        stall_time=float(t[below[0]]) if len(below) else None,
        min_engine_speed=float(np.min(data["engine_speed"])),
    )


def launch_table(run: LaunchRun) -> str:
    """The metrics as people read them (rpm, km/h, mm) for the terminal."""
    m = run.metrics
    lock = "never" if m.lockup_time is None else f"{m.lockup_time:.3f} s"
    speed = "-" if m.vehicle_speed_at_3s is None else f"{m.vehicle_speed_at_3s * 3.6:.1f} km/h"
    stall_rpm = run.stall_speed * RPM_PER_RAD_S
    stall = f"STALLED at {m.stall_time:.3f} s (below {stall_rpm:.0f} rpm)" if m.engine_stalled else "no"
    return "\n".join([
        f"{run.launch.name}: {run.launch.description}",
        f"  lock-up time        {lock}",
        f"  slip energy         {m.slip_energy:.0f} J "
        f"(recorded torque x slip {m.slip_energy_recorded:.0f} J)",
        f"  vehicle speed 3 s   {speed}",
        f"  lowest engine speed {m.min_engine_speed * RPM_PER_RAD_S:.0f} rpm",
        f"  engine stall        {stall}",
    ])


def write_launch(run: LaunchRun, out_dir: Path) -> None:
    """results.csv (SI) and results.json (its columns' units), metrics.json (SI, keys named with their
    units), figure.png (rpm, km/h, mm)."""
    from .figures import launch_figure

    out_dir.mkdir(parents=True, exist_ok=True)
    write_series(out_dir / "results.csv", run.data, RESULT_TABLE)
    metrics = {"launch": run.launch.name, **run.metrics.to_json_dict(run.stall_speed)}
    atomic_write_text(out_dir / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    launch_figure(run, out_dir / "figure.png")
