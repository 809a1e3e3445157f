"""The scenario report: `clutch-fmu report [--out DIR] [--fmus DIR] [--quick]`.

Every scenario with every controller through the FMUs and the cosim master (`experiment.run_scenario`),
each run written by `experiment.write_run` into DIR/<scenario>/<controller>/, the robustness runs
(plant mismatch, paper Sec. IV) into DIR/robustness/<mismatch>/<scenario>/<controller>/, and
DIR/report.md: per scenario the metrics per controller beside the paper's claims, the robustness
table, the Edges section (`report_edges.py`: end stops, holding, an unmeasured battery, the robustness
envelope; figures in DIR/edges/) and a reading generated from the numbers (which claims hold, and
why, citing docs/paper-findings.md).
Everything is SI inside; the report shows millimetres, seconds and 1/s.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cosim.atomic import atomic_write_text

from .closed_loop import CONTROLLERS
from .experiment import Mismatch, Run, run_scenario, write_run
from .markdown import mm, table
from .metrics import SegmentMetrics, SineMetrics
from .requirements import load_requirements, paper_spec
from .scenarios import Scenario, scenario_names

if TYPE_CHECKING:
    from cosim.supervisor import Supervisor

QUICK_SCENARIOS = ("step-0-10-11-0",)
QUICK_CONTROLLERS = ("default", "pid")
ROBUSTNESS_SCENARIOS = ("step-0-10-11-0", "full-stroke")
# (--mismatch text, battery measured by the controller)
ROBUSTNESS_MISMATCHES = (("mass=+20%,friction=-50%", True), ("vbat=10", True), ("vbat=10", False),
                         ("vbat=14", True))
NL_VARIANTS = tuple(c for c in CONTROLLERS if c != "pid")
# the order of the report's sections: the paper's figures first; any other scenario file after them
PAPER_ORDER = ("step-0-10-11-0", "step-1-11", "step-11-12", "full-stroke", "sine-4rad")

# the paper's numbers (docs/specification.md#reported-results), SI
PAPER_PID_STEADY = 0.25e-3     # m
PAPER_PID_SETTLING = 0.3       # s, "settling > 0.3 s"
PAPER_PID_SINE_PEAK = 0.6e-3   # m, on the 4 rad/s sine
PAPER_SINE_RATIO = 2.0         # PID peak / NL peak, "about twice"
FAR_LESS = 0.5                 # "dithers far less": NL median dither below half the PID's
OSCILLATION_WINDOW = 0.3       # s: the last 300 ms of a segment, where the printed law's swing is measured



def controller_notes() -> dict[str, str]:
    """One line per controller, its numbers from `models/controller.toml`."""
    from ..control.settings import load_controller

    v = load_controller().variants
    return {
        "default": f"full law (31)-(32) on a model-based observer, (s + {v['default'].k3:g})⁴, rest-to-rest "
                   "set-point shaping (`docs/paper-findings.md#observer-based-default`)",
        "paper": f"law (39)-(40) exactly as printed, filter (34) at {v['paper'].omega_n:g} rad/s",
        "full": f"full law (31)-(32) with fDD e1'' and the reference jerk, filter (34) at "
                f"{v['full'].omega_n:g} rad/s",
        "filtered": f"law (39)-(40), (s + {v['filtered'].k3:g})⁴, filter (34) at "
                    f"{v['filtered'].omega_n:g} rad/s, "
                    f"{v['filtered'].anti_windup_time * 1e3:g} ms anti-windup tracking "
                    "(`docs/paper-findings.md#the-printed-law-oscillates`)",
        "pid": "the paper's PID baseline, gains read as percent duty "
               "(`docs/paper-findings.md#pid-gain-units`)",
    }


# ------------------------------------------------------------------------------------------------------
# what runs
# ------------------------------------------------------------------------------------------------------
NOISE_SCENARIO = "step-0-10-11-0"  # the dither comparison with sensor noise runs on it


@dataclass(frozen=True)
class ReportJob:
    """One run of the report: a scenario, a controller, a plant mismatch, and its folder under DIR."""

    scenario: str
    controller: str
    mismatch: Mismatch
    folder: str  # relative to the report's folder, "/"-separated
    sensor_noise: bool = False  # seeded sensor noise before the ADC (the dither comparison)

    @property
    def label(self) -> str:
        text = f"{self.scenario} / {self.controller}"
        if self.sensor_noise:
            return f"{text} / sensor noise"
        return text if self.mismatch == Mismatch() else f"{text} / {self.mismatch.label()}"


def mismatch_slug(mismatch: Mismatch) -> str:
    """A folder name for a mismatch: mass+20-friction-50, resistance+35, vbat10-unknown (`Mismatch.slug`)."""
    return mismatch.slug()


def robustness_mismatches(quick: bool) -> list[Mismatch]:
    chosen = ROBUSTNESS_MISMATCHES[:1] if quick else ROBUSTNESS_MISMATCHES
    return [Mismatch.parse(text, battery_measured=measured) for text, measured in chosen]


def plan_jobs(quick: bool = False) -> list[ReportJob]:
    """The nominal runs (every scenario x controller; quick: one scenario, two controllers), then the
    robustness runs (every controller on the bounded step scenarios under each mismatch)."""
    scenarios = list(QUICK_SCENARIOS) if quick else sorted(
        scenario_names(), key=lambda n: PAPER_ORDER.index(n) if n in PAPER_ORDER else len(PAPER_ORDER))
    controllers = list(QUICK_CONTROLLERS) if quick else list(CONTROLLERS)
    nominal = Mismatch()
    jobs = [ReportJob(s, c, nominal, f"{s}/{c}") for s in scenarios for c in controllers]
    bounded = [s for s in ROBUSTNESS_SCENARIOS if s in scenarios]
    for mismatch in robustness_mismatches(quick):
        slug = mismatch_slug(mismatch)
        jobs += [ReportJob(s, c, mismatch, f"robustness/{slug}/{s}/{c}")
                 for c in controllers for s in bounded]
    jobs += [ReportJob(NOISE_SCENARIO, c, nominal, f"sensor-noise/{NOISE_SCENARIO}/{c}", sensor_noise=True)
             for c in ("default", "pid")]  # dither with realistic sensors (the paper measured hardware)
    return jobs


# ------------------------------------------------------------------------------------------------------
# summaries (SI)
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StepSummary:
    """Worst values over a set of step segments: settling [s] (None: some step never settles),
    overshoot [m], steady-state error [m]; median dither [1/s]; the spec on every step."""

    steps: int
    settling: float | None
    overshoot: float
    steady: float
    dither: float
    spec_steps: int  # steps meeting the specification (`requirements.paper_spec`)

    @property
    def spec(self) -> bool:
        return self.spec_steps == self.steps


def summarize(segments: Sequence[SegmentMetrics]) -> StepSummary:
    if not segments:
        raise ValueError("no step segments to summarize")
    spec = paper_spec()
    settle = [m.settling_time for m in segments]
    return StepSummary(
        steps=len(segments),
        settling=None if any(s is None for s in settle) else max(settle),
        overshoot=max(m.overshoot for m in segments),
        steady=max(m.steady_state_error for m in segments),
        dither=statistics.median(m.dither for m in segments),
        spec_steps=sum(spec.met_by(m) for m in segments),
    )


def step_segments(runs: Iterable[Run]) -> list[SegmentMetrics]:
    return [m for run in runs if isinstance(run.metrics, list) for m in run.metrics]


def dominant_frequency(t: np.ndarray, e: np.ndarray) -> float | None:
    """Angular frequency [rad/s] from the zero crossings of the detrended e; None below 3 crossings."""
    e = e - np.polyval(np.polyfit(t, e, 1), t)
    idx = np.flatnonzero(np.signbit(e[1:]) != np.signbit(e[:-1]))
    if len(idx) < 3:
        return None
    crossings = t[idx] - e[idx] * (t[idx + 1] - t[idx]) / (e[idx + 1] - e[idx])
    return math.pi * (len(crossings) - 1) / (crossings[-1] - crossings[0])


def residual_swings(run: Run) -> list[tuple[float | None, float, float]]:
    """Per step segment, over its last 300 ms: the error's dominant frequency [rad/s], half its
    peak-to-peak [m], and the peak-to-peak of the last half window over that of the first (decay)."""
    t, e = run.data["time"], run.data["reference"] - run.data["position"]
    out = []
    for m in run.metrics if isinstance(run.metrics, list) else []:
        window = (t >= m.end - OSCILLATION_WINDOW) & (t < m.end - 1e-9)
        half = m.end - OSCILLATION_WINDOW / 2
        first, last = np.ptp(e[window & (t < half)]), np.ptp(e[window & (t >= half)])
        out.append((dominant_frequency(t[window], e[window]), 0.5 * float(np.ptp(e[window])),
                    float(last / first) if first > 0 else math.inf))
    return out


# ------------------------------------------------------------------------------------------------------
# formatting (mm in the report)
# ------------------------------------------------------------------------------------------------------
def seconds(x: float | None) -> str:
    return "never" if x is None else f"{x:.3f}"


def seconds_unit(x: float | None) -> str:
    return "never" if x is None else f"{x:.3f} s"


def yes_no(flag: bool) -> str:
    return "yes" if flag else "**no**"


def names(items: Sequence[str]) -> str:
    items = [f"`{i}`" for i in items]
    if not items:
        return "none"
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def link(text: str, folder: str) -> str:
    return f"[{text}]({folder}/figure.png)"


# ------------------------------------------------------------------------------------------------------
# the report
# ------------------------------------------------------------------------------------------------------
class Results:
    """The runs of a report by (scenario, controller, mismatch), and the figures' folders."""

    def __init__(self) -> None:
        self.runs: dict[tuple[str, str, Mismatch], Run] = {}
        self.folders: dict[tuple[str, str, Mismatch], str] = {}
        self.noisy_dither: dict[str, float] = {}  # controller -> median dither with sensor noise

    def add(self, job: ReportJob, run: Run) -> None:
        if job.sensor_noise:
            self.noisy_dither[job.controller] = statistics.median(m.dither for m in run.metrics)
            return
        key = (job.scenario, job.controller, job.mismatch)
        self.runs[key], self.folders[key] = run, job.folder

    def get(self, scenario: str, controller: str, mismatch: Mismatch | None = None) -> Run | None:
        return self.runs.get((scenario, controller, mismatch or Mismatch()))

    def scenarios(self) -> list[str]:
        return list(dict.fromkeys(s for s, _, _ in self.runs))

    def controllers(self) -> list[str]:
        return [c for c in CONTROLLERS if any(c == k[1] for k in self.runs)]

    def scenario(self, name: str) -> Scenario:
        return next(run.scenario for key, run in self.runs.items() if key[0] == name)

    def step_scenarios(self) -> list[str]:
        return [s for s in self.scenarios() if self.scenario(s).kind == "steps"]

    def sine_scenarios(self) -> list[str]:
        return [s for s in self.scenarios() if self.scenario(s).kind == "sine"]

    def nominal_steps(self, controller: str) -> list[SegmentMetrics]:
        return step_segments(r for s in self.step_scenarios() if (r := self.get(s, controller)) is not None)


def write_report(out_dir: Path, fmu_dir: Path | None = None, quick: bool = False,
                 supervisor: Supervisor | None = None, kernel: str | None = None) -> Path:
    """Run the report's scenarios through the FMUs, write every run and DIR/report.md; returns its path.

    One progress line per run goes to stderr. `quick`: step-0-10-11-0 with default and pid and one
    mismatch (mass +20 %, friction -50 %), for tests. `supervisor`: each run in its child (else
    here); a run that fails ends the report with its error, its results.csv kept as far as it got.
    `kernel`: the master's stepping loop of every run (`System.run`'s; None: its default).
    """
    from cosim.supervisor import call_in

    from ..build import ensure_built

    out_dir = Path(out_dir)
    fmu_dir = ensure_built(fmu_dir, ("ClutchActuator", "TripleStepController", "PIDController",
                                     "ClutchActuatorC", "TripleStepControllerC"))  # C: the edges
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = plan_jobs(quick)
    results = Results()
    started = time.perf_counter()
    width = len(str(len(jobs)))
    for i, job in enumerate(jobs, 1):
        sys.stderr.write(f"[{i:{width}d}/{len(jobs)}] {job.label} ... ")
        sys.stderr.flush()
        t0 = time.perf_counter()
        table = out_dir / job.folder / "results.csv"
        run = call_in(supervisor, run_scenario, job.scenario, job.controller, job.mismatch, fmu_dir,
                      job.sensor_noise, out=table, kernel=kernel, outputs=[table])
        write_run(run, out_dir / job.folder)
        results.add(job, run)
        sys.stderr.write(f"{time.perf_counter() - t0:.1f} s\n")
        sys.stderr.flush()
    from .report_edges import edges_section

    edges = edges_section(out_dir, fmu_dir, quick)  # issue 19 item 7 (report_edges.py)
    elapsed = time.perf_counter() - started
    path = out_dir / "report.md"
    atomic_write_text(path, render(results, quick, elapsed, len(jobs), edges))
    return path


def render(results: Results, quick: bool, elapsed: float, count: int, edges: Sequence[str] = ()) -> str:
    """report.md's text; `edges`: the Edges section's lines (`report_edges.edges_section`), after the
    robustness table."""
    notes = controller_notes()
    spec = paper_spec()
    lines = [
        "# Scenario report: the triple-step controller and the PID against the paper",
        "",
        f"{count} runs through the FMUs (ClutchActuator with the TripleStepController or PIDController FMU) "
        f"and the cosim master at 1 ms, {elapsed:.0f} s in all"
        + (" (**quick**: one scenario, two controllers, one mismatch)." if quick else "."),
        "",
        "Each run's `results.csv` (SI; `results.json` names each column's unit), `metrics.json` (mm) and "
        "`figure.png` sit in "
        "`<scenario>/<controller>/`. Positions in mm, times in s, dither in 1/s (the sum of |Δu| per second "
        "over each step's last 100 ms, u as duty ratio). Settling: time after the step until |y* − y| "
        "stays within 0.1 mm; steady error: mean |y* − y| over each step's last 50 ms. **spec**: settling "
        f"< {spec.settling_text} and steady error < {spec.steady_text} on every step "
        "(`docs/specification.md#specification`). The plant is nominal unless a mismatch is named.",
        "",
        "Controllers: " + "; ".join(f"`{c}`: {notes[c]}" for c in results.controllers()) + ".",
        "",
    ]
    for name in results.scenarios():
        lines += scenario_section(results, name) + [""]
    lines += claims_section(results) + [""]
    lines += robustness_section(results) + [""]
    if edges:
        lines += [*edges, ""]
    lines += reading_section(results)
    return "\n".join(lines) + "\n"


def paper_step_rows() -> list[list[str]]:
    spec = paper_spec()
    return [
        ["*paper's claim: NL*", f"< {spec.settling_time:.3f}", "", f"< {spec.steady_state_error * 1e3:.3f}",
         "far less than PID", "yes", "Figs. 7, 9, 10"],
        ["*paper's claim: PID*", "> 0.300", "", "0.250", "", "no", "Figs. 7, 9, 10"],
    ]


def scenario_section(results: Results, name: str) -> list[str]:
    scenario = results.scenario(name)
    lines = [f"## {name}", "", f"{scenario.description}", ""]
    controllers = [c for c in results.controllers() if results.get(name, c) is not None]
    if scenario.kind == "sine":
        rows = []
        for c in controllers:
            run = results.get(name, c)
            assert isinstance(run.metrics, SineMetrics)
            rows.append([f"`{c}`", mm(run.metrics.peak_error), mm(run.metrics.rms_error),
                         link("figure", results.folders[(name, c, Mismatch())])])
        rows.append(["*paper's claim: PID*", mm(PAPER_PID_SINE_PEAK), "", "Fig. 11"])
        half = mm(PAPER_PID_SINE_PEAK / PAPER_SINE_RATIO)
        rows.append(["*paper's claim: NL*", f"≈ {half} (half the PID's)", "", "Fig. 11"])
        lines += table(["controller", "peak error [mm]", "RMS error [mm]", "figure"], rows, "lrrl")
        lines += ["", f"Errors after {scenario.metrics_from:g} s (the sine's start)."]
        return lines
    rows = []
    for c in controllers:
        run = results.get(name, c)
        s = summarize(run.metrics)
        rows.append([f"`{c}`", seconds(s.settling), mm(s.overshoot), mm(s.steady), f"{s.dither:.1f}",
                     yes_no(s.spec) + ("" if s.spec else f" ({s.spec_steps}/{s.steps})"),
                     link("figure", results.folders[(name, c, Mismatch())])])
    rows += paper_step_rows()
    lines += table(["controller", "settling, worst [s]", "overshoot, worst [mm]", "steady error, worst [mm]",
                    "dither, median [1/s]", "spec", "figure"], rows, "lrrrrcl")
    lines += ["", f"Worst over the {len(scenario.segments())} steps; \"spec (n/N)\": n of N steps meet it."]
    return lines


# ------------------------------------------------------------------------------------------------------
# the paper's claims, checked
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Verdict:
    claim: str
    paper: str
    measured: str
    holds: str  # "yes", "partly", "no", "not run"


def claim_verdicts(results: Results) -> list[Verdict]:
    """Each claim of the paper against the nominal runs, with the criterion applied stated."""
    verdicts = []
    nl = [c for c in NL_VARIANTS if results.nominal_steps(c)]
    step_names = results.step_scenarios()
    scope = f"every step of {names(step_names)}"
    spec = paper_spec()
    claim = f"NL settles < {spec.settling_text} with steady error < {spec.steady_text}"

    # 1. NL meets the spec
    if nl:
        meeting = [c for c in nl if summarize(results.nominal_steps(c)).spec]
        parts = []
        for c in nl:
            s = summarize(results.nominal_steps(c))
            parts.append(f"`{c}` {seconds_unit(s.settling)}, {mm(s.steady)} mm "
                         f"({s.spec_steps}/{s.steps} steps)")
        verdicts.append(Verdict(
            claim, f"yes, on {scope}",
            "worst settling, worst steady error: " + "; ".join(parts),
            _variant_verdict(meeting, nl)))
    else:
        verdicts.append(Verdict(claim, "yes", "", "not run"))

    # 2., 3. the PID's steady error and settling
    pid = results.nominal_steps("pid")
    if pid:
        steady = [m.steady_state_error for m in pid]
        missed = sum(e >= spec.steady_state_error for e in steady)
        close = PAPER_PID_STEADY / 2 <= max(steady) <= 2 * PAPER_PID_STEADY
        holds = "yes" if missed == len(pid) and close else "partly" if missed else "no"
        verdicts.append(Verdict(
            "PID steady-state error", "0.25 mm",
            f"{mm(min(steady))} … {mm(max(steady))} mm; ≥ {spec.steady_text} on {missed} of {len(pid)} steps",
            f"{holds}; criterion: every step ≥ {spec.steady_text}, the worst within a factor 2 of 0.25 mm"))
        slow = sum(m.settling_time is None or m.settling_time > PAPER_PID_SETTLING for m in pid)
        never = sum(m.settling_time is None for m in pid)
        holds = "yes" if slow == len(pid) else "partly" if slow else "no"
        verdicts.append(Verdict(
            "PID settling time", "> 0.3 s",
            f"> 0.3 s on {slow} of {len(pid)} steps ({never} never within 0.1 mm)", holds))
    else:
        verdicts += [Verdict("PID steady-state error", "0.25 mm", "", "not run"),
                     Verdict("PID settling time", "> 0.3 s", "", "not run")]

    # 4. the sine
    sine = results.sine_scenarios()
    pid_sine = results.get(sine[0], "pid") if sine else None
    nl_sine = {c: r for c in NL_VARIANTS if sine and (r := results.get(sine[0], c)) is not None}
    if pid_sine is not None and nl_sine:
        peak = pid_sine.metrics.peak_error
        ratios = {c: peak / r.metrics.peak_error for c, r in nl_sine.items()}
        about_twice = [c for c, q in ratios.items() if 1.5 <= q <= 3.0]
        beaten = [c for c, q in ratios.items() if q > 1.0]
        verdicts.append(Verdict(
            "4 rad/s sine: PID peak error, about twice the NL's", "0.6 mm; PID/NL ≈ 2",
            f"PID {mm(peak)} mm ({peak / PAPER_PID_SINE_PEAK:.2f} × the paper's); PID/NL: "
            + ", ".join(f"`{c}` {q:.2f}" for c, q in ratios.items()),
            f"0.6 mm: {'yes' if pid_peak_matches(peak) else 'no'}; PID worse than {names(beaten)}; "
            f"about twice (1.5-3) for {names(about_twice)}; criterion for 0.6 mm: within ±30 %"))
    else:
        verdicts.append(Verdict("4 rad/s sine: PID peak error, about twice the NL's", "0.6 mm; ≈ 2", "",
                                "not run"))

    # 5. dither
    if pid and nl:
        pid_dither = statistics.median(m.dither for m in pid)
        dithers = {c: statistics.median(m.dither for m in results.nominal_steps(c)) for c in nl}
        far_less = [c for c, d in dithers.items() if d < FAR_LESS * pid_dither]
        verdicts.append(Verdict(
            "NL's control signal dithers far less than the PID's", "yes",
            f"median over {scope}: PID {pid_dither:.1f} /s; " + ", ".join(f"`{c}` {d:.1f} /s"
                                                                           for c, d in dithers.items()),
            _variant_verdict(far_less, nl) + "; criterion: below half the PID's median"))
    else:
        verdicts.append(Verdict("NL's control signal dithers far less than the PID's", "yes", "", "not run"))
    return verdicts


def pid_peak_matches(peak: float) -> bool:
    """The PID's sine peak error [m] counts as the paper's 0.6 mm within +-30 %."""
    return 0.7 <= peak / PAPER_PID_SINE_PEAK <= 1.3


def _variant_verdict(holding: Sequence[str], tried: Sequence[str]) -> str:
    if not holding:
        return "no (none of " + names(tried) + ")"
    if len(holding) == len(tried):
        return "yes (" + names(holding) + ")"
    return "for " + names(holding) + " only"


def claims_section(results: Results) -> list[str]:
    lines = ["## The paper's claims against these runs (nominal plant)", ""]
    rows = [[v.claim, v.paper, v.measured, v.holds] for v in claim_verdicts(results)]
    lines += table(["claim", "paper", "measured here", "holds?"], rows, "llll")
    lines += ["", "\"NL\" is the paper's triple-step law; here its four variants are checked one by one: "
                  "`paper` is the law as printed, the others are this project's repairs."]
    return lines


# ------------------------------------------------------------------------------------------------------
# robustness
# ------------------------------------------------------------------------------------------------------
def robustness_rows(results: Results) -> list[tuple[Mismatch, str, StepSummary, list[str]]]:
    """(mismatch, controller, summary over the bounded step scenarios, figure folders), nominal first."""
    bounded = [s for s in ROBUSTNESS_SCENARIOS if s in results.scenarios()]
    mismatches = [Mismatch()] + list(dict.fromkeys(k[2] for k in results.runs if k[2] != Mismatch()))
    rows = []
    for mismatch in mismatches:
        for c in results.controllers():
            runs = [(s, results.get(s, c, mismatch)) for s in bounded]
            runs = [(s, r) for s, r in runs if r is not None]
            if not runs:
                continue
            rows.append((mismatch, c, summarize(step_segments(r for _, r in runs)),
                         [results.folders[(s, c, mismatch)] for s, _ in runs]))
    return rows


def robustness_section(results: Results) -> list[str]:
    bounded = [s for s in ROBUSTNESS_SCENARIOS if s in results.scenarios()]
    lines = [
        "## Robustness: the spec under plant mismatch (paper Sec. IV)",
        "",
        f"Every controller on {names(bounded)}; the mismatch perturbs the plant only, the controller keeps "
        "its nominal model. \"measured\": the controller's `battery_voltage` input gets the plant's voltage "
        "(used in B and fs); \"unknown\": it does not read it (`battery_measured` false): `default` "
        "estimates vbat online from the current (`control/battery.py`), the other variants assume 12 V. "
        "Worst over all steps of these scenarios.",
        "",
    ]
    rows = []
    for mismatch, c, s, folders in robustness_rows(results):
        figures = " · ".join(link(f.split("/")[-2], f) for f in folders)
        rows.append([mismatch.label(), f"`{c}`", seconds(s.settling), mm(s.overshoot), mm(s.steady),
                     yes_no(s.spec) + ("" if s.spec else f" ({s.spec_steps}/{s.steps})"), figures])
    lines += table(["plant", "controller", "settling, worst [s]", "overshoot, worst [mm]",
                    "steady error, worst [mm]", "spec", "figures"], rows, "llrrrcl")
    return lines


# ------------------------------------------------------------------------------------------------------
# the reading
# ------------------------------------------------------------------------------------------------------
def reading_section(results: Results) -> list[str]:
    lines = ["## Reading", ""]
    paragraphs = [
        _reading_spec(results),
        _reading_printed_law(results),
        _reading_observer(results),
        _reading_pid(results),
        _reading_sine(results),
        _reading_dither(results),
        _reading_robustness(results),
        "Anti-windup: every variant and the PID saturate u to ±1 and use back-calculation anti-windup, which "
        "the paper does not mention; the design study (`docs/paper-findings.md#anti-windup`) found that "
        "without it the k0 = −1e6 integral winds up during the ~60 ms of saturated travel (6-7 mm "
        "overshoot, a run-away on 11 → 0 mm). The FMUs "
        "always run with it (the tracking time must be > 0); the plain-Python test "
        "`test_without_anti_windup_the_integral_winds_up` confirms the finding (tracking time 1e9 s: "
        "millimetres of overshoot for `filtered` and `default` on step-0-10-11-0).",
    ]
    for p in paragraphs:
        if p:
            lines += [p, ""]
    return lines[:-1]


def _reading_spec(results: Results) -> str:
    step_names = results.step_scenarios()
    if not step_names:
        return ""
    meeting, missing = [], []
    for c in results.controllers():
        segs = results.nominal_steps(c)
        if not segs:
            continue
        s = summarize(segs)
        if s.spec:
            meeting.append(c)
        else:
            missing.append(f"`{c}` (met on {s.spec_steps} of {s.steps} steps; worst settling "
                           f"{seconds_unit(s.settling)}, worst steady error {mm(s.steady)} mm)")
    spec = paper_spec()
    text = (f"On the nominal plant, over every step of {names(step_names)}, the specification (settling "
            f"< {spec.settling_text}, steady error < {spec.steady_text}) holds for {names(meeting)}")
    return text + ("; it fails for " + "; ".join(missing) + "." if missing else ": every controller run.")


def _reading_printed_law(results: Results) -> str:
    runs = [r for s in results.step_scenarios() if (r := results.get(s, "paper")) is not None]
    if not runs:
        return ""
    from ..control.analysis import closed_loop_poles
    from ..control.settings import load_controller

    loop = closed_loop_poles(load_controller(), "paper", 8e-3)
    pair = loop.least_damped()
    unstable = [p for p in loop.nominal_poles if p.real > 0 and p.imag > 0]
    swings = [(f, a, q) for r in runs for f, a, q in residual_swings(r) if f is not None and a > 0.05e-3]
    s = summarize(step_segments(runs))
    text = (f"The law as printed (`paper`: {controller_notes()['paper']}) "
            + ("meets the spec here" if s.spec else
               f"misses the spec on {s.steps - s.spec_steps} of {s.steps} steps"))
    if swings:
        freqs = [f for f, _, _ in swings]
        amps = [a for _, a, _ in swings]
        decay = [q for _, _, q in swings]
        where = "every step" if len(swings) == s.steps else f"{len(swings)} of the {s.steps} steps"
        text += (f": on {where} its error still swings by {mm(min(amps))} … "
                 f"{mm(max(amps))} mm (half peak-to-peak, last 300 ms) at {min(freqs):.0f} … "
                 f"{max(freqs):.0f} rad/s (zero crossings)")
        text += (", a sustained oscillation (the last 150 ms swing "
                 f"{min(decay):.2f} … {max(decay):.2f} times as much as the 150 ms before)."
                 if min(decay) > 0.5 else
                 f", decaying (the last 150 ms swing down to {min(decay):.2f} times the 150 ms before).")
    else:
        text += ", and its error shows no oscillation above 0.05 mm in the last 300 ms of any step."
    text += (f" `clutch-fmu analyze` finds its linearized sampled loop at 8 mm with a lightly damped pair at "
             f"{pair.frequency:.1f} rad/s, damping {pair.damping:.3f}")
    if unstable:
        p = unstable[0]
        text += (f"; without fDD·e1'' the nominal error dynamics have roots at {p.real:+.0f} ± {p.imag:.0f}j "
                 "(unstable: `docs/paper-findings.md#dropping-fdd`)")
    text += (". Dropping fDD·e1'' is not harmless: the printed law survives only through the lag of the "
             "filter (34) and the sampling, which the design ignores (`docs/paper-findings.md#dropping-fdd`, "
             "`docs/paper-findings.md#the-printed-law-oscillates`; confirmed by the "
             "tests `test_dropping_fdd_makes_the_nominal_error_dynamics_unstable`, "
             "`test_paper_is_lightly_damped_near_the_simulated_52_rad_s` and "
             "`test_paper_law_misses_the_spec_with_a_52_rad_per_s_oscillation`).")
    return text


def overshoot_bound() -> float | None:
    """The strictest overshoot bound [m] of `models/requirements/paper-spec.toml`; None without one."""
    found = [r.bound for r in load_requirements().requirements if r.metric == "overshoot"]
    return min(found) if found else None


def _reading_observer(results: Results) -> str:
    have = {c: results.nominal_steps(c) for c in ("default", "filtered", "full") if results.nominal_steps(c)}
    if "default" not in have:
        return ""
    worst = {c: summarize(have[c]).overshoot for c in ("default", "filtered") if c in have}
    notes = controller_notes()
    text = f"The observer design (`default`: {notes['default']}) overshoots at most {mm(worst['default'])} mm"
    if "filtered" in worst:
        text += f", the filter design (`filtered`: {notes['filtered']}) {mm(worst['filtered'])} mm"
    bound = overshoot_bound()
    if bound is not None:
        within = [f"`{c}`" for c, x in worst.items() if x < bound]
        missed = [f"`{c}`" for c, x in worst.items() if x >= bound]
        text += (f", against the overshoot bound of {mm(bound)} mm (`models/requirements/paper-spec.toml`): "
                 + ("; ".join(([" and ".join(within) + " within it"] if within else [])
                              + ([" and ".join(missed) + " above it"] if missed else []))))
    if "filtered" in worst:
        text += ("; with the filter in the loop the bound needs faster law poles and a short anti-windup "
                 "tracking time, not only a faster filter "
                 "(`docs/paper-findings.md#the-printed-law-oscillates`)")
    if "full" in have:
        u = summarize(have["full"])
        text += (". Keeping fDD·e1'' on the filtered signals (`full`) "
                 + ("also meets the spec" if u.spec else "is no cure")
                 + f": worst settling {seconds_unit(u.settling)}, overshoot {mm(u.overshoot)} mm, "
                 f"steady error {mm(u.steady)} mm")
    return text + (" (tests: `test_default_meets_the_specification_on_every_step`, "
                   "`test_filtered_meets_the_specification_on_every_step` and the report's own test).")


def _reading_pid(results: Results) -> str:
    pid = results.nominal_steps("pid")
    if not pid:
        return ""
    from ..control.settings import load_controller

    gains = load_controller().pid
    steady = [m.steady_state_error for m in pid]
    never = sum(m.settling_time is None for m in pid)
    settled = [m.settling_time for m in pid if m.settling_time is not None]
    segment = min(m.end - m.start for m in pid)
    text = (f"The PID (Kp = {gains.kp:g} /m, Ki = {gains.ki:g} /(m·s), Kd = {gains.kd:g} s/m on the duty "
            f"ratio: the paper's {gains.kp * 100:g}, {gains.ki * 100:g}, {gains.kd * 100:g} read as percent "
            f"duty, `docs/paper-findings.md#pid-gain-units`) leaves "
            f"{mm(min(steady))} … {mm(max(steady))} mm of steady error (paper: 0.25 mm) and never enters "
            f"the 0.1 mm band on {never} of {len(pid)} steps")
    if settled:
        text += f"; the others settle in {min(settled):.3f} … {max(settled):.3f} s (paper: > 0.3 s)"
    text += (f". Its integral time Kp/Ki = {gains.kp / gains.ki:.1f} s is long against the "
             f"{segment:.2f} s a step lasts, so the residual error is still creeping in when the next step "
             "comes (see the error panel of its figures). Read literally (duty per metre) the same numbers "
             "make a ±1 bang-bang limit cycle with about ±100 A that only happens to mimic the paper's "
             "0.25 mm (`docs/paper-findings.md#pid-gain-units`, "
             "`test_pid_gains_read_literally_give_a_bang_bang_limit_cycle`), so "
             "the PID FMU uses the percent reading.")
    return text


def _reading_sine(results: Results) -> str:
    sine = results.sine_scenarios()
    if not sine:
        return ""
    peaks = {c: r.metrics for c in results.controllers() if (r := results.get(sine[0], c)) is not None}
    if "pid" not in peaks:
        return ""
    order = sorted(peaks, key=lambda c: peaks[c].peak_error)
    pid = peaks["pid"].peak_error
    text = ("On the 4 rad/s sine the peak errors are "
            + ", ".join(f"`{c}` {mm(peaks[c].peak_error)} mm" for c in order)
            + f". The PID's {mm(pid)} mm is {pid / PAPER_PID_SINE_PEAK:.2f} times the paper's 0.6 mm "
            + ("(reproduced within ±30 %)" if pid_peak_matches(pid) else "(not reproduced)"))
    for c, what in (("default", "the observer design's"), ("paper", "the printed law's")):
        if c in peaks:
            ratio = pid / peaks[c].peak_error
            verdict = ("about the paper's factor 2" if 1.5 <= ratio <= 3.0 else
                       "far more than the paper's factor 2" if ratio > 3.0 else
                       "less than the paper's factor 2" if ratio > 1.0 else "the PID is the better one here")
            text += f"; the PID's peak is {ratio:.2f} times {what}, {verdict}"
    return text + "."


def _reading_dither(results: Results) -> str:
    pid = results.nominal_steps("pid")
    nl = {c: results.nominal_steps(c) for c in NL_VARIANTS if results.nominal_steps(c)}
    if not pid or not nl:
        return ""
    from ..control.settings import load_controller

    adc = load_controller().adc
    lsb_position = (adc.position_max - adc.position_min) / 2**adc.position_bits
    lsb_current = (adc.current_max - adc.current_min) / 2**adc.current_bits
    pid_d = statistics.median(m.dither for m in pid)
    medians = {c: statistics.median(m.dither for m in segs) for c, segs in nl.items()}
    parts = ", ".join(f"`{c}` {d:.1f} /s" for c, d in medians.items())
    lower = [c for c, d in medians.items() if d < FAR_LESS * pid_d]
    higher = [c for c, d in medians.items() if d > pid_d]
    text = (f"Dither (median over the steps): PID {pid_d:.1f} /s; {parts}. The paper's claim that the NL "
            "signal dithers far less than the PID's "
            + (f"holds here for {names(lower)}" if lower else "does not hold in these runs"))
    verb = "dithers" if len(higher) == 1 else "dither"
    text += f"; {names(higher)} {verb} more than the PID." if higher else "."
    text += (" Caution: these FMU runs have no sensor noise. The controller FMUs' ADC quantizes the "
             f"position ({lsb_position * 1e6:.1f} µm steps) and the current ({lsb_current * 1e3:.0f} mA), "
             "but the sensors are ideal, so the dither here comes from quantization, friction and the "
             "controllers' own dynamics, and a PID holding a constant error hardly moves its output. The "
             "controllers' FMUs can add seeded sensor noise (`sensor_noise`, 2 µm and 50 mA rms before "
             "the ADC)")
    noisy = results.noisy_dither
    if noisy:
        text += (f"; with it, on {NOISE_SCENARIO}, the median dither is "
                 + ", ".join(f"`{c}` {d:.1f} /s" for c, d in noisy.items())
                 + " (figures in `sensor-noise/`). The design study expected the observer design's price "
                 "to be about 12 /s against 5 /s (`docs/paper-findings.md#control-dither`).")
    else:
        text += (". The design study expected the observer design's price to be about 12 /s against 5 /s "
                 "(`docs/paper-findings.md#control-dither`).")
    if "default" in medians and "default" not in lower:
        with_noise = (" nor with noise (" + ("less" if noisy["default"] < noisy["pid"] else "more")
                      + f": {noisy['default']:.1f} against {noisy['pid']:.1f} /s)") if noisy else ""
        text += (" So for the observer design the paper's \"far less\" is borne out neither here ("
                 + ("more" if "default" in higher else "not far less") + " than the PID)" + with_noise
                 + ": its faster, model-based correction costs dither.")
    return text


def _reading_robustness(results: Results) -> str:
    rows = [r for r in robustness_rows(results) if r[0] != Mismatch()]
    if not rows:
        return ""
    sentences = []
    for mismatch in dict.fromkeys(r[0] for r in rows):
        group = [(c, s) for m, c, s, _ in rows if m == mismatch]
        keep = [c for c, s in group if s.spec]
        lose = [c for c, s in group if not s.spec]
        if keep:
            sentence = f"With {mismatch.label()} the spec holds for {names(keep)}"
            sentence += f" and fails for {names(lose)}" if lose else ""
        else:
            sentence = f"With {mismatch.label()} the spec fails for every controller"
        d = next((s for c, s in group if c == "default"), None)
        if d is not None:
            sentence += (f" (`default`: settling {seconds_unit(d.settling)}, overshoot {mm(d.overshoot)} mm, "
                         f"steady {mm(d.steady)} mm)")
        sentences.append(sentence + ".")
    text = "Robustness (" + names([s for s in ROBUSTNESS_SCENARIOS if s in results.scenarios()]) + "): "
    text += " ".join(sentences)
    unknown = [r for r in rows if r[0].battery_voltage is not None and not r[0].battery_measured]
    measured = [r for r in rows if r[0].battery_voltage is not None and r[0].battery_measured
                and any(r[0].battery_voltage == u[0].battery_voltage for u in unknown)]
    du = next((s for m, c, s, _ in unknown if c == "default"), None)
    dm = next((s for m, c, s, _ in measured if c == "default"), None)
    if du is not None and dm is not None:
        vbat = unknown[0][0].battery_voltage
        text += (f" The battery voltage matters through B = b2·vbat/La and fs: at {vbat:g} V unknown to it, "
                 f"`default` estimates the voltage online and settles in {seconds_unit(du.settling)} with "
                 f"{mm(du.overshoot)} mm overshoot; measuring it, {seconds_unit(dm.settling)} and "
                 f"{mm(dm.overshoot)} mm (assuming 12 V instead overshoots 0.54 mm: "
                 "`docs/paper-findings.md#battery-voltage`).")
    return text
