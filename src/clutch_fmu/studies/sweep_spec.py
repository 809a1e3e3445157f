"""Sweep files (`models/sweeps/*.toml`): a grid or a Monte Carlo over plant parameters, with
controllers and scenarios; loaded, validated (one-line errors naming the file and key) and expanded
into runs.

    name = "robustness"                 # optional, default the file name
    description = "..."                 # optional
    kind = "grid"                       # "grid" (full factorial) or "monte-carlo"
    scenarios = ["step-0-10-11-0"]      # names of models/scenarios/*.toml
    controllers = ["default", "pid"]    # default, paper, full, filtered, pid
    battery = "measured"                # the controller measures vbat, or "unknown" (default estimates it)
    sensor_noise = false                # seeded sensor noise, seed per run from `seed` and the run index
    seed = 2014                         # integer >= 0; required for monte-carlo and for sensor noise
    samples = 50                        # monte-carlo only: plant samples

    [parameters.mass]                   # grid: the values, in the parameter's unit
    unit = "%"
    values = [-20, 0, 20]

    [parameters.friction]               # monte-carlo: a distribution in the parameter's unit
    unit = "%"
    distribution = "uniform"            # low, high; or "normal": mean, std
    low = -50
    high = 50

Parameters (file unit -> SI in the results): `mass` % (relative change of the moving mass and the
rotor inertia), `friction` % (every friction parameter), `inductance` % (armature inductance),
`battery_voltage` V (absolute), `spring_scale` 1 (a factor on the spring load, contact point
unchanged), `resistance` % (armature resistance), `inertia` % (rotor inertia alone), `lead` % (screw
lead), `torque_constant` % (Kt), `back_emf_constant` % (Kv). They are the `Mismatch` fields of
`mismatch.KNOBS`. A parameter not named stays nominal.

Runs: for each plant point (grid: every combination, the parameters in the order above, the last
varying fastest; monte-carlo: `samples` draws), each scenario, each controller, in the order of the
file; the run index counts them from 0. Monte Carlo draws each parameter from its own stream,
`numpy.random.default_rng(SeedSequence(seed, spawn_key=(k,)))` with k the parameter's position above,
so adding a parameter leaves the others' samples as they were.

Size: `check_size` counts the runs from the spec alone (the grid's axis lengths or `samples`, times
scenarios and controllers; nothing expanded) and refuses more than `MAX_RUNS` (`--max-runs N` raises
the limit) before a run is planned.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..datafile import models_dir, read_toml, reject_unknown, resolve_named
from ..errors import ParameterError
from .closed_loop import CONTROLLERS
from .mismatch import KNOBS, NEUTRAL, Mismatch, mismatch_fields
from .scenarios import _as_number, _require, _string, scenario_names

KINDS = ("grid", "monte-carlo")
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std")}
MAX_RUNS = 100_000
"""The default limit on a sweep's runs. 100 000 runs of the clutch loop are hours of computing (about
1.2 h at the measured 23 runs/s on 2 workers) and about 80 MB of planned jobs (760 B each, measured)
plus the result rows: the largest sweep one starts without a second thought. A typo
(`samples = 10000000`) is then one line at once, not gigabytes of planning; a deliberate bigger sweep
passes `--max-runs N`."""
_TOP_KEYS = {"name", "description", "kind", "scenarios", "controllers", "battery", "sensor_noise", "seed",
             "samples", "parameters"}


@dataclass(frozen=True)
class ParameterInfo:
    """A sweepable plant parameter: its unit in the file, the factor to SI, the SI unit, what it is."""

    unit: str
    to_si: float
    si_unit: str
    description: str
    display: str  # axis label for people


PARAMETERS: dict[str, ParameterInfo] = {
    "mass": ParameterInfo("%", 0.01, "1", "relative change of the moving mass and the rotor inertia",
                          "mass change [%]"),
    "friction": ParameterInfo("%", 0.01, "1", "relative change of every friction parameter",
                              "friction change [%]"),
    "battery_voltage": ParameterInfo("V", 1.0, "V", "battery voltage", "battery voltage [V]"),
    "spring_scale": ParameterInfo("1", 1.0, "1", "factor on the spring polynomial spring_c0..c3",
                                  "spring scale [-]"),
    "inductance": ParameterInfo("%", 0.01, "1", "relative change of the armature inductance",
                                "inductance change [%]"),
    # every plant parameter a parameter (issue 19 item 3); appended, so the others' Monte Carlo streams stay
    "resistance": ParameterInfo("%", 0.01, "1", "relative change of the armature resistance R",
                                "resistance change [%]"),
    "inertia": ParameterInfo("%", 0.01, "1", "relative change of the rotor inertia Jm alone",
                             "rotor inertia change [%]"),
    "lead": ParameterInfo("%", 0.01, "1", "relative change of the ball-screw lead h",
                          "screw lead change [%]"),
    "torque_constant": ParameterInfo("%", 0.01, "1", "relative change of the motor torque constant Kt",
                                     "Kt change [%]"),
    "back_emf_constant": ParameterInfo("%", 0.01, "1", "relative change of the motor back-EMF constant Kv",
                                       "Kv change [%]"),
}
if set(PARAMETERS) != set(mismatch_fields()):
    raise AssertionError("every Mismatch knob (mismatch.KNOBS) needs its sweep parameter, and only those")


@dataclass(frozen=True)
class Distribution:
    """A Monte Carlo distribution in SI: uniform on [a, b) or normal with mean a, std b."""

    kind: str
    a: float
    b: float

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.kind == "uniform":
            return rng.uniform(self.a, self.b, n)
        return rng.normal(self.a, self.b, n)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file; parameter values and distributions in SI."""

    path: Path
    name: str
    description: str
    kind: str
    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    battery_measured: bool
    sensor_noise: bool
    seed: int | None
    samples: int | None
    grid: dict[str, tuple[float, ...]]  # grid: parameter -> values [SI]
    distributions: dict[str, Distribution]  # monte-carlo: parameter -> distribution [SI]

    @property
    def swept(self) -> list[str]:
        """The parameters the file names, in the canonical order of PARAMETERS."""
        named = set(self.grid) | set(self.distributions)
        return [p for p in PARAMETERS if p in named]

    def points(self) -> list[dict[str, float]]:
        """The plant points: {parameter: SI value} for the swept parameters, in run order."""
        names = self.swept
        if self.kind == "grid":
            return [dict(zip(names, combo, strict=True))
                    for combo in itertools.product(*(self.grid[p] for p in names))]
        columns = {}
        for p in names:
            stream = np.random.SeedSequence(self.seed, spawn_key=(list(PARAMETERS).index(p),))
            columns[p] = self.distributions[p].sample(np.random.default_rng(stream), self.samples or 0)
        return [{p: float(columns[p][i]) for p in names} for i in range(self.samples or 0)]

    def run_count(self) -> int:
        """The number of runs, from the axis lengths or `samples` (nothing expanded; Python integers,
        so no product overflows)."""
        points = math.prod(len(v) for v in self.grid.values()) if self.kind == "grid" else self.samples or 0
        return points * len(self.scenarios) * len(self.controllers)

    def size_text(self) -> str:
        """How the run count is made up: "3 mass x 2 spring_scale values x 1 scenario x 2 controllers"
        or "40 samples x 1 scenario x 2 controllers"."""
        if self.kind == "grid":
            swept = self.swept
            points = (" x ".join(f"{len(self.grid[p])} {p}" for p in swept) + " values") if swept \
                else "1 nominal point"
        else:
            points = f"{self.samples} sample{'s' if self.samples != 1 else ''}"
        scenarios, controllers = len(self.scenarios), len(self.controllers)
        return (f"{points} x {scenarios} scenario{'s' if scenarios != 1 else ''} x {controllers} "
                f"controller{'s' if controllers != 1 else ''}")


def check_size(spec: SweepSpec, max_runs: int = MAX_RUNS) -> int:
    """The spec's run count; a ParameterError naming the file, the count and how it is made up if it is
    above `max_runs` (checked before anything is planned)."""
    count = spec.run_count()
    if count > max_runs:
        raise ParameterError(f"{spec.path}: {count} runs ({spec.size_text()}) exceed the limit of "
                             f"{max_runs} runs; raise it with --max-runs N")
    return count


def mismatch_of(point: dict[str, float], battery_measured: bool) -> Mismatch:
    """The plant mismatch of a point ({parameter: SI value}); parameters not in it stay nominal."""
    return Mismatch(**{k.field: point.get(k.field, NEUTRAL[k.kind]) for k in KNOBS},
                    battery_measured=battery_measured)


def nominal_point(battery_voltage: float) -> dict[str, float]:
    """Every PARAMETERS entry at its nominal value (no change, factor 1; the battery at `battery_voltage`
    [V]): what a sweep's table shows for a parameter it does not sweep."""
    kinds = {k.field: k.kind for k in KNOBS}
    return {name: battery_voltage if kinds[name] == "absolute" else NEUTRAL[kinds[name]]
            for name in PARAMETERS}


def sweeps_dir() -> Path:
    """The folder of the shipped sweep files: `models_dir() / "sweeps"`."""
    return models_dir() / "sweeps"


def load_spec(name_or_path: str | Path) -> SweepSpec:
    """Load and validate a sweep file (a path, or a name in `sweeps_dir()`); ParameterError if bad."""
    path = resolve_named(name_or_path, sweeps_dir(), "sweep")
    data = read_toml(path, "sweep")
    reject_unknown(data, _TOP_KEYS, str(path))
    name = _string(path, data, "name") if "name" in data else path.stem
    description = _string(path, data, "description") if "description" in data else ""
    kind = _string(path, data, "kind")
    if kind not in KINDS:
        raise ParameterError(f"{path}: key 'kind' must be one of {', '.join(KINDS)}, got '{kind}'")
    scenarios = _choices(path, data, "scenarios", scenario_names(), "scenario")
    controllers = _choices(path, data, "controllers", list(CONTROLLERS), "controller")
    battery = _string(path, data, "battery") if "battery" in data else "measured"
    if battery not in ("measured", "unknown"):
        raise ParameterError(f"{path}: key 'battery' must be 'measured' or 'unknown', got '{battery}'")
    sensor_noise = data.get("sensor_noise", False)
    if not isinstance(sensor_noise, bool):
        raise ParameterError(f"{path}: key 'sensor_noise' must be true or false, got {sensor_noise!r}")
    seed = _integer(path, data, "seed", 0) if "seed" in data else None
    if seed is None and (kind == "monte-carlo" or sensor_noise):
        why = "monte-carlo" if kind == "monte-carlo" else "sensor_noise"
        raise ParameterError(f"{path}: missing key 'seed' (an integer >= 0; {why} needs it)")
    samples = None
    if kind == "monte-carlo":
        if "samples" not in data:
            raise ParameterError(f"{path}: missing key 'samples' (the number of monte-carlo samples)")
        samples = _integer(path, data, "samples", 1)
    elif "samples" in data:
        raise ParameterError(f"{path}: key 'samples' is for kind = \"monte-carlo\", not a grid")
    tables = data.get("parameters", {})
    if not isinstance(tables, dict):
        raise ParameterError(f"{path}: key 'parameters' must be a table of [parameters.NAME] tables")
    if kind == "monte-carlo" and not tables:
        raise ParameterError(f"{path}: missing table [parameters.NAME]: a monte-carlo sweep samples at least "
                             "one parameter")
    grid: dict[str, tuple[float, ...]] = {}
    distributions: dict[str, Distribution] = {}
    for key, table in tables.items():
        where = f"parameters.{key}"
        if key not in PARAMETERS:
            raise ParameterError(f"{path}: unknown parameter '{where}'; choose from {', '.join(PARAMETERS)}")
        if not isinstance(table, dict):
            raise ParameterError(f"{path}: key '{where}' must be a table with unit and "
                                 + ("values" if kind == "grid" else "distribution"))
        info = PARAMETERS[key]
        unit = _string(path, table, "unit", where + ".")
        if unit != info.unit:
            raise ParameterError(f"{path}: key '{where}.unit' must be '{info.unit}', got '{unit}'")
        if kind == "grid":
            reject_unknown(table, {"unit", "values"}, str(path), where + ".")
            values = table.get("values")
            if not isinstance(values, list) or not values:
                raise ParameterError(f"{path}: key '{where}.values' must be a non-empty list of numbers "
                                     f"[{info.unit}]")
            numbers = [_as_number(path, v, f"{where}.values") * info.to_si for v in values]
            if len(set(numbers)) != len(numbers):
                raise ParameterError(f"{path}: key '{where}.values' repeats a value: {values}")
            grid[key] = tuple(numbers)
        else:
            distributions[key] = _distribution(path, table, where, info)
    return SweepSpec(path, name, description, kind, scenarios, controllers, battery == "measured",
                     sensor_noise, seed, samples, grid, distributions)


def _distribution(path: Path, table: dict[str, Any], where: str, info: ParameterInfo) -> Distribution:
    kind = _string(path, table, "distribution", where + ".")
    if kind not in DISTRIBUTIONS:
        raise ParameterError(f"{path}: key '{where}.distribution' must be one of {', '.join(DISTRIBUTIONS)}, "
                             f"got '{kind}'")
    first, second = DISTRIBUTIONS[kind]
    reject_unknown(table, {"unit", "distribution", first, second}, str(path), where + ".")
    a, b = (_as_number(path, _require(path, table, k, where + "."), f"{where}.{k}") for k in (first, second))
    if kind == "uniform" and not a < b:
        raise ParameterError(f"{path}: key '{where}.high' must be > low = {a:g} {info.unit}, got {b:g}")
    if kind == "normal" and not b > 0.0:
        raise ParameterError(f"{path}: key '{where}.std' must be > 0 {info.unit}, got {b:g}")
    return Distribution(kind, a * info.to_si, b * info.to_si)


def _integer(path: Path, table: dict[str, Any], key: str, minimum: int) -> int:
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ParameterError(f"{path}: key '{key}' must be an integer >= {minimum}, got {value!r}")
    return value


def _choices(path: Path, data: dict[str, Any], key: str, valid: list[str], what: str) -> tuple[str, ...]:
    items = _require(path, data, key)
    if not isinstance(items, list) or not items or not all(isinstance(i, str) for i in items):
        raise ParameterError(f"{path}: key '{key}' must be a non-empty list of {what} names")
    for item in items:
        if item not in valid:
            raise ParameterError(f"{path}: key '{key}': unknown {what} '{item}'; valid: {', '.join(valid)}")
    if len(set(items)) != len(items):
        raise ParameterError(f"{path}: key '{key}' names a {what} twice: {items}")
    return tuple(items)
