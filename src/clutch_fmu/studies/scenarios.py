"""Test scenarios of the paper (docs/specification.md#scenarios): the loader of `models/scenarios/*.toml`.

The files give positions in millimetres (as the paper plots them) and times in seconds; a `Scenario`
holds everything in SI (metres, seconds). The plant starts at rest on the reference's value at t = 0.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.master.signals import Signal

from ..datafile import models_dir, named_files, read_toml, reject_unknown, resolve_named
from ..errors import ParameterError

TIME_TOLERANCE = 1e-12  # s: a jump at time T applies to every t >= T - TIME_TOLERANCE
KINDS = ("steps", "sine")
_M_PER_MM = 1e-3
_COMMON_KEYS = {"name", "description", "stop_time", "reference", "initial_position"}
_REFERENCE_KEYS = {
    "steps": {"kind", "unit", "times", "values"},
    "sine": {"kind", "unit", "offset", "amplitude", "angular_frequency", "start"},
}


@dataclass(frozen=True)
class Segment:
    """One set-point jump: from `start` to `end` [s], to `target` from `previous` [m]."""

    start: float
    end: float
    target: float
    previous: float


@dataclass(frozen=True)
class Scenario:
    """A reference trajectory in SI.

    kind "steps": piecewise constant, `values[i]` [m] for t >= `times[i]` [s] (times[0] = 0).
    kind "sine": `offset` [m] before `start` [s], then offset + amplitude·sin(angular_frequency·(t − start))
    with `amplitude` [m] and `angular_frequency` [rad/s]; errors are evaluated from `metrics_from` [s].
    """

    name: str
    description: str
    stop_time: float
    kind: str
    times: tuple[float, ...] = ()
    values: tuple[float, ...] = ()
    offset: float = 0.0
    amplitude: float = 0.0
    angular_frequency: float = 0.0
    start: float = 0.0
    metrics_from: float = 0.0
    start_position: float | None = None  # m; None: the reference at t = 0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(f"scenario {self.name}: kind must be one of {', '.join(KINDS)}")

    def reference(self, t: float) -> float:
        """The reference position [m] at time t [s]."""
        if self.kind == "steps":
            i = bisect.bisect_right(self.times, t + TIME_TOLERANCE) - 1
            return self.values[max(i, 0)]
        if t < self.start - TIME_TOLERANCE:
            return self.offset
        return self.offset + self.amplitude * math.sin(self.angular_frequency * (t - self.start))

    def reference_array(self, t: np.ndarray) -> np.ndarray:
        """The reference positions [m] at the times t [s]."""
        t = np.asarray(t, dtype=float)
        if self.kind == "steps":
            i = np.searchsorted(np.asarray(self.times), t + TIME_TOLERANCE, side="right") - 1
            return np.asarray(self.values)[np.maximum(i, 0)]
        wave = self.offset + self.amplitude * np.sin(self.angular_frequency * (t - self.start))
        return np.where(t >= self.start - TIME_TOLERANCE, wave, self.offset)

    @property
    def input_signal(self) -> Callable[[float], float]:
        """The reference as a master's input signal: a step scenario as a held `cosim` Signal (the same
        values as `reference`, bit for bit, and sampled a block at a time by the C kernel), a sine as
        `reference` itself."""
        if self.kind == "steps":
            return Signal(list(self.times), list(self.values), "hold", self.name)
        return self.reference

    @property
    def initial_position(self) -> float:
        """Where the plant starts at rest [m]: the file's `initial_position`, else the reference at t = 0."""
        return self.reference(0.0) if self.start_position is None else self.start_position

    def segments(self) -> list[Segment]:
        """One segment per jump of a step scenario, up to the next jump or stop_time; none for a sine."""
        if self.kind != "steps":
            return []
        ends = (*self.times[2:], self.stop_time)
        return [Segment(start, end, self.values[i + 1], self.values[i])
                for i, (start, end) in enumerate(zip(self.times[1:], ends, strict=True))]


def scenarios_dir() -> Path:
    """The folder of the scenario files: `models_dir() / "scenarios"`."""
    return models_dir() / "scenarios"


def scenario_names() -> list[str]:
    """The names (file stems) of the shipped scenarios, sorted."""
    return named_files(scenarios_dir())


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario by name (a file in `scenarios_dir()`) or by path; SI on return."""
    path = resolve_named(name_or_path, scenarios_dir(), "scenario")
    return _parse(path, read_toml(path, "scenario"))


def _parse(path: Path, data: dict[str, Any]) -> Scenario:
    name = _string(path, data, "name")
    if name != path.stem:
        raise ParameterError(f"{path}: key 'name' must match the file name '{path.stem}', got '{name}'")
    description = _string(path, data, "description")
    stop_time = _number(path, data, "stop_time")
    if not stop_time > 0.0:
        raise ParameterError(f"{path}: key 'stop_time' must be > 0 s, got {stop_time}")
    ref = _require(path, data, "reference")
    if not isinstance(ref, dict):
        raise ParameterError(f"{path}: key 'reference' must be a table")
    kind = _string(path, ref, "kind", "reference.")
    if kind not in KINDS:
        raise ParameterError(f"{path}: key 'reference.kind' must be one of {', '.join(KINDS)}, got '{kind}'")
    unit = _string(path, ref, "unit", "reference.")
    if unit != "mm":
        raise ParameterError(f"{path}: key 'reference.unit' must be 'mm', got '{unit}'")
    reject_unknown(data, _COMMON_KEYS | ({"metrics_from"} if kind == "sine" else set()), str(path))
    reject_unknown(ref, _REFERENCE_KEYS[kind], str(path), "reference.")
    common = {"name": name, "description": description, "stop_time": stop_time, "kind": kind,
              "start_position": _number(path, data, "initial_position") * _M_PER_MM
              if "initial_position" in data else None}
    if kind == "steps":
        times, values = _steps(path, ref, stop_time)
        return Scenario(**common, times=times, values=values)
    omega = _number(path, ref, "angular_frequency", "reference.")
    if not omega > 0.0:
        raise ParameterError(f"{path}: key 'reference.angular_frequency' must be > 0 rad/s, got {omega}")
    start = _time_in_run(path, ref, "start", "reference.", stop_time)
    return Scenario(**common, offset=_number(path, ref, "offset", "reference.") * _M_PER_MM,
                    amplitude=_number(path, ref, "amplitude", "reference.") * _M_PER_MM,
                    angular_frequency=omega, start=start,
                    metrics_from=_time_in_run(path, data, "metrics_from", "", stop_time))


def _steps(path: Path, ref: dict[str, Any], stop_time: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    times = _numbers(path, ref, "times", "reference.")
    values = _numbers(path, ref, "values", "reference.")
    if times[0] != 0.0:
        raise ParameterError(f"{path}: key 'reference.times' must start at 0 s, got {times[0]}")
    if any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise ParameterError(f"{path}: key 'reference.times' must be strictly increasing, got {times}")
    if times[-1] >= stop_time:
        raise ParameterError(f"{path}: key 'reference.times' must be < stop_time = {stop_time} s, "
                             f"got {times[-1]}")
    if len(values) != len(times):
        raise ParameterError(f"{path}: key 'reference.values' needs one value per time: "
                             f"{len(values)} values, {len(times)} times")
    return tuple(times), tuple(v * _M_PER_MM for v in values)


def _require(path: Path, table: dict[str, Any], key: str, prefix: str = "") -> Any:
    if key not in table:
        raise ParameterError(f"{path}: missing key '{prefix}{key}'")
    return table[key]


def _string(path: Path, table: dict[str, Any], key: str, prefix: str = "") -> str:
    value = _require(path, table, key, prefix)
    if not isinstance(value, str) or not value:
        raise ParameterError(f"{path}: key '{prefix}{key}' must be a non-empty string, got {value!r}")
    return value


def _as_number(path: Path, value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{path}: key '{key}' must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(f"{path}: key '{key}' must be finite, got {value}")
    return float(value)


def _number(path: Path, table: dict[str, Any], key: str, prefix: str = "") -> float:
    return _as_number(path, _require(path, table, key, prefix), prefix + key)


def _numbers(path: Path, table: dict[str, Any], key: str, prefix: str = "") -> list[float]:
    value = _require(path, table, key, prefix)
    if not isinstance(value, list) or not value:
        raise ParameterError(f"{path}: key '{prefix}{key}' must be a non-empty list of numbers")
    return [_as_number(path, item, prefix + key) for item in value]


def _time_in_run(path: Path, table: dict[str, Any], key: str, prefix: str, stop_time: float) -> float:
    value = _number(path, table, key, prefix)
    if not 0.0 <= value < stop_time:
        raise ParameterError(f"{path}: key '{prefix}{key}' must be in [0, stop_time = {stop_time}) s, "
                             f"got {value}")
    return value
