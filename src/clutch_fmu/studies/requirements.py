"""Requirements files (`models/requirements/*.toml`, see paper-spec.toml) and the paper's specification.

A requirements file names the scenarios to run, the controller and the requirements: each a metric of
`metrics.py` with an upper bound, its unit and a source. Positions are in mm there, as people read
them; `load_requirements` checks the file and holds everything in SI. `verify.py` runs and checks
them (`clutch-fmu verify`).

A file with an `[envelope]` table (`envelope_spec.py`; models/requirements/robustness.toml) is checked
over the envelope's cases (`envelope.py`). Its requirements may also give a settling bound relative to
the case's fastest saturated settling time (`unit = "T_min"`, `fastest.py`), `fraction` (the share of
the cases that must meet it, default 1), `cases` ("all", "corners" or "samples": which of them count)
and `aim = true` (reported, never failing the run).

`paper_spec()`: the specification a step must meet in the report and the sweep (settling within the
bound, steady-state error below the bound), read from the settling_time and steady_state_error
requirements of paper-spec.toml: the one home of those bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..datafile import check_number, read_toml, reject_unknown, resolve_named
from ..errors import ParameterError
from ..plant.parameters import models_dir
from .closed_loop import CONTROLLERS
from .metrics import SegmentMetrics
from .scenarios import load_scenario, scenario_names

if TYPE_CHECKING:
    from .envelope_spec import Envelope

DEFAULT_REQUIREMENTS = "paper-spec"
_TOP_KEYS = {"description", "controller", "scenarios", "requirements", "envelope"}
_REQUIREMENT_KEYS = {"metric", "bound", "unit", "source", "scenarios"}
_ENVELOPE_KEYS = {"fraction", "cases", "aim"}  # requirement keys of a file with an [envelope]
RELATIVE_UNIT = "T_min"  # a settling bound as a factor on the case's fastest settling time (fastest.py)
CASE_GROUPS = ("all", "corners", "samples")
SETTLING_METRICS = ("settling_time", "settling_time_interpolated")  # the ones a T_min bound applies to


@dataclass(frozen=True)
class Metric:
    """A metric of `metrics.py`: the unit of requirement files, how many of it make one SI unit
    (`scale`, 1e3 for mm), and the kind of scenario it is measured on."""

    name: str
    unit: str
    scale: float
    kind: str  # "steps": per segment (SegmentMetrics), "sine": per scenario (SineMetrics)
    digits: int = 3


METRICS = {
    m.name: m
    for m in (
        Metric("settling_time", "s", 1.0, "steps"),
        Metric("settling_time_interpolated", "s", 1.0, "steps", digits=4),
        Metric("overshoot", "mm", 1e3, "steps"),
        Metric("steady_state_error", "mm", 1e3, "steps"),
        Metric("dither", "1/s", 1.0, "steps", digits=1),
        Metric("peak_error", "mm", 1e3, "sine"),
        Metric("rms_error", "mm", 1e3, "sine"),
    )
}


@dataclass(frozen=True)
class Requirement:
    """`metric` < `bound` [SI] on each of `scenarios`; `unit` is the file's (for display).

    In an envelope file: `relative` (unit T_min): the bound is a factor on each step's T_min;
    `fraction` of the `cases` group must meet it; an `aim` is reported and never fails."""

    name: str
    metric: str
    bound: float
    unit: str
    source: str
    scenarios: tuple[str, ...]
    relative: bool = False
    fraction: float = 1.0
    cases: str = "all"
    aim: bool = False

    def shown(self, value: float | None) -> str:
        """A value [SI] of this requirement's metric as people read it: `0.108 s`, `0.004 mm`
        (relative: `1.57 T_min`)."""
        metric = METRICS[self.metric]
        if value is None:
            return "never"
        if not math.isfinite(value):
            return "n/a"
        if self.relative:
            return f"{value:.2f} {RELATIVE_UNIT}"
        return f"{value * metric.scale:.{metric.digits}f} {self.unit}"


@dataclass(frozen=True)
class Requirements:
    """A checked requirements file: scenarios run in this order with `controller`, all SI."""

    path: Path
    name: str  # the file's stem
    description: str
    controller: str
    scenarios: tuple[str, ...]
    requirements: tuple[Requirement, ...]
    envelope: Envelope | None = None


def requirements_dir() -> Path:
    """The folder of the shipped requirements files: `models_dir() / "requirements"`."""
    return models_dir() / "requirements"


def load_requirements(name_or_path: str | Path | None = None) -> Requirements:
    """Load and check a requirements file, by path or by name in `requirements_dir()` (default
    paper-spec); one-line ParameterErrors name the file and the key."""
    path = resolve_named(DEFAULT_REQUIREMENTS if name_or_path is None else name_or_path, requirements_dir(),
                         "requirements file")
    data = read_toml(path, "requirements")
    reject_unknown(data, _TOP_KEYS, f"{path}")
    description = _string(data, "description", f"{path}")
    controller = data.get("controller", "default")
    if controller not in CONTROLLERS:
        raise ParameterError(f"{path}: controller: unknown controller {controller!r}; choose one of "
                             f"{', '.join(CONTROLLERS)}")
    scenarios = _names(data, "scenarios", f"{path}", scenario_names(), "scenario")
    if scenarios is None:
        raise ParameterError(f"{path}: missing key 'scenarios'")
    kinds = {}
    for name in scenarios:
        scenario = load_scenario(name)
        if scenario.kind == "steps" and not scenario.segments():
            raise ParameterError(f"{path}: scenarios: {name} has no step to check")
        kinds[name] = scenario.kind
    envelope = None
    if "envelope" in data:
        from .envelope_spec import load_envelope

        envelope = load_envelope(path, data["envelope"])
        sines = [name for name in scenarios if kinds[name] != "steps"]
        if sines:
            raise ParameterError(f"{path}: scenarios: an envelope is checked on step scenarios, not on "
                                 f"{', '.join(sines)}")
    table = data.get("requirements")
    if not isinstance(table, dict) or not table:
        raise ParameterError(f"{path}: needs [requirements.NAME] tables (metric, bound, unit, source)")
    requirements = tuple(_requirement(path, name, item, kinds, envelope is not None)
                         for name, item in table.items())
    return Requirements(path, path.stem, description, controller, scenarios, requirements, envelope)


def _requirement(path: Path, name: str, item: Any, kinds: dict[str, str],
                 envelope: bool = False) -> Requirement:
    where = f"{path}: [requirements.{name}]"
    if not isinstance(item, dict):
        raise ParameterError(f"{where} must be a table (metric, bound, unit, source)")
    extra = sorted(set(item) & _ENVELOPE_KEYS)
    if extra and not envelope:
        raise ParameterError(f"{where} {extra[0]}: only in a file with an [envelope] table")
    reject_unknown(item, _REQUIREMENT_KEYS | (_ENVELOPE_KEYS if envelope else set()), where)
    metric_name = _string(item, "metric", where)
    metric = METRICS.get(metric_name)
    if metric is None:
        raise ParameterError(f"{where} metric: unknown metric '{metric_name}'; choose one of "
                             f"{', '.join(METRICS)}")
    if "bound" not in item:
        raise ParameterError(f"{where}: missing key 'bound'")
    unit = _string(item, "unit", where)
    relative = envelope and metric.name in SETTLING_METRICS and unit == RELATIVE_UNIT
    if unit != metric.unit and not relative:
        also = f" (or '{RELATIVE_UNIT}')" if envelope and metric.name in SETTLING_METRICS else ""
        raise ParameterError(f"{where} unit: must be '{metric.unit}'{also} for {metric.name}, got '{unit}'")
    bound = check_number(item["bound"], "positive", f"{where} bound", unit)
    bound /= 1.0 if relative else metric.scale
    fraction = item.get("fraction", 1.0)
    if isinstance(fraction, bool) or not isinstance(fraction, int | float) or not 0.0 < fraction <= 1.0:
        raise ParameterError(f"{where} fraction: must be a number in (0, 1], got {fraction!r}")
    cases = item.get("cases", "all")
    if cases not in CASE_GROUPS:
        raise ParameterError(f"{where} cases: must be one of {', '.join(CASE_GROUPS)}, got {cases!r}")
    aim = item.get("aim", False)
    if not isinstance(aim, bool):
        raise ParameterError(f"{where} aim: must be true or false, got {aim!r}")
    source = _string(item, "source", where)
    chosen = _names(item, "scenarios", where, list(kinds), "scenario of the file's 'scenarios'")
    if chosen is None:
        chosen = tuple(s for s in kinds if kinds[s] == metric.kind)
        if not chosen:
            raise ParameterError(f"{where} metric: {metric.name} is measured on {metric.kind} scenarios; "
                                 "the file's 'scenarios' has none")
    wrong = [s for s in chosen if kinds[s] != metric.kind]
    if wrong:
        raise ParameterError(f"{where} scenarios: {metric.name} is measured on {metric.kind} scenarios, "
                             f"not on {', '.join(wrong)}")
    return Requirement(name, metric.name, bound, unit, source, chosen, relative, float(fraction), cases, aim)


def _key(where: str, key: str) -> str:
    """`FILE: key` at the top of the file, `FILE: [requirements.NAME] key` in a table (as datafile.py)."""
    return f"{where} {key}" if where.endswith("]") else f"{where}: {key}"


def _string(table: dict[str, Any], key: str, where: str) -> str:
    if key not in table:
        raise ParameterError(f"{where}: missing key '{key}'")
    value = table[key]
    if not isinstance(value, str) or not value.strip():
        raise ParameterError(f"{_key(where, key)}: must be a non-empty string, got {value!r}")
    return value


def _names(table: dict[str, Any], key: str, where: str, valid: list[str],
           what: str) -> tuple[str, ...] | None:
    """The optional list of names `table[key]`, each in `valid`, none twice; None if absent."""
    if key not in table:
        return None
    value = table[key]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ParameterError(f"{_key(where, key)}: must be a non-empty list of names, got {value!r}")
    unknown = [v for v in value if v not in valid]
    if unknown:
        raise ParameterError(f"{_key(where, key)}: unknown {what} {', '.join(map(repr, unknown))}; valid: "
                             f"{', '.join(valid)}")
    twice = sorted({v for v in value if value.count(v) > 1})
    if twice:
        raise ParameterError(f"{_key(where, key)}: listed twice: {', '.join(twice)}")
    return tuple(value)


# -- the paper's specification on a step -------------------------------------------------------------
@dataclass(frozen=True)
class StepSpec:
    """A step meets the specification when it settles in less than `settling_time` [s] and its
    steady-state error is below `steady_state_error` [m] (both strict, as in `verify`)."""

    settling_time: float
    steady_state_error: float

    def met_by(self, m: SegmentMetrics) -> bool:
        """Does the step `m` meet it? (A step that never settles does not.)"""
        settled = m.settling_time is not None and m.settling_time < self.settling_time
        return settled and m.steady_state_error < self.steady_state_error

    @property
    def settling_text(self) -> str:
        """The settling bound as people read it: `0.15 s`."""
        return f"{self.settling_time:g} s"

    @property
    def steady_text(self) -> str:
        """The steady-error bound as people read it: `0.1 mm`."""
        return f"{self.steady_state_error * 1e3:g} mm"


_SPEC_CACHE: dict[tuple[str, int], StepSpec] = {}


def paper_spec() -> StepSpec:
    """The specification of `models/requirements/paper-spec.toml`: its settling_time and
    steady_state_error bounds (the strictest of each, if the file has several); read once per
    version of the file."""
    path = requirements_dir() / f"{DEFAULT_REQUIREMENTS}.toml"
    try:
        key = (str(path), path.stat().st_mtime_ns)
    except OSError:
        key = (str(path), -1)  # load_requirements names the missing file
    spec = _SPEC_CACHE.get(key)
    if spec is None:
        requirements = load_requirements(path)
        bounds = {}
        for metric in ("settling_time", "steady_state_error"):
            found = [r.bound for r in requirements.requirements if r.metric == metric]
            if not found:
                raise ParameterError(f"{path}: needs a requirement on {metric} (the specification of a step)")
            bounds[metric] = min(found)
        spec = _SPEC_CACHE[key] = StepSpec(**bounds)
    return spec
