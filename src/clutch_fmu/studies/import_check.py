"""The numbers a user should see for step-0-10-11-0 when the all-C loop runs in another tool.

README.md, section "In Dymola, Simulink, OMSimulator", holds the tables `import_check_text` writes,
between the markers BEGIN and END; tests/studies/test_import_check.py runs the loop afresh and asserts
the README's text is what it gives. After a change that moves them: `python -m
clutch_fmu.studies.import_check` prints the new tables (paste them between the markers).

The run is what a user sets up: clutch_loop_c.ssd (TripleStepControllerC, ClutchActuatorC) with every
parameter at its FMU default (the plant at rest at 0 mm), 1 ms communication steps, the scenario's
reference (0 mm, 10 mm at 0.05 s, 11 mm at 0.45 s, 0 mm at 0.85 s) into the controller's position_ref.
Two orderings, because tools differ in the order they exchange values and the loop's numbers depend
on it: Gauss-Seidel (the plant's outputs of an instant reach the controller before it samples) and
Jacobi (every FMU steps, then all values are exchanged: the controller sees the previous instant's).
The co-simulation FMUs integrate inside each step, so a host's own solver settings do not enter: a
host with the same ordering and step gives these numbers to the digits shown.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .metrics import SegmentMetrics, rise_time, segment_metrics
from .scenarios import load_scenario

SCENARIO = "step-0-10-11-0"
ORDERINGS = {"gauss-seidel": "Gauss-Seidel", "jacobi": "Jacobi"}
CHECK_TIMES = (0.06, 0.08, 0.10, 0.15, 0.30, 0.47, 0.60, 0.90, 1.00, 1.25)  # s: in each phase of the run
BEGIN = "<!-- import-check: begin (written by python -m clutch_fmu.studies.import_check) -->"
END = "<!-- import-check: end -->"


@dataclass(frozen=True)
class CheckRun:
    """One ordering's run: time [s], position [m], duty u [1], and each step's metrics and rise time."""

    time: np.ndarray
    position: np.ndarray
    u: np.ndarray
    segments: list[SegmentMetrics]
    rise_times: list[float | None]  # s, 10-90 %

    def at(self, t: float) -> tuple[float, float]:
        """(position [m], u) at the communication point t [s]."""
        k = int(np.flatnonzero(np.isclose(self.time, t, rtol=0.0, atol=1e-9))[0])
        return float(self.position[k]), float(self.u[k])


def check_runs(fmu_dir: Path | None = None, system_file: str | Path | None = None,
               reference_factor: float = 1.0) -> dict[str, CheckRun]:
    """The scenario through the all-C loop, once per ordering, every start value the FMUs' own:
    models/systems/clutch_loop_c.ssd with the FMUs of `fmu_dir` (default the project's build, built
    when stale), or `system_file` as it is (its FMUs where its sources say: a no-Python folder's).
    `reference_factor` scales the reference (a test's perturbation: which digits survive another
    host's rounding)."""
    from cosim.master.system import System

    from ..build import ensure_built
    from .experiment import load_loop, loop_fmus

    scenario = load_scenario(SCENARIO)
    if system_file is not None:
        system = System.load(system_file)
    else:
        system = load_loop("default", ensure_built(fmu_dir, loop_fmus("default", all_c=True)), all_c=True)
    runs = {}
    with system:
        for algorithm in ORDERINGS:
            data = system.run(scenario.stop_time,
                              inputs={"position_ref": lambda x: reference_factor * scenario.reference(x)},
                              record=["position", "u"], algorithm=algorithm).data
            t, y, u = data["time"], data["position"], data["u"]
            r = np.array([scenario.reference(x) for x in t])
            segments = scenario.segments()
            runs[algorithm] = CheckRun(t, y, u, segment_metrics(t, r, y, u, segments),
                                       [rise_time(t, y, s) for s in segments])
    return runs


def _seconds(value: float | None) -> str:
    return "never" if value is None else f"{value:.3f}"


def import_check_text(runs: dict[str, CheckRun]) -> str:
    """The README's two tables (positions and duty at CHECK_TIMES; each step's metrics), one column
    pair per ordering, with the markers: mm to 1 um, the duty to 0.001, times to 1 ms."""
    names = list(ORDERINGS)
    head = " | ".join(f"{ORDERINGS[a]}: position [mm] | {ORDERINGS[a]}: u [1]" for a in names)
    lines = [BEGIN, "", f"| t [s] | {head} |", "|---" * (1 + 2 * len(names)) + "|"]
    for t in CHECK_TIMES:
        cells = []
        for a in names:
            y, u = runs[a].at(t)
            cells += [f"{y * 1e3:.3f}", f"{u:.3f}"]
        lines.append(f"| {t:.2f} | " + " | ".join(cells) + " |")
    lines += ["", "| step at [s] | to [mm] | ordering | rise 10-90 % [s] | settling [s] | overshoot [mm] "
              "| steady error [mm] |", "|---|---|---|---|---|---|---|"]
    first = runs[names[0]]
    for k, seg in enumerate(first.segments):
        for a in names:
            m, rise = runs[a].segments[k], runs[a].rise_times[k]
            lines.append(f"| {seg.start:.2f} | {seg.target * 1e3:.0f} | {ORDERINGS[a]} | {_seconds(rise)} | "
                         f"{_seconds(m.settling_time)} | {m.overshoot * 1e3:.3f} | "
                         f"{m.steady_state_error * 1e3:.3f} |")
    lines += ["", END]
    return "\n".join(lines)


def readme_block(text: str) -> str:
    """The text between BEGIN and END (both included) of a README; ValueError if they are missing."""
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"README: no block between {BEGIN!r} and {END!r}")
    return text[start:end + len(END)]


if __name__ == "__main__":
    sys.stdout.write(import_check_text(check_runs()) + "\n")
