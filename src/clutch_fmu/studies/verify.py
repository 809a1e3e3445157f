"""Requirement checks for CI: `clutch-fmu verify [REQUIREMENTS.toml] [--controller NAME] [--junit FILE]`.

A requirements file (`models/requirements/*.toml`, see paper-spec.toml; read by
`requirements.load_requirements`, all SI) names the scenarios to run, the controller and the
requirements: each a metric of `metrics.py` with an upper bound, its unit and a source. `verify`
runs every scenario through the FMUs and the cosim master (`experiment.run_scenario`) and checks
each requirement on every step segment of every scenario it applies to: one `Outcome` per
(requirement, scenario, segment); a requirement passes when the measured value is strictly below
the bound (a step that never settles fails a settling bound). `run_verify` prints the checks as a
table and exits 0 if all pass, 1 if any is missed, 2 if it cannot verify (bad file, failed run);
`--junit FILE` writes a test case per check (`cosim/junit.py`).

A file with an `[envelope]` (models/requirements/robustness.toml) is checked over the envelope's
corners and Monte Carlo samples instead, as pass fractions (`envelope.py`, `_run_envelope`).

`--replace NAME=FMU [--map INNER=OUTER ...]` swaps a unit of `models/systems/clutch_loop.ssd`
(Plant or Controller) for someone's FMU, as `python -m cosim run` does, through `run_scenario`'s
`replace` (nominal plant, battery voltage measured): the start values `run_scenario` gives the
swapped unit are set where its FMU has the variable (after `--map`), and reported as skipped where it
has not.

Each scenario runs in a supervised child (`cosim.supervisor`, `--timeout` per run, default 300 s;
`--in-process` to run here): a run whose FMU fails, crashes, exits or hangs fails every check of
that scenario with the run's one-line error (in the table, in the JUnit file, on stderr), and the
other scenarios still run; the exit status is then 1.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from cosim import exits
from cosim.cli import (
    add_kernel_argument,
    add_supervision_arguments,
    add_swap_arguments,
    replacements,
    supervisor_of,
)
from cosim.errors import SimulationError

from ..build import FMUS_HELP
from ..errors import ClutchFmuError, ParameterError
from .closed_loop import CONTROLLERS
from .experiment import loop_fmus
from .metrics import SETTLING_TOLERANCE, SegmentMetrics, SineMetrics
from .requirements import (  # noqa: F401 - requirements_dir: verify's API as before
    DEFAULT_REQUIREMENTS,
    Requirement,
    load_requirements,
    requirements_dir,
)

if TYPE_CHECKING:
    from cosim.supervisor import Supervisor

    from .experiment import Replacement

EXIT_PASSED, EXIT_MISSED, EXIT_ERROR = 0, 1, 2
DEFAULT_TIMEOUT = 300.0  # s of wall time per scenario run: a CI gate must not wait forever on a hang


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
    error: str = ""  # the scenario's run failed: its one-line error (then measured is None)

    @property
    def bound(self) -> float:
        return self.requirement.bound

    @property
    def case_name(self) -> str:
        """`step-1-11 step 2 (0.450 s, to 1 mm)`, or the scenario's name for a sine or a failed run."""
        if self.error:
            return f"{self.scenario} (run failed)"
        if self.step is None:
            return self.scenario
        return f"{self.scenario} step {self.step} ({self.start:.3f} s, to {self.target * 1e3:g} mm)"

    def failure(self) -> str | None:
        """None if passed, else the measured value against the bound, the source and where."""
        if self.passed:
            return None
        r = self.requirement
        if self.error:
            return (f"the run failed: {self.error}\nrequirement {r.name}: {r.source}\n"
                    f"scenario {self.scenario}, controller {self.controller}")
        where = f"scenario {self.scenario}" + (f", step {self.step} at {self.start:.3f} s to "
                                               f"{self.target * 1e3:g} mm" if self.step is not None else "")
        value = (f"never (not within {SETTLING_TOLERANCE * 1e3:g} mm at the step's end)"
                 if self.measured is None else r.shown(self.measured))
        return (f"{r.metric} = {value}, required < {r.shown(r.bound)}\n"
                f"requirement {r.name}: {r.source}\n{where}, controller {self.controller}")


# -- running and checking --------------------------------------------------------------------------------
def verify(requirements_path: str | Path | None = None, controller: str | None = None,
           fmu_dir: Path | None = None, replace: Mapping[str, Replacement] | None = None, *,
           notes: list[str] | None = None, supervisor: Supervisor | None = None,
           all_c: bool = False, kernel: str | None = None) -> list[Outcome]:
    """Run the file's scenarios with `controller` (default the file's) and check every requirement on
    every step segment: the outcomes in the order requirement, scenario, segment.

    `fmu_dir`: the built FMUs (default fmus/, built when stale). `replace`: {unit: FMU} or
    {unit: (FMU, {inner: outer}[, dropped input connectors])} swaps units of the clutch loop
    (`experiment.run_scenario`'s `replace`); start values the swapped FMU lacks are skipped and
    described in `notes` (if given). `supervisor`: runs each scenario in its child (else here); a run
    that fails (`SimulationError`, a crash or hang in the child included) fails the scenario's checks.
    `all_c`: through the all-C loop, models/systems/clutch_loop_c.ssd. `kernel`: the master's stepping
    loop (`System.run`'s; None: its default).
    """
    spec = load_requirements(requirements_path)
    controller = spec.controller if controller is None else controller
    if controller not in CONTROLLERS:
        raise ParameterError(f"--controller: unknown controller '{controller}'; choose one of "
                             f"{', '.join(CONTROLLERS)}")
    notes = [] if notes is None else notes
    measured: dict[str, tuple[list[SegmentMetrics] | SineMetrics | str, float]] = {}
    for name in spec.scenarios:
        start = time.perf_counter()
        try:
            metrics = _run(name, controller, fmu_dir, dict(replace or {}), notes, supervisor, all_c, kernel)
        except SimulationError as exc:
            metrics = " ".join(str(exc).split())  # the run failed: its error stands for its metrics
        measured[name] = (metrics, time.perf_counter() - start)
    checks = {}  # outcomes per scenario, to share its wall time among them
    for name, (metrics, _) in measured.items():
        per_requirement = len(metrics) if isinstance(metrics, list) else 1
        checks[name] = max(1, per_requirement * sum(name in r.scenarios for r in spec.requirements))
    outcomes = []
    for requirement in spec.requirements:
        for name in requirement.scenarios:
            metrics, seconds = measured[name]
            share = seconds / checks[name]
            if isinstance(metrics, str):
                outcomes.append(Outcome(requirement, name, None, None, None, None, False, controller, share,
                                        error=metrics))
                continue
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
         notes: list[str], supervisor: Supervisor | None,
         all_c: bool = False, kernel: str | None = None) -> list[SegmentMetrics] | SineMetrics:
    from cosim.supervisor import call_in

    from .experiment import run_scenario_noted

    run, said = call_in(supervisor, run_scenario_noted, name, controller, fmu_dir=fmu_dir,
                        replace=replace or None, all_c=all_c, kernel=kernel)
    notes.extend(note for note in said if note not in notes)
    return run.metrics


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
                     "run failed" if o.error else r.shown(o.measured), f"< {r.shown(r.bound)}",
                     "PASS" if o.passed else "FAIL"))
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
                             f"(default {DEFAULT_REQUIREMENTS}; robustness: the robustness envelope)")
    parser.add_argument("--controller", default=None,
                        help="default, paper, full, filtered (triple-step variants) or pid "
                             "(default: the file's controller)")
    parser.add_argument("--all-c", action="store_true",
                        help="through the loop of C FMUs only, models/systems/clutch_loop_c.ssd")
    add_swap_arguments(parser, "swap a unit of the clutch loop (Plant, Controller) for this FMU")
    add_supervision_arguments(parser, default=DEFAULT_TIMEOUT)
    add_kernel_argument(parser)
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
        from ..build import ensure_built

        if spec.envelope is not None:
            return _run_envelope(args, spec, controller, replace)

        notes: list[str] = []
        fmu_dir = ensure_built(Path(args.fmus) if args.fmus else None,
                               loop_fmus(controller, replace, args.all_c))
        supervisor = supervisor_of(args)
        with supervisor or contextlib.nullcontext():
            outcomes = verify(spec.path, controller, fmu_dir, replace, notes=notes, supervisor=supervisor,
                              all_c=args.all_c, kernel=args.kernel)
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
        for o in {o.scenario: o for o in outcomes if o.error}.values():
            exits.error("clutch-fmu", f"scenario {o.scenario}: {o.error}", exits.FAILED)
        swapped = "".join(f", {unit} swapped for {fmu}" for unit, (fmu, *_) in replace.items())
        print(outcomes_table(outcomes, f"verify {spec.name} ({spec.path}): controller {controller}{swapped}"))
        if args.junit:
            from cosim.junit import write_junit

            path = write_junit(args.junit, f"{spec.name} ({controller})", junit_cases(spec.name, outcomes))
            print(f"wrote {path}")
    except (ClutchFmuError, RuntimeError, OSError) as exc:
        return exits.fail("clutch-fmu", exc)
    return exits.OK if all(o.passed for o in outcomes) else exits.FAILED


def _run_envelope(args: argparse.Namespace, spec, controller: str, replace) -> int:
    """`clutch-fmu verify` of a file with an [envelope] (`envelope.py`): the pass-fraction table; 0 if
    every required requirement passes, 1 if one fails."""
    from ..build import ensure_built
    from .envelope import envelope_table, junit_cases, verify_envelope

    if replace:
        raise ParameterError("--replace: not with an [envelope] file (the envelope runs the loop's own FMUs)")
    all_c = bool(args.all_c or spec.envelope.all_c)
    fmu_dir = ensure_built(Path(args.fmus) if args.fmus else None, loop_fmus(controller, None, all_c))
    supervisor = supervisor_of(args)
    with supervisor or contextlib.nullcontext():
        result = verify_envelope(spec, controller, fmu_dir, supervisor=supervisor, all_c=all_c,
                                 kernel=args.kernel)
    loop = "all-C loop" if all_c else "Python FMUs"
    print(envelope_table(result, f"verify {spec.name} ({spec.path}): controller {controller}, {loop}"))
    if args.junit:
        from cosim.junit import write_junit

        path = write_junit(args.junit, f"{spec.name} ({controller})", junit_cases(spec.name, result))
        print(f"wrote {path}")
    return exits.OK if result.passed else exits.FAILED
