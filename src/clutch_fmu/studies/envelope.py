"""The robustness envelope through `clutch-fmu verify` (a requirements file with an [envelope] table,
models/requirements/robustness.toml; issue 19 item 5).

For each case of the envelope (`envelope_spec.Envelope.cases`: the corners, then the Monte Carlo
samples) every scenario of the file runs through the FMUs and the cosim master (`run_scenario` on a
loaded loop kept for all cases, the all-C loop unless the file says `loop = "python"`; in verify's
supervised child unless `--in-process`), and T_min of each step is computed on that case's plant
(`fastest.py`). A case meets a requirement when every step of its scenarios does (measured strictly
below the bound; a relative bound is `bound * T_min` of the step; a step that never settles, or a
failed run, misses it). Per requirement: the pass fraction over the corners, the samples and all
cases, the worst value and case; it passes when at least `fraction` of its `cases` group meet it. An
`aim` is reported and never fails. verify exits 1 when a required requirement fails.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ClutchFmuError
from ..plant.parameters import load_actuator
from .envelope_spec import CORNER, SAMPLE, Case
from .fastest import fastest_steps
from .metrics import SegmentMetrics
from .mismatch import Mismatch
from .requirements import RELATIVE_UNIT, Requirement, Requirements
from .scenarios import load_scenario

if TYPE_CHECKING:
    from cosim.supervisor import Supervisor


@dataclass
class CaseResult:
    """One case: per scenario its step metrics (or the run's one-line error) and each step's T_min [s]."""

    case: Case
    metrics: dict[str, list[SegmentMetrics] | str]
    t_min: dict[str, list[float]]
    seconds: float = 0.0

    def values(self, requirement: Requirement) -> list[tuple[str, int, float | None, float]]:
        """(scenario, step, measured, bound) of each step the requirement applies to, SI; a relative
        requirement's measured value is settling / T_min and its bound the factor. A failed run: one
        entry (scenario, 0, None, bound)."""
        out = []
        for name in requirement.scenarios:
            segments = self.metrics[name]
            if isinstance(segments, str):
                out.append((name, 0, None, requirement.bound))
                continue
            for step, (segment, t_min) in enumerate(zip(segments, self.t_min[name], strict=True), start=1):
                value = getattr(segment, requirement.metric)
                if requirement.relative and value is not None:
                    value = value / t_min if t_min > 0.0 else math.inf
                out.append((name, step, value, requirement.bound))
        return out

    def meets(self, requirement: Requirement) -> bool:
        return all(_passes(v, b) for _, _, v, b in self.values(requirement))

    def worst(self, requirement: Requirement) -> tuple[float, str, int]:
        """The largest value (inf: never settles or failed run) with its scenario and step."""
        best = (-math.inf, "", 0)
        for name, step, value, _ in self.values(requirement):
            v = math.inf if value is None or not math.isfinite(value) else value
            if v > best[0]:
                best = (v, name, step)
        return best

    def missed(self, requirements: Sequence[Requirement]) -> list[str]:
        """One line per missed step of the required requirements: what, where, measured, bound."""
        lines = []
        for r in requirements:
            if r.aim:
                continue
            for name, step, value, bound in self.values(r):
                if not _passes(value, bound):
                    where = (f"{name} (run failed: {self.metrics[name]})" if step == 0
                             else f"{name} step {step}")
                    lines.append(f"{r.name}: {where}: {r.shown(value)}, required < {r.shown(bound)}")
        return lines


@dataclass
class RequirementResult:
    """A requirement over the envelope: cases meeting it per group, its worst case."""

    requirement: Requirement
    met: dict[str, int]  # group ("corners", "samples", "all") -> cases meeting it
    total: dict[str, int]  # group -> cases
    worst: tuple[float, str] = (-math.inf, "")  # the worst value and where (case, scenario, step)
    median: float = math.nan  # the median over the cases of each case's worst value (inf: never)

    def fraction(self, group: str) -> float | None:
        return self.met[group] / self.total[group] if self.total[group] else None

    @property
    def passed(self) -> bool:
        """At least `fraction` of its `cases` group meet it (an empty group passes)."""
        share = self.fraction(self.requirement.cases)
        return share is None or share >= self.requirement.fraction - 1e-12


@dataclass
class EnvelopeResult:
    """Every case's result and the requirements' results, with the nominal plant's T_min."""

    spec: Requirements
    controller: str
    cases: list[CaseResult]
    requirements: list[RequirementResult] = field(default_factory=list)
    nominal_t_min: dict[str, list[float]] = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.requirements if not r.requirement.aim)


def _passes(value: float | None, bound: float) -> bool:
    return value is not None and math.isfinite(value) and value < bound


def case_t_min(case: Case, scenarios: Sequence[str]) -> dict[str, list[float]]:
    """T_min [s] of each step of each scenario on the case's plant (a step repeated in the scenarios
    computed once)."""
    params = case.mismatch.apply(load_actuator(), f"plant mismatch {case.mismatch.label()}")
    known: dict[tuple[float, float], float] = {}
    out = {}
    for name in scenarios:
        times = []
        for seg in load_scenario(name).segments():
            key = (seg.previous, seg.target)
            if key not in known:
                try:
                    known[key] = fastest_steps(params, [seg])[0].settling_time
                except RuntimeError as exc:
                    raise ClutchFmuError(f"T_min of {case.label}, {name} {seg.previous * 1e3:g} -> "
                                         f"{seg.target * 1e3:g} mm: {exc}") from None
            times.append(known[key])
        out[name] = times
    return out


def run_case(case: Case, scenarios: Sequence[str], controller: str, fmu_dir: str,
             all_c: bool, kernel: str | None = None) -> dict[str, list[SegmentMetrics] | str]:
    """Every scenario with the case's plant on this process's cached loop: its step metrics, or the
    run's one-line error (what a supervised child returns)."""
    from .experiment import run_scenario
    from .sweep import cached_loop, one_line

    system = cached_loop(controller, Path(fmu_dir), None, all_c)
    out: dict[str, list[SegmentMetrics] | str] = {}
    for name in scenarios:
        try:
            run = run_scenario(name, controller, case.mismatch, system=system, all_c=all_c, kernel=kernel)
            out[name] = list(run.metrics)  # step scenarios only (requirements.py)
        except Exception as exc:  # noqa: BLE001 - a failed run fails the case's checks, the rest go on
            out[name] = one_line(exc)
    return out


def verify_envelope(spec: Requirements, controller: str, fmu_dir: Path, *,
                    supervisor: Supervisor | None = None, all_c: bool | None = None,
                    cases: Sequence[Case] | None = None, progress=None,
                    kernel: str | None = None) -> EnvelopeResult:
    """Run every case (default the envelope's) and check the requirements; `all_c` overrides the file's
    loop; `supervisor`: the runs in its child (a crashing FMU fails that case's runs only); `kernel`: the
    master's stepping loop (`System.run`'s)."""
    from cosim.errors import SimulationError
    from cosim.supervisor import call_in

    from .sweep import release

    envelope = spec.envelope
    assert envelope is not None
    loop_c = envelope.all_c if all_c is None else all_c
    cases = envelope.cases() if cases is None else list(cases)
    begin = time.perf_counter()
    results = []
    try:
        for case in cases:
            start = time.perf_counter()
            try:
                metrics = call_in(supervisor, run_case, case, spec.scenarios, controller, str(fmu_dir),
                                  loop_c, kernel)
            except SimulationError as exc:
                metrics = {name: " ".join(str(exc).split()) for name in spec.scenarios}
            results.append(CaseResult(case, metrics, case_t_min(case, spec.scenarios),
                                      time.perf_counter() - start))
            if progress:
                progress()
    finally:
        if supervisor is None:
            release()
    nominal = Case("nominal", 0, {}, Mismatch(battery_measured=envelope.battery_measured,
                                              resistance_estimated=envelope.resistance_estimated))
    result = EnvelopeResult(spec, controller, results, nominal_t_min=case_t_min(nominal, spec.scenarios),
                            seconds=time.perf_counter() - begin)
    result.requirements = [requirement_result(r, results) for r in spec.requirements]
    return result


def requirement_result(requirement: Requirement, results: Sequence[CaseResult]) -> RequirementResult:
    """Cases meeting `requirement` per group and its worst case."""
    groups = {"corners": [r for r in results if r.case.kind == CORNER],
              "samples": [r for r in results if r.case.kind == SAMPLE], "all": list(results)}
    met = {g: sum(r.meets(requirement) for r in items) for g, items in groups.items()}
    total = {g: len(items) for g, items in groups.items()}
    worst: tuple[float, str] = (-math.inf, "")
    each = []
    for r in results:
        value, scenario, step = r.worst(requirement)
        each.append(value)
        if value > worst[0]:
            worst = (value, f"{r.case.label}, {scenario}" + (f" step {step}" if step else " (run failed)"))
    median = statistics.median(each) if each else math.nan
    return RequirementResult(requirement, met, total, worst, median)


# -- reporting -------------------------------------------------------------------------------------------
def _share(met: int, total: int) -> str:
    return "-" if not total else f"{met}/{total} ({100.0 * met / total:.1f} %)"


def _shown(q: Requirement, value: float) -> str:
    """A worst value: `never` for a step that never settles (or a failed run)."""
    return "never" if math.isinf(value) and value > 0 else q.shown(value)


def slowest(result: EnvelopeResult) -> tuple[float, str]:
    """The largest T_min [s] over the cases and steps, and where."""
    worst = (-math.inf, "")
    for c in result.cases:
        for name, times in c.t_min.items():
            for step, t in enumerate(times, start=1):
                if t > worst[0]:
                    worst = (t, f"{c.case.label}, {name} step {step}")
    return worst


def _verdict(r: RequirementResult) -> str:
    if r.requirement.aim:
        return "aim met" if r.passed else "aim MISSED"
    return "PASS" if r.passed else "FAIL"


def _ratio(c: CaseResult, scenario: str, step: int, metric: str) -> float:
    """`metric` of the step / its T_min (inf: never settles, or the run failed)."""
    metrics = c.metrics[scenario]
    value = None if isinstance(metrics, str) else getattr(metrics[step - 1], metric)
    return math.inf if value is None else value / c.t_min[scenario][step - 1]


def step_table(result: EnvelopeResult) -> str:
    """Per step of the scenarios, over the cases: T_min (nominal, largest), the median settling time
    and settling / T_min, the share of the cases that settle at all and within the file's relative
    settling bounds: where the controller falls short."""
    relative = [r for r in result.spec.requirements if r.relative]
    header = ("scenario", "step", "to [mm]", "T_min nom [s]", "T_min max [s]", "settling med [s]",
              "/T_min med", "settles", *(f"< {r.shown(r.bound)}" for r in relative))
    rows = [header]
    for name, nominal in result.nominal_t_min.items():
        segments = load_scenario(name).segments()
        for step, (seg, t_nom) in enumerate(zip(segments, nominal, strict=True), start=1):
            settling, ratios = [], []
            for c in result.cases:
                metrics = c.metrics[name]
                value = None if isinstance(metrics, str) else metrics[step - 1].settling_time
                settling.append(math.inf if value is None else value)
                ratios.append(math.inf if value is None else value / c.t_min[name][step - 1])
            n = len(result.cases)
            shares = [f"{sum(_ratio(c, name, step, r.metric) < r.bound for c in result.cases)}/{n}"
                      for r in relative]
            rows.append((name, str(step), f"{seg.target * 1e3:g}", f"{t_nom:.4f}",
                         f"{max(c.t_min[name][step - 1] for c in result.cases):.4f}",
                         _median_text(settling, "{:.3f}"), _median_text(ratios, "{:.2f}"),
                         f"{sum(math.isfinite(x) for x in settling)}/{n}", *shares))
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    return "\n".join("  " + "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                                      for i, (c, w) in enumerate(zip(row, widths, strict=True))).rstrip()
                     for row in rows)


def _median_text(values: list[float], form: str) -> str:
    median = statistics.median(values)
    return "never" if math.isinf(median) else form.format(median)


def envelope_table(result: EnvelopeResult, title: str = "") -> str:
    """The pass fractions per requirement (corners, samples, all), the worst case of each, the
    fraction of cases meeting every required one, and T_min of the nominal plant."""
    spec, envelope = result.spec, result.spec.envelope
    assert envelope is not None
    corners = sum(r.case.kind == CORNER for r in result.cases)
    samples = len(result.cases) - corners
    lines = [title] if title else []
    lines.append(f"  envelope: {envelope.describe()}")
    lines.append(f"  cases: {corners} corners + {samples} samples (seed {envelope.seed}) x "
                 f"{len(spec.scenarios)} scenarios, {sum(len(v) for v in result.nominal_t_min.values())} "
                 f"steps each; {result.seconds:.1f} s")
    lines.append("  T_min of the nominal plant [s]: " + "; ".join(
        f"{name} " + " ".join(f"{t:.4f}" for t in times) for name, times in result.nominal_t_min.items()))
    if result.cases:
        t, where = slowest(result)
        lines.append(f"  largest T_min over the cases: {t:.4f} s at {where}")
    header = ("requirement", "bound", "need", "corners", "samples", "all", "median", "worst", "result")
    rows = [header]
    for r in result.requirements:
        q = r.requirement
        need = f"{q.fraction:.0%} of {q.cases}" if q.fraction < 1.0 or q.cases != "all" else "every case"
        shares = tuple(_share(r.met[g], r.total[g]) for g in ("corners", "samples", "all"))
        rows.append((q.name + (" (aim)" if q.aim else ""), f"< {q.shown(q.bound)}", need, *shares,
                     *((_shown(q, r.median), _shown(q, r.worst[0])) if r.total["all"] else ("-", "-")),
                     _verdict(r)))
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    for row in rows:
        cells = [c.ljust(w) if i < 3 else c.rjust(w)
                 for i, (c, w) in enumerate(zip(row, widths, strict=True))]
        lines.append("  " + "  ".join(cells).rstrip())
    for r in result.requirements:
        if r.total["all"] and r.met["all"] < r.total["all"]:
            lines.append(f"  worst {r.requirement.name}: {_shown(r.requirement, r.worst[0])} at {r.worst[1]}")
    lines.append("  median, worst: of each case's worst step")
    if result.cases:
        lines.append("  per step, over the cases:")
        lines.append(step_table(result))
    lines.append(unit_note())
    lines.append(summary(result))
    return "\n".join(lines)


def summary(result: EnvelopeResult) -> str:
    """`232 cases: 12 (5.2 %) meet every required requirement (corners 0/32, samples 12/200); FAILED
    (settling)` or `...; all passed`."""
    required = [r.requirement for r in result.requirements if not r.requirement.aim]
    every = [all(c.meets(q) for q in required) for c in result.cases]
    corners = [ok for ok, c in zip(every, result.cases, strict=True) if c.case.kind == CORNER]
    samples = [ok for ok, c in zip(every, result.cases, strict=True) if c.case.kind == SAMPLE]
    share = 100.0 * sum(every) / max(1, len(every))
    text = (f"{len(every)} cases: {sum(every)} ({share:.1f} %) meet every required requirement (corners "
            f"{sum(corners)}/{len(corners)}, samples {sum(samples)}/{len(samples)})")
    failed = [r.requirement.name for r in result.requirements if not r.requirement.aim and not r.passed]
    missed = [r.requirement.name for r in result.requirements if r.requirement.aim and not r.passed]
    text += f"; FAILED ({', '.join(failed)})" if failed else "; all passed"
    return text + (f"; aims missed: {', '.join(missed)}" if missed else "")


def junit_cases(suite: str, result: EnvelopeResult) -> list:
    """A JUnit case per requirement (classname `SUITE.requirements`; an aim missed is skipped, with its
    fractions) and per envelope case (`SUITE.corners`, `SUITE.samples`: failing when it misses a
    required requirement on some step), each with its pass fractions as properties."""
    from cosim.junit import Case as JunitCase

    out = []
    for r in result.requirements:
        q = r.requirement
        shares = ", ".join(f"{g} {_share(r.met[g], r.total[g])}" for g in ("corners", "samples", "all"))
        text = (f"{q.name}: {q.metric} < {q.shown(q.bound)} on {q.fraction:.0%} of the {q.cases} cases; "
                f"met by {shares}; worst {_shown(q, r.worst[0])} at {r.worst[1]}\nsource: {q.source}")
        props = tuple((f"pass_fraction_{g}", f"{r.fraction(g):.6f}") for g in ("corners", "samples", "all")
                      if r.fraction(g) is not None)
        failure = None if r.passed or q.aim else text
        skipped = "aim missed: " + text if q.aim and not r.passed else None
        out.append(JunitCase(q.name, f"{suite}.requirements", 0.0, failure, skipped=skipped,
                             output=text if r.passed else None, properties=props))
    for c in result.cases:
        missed = c.missed(result.spec.requirements)
        group = "corners" if c.case.kind == CORNER else "samples"
        failure = (f"{c.case.label}: {len(missed)} missed step(s)\n" + "\n".join(missed)) if missed else None
        out.append(JunitCase(c.case.label, f"{suite}.{group}", c.seconds, failure))
    return out


def unit_note() -> str:
    """What a relative bound means, for the table's footer."""
    return (f"  {RELATIVE_UNIT}: the step's fastest saturated settling time on the case's plant "
            "(studies/fastest.py)")
