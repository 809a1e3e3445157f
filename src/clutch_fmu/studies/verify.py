"""Requirement checks for CI: `clutch-fmu verify [REQUIREMENTS.toml] [--controller NAME] [--junit FILE]`.

A requirements file (`models/requirements/*.toml`, see paper-spec.toml) names the scenarios to run,
the controller and the requirements: each a metric of `metrics.py` with an upper bound, its unit and
a source. Positions are in mm there, as people read them; `load_requirements` checks the file and
holds everything in SI. `verify` runs every scenario through the FMUs and the cosim master
(`experiment.run_scenario`) and checks each requirement on every step segment of every scenario it
applies to: one `Outcome` per (requirement, scenario, segment); a requirement passes when the
measured value is strictly below the bound (a step that never settles fails a settling bound).
`run_verify` prints the checks as a table and exits 0 if all pass, 1 if any is missed, 2 if it cannot
verify (bad file, failed run); `--junit FILE` writes a test case per check (`cosim/junit.py`).

`--replace NAME=FMU [--map INNER=OUTER ...]` swaps a unit of `models/systems/clutch_loop.ssd`
(Plant or Controller) for someone's FMU, as `python -m cosim run` does. `run_scenario` has no such
hook, so that run is made here with `cosim.master.system.System` the way `run_scenario` makes it (nominal
plant, battery voltage measured): the start values `run_scenario` gives the swapped unit are set
where its FMU has the variable (after `--map`), and reported as skipped where it has not.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim import exits
from cosim.cli import add_swap_arguments, replacements

from ..build import FMUS_HELP
from ..datafile import check_number, models_dir, read_toml, resolve_named
from ..errors import ClutchFmuError, ParameterError
from ..plant.dynamics import ActuatorModel
from ..plant.parameters import load_actuator
from .closed_loop import CONTROLLERS, holding_current
from .metrics import SETTLING_TOLERANCE, SegmentMetrics, SineMetrics, scenario_metrics
from .scenarios import Scenario, load_scenario, scenario_names

DEFAULT_REQUIREMENTS = "paper-spec"
_TOP_KEYS = {"description", "controller", "scenarios", "requirements"}
_REQUIREMENT_KEYS = {"metric", "bound", "unit", "source", "scenarios"}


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
        Metric("overshoot", "mm", 1e3, "steps"),
        Metric("steady_state_error", "mm", 1e3, "steps"),
        Metric("dither", "1/s", 1.0, "steps", digits=1),
        Metric("peak_error", "mm", 1e3, "sine"),
        Metric("rms_error", "mm", 1e3, "sine"),
    )
}


@dataclass(frozen=True)
class Requirement:
    """`metric` < `bound` [SI] on each of `scenarios`; `unit` is the file's (for display)."""

    name: str
    metric: str
    bound: float
    unit: str
    source: str
    scenarios: tuple[str, ...]

    def shown(self, value: float | None) -> str:
        """A value [SI] of this requirement's metric as people read it: `0.108 s`, `0.004 mm`."""
        metric = METRICS[self.metric]
        if value is None:
            return "never"
        if not math.isfinite(value):
            return "n/a"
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


@dataclass(frozen=True)
class Outcome:
    """One check: `requirement` on `scenario`'s step `step` (1-based; None for a sine), which starts at
    `start` [s] towards `target` [m]; `measured` [SI] (None: never settles) against the bound."""

    requirement: Requirement
    scenario: str
    step: int | None
    start: float | None
    target: float | None
    measured: float | None
    passed: bool
    controller: str
    seconds: float = 0.0  # this check's share of its scenario's wall time

    @property
    def bound(self) -> float:
        return self.requirement.bound

    @property
    def case_name(self) -> str:
        """`step-1-11 step 2 (0.450 s, to 1 mm)`, or the scenario's name for a sine."""
        if self.step is None:
            return self.scenario
        return f"{self.scenario} step {self.step} ({self.start:.3f} s, to {self.target * 1e3:g} mm)"

    def failure(self) -> str | None:
        """None if passed, else the measured value against the bound, the source and where."""
        if self.passed:
            return None
        r = self.requirement
        where = f"scenario {self.scenario}" + (f", step {self.step} at {self.start:.3f} s to "
                                               f"{self.target * 1e3:g} mm" if self.step is not None else "")
        value = (f"never (not within {SETTLING_TOLERANCE * 1e3:g} mm at the step's end)"
                 if self.measured is None else r.shown(self.measured))
        return (f"{r.metric} = {value}, required < {r.shown(r.bound)}\n"
                f"requirement {r.name}: {r.source}\n{where}, controller {self.controller}")


# -- the requirements file -----------------------------------------------------------------------------
def requirements_dir() -> Path:
    """The folder of the shipped requirements files: `models_dir() / "requirements"`."""
    return models_dir() / "requirements"


def load_requirements(name_or_path: str | Path | None = None) -> Requirements:
    """Load and check a requirements file, by path or by name in `requirements_dir()` (default
    paper-spec); one-line ParameterErrors name the file and the key."""
    path = resolve_named(DEFAULT_REQUIREMENTS if name_or_path is None else name_or_path, requirements_dir(),
                         "requirements file")
    data = read_toml(path, "requirements")
    _reject_unknown(data, _TOP_KEYS, f"{path}")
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
    table = data.get("requirements")
    if not isinstance(table, dict) or not table:
        raise ParameterError(f"{path}: needs [requirements.NAME] tables (metric, bound, unit, source)")
    requirements = tuple(_requirement(path, name, item, kinds) for name, item in table.items())
    return Requirements(path, path.stem, description, controller, scenarios, requirements)


def _requirement(path: Path, name: str, item: Any, kinds: dict[str, str]) -> Requirement:
    where = f"{path}: [requirements.{name}]"
    if not isinstance(item, dict):
        raise ParameterError(f"{where} must be a table (metric, bound, unit, source)")
    _reject_unknown(item, _REQUIREMENT_KEYS, where)
    metric_name = _string(item, "metric", where)
    metric = METRICS.get(metric_name)
    if metric is None:
        raise ParameterError(f"{where} metric: unknown metric '{metric_name}'; choose one of "
                             f"{', '.join(METRICS)}")
    if "bound" not in item:
        raise ParameterError(f"{where}: missing key 'bound'")
    unit = _string(item, "unit", where)
    if unit != metric.unit:
        raise ParameterError(f"{where} unit: must be '{metric.unit}' for {metric.name}, got '{unit}'")
    bound = check_number(item["bound"], "positive", f"{where} bound", unit) / metric.scale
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
    return Requirement(name, metric.name, bound, unit, source, chosen)


def _reject_unknown(table: dict[str, Any], known: set[str], where: str) -> None:
    unknown = sorted(set(table) - known)
    if unknown:
        raise ParameterError(f"{where}: unknown key(s) {', '.join(unknown)}; valid: "
                             f"{', '.join(sorted(known))}")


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


# -- running and checking --------------------------------------------------------------------------------
Replacement = str | Path | tuple[str | Path, Mapping[str, str]]


def verify(requirements_path: str | Path | None = None, controller: str | None = None,
           fmu_dir: Path | None = None, replace: Mapping[str, Replacement] | None = None, *,
           notes: list[str] | None = None) -> list[Outcome]:
    """Run the file's scenarios with `controller` (default the file's) and check every requirement on
    every step segment: the outcomes in the order requirement, scenario, segment.

    `fmu_dir`: the built FMUs (default fmus/, built when stale). `replace`: {unit: FMU} or
    {unit: (FMU, {inner: outer}[, dropped input connectors])} swaps units of the clutch loop (as
    `cosim.master.system.System.load`); start values the swapped FMU lacks
    are skipped and described in `notes` (if given).
    """
    spec = load_requirements(requirements_path)
    controller = spec.controller if controller is None else controller
    if controller not in CONTROLLERS:
        raise ParameterError(f"--controller: unknown controller '{controller}'; choose one of "
                             f"{', '.join(CONTROLLERS)}")
    notes = [] if notes is None else notes
    measured: dict[str, tuple[list[SegmentMetrics] | SineMetrics, float]] = {}
    for name in spec.scenarios:
        start = time.perf_counter()
        metrics = _run(name, controller, fmu_dir, dict(replace or {}), notes)
        measured[name] = (metrics, time.perf_counter() - start)
    checks = {}  # outcomes per scenario, to share its wall time among them
    for name, (metrics, _) in measured.items():
        per_requirement = 1 if isinstance(metrics, SineMetrics) else len(metrics)
        checks[name] = per_requirement * sum(name in r.scenarios for r in spec.requirements)
    outcomes = []
    for requirement in spec.requirements:
        for name in requirement.scenarios:
            metrics, seconds = measured[name]
            share = seconds / checks[name]
            if isinstance(metrics, SineMetrics):
                value = getattr(metrics, requirement.metric)
                outcomes.append(Outcome(requirement, name, None, None, None, value,
                                        _passes(value, requirement.bound), controller, share))
                continue
            for step, segment in enumerate(metrics, start=1):
                value = getattr(segment, requirement.metric)
                outcomes.append(Outcome(requirement, name, step, segment.start, segment.target, value,
                                        _passes(value, requirement.bound), controller, share))
    return outcomes


def _passes(value: float | None, bound: float) -> bool:
    return value is not None and math.isfinite(value) and value < bound


def _run(name: str, controller: str, fmu_dir: Path | None, replace: dict[str, Replacement],
         notes: list[str]) -> list[SegmentMetrics] | SineMetrics:
    if not replace:
        from .experiment import run_scenario

        return run_scenario(name, controller, fmu_dir=fmu_dir).metrics
    return _run_replaced(load_scenario(name), controller, fmu_dir, replace, notes)


def _run_replaced(scenario: Scenario, controller: str, fmu_dir: Path | None, replace: dict[str, Replacement],
                  notes: list[str]) -> list[SegmentMetrics] | SineMetrics:
    """`experiment.run_scenario` (nominal plant, battery measured) with units of the loop swapped."""
    from cosim.master.system import System

    from ..build import ensure_built
    from .experiment import VARIANT_CODES, loop_replacements

    ours = {unit: path.stem for unit, path in loop_replacements(controller, Path()).items()}
    fmu_dir = ensure_built(fmu_dir, [fmu for unit, fmu in ours.items() if unit not in replace])
    plant = load_actuator()
    x0 = scenario.initial_position
    wanted: dict[str, dict[str, object]] = {
        "Plant": {"position_start": x0, "current_start": holding_current(ActuatorModel(plant), x0)},
        "Controller": {} if controller == "pid" else {"variant": VARIANT_CODES[controller]},
    }
    wanted["Controller"]["battery_voltage"] = plant.battery_voltage
    units: dict[str, Replacement] = {unit: fmu_dir / f"{fmu}.fmu" for unit, fmu in ours.items()}
    units.update(replace)
    with System.load(models_dir() / "systems" / "clutch_loop.ssd", replace=units) as system:
        start_values = {}
        for unit, values in wanted.items():
            if unit not in replace:
                start_values[unit] = values
                continue
            plan = system.plan.units[unit]
            start_values[unit] = {}
            for variable, value in values.items():
                inner = plan.variable_of.get(variable, variable)
                if inner in plan.model.variables:
                    start_values[unit][inner] = value
                    continue
                note = (f"--replace {unit}: {plan.model.path.name} has no variable '{inner}'; its start "
                        f"value ({variable} = {value!r}) is not set")
                if note not in notes:
                    notes.append(note)
        result = system.run(
            scenario.stop_time,
            inputs={"position_ref": scenario.reference},
            record=["Controller.position_ref", "Plant.position", "Controller.u"],
            start_values=start_values,
        )
    data = result.data
    return scenario_metrics(scenario, data["time"], data["Controller.position_ref"],
                            data["Plant.position"], data["Controller.u"])


# -- reporting -----------------------------------------------------------------------------------------------
def outcomes_table(outcomes: Sequence[Outcome], title: str = "") -> str:
    """The checks as a table (positions in mm, times in s): measured against bound, PASS or FAIL, and a
    summary line naming the requirements missed."""
    header = ("requirement", "scenario", "step", "at [s]", "target [mm]", "measured", "bound", "result")
    rows = [header]
    for o in outcomes:
        r = o.requirement
        rows.append((r.name, o.scenario, "-" if o.step is None else str(o.step),
                     "-" if o.start is None else f"{o.start:.3f}",
                     "-" if o.target is None else f"{o.target * 1e3:.2f}",
                     r.shown(o.measured), f"< {r.shown(r.bound)}", "PASS" if o.passed else "FAIL"))
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    left = {0, 1}
    lines = [title] if title else []
    for row in rows:
        cells = [c.ljust(w) if i in left else c.rjust(w)
                 for i, (c, w) in enumerate(zip(row, widths, strict=True))]
        lines.append("  " + "  ".join(cells).rstrip())
    lines.append(summary(outcomes))
    return "\n".join(lines)


def summary(outcomes: Sequence[Outcome]) -> str:
    """`33 checks: 30 passed, 3 FAILED (settling 3)` or `33 checks: all passed`."""
    missed: dict[str, int] = {}
    for o in outcomes:
        if not o.passed:
            missed[o.requirement.name] = missed.get(o.requirement.name, 0) + 1
    if not missed:
        return f"{len(outcomes)} checks: all passed"
    failed = sum(missed.values())
    return (f"{len(outcomes)} checks: {len(outcomes) - failed} passed, {failed} FAILED ("
            + ", ".join(f"{name} {count}" for name, count in missed.items()) + ")")


def junit_cases(suite: str, outcomes: Sequence[Outcome]) -> list:
    """One JUnit case per outcome: classname `SUITE.REQUIREMENT`, name `Outcome.case_name`."""
    from cosim.junit import Case

    return [Case(o.case_name, f"{suite}.{o.requirement.name}", o.seconds, o.failure()) for o in outcomes]


# -- command line ------------------------------------------------------------------------------------------
def add_verify_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The arguments of `clutch-fmu verify` on `parser` (a subparser); `run_verify` reads them."""
    parser.add_argument("requirements", nargs="?", default=None, metavar="REQUIREMENTS.toml",
                        help="requirements file, or a name in models/requirements/ "
                             f"(default {DEFAULT_REQUIREMENTS})")
    parser.add_argument("--controller", default=None,
                        help="default, paper, full, filtered (triple-step variants) or pid "
                             "(default: the file's controller)")
    add_swap_arguments(parser, "swap a unit of the clutch loop (Plant, Controller) for this FMU")
    parser.add_argument("--junit", default=None, metavar="FILE",
                        help="write a JUnit XML report: a test case per requirement, scenario and step")
    parser.add_argument("--fmus", default=None, metavar="DIR", help=FMUS_HELP)
    return parser


def run_verify(args: argparse.Namespace) -> int:
    """`clutch-fmu verify`: print the checks; 0 if all pass, 1 if any is missed or a run failed, 2 if it
    cannot run (the statuses of `cosim.exits`; notes and errors on stderr)."""
    try:
        spec = load_requirements(args.requirements)
        controller = args.controller or spec.controller
        replace = replacements(args.swaps or [])
        notes: list[str] = []
        outcomes = verify(spec.path, controller, Path(args.fmus) if args.fmus else None, replace, notes=notes)
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
        swapped = "".join(f", {unit} swapped for {fmu}" for unit, (fmu, *_) in replace.items())
        print(outcomes_table(outcomes, f"verify {spec.name} ({spec.path}): controller {controller}{swapped}"))
        if args.junit:
            from cosim.junit import write_junit

            path = write_junit(args.junit, f"{spec.name} ({controller})", junit_cases(spec.name, outcomes))
            print(f"wrote {path}")
    except (ClutchFmuError, RuntimeError, OSError) as exc:
        return exits.fail("clutch-fmu", exc)
    return exits.OK if all(o.passed for o in outcomes) else exits.FAILED
