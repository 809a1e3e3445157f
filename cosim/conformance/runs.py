"""The runs of the dynamic rules lifecycle, step-sizes and finite-outputs: one run as a master makes it
(`_simulate`: setupExperiment, initialization with the start inputs, doSteps over the DefaultExperiment,
every status checked, every Real output finite, the independent variable at the communication point),
at the default step (`step_lifecycle`) and at coarser multiples of it (`step_step_sizes`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from fmpy.fmi2 import (
    fmi2Boolean,
    fmi2Integer,
    fmi2Real,
    fmi2ValueReference,
)

from ..fmi.status import DISCARD, OK, WARNING, status_name
from . import rules
from .target import (
    ELEMENTS,
    NO_INIT,
    NO_INSTANCE,
    RUN_FAILED,
    CheckedInstance,
    Emit,
    FatalStatus,
    Plan,
    Target,
)

COARSER = (10, 100)  # step-sizes: these multiples of the default step ...
MIN_COARSE_STEPS = 10  # ... where they give at least this many steps over the span
TIME_TOLERANCE = 1e-9  # the independent variable may differ from the point by 1e-9*(1+|t|)


@dataclass
class RunOutcome:
    """What one run (`_simulate`) did: `failed` the failing call and the message ("" if none)."""

    plan: Plan
    done: int = 0  # the steps completed
    warnings: int = 0  # calls that returned fmi2Warning
    failed: tuple[str, str] = ("", "")
    init_failed: bool = False  # the call that failed was one of the initialization
    discard: str = ""  # a doStep returned fmi2Discard: where (the run ended there)
    non_finite: str = ""  # the first Real output that was NaN or infinite: which, when
    time_off: str = ""  # the first time the independent variable was not the communication point


def _at_step(plan: Plan, k: int) -> str:
    return f"at t = {plan.point(k - 1):.9g} s (step {k} of {plan.steps}, h = {plan.h:g} s)"


def _simulate(t: Target, inst: CheckedInstance, plan: Plan) -> RunOutcome:
    """One run of `plan` on `inst` as a master makes it: setupExperiment (the plan's start, the
    DefaultExperiment's stop time and tolerance where it gives them), initialization with the start
    inputs, the doSteps with the inputs set before each, every Real, Integer and Boolean output read
    after initialization and each step (Real ones checked finite, the independent variable against the
    communication point), fmi2Terminate. Every status is checked; the instance is the caller's to
    free."""
    out, at, tol, stop = RunOutcome(plan), t.progress.at, t.tolerance, t.stop_time

    def failed(function: str, status: int, when: str = "") -> RunOutcome:
        out.failed = (function, f"returned {status_name(status)}{when}{inst.detail()}")
        return out

    def buffers(ctype, refs):  # ctypes arguments built once per run: the hot loop only calls
        return (fmi2ValueReference * len(refs))(*refs), len(refs), (ctype * len(refs))()

    inputs = buffers(fmi2Real, list(t.excitation)) if t.excitation else None
    if inputs:
        inputs[2][:] = list(t.excitation.values())
    outputs = buffers(fmi2Real, t.real_outputs) if t.real_outputs else None
    typed = [
        (f"fmi2Get{kind}", buffers({"Integer": fmi2Integer, "Boolean": fmi2Boolean}[kind], refs))
        for kind, refs in t.typed_outputs.items() if refs
    ]
    clock = buffers(fmi2Real, [t.independent[1]]) if t.independent else None

    def observe(k: int) -> bool:
        """Read the outputs after step k (0: initialization); False if a read failed."""
        nonlocal clock

        def when() -> str:
            if not k:
                return f"after initialization (t = {plan.start:.9g} s)"
            return f"after the step to t = {plan.point(k):.9g} s (step {k} of {plan.steps}, h = {plan.h:g} s)"

        if outputs:
            if (status := inst.call("fmi2GetReal", *outputs)) > WARNING:
                failed("fmi2GetReal", status, f" for the outputs {when()}")
                return False
            if not out.non_finite:
                for name, value in zip(t.real_output_names, outputs[2], strict=True):
                    if not math.isfinite(value):
                        out.non_finite = f"{name} = {value} {when()}"
                        break
        for function, args in typed:
            if (status := inst.call(function, *args)) > WARNING:
                failed(function, status, f" for the outputs {when()}")
                return False
        if clock and not out.time_off:
            if inst.call("fmi2GetReal", *clock) != OK:  # the FMU does not give its time: not checked
                clock = None
                return True
            value, point = clock[2][0], plan.point(k)
            if not abs(value - point) <= TIME_TOLERANCE * (1 + abs(point)):
                out.time_off = f"{t.independent[0]} = {value:.17g} s {when()}, not the communication point"
        return True

    for function, args in (
        ("fmi2SetupExperiment", (int(tol is not None), tol or 0.0, plan.start, int(stop is not None),
                                 stop or 0.0)),
        ("fmi2EnterInitializationMode", ()),
        ("fmi2SetReal", inputs),
        ("fmi2ExitInitializationMode", ()),
    ):
        if args is None:  # no inputs to set
            continue
        at(function)
        if (status := inst.call(function, *args)) > WARNING:
            out.init_failed = True
            return failed(function, status, " (the inputs)" * (function == "fmi2SetReal"))
        out.warnings += status == WARNING
    if not observe(0):
        return out
    for k in range(1, plan.steps + 1):
        time, until = plan.point(k - 1), plan.point(k)
        if inputs and (status := inst.call("fmi2SetReal", *inputs)) > WARNING:
            return failed("fmi2SetReal", status, f" before step {k} (t = {time:.9g} s)")
        at(f"fmi2DoStep {_at_step(plan, k)}")
        status = inst.step(time, until - time)
        if status == DISCARD:
            out.discard = _at_step(plan, k) + inst.detail()
            break
        if status > WARNING:
            return failed("fmi2DoStep", status, f" {_at_step(plan, k)}")
        out.warnings += status == WARNING
        out.done = k
        at(f"fmi2Get... of the outputs after step {k} (t = {until:.9g} s)")
        if not observe(k):
            return out
    at("fmi2Terminate")
    if (status := inst.call("fmi2Terminate")) > WARNING:
        return failed("fmi2Terminate", status)
    at("fmi2FreeInstance")
    return out


def _h(name: str, h: float) -> str:
    """The element of a run's finding: `name (h = 0.001 s)`."""
    return f"{name} (h = {h:g} s)"


def _report_run(t: Target, emit: Emit, rule: str, out: RunOutcome, element: str, done: str) -> None:
    """The findings of one run for `rule` (lifecycle or step-sizes) and for finite-outputs: each problem
    a finding (fmi2Discard and a wrong time with the warning severity), else one that says `done`.
    `element` names the rule's findings ("": the failing call's name, as lifecycle's do)."""
    plan, problems = out.plan, []
    function, message = out.failed
    # at a coarser step than the default, a refusal is a status 4.2.2 allows (the master may retry
    # with another step size): info, shown; at the default step the run must go through
    refused = rules.INFO if rule == "step-sizes" else ""
    if function:
        text = message if not element else f"{function} {message}"
        problems.append((function, f"{text}: refused, as 4.2.2 allows" if refused else text, refused))
    if out.discard:
        problems.append(("fmi2DoStep", f"fmi2DoStep returned fmi2Discard {out.discard}: the run ends there",
                         refused or rules.WARNING))
    if out.time_off:
        problems.append((f'ScalarVariable "{t.independent[0]}"', out.time_off, rules.WARNING))
    for name, text, severity in problems:
        emit(element or name, rule, text, False, severity=severity)
    if not problems:
        warnings = f" ({out.warnings} fmi2Warning)" if out.warnings else ""
        emit(element or ELEMENTS[rule], rule, f"{done}: all fmi2OK{warnings}", True)
    finite = _h(ELEMENTS["finite-outputs"], plan.h)
    if out.init_failed:
        emit(finite, "finite-outputs", f"not run: the initialization failed ({rule}, counted there)", False,
             not_run=True)
    elif out.non_finite:
        emit(finite, "finite-outputs", out.non_finite, False)
    elif not t.real_outputs:
        emit(finite, "finite-outputs", "not applicable: the FMU has no Real outputs", True)
    else:
        ended = f" (the run ended at step {out.done + 1}: {rule})" if out.done < plan.steps else ""
        emit(finite, "finite-outputs",
             f"{len(t.real_outputs)} Real outputs finite after initialization and each of the {out.done} "
             f"steps{ended}", True)


def _describe(t: Target, plan: Plan) -> str:
    return f"{plan.steps} steps of {plan.h:g} s over {plan.start:g}..{plan.end:g} s"


def step_lifecycle(t: Target, emit: Emit) -> None:
    """The default run: instantiate .. free (rules lifecycle and finite-outputs)."""
    plan = t.plan
    finite = _h(ELEMENTS["finite-outputs"], plan.h)
    t.progress.context("lifecycle", [("lifecycle", ELEMENTS["lifecycle"]), ("finite-outputs", finite)])
    t.progress.at("fmi2Instantiate")
    try:
        inst = t.instance("lifecycle")
    except RuntimeError as exc:
        emit("fmi2Instantiate", "lifecycle", str(exc), False)
        t.learn(NO_INSTANCE, "fmi2Instantiate returned NULL in lifecycle (counted there)")
        emit(finite, "finite-outputs", t.no_instance(exc), False, not_run=True)
        return
    try:
        out = _simulate(t, inst, plan)
        function, message = out.failed
        if out.init_failed:
            brief = message.split(" (FMU log")[0]
            t.learn(NO_INIT, f"{function} {brief} in lifecycle (counted there)")
        if function:
            t.learn(RUN_FAILED, f"the run at the default step failed in lifecycle ({function}, "
                    "counted there)")
        setup = ", ".join((f"start {plan.start:g} s",
                           f"stop {t.stop_time:g} s" if t.stop_time is not None else "no stop time",
                           *([f"tolerance {t.tolerance:g}"] if t.tolerance is not None else [])))
        _report_run(
            t, emit, "lifecycle", out, "",
            f"instantiate, setupExperiment ({setup}), "
            "initialization, "
            f"{_describe(t, plan)} ({t.plan_note}), terminate, free",
        )
    finally:
        inst.free()
        if inst.fatal:
            raise FatalStatus


def step_step_sizes(t: Target, emit: Emit) -> None:
    """The default run again at COARSER multiples of the step that give MIN_COARSE_STEPS steps or more
    (rules step-sizes and finite-outputs, a finding each per step size)."""
    base = t.plan
    span = base.end - base.start
    plans = [Plan.over(base.start, span, m * base.h) for m in COARSER]
    plans = [p for p in plans if p.steps >= MIN_COARSE_STEPS]
    if not plans:
        emit(ELEMENTS["step-sizes"], "step-sizes",
             f"not applicable: {span:g} s at {COARSER[0]} times the step ({COARSER[0] * base.h:g} s) are "
             f"fewer than {MIN_COARSE_STEPS} steps", True)
        return
    known = next((t.facts[fact] for fact in (NO_INSTANCE, NO_INIT, RUN_FAILED) if fact in t.facts), "")
    for plan in plans:
        element, finite = _h("fmi2DoStep", plan.h), _h(ELEMENTS["finite-outputs"], plan.h)
        if known:
            emit(element, "step-sizes", f"not run: {known}", False, not_run=True)
            emit(finite, "finite-outputs", f"not run: {known}", False, not_run=True)
            continue
        t.progress.context("step-sizes", [("step-sizes", element), ("finite-outputs", finite)])
        t.progress.at("fmi2Instantiate")
        try:
            inst = t.instance(f"step-sizes-{plan.h:g}")
        except RuntimeError as exc:
            emit(element, "step-sizes", t.no_instance(exc), False, not_run=True)
            emit(finite, "finite-outputs", t.no_instance(exc), False, not_run=True)
            continue
        try:
            _report_run(t, emit, "step-sizes", _simulate(t, inst, plan), element,
                        f"{_describe(t, plan)} ({round(plan.h / base.h)} times the default step)")
        finally:
            inst.free()
            if inst.fatal:
                raise FatalStatus


