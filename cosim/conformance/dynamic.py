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

Leak tolerances (100 instantiate/free cycles after 10 warm-up cycles, measured in the child):
open file descriptors +0; resident memory (/proc/self/statm) +256 KiB, i.e. less than one 4 KiB page
per instance on average; Python objects tracked by the garbage collector +100, i.e. less than one per
instance, and sys.path entries +0 (these two only see FMUs that run Python code in the host's
interpreter, like pythonfmu's).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import mmap
import os
import sys
import tempfile
from collections.abc import Callable
from ctypes import CDLL, byref, c_size_t
from dataclasses import dataclass, field
from pathlib import Path

from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2Byte,
    fmi2FMUstate,
    fmi2Integer,
    fmi2Real,
    fmi2ValueReference,
)

from ..fmi.description import binary_member, model_description
from ..fmi.instance import Instance, new_slave
from ..fmi.status import DISCARD, ERROR, OK, WARNING, status_name
from ..ssp.archive import safe_extract
from . import rules
from .child import exit_reason, run_module, stderr_summary

DEFAULT_SPAN = 1.0  # s: the run's span when the DefaultExperiment has no stopTime
DEFAULT_INTERVALS = 500  # without a stepSize the step is span/500 (fmpy's default output interval)
MAX_STEPS = 20000  # steps of one run at most (a longer DefaultExperiment is shortened)
COARSER = (10, 100)  # step-sizes: these multiples of the default step ...
MIN_COARSE_STEPS = 10  # ... where they give at least this many steps over the span
WRONG_GUID = "{00000000-0000-0000-0000-000000000000}"  # guid-checked: a GUID no FMU has
TIME_TOLERANCE = 1e-9  # the independent variable may differ from the point by 1e-9*(1+|t|)
CYCLES, WARM_UP = 100, 10
# no-leak: what an instantiate/free cycle may leave behind, on average over CYCLES cycles (a
# waiver, cosim/conformance/waivers.py, may raise a limit for a known finding of a third-party part)
LEAK_LIMITS: dict[str, float] = {
    "resident_kib_per_instance": 2.56,  # 256 KiB over the 100 cycles: allocator noise
    "python_objects_per_instance": 0.5,  # gc-tracked objects: one per instance is a leak
    "sys_path_entries": 0.0,
    "open_file_descriptors": 0.0,
}
LEAK_LABELS = {  # quantity -> (what it is, its unit as printed)
    "resident_kib_per_instance": ("resident memory", " KiB per instance"),
    "python_objects_per_instance": ("Python objects", " per instance"),
    "sys_path_entries": ("sys.path entries", ""),
    "open_file_descriptors": ("open file descriptors", ""),
}
CHILD_TIMEOUT = 300.0

# Every function an FMI 2.0 co-simulation binary exports (also those it does not support: they return
# fmi2Error).
FMI2_CS_FUNCTIONS = tuple(
    f"fmi2{name}"
    for name in (
        "GetTypesPlatform",
        "GetVersion",
        "SetDebugLogging",
        "Instantiate",
        "FreeInstance",
        "SetupExperiment",
        "EnterInitializationMode",
        "ExitInitializationMode",
        "Terminate",
        "Reset",
        "GetReal",
        "GetInteger",
        "GetBoolean",
        "GetString",
        "SetReal",
        "SetInteger",
        "SetBoolean",
        "SetString",
        "GetFMUstate",
        "SetFMUstate",
        "FreeFMUstate",
        "SerializedFMUstateSize",
        "SerializeFMUstate",
        "DeSerializeFMUstate",
        "GetDirectionalDerivative",
        "SetRealInputDerivatives",
        "GetRealOutputDerivatives",
        "DoStep",
        "CancelStep",
        "GetStatus",
        "GetRealStatus",
        "GetIntegerStatus",
        "GetBooleanStatus",
        "GetStringStatus",
    )
)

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
    "instantiate-free": ("repeated-instantiate", "no-leak"),
}
DYNAMIC_RULES = tuple(dict.fromkeys((*(rule for rules in STEPS.values() for rule in rules), "clean-exit")))
CYCLE = "fmi2Instantiate/fmi2FreeInstance"
ELEMENTS = {  # the element a finding of the rule names when no single call is to blame
    "lifecycle": "fmi2Instantiate..fmi2FreeInstance",
    "finite-outputs": "Real outputs",
    "step-sizes": "fmi2DoStep",
    "guid-checked": "fmi2Instantiate",
    "repeated-instantiate": CYCLE,
    "no-leak": CYCLE,
    "wrong-state-doStep": "fmi2DoStep",
    "invalid-vr-getReal": "fmi2GetReal",
    "invalid-vr-setReal": "fmi2SetReal",
    "invalid-step-size": "fmi2DoStep",
    "fmu-state-identity": "fmi2GetFMUstate/fmi2SetFMUstate",
    "fmu-state-serialize": "fmi2SerializeFMUstate/fmi2DeSerializeFMUstate",
}
# what a step learns that the later ones need (fact -> the reason a rule that needs it gives for not
# running): lifecycle's fmi2Instantiate returned NULL, its initialization failed, its run failed
NO_INSTANCE, NO_INIT, RUN_FAILED = "no-instance", "no-init", "run-failed"

# emit(element, rule, message, passed, values=None, *, severity="", not_run=False): values, for a rule
# that measures, by quantity name; severity, a finding's own (lower) severity; not_run, the rule could not
# run (the message says why)
Emit = Callable[..., None]


class FatalStatus(Exception):
    """An FMU call returned fmi2Fatal: nothing more may be called in this process."""


class Progress:
    """Where the child is, for the parent when the child crashes or hangs: a small file mapped in memory
    (what is written survives a kill), holding the step, its pending (rule, element) pairs and the call
    in progress. Without a file, a no-op (the steps run in this process)."""

    SIZE, AT = 4096, 2048  # the file's size; where the call in progress starts

    def __init__(self, path: Path | None = None):
        self.map: mmap.mmap | None = None
        if path is not None:
            with open(path, "wb+") as f:
                f.write(b"\n" * self.SIZE)
                f.flush()
                self.map = mmap.mmap(f.fileno(), self.SIZE)

    def context(self, step: str, pending: list[tuple[str, str]]) -> None:
        """The step now running and the (rule, element) pairs it has yet to report."""
        if self.map is not None:
            data = json.dumps({"step": step, "pending": pending}).encode()[: self.AT - 1]
            self.map[: len(data) + 1] = data + b"\n"
            self.at("")

    def at(self, call: str) -> None:
        """The call in progress, in words (`fmi2DoStep at t = 0.05 s (step 51 of 500, h = 0.001 s)`)."""
        if self.map is not None:
            data = call.encode()[: self.SIZE - self.AT - 1]
            self.map[self.AT : self.AT + len(data) + 1] = data + b"\n"

    @classmethod
    def read(cls, path: Path) -> dict:
        """What the child last wrote: {"step", "pending", "at"}, or {} if it wrote nothing readable."""
        try:
            data = path.read_bytes()
            record = json.loads(data[: cls.AT].split(b"\n", 1)[0])
            record["at"] = data[cls.AT :].split(b"\n", 1)[0].decode("utf-8", "replace")
            return record
        except (OSError, ValueError):
            return {}


class CheckedInstance(Instance):
    """An instance of the target under check: `call` returns the status, never raises."""

    def __init__(self, target: Target, slave: FMU2Slave, name: str):
        self.target = target
        try:
            super().__init__(slave, name, owns_library=slave is not target.anchor)
        except RuntimeError:
            raise RuntimeError(f"fmi2Instantiate returned NULL{self.detail()}") from None

    def detail(self) -> str:
        return f" (FMU log: {' | '.join(self.log_lines()[-2:])})" if self.log else ""

    def call(self, function: str, *args) -> int:
        return self.status(function, *args)

    def init(self, inputs: bool = True) -> tuple[str, int]:
        """setupExperiment, enter, (inputs), exit: the first call not OK/Warning and its status, or
        ("", OK)."""
        t = self.target
        for function, args in (
            ("fmi2SetupExperiment", (0, 0.0, t.start_time, 0, 0.0)),
            ("fmi2EnterInitializationMode", ()),
        ):
            status = self.call(function, *args)
            if status > WARNING:
                return function, status
        if inputs and t.excitation:
            status = self.set_reals(list(t.excitation), list(t.excitation.values()))
            if status > WARNING:
                return "fmi2SetReal", status
        status = self.call("fmi2ExitInitializationMode")
        return ("fmi2ExitInitializationMode", status) if status > WARNING else ("", OK)

    def init_or_report(self, emit, rule: str, context: str = "") -> bool:
        """`init()`; if a call fails, report the rule not run: `not run: CONTEXT<call> returned <status>`
        (with the FMU's last log lines, and where lifecycle already counted it, so) and return False."""
        function, status = self.init()
        if function:
            message = f"not run: {context}{function} returned {status_name(status)}{self.detail()}"
            if NO_INIT in self.target.facts:
                message += "; as in lifecycle (counted there)"
            emit(function, rule, message, False, not_run=True)
            return False
        return True

    def get_reals(self, refs: list[int]) -> tuple[int, list[float]]:
        vr, value = (fmi2ValueReference * len(refs))(*refs), (fmi2Real * len(refs))()
        return self.call("fmi2GetReal", vr, len(refs), value), list(value)

    def set_reals(self, refs: list[int], values: list[float]) -> int:
        vr, value = (fmi2ValueReference * len(refs))(*refs), (fmi2Real * len(refs))(*values)
        return self.call("fmi2SetReal", vr, len(refs), value)

    def get_typed(self, kind: str, refs: list[int]) -> int:
        ctype = {"Integer": fmi2Integer, "Boolean": fmi2Boolean}[kind]
        vr, value = (fmi2ValueReference * len(refs))(*refs), (ctype * len(refs))()
        return self.call(f"fmi2Get{kind}", vr, len(refs), value)

    def step(self, time: float, size: float) -> int:
        return self.call("fmi2DoStep", time, size, 1)


@dataclass(frozen=True)
class Plan:
    """One run: `steps` communication steps of `h` s from `start`, the last one ending at `end` (s).
    The k-th communication point is start + k*h (no accumulated rounding)."""

    start: float
    end: float
    h: float
    steps: int

    @classmethod
    def over(cls, start: float, span: float, h: float) -> Plan:
        return cls(start, start + span, h, max(1, math.ceil(span / h - 1e-9)))

    def point(self, k: int) -> float:
        return self.end if k >= self.steps else self.start + k * self.h


class Target:
    """The extracted FMU: its interface from the model description, its default run and one loaded
    library; `facts` what earlier steps learnt (fact -> reason), `progress` where the child is."""

    def __init__(self, fmu: Path, workdir: Path, facts: dict[str, str] | None = None,
                 progress: Progress | None = None):
        self.fmu = Path(fmu)
        self.facts: dict[str, str] = dict(facts or {})
        self.progress = progress or Progress()
        self.directory = safe_extract(self.fmu, Path(workdir) / "fmu")
        md = model_description(self.directory, origin=self.fmu)
        self.md = md
        self.cs = md.coSimulation
        self.identifier = self.cs.modelIdentifier
        self.library = self.directory / binary_member(self.identifier)
        self._plan_run(md.defaultExperiment)
        variables = md.modelVariables
        outputs = [v for v in variables if v.causality == "output" and v.type == "Real"]
        self.real_outputs = [v.valueReference for v in outputs]
        self.real_output_names = [v.name for v in outputs]
        self.typed_outputs = {
            kind: [v.valueReference for v in variables if v.causality == "output" and v.type in kinds]
            for kind, kinds in (("Integer", ("Integer", "Enumeration")), ("Boolean", ("Boolean",)))
        }
        self.excitation = {
            v.valueReference: _excitation(v)
            for v in variables
            if v.causality == "input" and v.type == "Real" and v.start is not None
        }
        self.independent = next(
            ((v.name, v.valueReference) for v in variables
             if v.causality == "independent" and v.type == "Real"),
            None,
        )
        used = {v.valueReference for v in variables}
        self.unused_reference = max(used, default=-1) + 1
        if self.unused_reference >= 2**32:  # fmi2ValueReference is 32 bits: take the first gap
            self.unused_reference = next(vr for vr in range(2**32) if vr not in used)
        self.anchor: FMU2Slave | None = None
        self.on_fact: Callable[[str, str], None] = lambda fact, reason: None  # the child passes them on

    def learn(self, fact: str, reason: str) -> None:
        """Record what a step learnt for the later steps (and the later child processes)."""
        if fact not in self.facts:
            self.facts[fact] = reason
            self.on_fact(fact, reason)

    def _plan_run(self, experiment) -> None:
        """The default run (`plan`, `tolerance`, and `plan_note`, how they follow from the
        DefaultExperiment) and the default step `step_size` the probes use too."""

        def number(name: str) -> float | None:
            value = getattr(experiment, name, None) if experiment is not None else None
            return float(value) if value not in (None, "") else None

        start, stop, step = number("startTime") or 0.0, number("stopTime"), number("stepSize")
        self.tolerance = number("tolerance")
        self.stop_time = stop if stop is not None and stop > start else None  # for fmi2SetupExperiment
        if self.stop_time is not None:
            span, spanned = stop - start, "the DefaultExperiment's span"
        else:
            span, spanned = DEFAULT_SPAN, f"{DEFAULT_SPAN:g} s: no DefaultExperiment stopTime"
        if step is not None and step > 0:
            h, stepped = step, "h = the DefaultExperiment's stepSize"
        else:
            h = span / DEFAULT_INTERVALS
            stepped = (f"no DefaultExperiment stepSize: h = span/{DEFAULT_INTERVALS}, fmpy's default output "
                       "interval")
        if span / h > MAX_STEPS:
            spanned += f", shortened to {MAX_STEPS} steps (of {span:g} s)"
            span = MAX_STEPS * h
        self.start_time, self.step_size = start, h
        self.plan = Plan.over(start, span, h)
        self.plan_note = f"{spanned}; {stepped}"

    def load(self) -> None:
        if self.anchor is None:
            self.anchor = self.slave()

    def slave(self, guid: str | None = None) -> FMU2Slave:
        """A new FMU2Slave on the library (`guid`: the GUID it passes to fmi2Instantiate, default the
        description's)."""
        slave = new_slave(self.md, self.directory, "conformance")
        if guid is not None:
            slave.guid = guid
        return slave

    def instance(self, name: str, own_library: bool = False) -> CheckedInstance:
        """An instance on the anchor library (one at a time) or, `own_library`, on its own FMU2Slave."""
        self.load()
        return CheckedInstance(self, self.slave() if own_library else self.anchor, name)

    def no_instance(self, exc: Exception) -> str:
        """Why a rule is not run when its fmi2Instantiate returned NULL (`exc`)."""
        if NO_INSTANCE in self.facts:
            return f"not run: {self.facts[NO_INSTANCE]}"
        return f"not run: {exc}"

    def close(self) -> None:
        if self.anchor is not None:
            self.anchor.freeLibrary()
            self.anchor = None


def _excitation(v) -> float:
    """A value for a Real input that moves the model: a quarter of the way from its start towards its
    max (or min); its start value if it is unbounded (its meaning is unknown)."""
    start = float(v.start)
    high = float(v.max) if v.max is not None else None
    low = float(v.min) if v.min is not None else None
    if high is not None and high > start:
        return start + 0.25 * (high - start)
    if low is not None and low < start:
        return start - 0.25 * (start - low)
    return start


def _same(a: list[float], b: list[float]) -> bool:
    return len(a) == len(b) and all(
        x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True)
    )


def _max_difference(a: list[list[float]], b: list[list[float]]) -> float:
    return max(
        (abs(x - y) for ra, rb in zip(a, b, strict=False) for x, y in zip(ra, rb, strict=False)), default=0.0
    )


# -- the steps --------------------------------------------------------------------------------------
def step_binary_interface(t: Target, emit: Emit) -> bool:
    element = binary_member(t.identifier)
    if not t.library.is_file():
        emit(element, "binary-interface", "the FMU has no linux64 binary", False)
        return False
    try:
        library = CDLL(str(t.library))
    except OSError as exc:
        emit(element, "binary-interface", f"cannot be loaded: {exc}", False)
        return False
    missing = [name for name in FMI2_CS_FUNCTIONS if not hasattr(library, name)]
    if missing:
        emit(element, "binary-interface", f"does not export {', '.join(missing)}", False)
        return False
    t.load()
    version = t.anchor.fmi2GetVersion()
    platform = t.anchor.fmi2GetTypesPlatform()
    problems = []
    if version != b"2.0":
        problems.append(f"fmi2GetVersion returns {version!r}, not '2.0'")
    if platform != b"default":
        problems.append(f"fmi2GetTypesPlatform returns {platform!r}, not 'default'")
    emit(
        element,
        "binary-interface",
        "; ".join(problems) or f"exports all {len(FMI2_CS_FUNCTIONS)} FMI 2.0 co-simulation functions",
        not problems,
    )
    return not problems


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


def step_guid_checked(t: Target, emit: Emit) -> None:
    """fmi2Instantiate with a GUID that is not the description's: NULL expected."""
    rule, element = "guid-checked", ELEMENTS["guid-checked"]
    if NO_INSTANCE in t.facts:
        emit(element, rule, f"not run: {t.facts[NO_INSTANCE]}", False, not_run=True)  # with the right GUID
        return
    wrong = WRONG_GUID if t.md.guid != WRONG_GUID else WRONG_GUID.replace("0", "1")
    t.load()  # the anchor keeps the library loaded while the wrong-GUID slave loads and frees it
    t.progress.at(f"fmi2Instantiate with the GUID {wrong}")
    try:
        inst = CheckedInstance(t, t.slave(guid=wrong), rule)
    except RuntimeError as exc:
        emit(element, rule, f"with the GUID {wrong} (the description's is {t.md.guid}): {exc}", True)
        return
    try:
        emit(element, rule,
             f"with the GUID {wrong} (the description's is {t.md.guid}) it returned an instance: the FMU "
             "does not check that its modelDescription.xml and binary belong together", False)
    finally:
        inst.free()
        if inst.fatal:
            raise FatalStatus


def _resident() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):  # pragma: no cover - not Linux: the peak, which only grows
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _open_files() -> int:
    try:
        return len(os.listdir("/proc/self/fd"))
    except OSError:  # pragma: no cover - not Linux
        return 0


def step_instantiate_free(t: Target, emit: Emit) -> None:
    if t.cs.canBeInstantiatedOnlyOncePerProcess:
        for rule in STEPS["instantiate-free"]:
            emit(CYCLE, rule, "not applicable: canBeInstantiatedOnlyOncePerProcess=true", True)
        return
    t.load()

    done = 0

    def cycle() -> None:
        nonlocal done
        t.progress.at(f"instantiate/free cycle {done + 1} of {WARM_UP + CYCLES}")
        CheckedInstance(t, t.anchor, f"cycle{done + 1}").free()
        done += 1

    t.progress.context("instantiate-free", [("repeated-instantiate", CYCLE), ("no-leak", CYCLE)])
    try:
        for _ in range(WARM_UP):
            cycle()
        gc.collect()
        objects = len(gc.get_objects())  # first: the list it builds must not count as resident growth
        files, paths, rss = _open_files(), len(sys.path), _resident()
        for _ in range(CYCLES):
            cycle()
        gc.collect()
        rss, files, paths = _resident() - rss, _open_files() - files, len(sys.path) - paths
        objects = len(gc.get_objects()) - objects
    except RuntimeError as exc:
        if done == 0 and NO_INSTANCE in t.facts:  # never instantiated at all: counted in lifecycle
            for rule in STEPS["instantiate-free"]:
                emit(CYCLE, rule, f"not run: {t.facts[NO_INSTANCE]}", False, not_run=True)
            return
        emit(CYCLE, "repeated-instantiate", f"cycle {done + 1} of {WARM_UP + CYCLES}: {exc}", False)
        emit(CYCLE, "no-leak", f"not run: the instantiate/free cycles stopped at cycle {done + 1} of "
             f"{WARM_UP + CYCLES} (repeated-instantiate, counted there)", False, not_run=True)
        return
    emit(CYCLE, "repeated-instantiate", f"{WARM_UP + CYCLES} instantiate/free cycles succeeded", True)
    values = {
        "resident_kib_per_instance": round(rss / 1024 / CYCLES, 2),
        "python_objects_per_instance": round(objects / CYCLES, 2),
        "sys_path_entries": float(paths),
        "open_file_descriptors": float(files),
    }
    passed, message = leak_verdict(values, LEAK_LIMITS)
    emit(CYCLE, "no-leak", f"{CYCLES} cycles after {WARM_UP} warm-up: {message}", passed, values)


def leak_verdict(values: dict[str, float], limits: dict[str, float]) -> tuple[bool, str]:
    """Whether the measured growth `values` is within `limits`, and the message that says so."""
    text = ", ".join(
        f"{LEAK_LABELS[name][0]} {value:+g}{LEAK_LABELS[name][1]} (limit {limits[name]:g})"
        for name, value in values.items()
    )
    bad = [LEAK_LABELS[name][0] for name, value in values.items() if value > limits[name]]
    return not bad, text + (f": {', '.join(bad)} beyond the limit" if bad else "")


def _probe(
    t: Target, emit: Emit, rule: str, initialize: bool, action: Callable[[CheckedInstance], int], what: str
) -> None:
    element = ELEMENTS[rule]
    t.progress.at("fmi2Instantiate")
    try:
        inst = t.instance(rule)
    except RuntimeError as exc:
        emit("fmi2Instantiate", rule, t.no_instance(exc), False, not_run=True)
        return
    try:
        if initialize:
            t.progress.at("initialization")
            if not inst.init_or_report(emit, rule):
                return
        t.progress.at(what)
        status = action(inst)
        passed = status >= ERROR
        emit(
            element,
            rule,
            f"{what}: {status_name(status)}"
            + ("" if passed else ", expected fmi2Error or fmi2Fatal")
            + (inst.detail() if passed else ""),
            passed,
        )
    finally:
        inst.free()
        if inst.fatal:
            raise FatalStatus


# the calls in a wrong state or with wrong arguments: rule -> (initialize first, the call, what it is)
PROBES: dict[str, tuple[bool, Callable[[Target, CheckedInstance], int], Callable[[Target], str]]] = {
    "wrong-state-doStep": (
        False,
        lambda t, i: i.step(t.start_time, t.step_size),
        lambda t: "fmi2DoStep right after fmi2Instantiate (before initialization)",
    ),
    "invalid-vr-getReal": (
        True,
        lambda t, i: i.get_reals([t.unused_reference])[0],
        lambda t: f"fmi2GetReal of value reference {t.unused_reference} (no variable has it), "
        "after initialization",
    ),
    "invalid-vr-setReal": (
        True,
        lambda t, i: i.set_reals([t.unused_reference], [0.0]),
        lambda t: f"fmi2SetReal of value reference {t.unused_reference} (no variable has it), "
        "after initialization",
    ),
    "invalid-step-size": (
        True,
        lambda t, i: i.step(t.start_time, -t.step_size),
        lambda t: f"fmi2DoStep with communicationStepSize = {-t.step_size:g} s",
    ),
}


def probe_step(rule: str) -> Callable[[Target, Emit], None]:
    """The step that runs the probe of `rule` (PROBES)."""
    initialize, call, what = PROBES[rule]

    def step(t: Target, emit: Emit) -> None:
        _probe(t, emit, rule, initialize, lambda i: call(t, i), what(t))

    return step


def _run(inst: CheckedInstance, t: Target, time: float, steps: int) -> tuple[str, list[list[float]]]:
    """`steps` steps from `time` with the excitation inputs; the Real outputs after each, or the failing
    call with its status as the first element."""
    rows = []
    for _ in range(steps):
        if (
            t.excitation
            and (status := inst.set_reals(list(t.excitation), list(t.excitation.values()))) > WARNING
        ):
            return f"fmi2SetReal returned {status_name(status)}", rows
        if (status := inst.step(time, t.step_size)) > WARNING:
            return f"fmi2DoStep at t = {time:.9g} s returned {status_name(status)}{inst.detail()}", rows
        time += t.step_size
        status, values = inst.get_reals(t.real_outputs)
        if status > WARNING:
            return f"fmi2GetReal returned {status_name(status)}", rows
        rows.append(values)
    return "", rows


IDENTITY, SERIALIZE = "fmu-state-identity", "fmu-state-serialize"
STATE_BEFORE, STATE_AFTER = 3, 4  # steps before the state is saved, steps after it


def step_fmu_state(t: Target, emit: Emit) -> None:
    """Save, step, restore, step the same: identical outputs; then the same through a serialized state
    in a second instance."""
    if not t.cs.canGetAndSetFMUstate:
        for rule in (IDENTITY, SERIALIZE):
            emit(ELEMENTS[rule], rule, "not applicable: canGetAndSetFMUstate=false", True)
        return
    insts: list[CheckedInstance] = []
    state, copy = fmi2FMUstate(), fmi2FMUstate()
    t.progress.context("fmu-state", [(IDENTITY, ELEMENTS[IDENTITY]), (SERIALIZE, ELEMENTS[SERIALIZE])])
    try:
        try:
            a = t.instance("state-a")
        except RuntimeError as exc:
            for rule in (IDENTITY, SERIALIZE):
                emit(ELEMENTS[rule], rule, t.no_instance(exc), False, not_run=True)
            return
        insts.append(a)
        saved = _check_state_identity(t, emit, a, state)
        if saved is None:
            return
        if not t.cs.canSerializeFMUstate:
            emit(ELEMENTS[SERIALIZE], SERIALIZE, "not applicable: canSerializeFMUstate=false", True)
            return
        _check_state_serialize(t, emit, a, state, copy, insts, *saved)
    finally:
        _free_with_states(insts, (state, copy))


def _check_state_identity(
    t: Target, emit: Emit, a: CheckedInstance, state: fmi2FMUstate
) -> tuple[float, list[list[float]]] | None:
    """Rule fmu-state-identity on instance `a`; (the time of the save, the outputs of the steps after
    it) for the serialize rule, or None if no state could be saved (both rules then reported)."""
    no_state = "not run: no FMU state was saved (fmu-state-identity)"
    if not a.init_or_report(emit, IDENTITY):
        emit(ELEMENTS[SERIALIZE], SERIALIZE, no_state, False, not_run=True)
        return None
    after = STATE_AFTER
    problem, _ = _run(a, t, t.start_time, STATE_BEFORE)
    if problem:  # the run itself fails: lifecycle's to count
        reason = f"; {t.facts[RUN_FAILED]}" if RUN_FAILED in t.facts else ""
        message = f"not run: the steps before the save failed: {problem}{reason}"
        emit(ELEMENTS[IDENTITY], IDENTITY, message, False, not_run=True)
        emit(ELEMENTS[SERIALIZE], SERIALIZE, no_state, False, not_run=True)
        return None
    saved_time = t.start_time + STATE_BEFORE * t.step_size
    _status, at_save = a.get_reals(t.real_outputs)
    if (status := a.call("fmi2GetFMUstate", byref(state))) > WARNING:
        message = f"fmi2GetFMUstate returned {status_name(status)}{a.detail()}"
        emit(ELEMENTS[IDENTITY], IDENTITY, message, False)
        emit(ELEMENTS[SERIALIZE], SERIALIZE, no_state, False, not_run=True)
        return None
    problem, first = _run(a, t, saved_time, after)
    if not problem and (status := a.call("fmi2SetFMUstate", state)) > WARNING:
        problem = f"fmi2SetFMUstate returned {status_name(status)}{a.detail()}"
    restored: list[float] = []
    if not problem:
        _status, restored = a.get_reals(t.real_outputs)
        problem, second = _run(a, t, saved_time, after)
    if problem:
        emit(ELEMENTS[IDENTITY], IDENTITY, problem, False)
    elif not _same(restored, at_save):
        emit(
            ELEMENTS[IDENTITY],
            IDENTITY,
            f"after fmi2SetFMUstate the outputs are {restored}, at the save they were {at_save}",
            False,
        )
    elif not all(_same(x, y) for x, y in zip(first, second, strict=True)):
        emit(
            ELEMENTS[IDENTITY],
            IDENTITY,
            f"save, {after} steps, restore, the same {after} steps: the outputs "
            f"differ by up to {_max_difference(first, second):.3g}",
            False,
        )
    else:
        moved = not _same(first[-1], at_save) if first and t.real_outputs else False
        emit(
            ELEMENTS[IDENTITY],
            IDENTITY,
            f"save at t = {saved_time:g} s, {after} steps, restore, the same {after} steps: "
            f"{len(t.real_outputs)} Real outputs identical bit for bit"
            + ("" if moved else " (they did not change over the steps: a weak check)"),
            True,
        )
    return saved_time, first


def _serialized(a: CheckedInstance, state: fmi2FMUstate) -> tuple[bytes, str]:
    """(the serialized state, "") or (b"", the failing call and its status)."""
    size = c_size_t()
    if (status := a.call("fmi2SerializedFMUstateSize", state, byref(size))) > WARNING:
        return b"", f"fmi2SerializedFMUstateSize returned {status_name(status)}"
    buffer = (fmi2Byte * size.value)()
    if (status := a.call("fmi2SerializeFMUstate", state, buffer, size)) > WARNING:
        return b"", f"fmi2SerializeFMUstate returned {status_name(status)}"
    return bytes(buffer), ""


def _check_state_serialize(
    t: Target,
    emit: Emit,
    a: CheckedInstance,
    state: fmi2FMUstate,
    copy: fmi2FMUstate,
    insts: list[CheckedInstance],
    saved_time: float,
    first: list[list[float]],
) -> None:
    """Rule fmu-state-serialize: `a`'s saved state serialized, deserialized into a second instance (on
    its own library, appended to `insts`) and stepped as `a` was after the save (outputs `first`)."""
    after = STATE_AFTER
    blob, problem = _serialized(a, state)
    if problem:
        emit(ELEMENTS[SERIALIZE], SERIALIZE, problem + a.detail(), False)
        return
    try:
        b = t.instance("state-b", own_library=True)
    except RuntimeError as exc:
        emit(ELEMENTS[SERIALIZE], SERIALIZE, f"a second instance, while the first one lives: {exc}", False)
        return
    insts.append(b)
    if not b.init_or_report(emit, SERIALIZE, "a second instance: "):
        return
    data = (fmi2Byte * len(blob)).from_buffer_copy(blob)
    if (status := b.call("fmi2DeSerializeFMUstate", data, len(blob), byref(copy))) > WARNING:
        problem = f"fmi2DeSerializeFMUstate returned {status_name(status)}{b.detail()}"
    elif (status := b.call("fmi2SetFMUstate", copy)) > WARNING:
        problem = f"fmi2SetFMUstate of the deserialized state returned {status_name(status)}{b.detail()}"
    third: list[list[float]] = []
    if not problem:
        problem, third = _run(b, t, saved_time, after)
    if problem:
        emit(ELEMENTS[SERIALIZE], SERIALIZE, problem, False)
    elif not all(_same(x, y) for x, y in zip(first, third, strict=True)) or len(third) != len(first):
        emit(
            ELEMENTS[SERIALIZE],
            SERIALIZE,
            f"a second instance after deserializing the {len(blob)}-byte state "
            f"differs from the original by up to "
            f"{_max_difference(first, third):.3g}",
            False,
        )
    else:
        emit(
            ELEMENTS[SERIALIZE],
            SERIALIZE,
            f"serialized ({len(blob)} bytes), deserialized into a second "
            f"instance: the same {after} steps, identical bit for bit",
            True,
        )


def _free_with_states(insts: list[CheckedInstance], states: tuple[fmi2FMUstate, ...]) -> None:
    """Free each instance's FMU state (the i-th instance holds the i-th state), then the instances;
    FatalStatus if one returned fmi2Fatal."""
    for inst, st in zip(insts, states, strict=False):
        if st.value and not inst.fatal and not inst.freed:
            inst.call("fmi2FreeFMUstate", byref(st))
    fatal = any(inst.fatal for inst in insts)
    for inst in insts:
        inst.free()
    if fatal:
        raise FatalStatus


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
