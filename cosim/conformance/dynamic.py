"""Dynamic conformance rules of an FMI 2.0 co-simulation FMU: its binary driven through fmpy's FMU2Slave.

The FMU is extracted with `cosim.ssp.archive.safe_extract` and its description read with
`cosim.fmi.description`; every instance is a `cosim.fmi.instance.Instance` (its messages are kept for
the findings, its log sink is released when it is freed). One library handle stays loaded for the whole
check, so instances are made and freed on a loaded library, as a master does.

The steps, in the order they run (`STEPS`): binary-interface; lifecycle (one run as a master makes it:
instantiate, setupExperiment with the DefaultExperiment, initialization with the start inputs, doSteps
over the DefaultExperiment, or 1 s without a stopTime, at its stepSize, or span/500 without one, at
most `MAX_STEPS` steps; terminate, free; every status checked, every Real output finite after every
step, the independent variable equal to the communication point); step-sizes (the same run at coarser
multiples of the step); guid-checked; the probes of calls the standard forbids the master; the FMU
state; and last the instantiate/free cycles (a licence limit of instances per process then costs only
repeated-instantiate, not the rules before it).

No cascades: a rule that needs an instance, an initialized instance or a working run is "not run"
(`not_run=True`, the reason in the message) when an earlier rule already counted that failure. What
one step learns for the later ones (the facts `NO_INSTANCE`, `NO_INIT`, `RUN_FAILED`) travels to the
next child process with `--facts`.

`check_dynamic` runs the steps in a child process (`python -m cosim.conformance.dynamic`, through
`cosim.conformance.child`): a crash or a hang of the FMU then becomes a finding of the step it happened
in (the rule in progress fails, naming the call and the time from a progress record the child keeps in
a shared memory map; the step's other pending rules are not run) instead of ending the checker, and the
remaining steps run in a fresh process. Steps report through a JSON-lines file. An fmi2Fatal status also
ends the process (FMI 2.0: after fmi2Fatal no function of the FMU may be called), and the remaining
steps continue in a fresh one.

The steps live in `target` (the FMU under check), `runs` (lifecycle, step-sizes, finite-outputs)
and `probes` (the other rules); this module orders them (`STEPS`) and isolates them.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .child import exit_reason, run_module, stderr_summary
from .probes import (
    CYCLE_RULES,
    PROBES,
    probe_step,
    step_binary_interface,
    step_fmu_state,
    step_guid_checked,
    step_instantiate_free,
)
from .runs import step_lifecycle, step_step_sizes
from .target import (
    ELEMENTS,
    RUN_FAILED,
    Emit,
    FatalStatus,
    Progress,
    Target,
)

CHILD_TIMEOUT = 300.0

# step -> the rules it reports, in the order the steps run (a crash in a step fails the rule in progress,
# the step's other pending rules are not run)
STEPS: dict[str, tuple[str, ...]] = {
    "binary-interface": ("binary-interface",),
    "lifecycle": ("lifecycle", "finite-outputs"),
    "step-sizes": ("step-sizes", "finite-outputs"),
    "guid-checked": ("guid-checked",),
    "wrong-state-doStep": ("wrong-state-doStep",),
    "invalid-vr-getReal": ("invalid-vr-getReal",),
    "invalid-vr-setReal": ("invalid-vr-setReal",),
    "invalid-step-size": ("invalid-step-size",),
    "fmu-state": ("fmu-state-identity", "fmu-state-serialize"),
    "instantiate-free": CYCLE_RULES,
}
DYNAMIC_RULES = tuple(dict.fromkeys((*(rule for rules in STEPS.values() for rule in rules), "clean-exit")))


_FUNCTIONS: dict[str, Callable[[Target, Emit], object]] = {
    "binary-interface": step_binary_interface,
    "lifecycle": step_lifecycle,
    "step-sizes": step_step_sizes,
    "guid-checked": step_guid_checked,
    **{rule: probe_step(rule) for rule in PROBES},
    "fmu-state": step_fmu_state,
    "instantiate-free": step_instantiate_free,
}
STEP_FUNCTIONS = {step: _FUNCTIONS[step] for step in STEPS}  # in the order of STEPS


def _not_run(emit: Emit, steps, reason: str) -> None:
    """Report every rule of `steps` not run, for `reason`."""
    for step in steps:
        for rule in STEPS[step]:
            emit(ELEMENTS.get(rule, step), rule, f"not run: {reason}", False, not_run=True)


def run_steps(
    fmu: Path,
    workdir: Path,
    emit: Emit,
    skip: frozenset[str] = frozenset(),
    progress: Callable[[str, str], None] = lambda step, event: None,
    facts: dict[str, str] | None = None,
    progress_file: Path | None = None,
    on_fact: Callable[[str, str], None] = lambda fact, reason: None,
) -> str:
    """Run the dynamic steps not in `skip`: "complete", "fatal" (an fmi2Fatal ended them) or "stopped"
    (the binary is unusable: the remaining steps are reported not run). `facts`: what earlier steps
    learnt (fact -> reason), `on_fact` told what these learn; `progress_file`: where the child keeps its
    `Progress`."""
    todo = [step for step in STEPS if step not in skip]
    try:
        t = Target(fmu, workdir, facts, Progress(progress_file) if progress_file else None)
    except Exception as exc:  # extraction or the description failed (the static rules say why)
        emit(
            "binaries/linux64",
            "binary-interface",
            f"the FMU cannot be prepared: {type(exc).__name__}: {exc}",
            False,
        )
        _not_run(emit, [s for s in todo if s != "binary-interface"], "the FMU cannot be prepared "
                 "(binary-interface, counted there)")
        return "stopped"
    t.on_fact = on_fact
    try:
        for index, step in enumerate(todo):
            progress(step, "start")
            t.progress.context(step, [])
            try:
                result = STEP_FUNCTIONS[step](t, emit)
            except FatalStatus:
                progress(step, "end")
                return "fatal"
            except Exception as exc:  # the checker could not drive the FMU through the step: a finding
                for rule in STEPS[step]:
                    emit(
                        ELEMENTS.get(rule, step),
                        rule,
                        f"could not be checked: {type(exc).__name__}: {exc}",
                        False,
                    )
                result = None
            progress(step, "end")
            if step == "binary-interface" and result is False:
                _not_run(emit, todo[index + 1 :], "the binary is unusable (binary-interface, counted there)")
                return "stopped"
        return "complete"
    finally:
        t.close()


# -- isolation: the steps in a child process ----------------------------------------------------------
def check_dynamic(fmu: Path, emit: Emit, timeout: float = CHILD_TIMEOUT, isolate: bool = True) -> None:
    """Run every dynamic step on `fmu`, reporting through `emit`; in child processes unless not `isolate`
    (each child at most `timeout` s)."""
    fmu = Path(fmu).resolve()
    with tempfile.TemporaryDirectory(prefix="cosim-check-") as tmp:
        if not isolate:
            _check_in_process(fmu, Path(tmp), emit)
            return
        done: set[str] = set()
        facts: dict[str, str] = {}
        for attempt in range(len(STEPS)):
            if _check_in_child(fmu, Path(tmp), attempt, done, facts, emit, timeout):
                return


def _check_in_process(fmu: Path, workdir: Path, emit: Emit) -> None:
    """The steps in this process; after an fmi2Fatal the steps not run are reported not run."""
    ran: set[str] = set()
    outcome = run_steps(fmu, workdir, emit, progress=lambda step, event: ran.add(step))
    if outcome == "fatal":  # FMI 2.0: nothing may be called after fmi2Fatal, in this process
        _not_run(emit, [s for s in STEPS if s not in ran],
                 "an earlier call returned fmi2Fatal (check in a child process to run it)")


@dataclass
class _Attempt:
    """What one child reported through its results file."""

    current: str | None = None  # the step it was in when it ended (None: between steps)
    ended: set[str] = field(default_factory=set)  # the steps it finished
    reported: set[tuple[str, str]] = field(default_factory=set)  # (rule, element) reported in `current`
    outcome: str | None = None  # complete | fatal | stopped, None if it died


def _check_in_child(fmu: Path, tmp: Path, attempt: int, done: set[str], facts: dict[str, str], emit: Emit,
                    timeout: float) -> bool:
    """One child runs the steps not `done` (updated) knowing `facts` (updated); True when nothing is left
    to run."""
    results, progress = tmp / f"results{attempt}.jsonl", tmp / f"progress{attempt}"
    child = run_module(
        "cosim.conformance.dynamic",
        [str(fmu), str(results), str(tmp / f"run{attempt}"), "--skip", ",".join(sorted(done)),
         "--facts", json.dumps(facts), "--progress", str(progress)],
        timeout,
    )
    seen = _read_results(results, emit, facts)
    done |= seen.ended
    tail = stderr_summary(child.stderr)
    stderr = f" (stderr: {tail})" if tail else ""
    if seen.outcome in ("complete", "stopped"):
        clean = child.returncode == 0
        emit(
            "process exit",
            "clean-exit",
            "the host process exited with status 0"
            if clean
            else f"the host process failed at exit ({exit_reason(child.returncode, timeout)})" + stderr,
            clean,
        )
        return True
    if seen.outcome != "fatal":  # the process died or hung in `current`
        step = seen.current or next(s for s in STEPS if s not in done)
        _report_death(step, seen, Progress.read(progress), exit_reason(child.returncode, timeout), stderr,
                      emit, facts)
        done.add(step)
    return all(step in done for step in STEPS)


def _report_death(step: str, seen: _Attempt, where: dict, why: str, stderr: str, emit: Emit,
                  facts: dict[str, str]) -> None:
    """A child died (crashed or hung) in `step`: the rule in progress fails, naming the call in progress
    (`where`, the child's last `Progress`), the step's other pending rules are not run."""
    current = where if where.get("step") == step else {}
    pending = [(rule, element) for rule, element in current.get("pending", [])
               if (rule, element) not in seen.reported]
    if not current.get("pending"):  # the step keeps no pending list: its rules not reported yet
        reported = {rule for rule, _ in seen.reported}
        pending = [(rule, ELEMENTS.get(rule, step)) for rule in STEPS[step] if rule not in reported]
    if not pending:
        return
    place = f" in {current['at']}" if current.get("at") else f" in step {step}"
    (first, element), *rest = pending
    emit(element, first, f"{why}{place}{stderr}", False)
    for rule, other in rest:
        emit(other, rule, f"not run: {why}{place} ({first}, counted there)", False, not_run=True)
    if step == "lifecycle" and RUN_FAILED not in facts:
        facts[RUN_FAILED] = f"the run at the default step ended in lifecycle: {why} (counted there)"


def _read_results(results: Path, emit: Emit, facts: dict[str, str] | None = None) -> _Attempt:
    """Emit the findings a child wrote, add the facts it learnt to `facts`, and say how far it got."""
    seen = _Attempt()
    for line in results.read_text().splitlines() if results.is_file() else []:
        record = json.loads(line)
        if "finding" in record:
            element, rule, message, passed = record["finding"]
            emit(element, rule, message, passed, record.get("values"), severity=record.get("severity", ""),
                 not_run=bool(record.get("not_run", False)))
            seen.reported.add((rule, element))
        elif "fact" in record:
            if facts is not None:
                facts.setdefault(record["fact"], record["reason"])
        elif record.get("event") == "start":
            seen.current = record["step"]
            seen.reported = set()
        elif record.get("event") == "end":
            seen.ended.add(record["step"])
            seen.current = None
        elif record.get("event") in ("complete", "fatal", "stopped"):
            seen.outcome = record["event"]
    return seen


def _child(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.conformance.dynamic")
    parser.add_argument("fmu", type=Path)
    parser.add_argument("results", type=Path)
    parser.add_argument("workdir", type=Path)
    parser.add_argument("--skip", default="")
    parser.add_argument("--facts", default="{}", help="what earlier steps learnt, JSON {fact: reason}")
    parser.add_argument("--progress", type=Path, help="the file the child keeps its progress in")
    args = parser.parse_args(argv)
    with open(args.results, "w", encoding="utf-8") as out:

        def write(record: dict) -> None:
            out.write(json.dumps(record) + "\n")
            out.flush()

        def emit(
            element: str, rule: str, message: str, passed: bool, values: dict | None = None, *,
            severity: str = "", not_run: bool = False,
        ) -> None:
            write({"finding": [element, rule, message, bool(passed)], "values": values,
                   "severity": severity, "not_run": bool(not_run)})

        outcome = run_steps(
            args.fmu,
            args.workdir,
            emit,
            frozenset(filter(None, args.skip.split(","))),
            lambda step, event: write({"event": event, "step": step}),
            facts=json.loads(args.facts),
            progress_file=args.progress,
            on_fact=lambda fact, reason: write({"fact": fact, "reason": reason}),
        )
        write({"event": outcome})
    return 0  # a normal exit: the FMU's exit handlers run (and `clean-exit` reports if they crash)


if __name__ == "__main__":
    sys.exit(_child())
