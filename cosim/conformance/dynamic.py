"""Dynamic conformance rules of an FMI 2.0 co-simulation FMU: its binary driven through fmpy's FMU2Slave.

The FMU is extracted with `cosim.ssp.archive.safe_extract` and its description read with
`cosim.fmi.description`; every instance is a `cosim.fmi.instance.Instance` (its messages are kept for
the findings, its log sink is released when it is freed). One library handle stays loaded for the whole
check, so instances are made and freed on a loaded library, as a master does.

`check_dynamic` runs the steps below in a child process (`python -m cosim.conformance.dynamic`, through
`cosim.conformance.child`): a
crash or a hang of the FMU then becomes a finding of the step it happened in instead of ending the
checker, and the remaining steps run in a fresh process. Steps report through a JSON-lines file. An
fmi2Fatal status also ends the process (FMI 2.0: after fmi2Fatal no function of the FMU may be
called), and the remaining steps continue in a fresh one.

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
from ..fmi.status import ERROR, OK, WARNING, status_name
from ..ssp.archive import safe_extract
from .child import exit_reason, run_module, stderr_summary

STEPS_PER_RUN = 10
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

# step -> the rules it reports (a crash in a step fails each of its rules not yet reported)
STEPS: dict[str, tuple[str, ...]] = {
    "binary-interface": ("binary-interface",),
    "lifecycle": ("lifecycle",),
    "instantiate-free": ("repeated-instantiate", "no-leak"),
    "wrong-state-doStep": ("wrong-state-doStep",),
    "invalid-vr-getReal": ("invalid-vr-getReal",),
    "invalid-vr-setReal": ("invalid-vr-setReal",),
    "invalid-step-size": ("invalid-step-size",),
    "fmu-state": ("fmu-state-identity", "fmu-state-serialize"),
}
DYNAMIC_RULES = (*(rule for rules in STEPS.values() for rule in rules), "clean-exit")
CYCLE = "fmi2Instantiate/fmi2FreeInstance"
ELEMENTS = {  # the element a finding of the rule names when no single call is to blame
    "lifecycle": "fmi2Instantiate..fmi2FreeInstance",
    "repeated-instantiate": CYCLE,
    "no-leak": CYCLE,
    "wrong-state-doStep": "fmi2DoStep",
    "invalid-vr-getReal": "fmi2GetReal",
    "invalid-vr-setReal": "fmi2SetReal",
    "invalid-step-size": "fmi2DoStep",
    "fmu-state-identity": "fmi2GetFMUstate/fmi2SetFMUstate",
    "fmu-state-serialize": "fmi2SerializeFMUstate/fmi2DeSerializeFMUstate",
}

# (element, rule, message, passed[, values]): values, for a rule that measures, by quantity name
Emit = Callable[..., None]


class FatalStatus(Exception):
    """An FMU call returned fmi2Fatal: nothing more may be called in this process."""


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
        """`init()`; if a call fails, emit `not checked: CONTEXT<call> returned <status>` for the
        rule (with the FMU's last log lines) and return False."""
        function, status = self.init()
        if function:
            message = f"not checked: {context}{function} returned {status_name(status)}{self.detail()}"
            emit(function, rule, message, False)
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


class Target:
    """The extracted FMU: its interface from the model description and one loaded library."""

    def __init__(self, fmu: Path, workdir: Path):
        self.fmu = Path(fmu)
        self.directory = safe_extract(self.fmu, Path(workdir) / "fmu")
        md = model_description(self.directory, origin=self.fmu)
        self.md = md
        self.cs = md.coSimulation
        self.identifier = self.cs.modelIdentifier
        self.library = self.directory / binary_member(self.identifier)
        experiment = md.defaultExperiment
        self.step_size = float(experiment.stepSize) if experiment and experiment.stepSize else 1e-3
        self.start_time = float(experiment.startTime) if experiment and experiment.startTime else 0.0
        variables = md.modelVariables
        self.real_outputs = [
            v.valueReference for v in variables if v.causality == "output" and v.type == "Real"
        ]
        self.typed_outputs = {
            kind: [v.valueReference for v in variables if v.causality == "output" and v.type in kinds]
            for kind, kinds in (("Integer", ("Integer", "Enumeration")), ("Boolean", ("Boolean",)))
        }
        self.excitation = {
            v.valueReference: _excitation(v)
            for v in variables
            if v.causality == "input" and v.type == "Real" and v.start is not None
        }
        used = {v.valueReference for v in variables}
        self.unused_reference = max(used, default=-1) + 1
        if self.unused_reference >= 2**32:  # fmi2ValueReference is 32 bits: take the first gap
            self.unused_reference = next(vr for vr in range(2**32) if vr not in used)
        self.anchor: FMU2Slave | None = None

    def load(self) -> None:
        if self.anchor is None:
            self.anchor = self.slave()

    def slave(self) -> FMU2Slave:
        return new_slave(self.md, self.directory, "conformance")

    def instance(self, name: str, own_library: bool = False) -> CheckedInstance:
        """An instance on the anchor library (one at a time) or, `own_library`, on its own FMU2Slave."""
        self.load()
        return CheckedInstance(self, self.slave() if own_library else self.anchor, name)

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


def step_lifecycle(t: Target, emit: Emit) -> None:
    try:
        inst = t.instance("lifecycle")
    except RuntimeError as exc:
        emit("fmi2Instantiate", "lifecycle", str(exc), False)
        return
    warnings = 0

    def failed(function: str, status: int, when: str = "") -> None:
        emit(function, "lifecycle", f"returned {status_name(status)}{when}{inst.detail()}", False)

    try:
        function, status = inst.init()
        if function:
            return failed(function, status)
        time = t.start_time
        for k in range(STEPS_PER_RUN):
            if t.excitation:
                status = inst.set_reals(list(t.excitation), list(t.excitation.values()))
                if status > WARNING:
                    return failed("fmi2SetReal", status, f" before step {k + 1}")
            status = inst.step(time, t.step_size)
            if status > WARNING:
                return failed(
                    "fmi2DoStep",
                    status,
                    f" at t = {time:.9g} s (step {k + 1} of {STEPS_PER_RUN}, h = {t.step_size:g} s)",
                )
            warnings += status == WARNING
            time += t.step_size
            if t.real_outputs:
                status, values = inst.get_reals(t.real_outputs)
                if status > WARNING:
                    return failed("fmi2GetReal", status, f" for the outputs after step {k + 1}")
            for kind, refs in t.typed_outputs.items():
                if refs and (status := inst.get_typed(kind, refs)) > WARNING:
                    return failed(f"fmi2Get{kind}", status, f" for the outputs after step {k + 1}")
        status = inst.call("fmi2Terminate")
        if status > WARNING:
            return failed("fmi2Terminate", status)
        emit(
            ELEMENTS["lifecycle"],
            "lifecycle",
            f"instantiate, setupExperiment, initialization, {STEPS_PER_RUN} steps of {t.step_size:g} s, "
            f"terminate, free: all fmi2OK{f' ({warnings} warnings)' if warnings else ''}",
            True,
        )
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
        CheckedInstance(t, t.anchor, f"cycle{done + 1}").free()
        done += 1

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
        emit(CYCLE, "repeated-instantiate", f"cycle {done + 1} of {WARM_UP + CYCLES}: {exc}", False)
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
    try:
        inst = t.instance(rule)
    except RuntimeError as exc:
        emit("fmi2Instantiate", rule, f"not checked: {exc}", False)
        return
    try:
        if initialize and not inst.init_or_report(emit, rule):
            return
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
    try:
        a = t.instance("state-a")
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
    if not a.init_or_report(emit, IDENTITY):
        emit(ELEMENTS[SERIALIZE], SERIALIZE, "not checked: initialization failed", False)
        return None
    after = STATE_AFTER
    problem, _ = _run(a, t, t.start_time, STATE_BEFORE)
    saved_time = t.start_time + STATE_BEFORE * t.step_size
    _status, at_save = a.get_reals(t.real_outputs)
    if not problem and (status := a.call("fmi2GetFMUstate", byref(state))) > WARNING:
        problem = f"fmi2GetFMUstate returned {status_name(status)}{a.detail()}"
    if problem:
        emit(ELEMENTS[IDENTITY], IDENTITY, f"not checked: {problem}", False)
        emit(ELEMENTS[SERIALIZE], SERIALIZE, "not checked: no FMU state", False)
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
    b = t.instance("state-b", own_library=True)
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


STEP_FUNCTIONS: dict[str, Callable[[Target, Emit], object]] = {
    "binary-interface": step_binary_interface,
    "lifecycle": step_lifecycle,
    "instantiate-free": step_instantiate_free,
    **{rule: probe_step(rule) for rule in PROBES},
    "fmu-state": step_fmu_state,
}


def run_steps(
    fmu: Path,
    workdir: Path,
    emit: Emit,
    skip: frozenset[str] = frozenset(),
    progress: Callable[[str, str], None] = lambda step, event: None,
) -> str:
    """Run the dynamic steps not in `skip`: "complete", "fatal" (an fmi2Fatal ended them) or "stopped"
    (the binary is unusable: the remaining steps are not run)."""
    try:
        t = Target(fmu, workdir)
    except Exception as exc:  # extraction or the description failed (the static rules say why)
        emit(
            "binaries/linux64",
            "binary-interface",
            f"the FMU cannot be prepared: {type(exc).__name__}: {exc}",
            False,
        )
        return "stopped"
    try:
        for step, function in STEP_FUNCTIONS.items():
            if step in skip:
                continue
            progress(step, "start")
            try:
                result = function(t, emit)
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
                return "stopped"
        return "complete"
    finally:
        t.close()


# -- isolation: the steps in a child process ----------------------------------------------------------
def check_dynamic(fmu: Path, emit: Emit, timeout: float = CHILD_TIMEOUT, isolate: bool = True) -> None:
    """Run every dynamic step on `fmu`, reporting through `emit`; in child processes unless not `isolate`."""
    fmu = Path(fmu).resolve()
    with tempfile.TemporaryDirectory(prefix="cosim-check-") as tmp:
        if not isolate:
            _check_in_process(fmu, Path(tmp), emit)
            return
        done: set[str] = set()
        for attempt in range(len(STEPS)):
            if _check_in_child(fmu, Path(tmp), attempt, done, emit, timeout):
                return


def _check_in_process(fmu: Path, workdir: Path, emit: Emit) -> None:
    """The steps in this process; after an fmi2Fatal the steps not run are reported as not checked."""
    ran: set[str] = set()
    outcome = run_steps(fmu, workdir, emit, progress=lambda step, event: ran.add(step))
    if outcome == "fatal":  # FMI 2.0: nothing may be called after fmi2Fatal, in this process
        for step in (s for s in STEPS if s not in ran):
            for rule in STEPS[step]:
                emit(
                    ELEMENTS.get(rule, step),
                    rule,
                    "not checked: an earlier call returned fmi2Fatal "
                    "(check in a child process to run it)",
                    False,
                )


@dataclass
class _Attempt:
    """What one child reported through its results file."""

    current: str | None = None  # the step it was in when it ended (None: between steps)
    ended: set[str] = field(default_factory=set)  # the steps it finished
    reported: set[str] = field(default_factory=set)  # the rules it reported
    outcome: str | None = None  # complete | fatal | stopped, None if it died


def _check_in_child(fmu: Path, tmp: Path, attempt: int, done: set[str], emit: Emit, timeout: float) -> bool:
    """One child runs the steps not `done` (updated); True when nothing is left to run."""
    results = tmp / f"results{attempt}.jsonl"
    child = run_module(
        "cosim.conformance.dynamic",
        [str(fmu), str(results), str(tmp / f"run{attempt}"), "--skip", ",".join(sorted(done))],
        timeout,
    )
    seen = _read_results(results, emit)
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
        why = exit_reason(child.returncode, timeout)
        step = seen.current or next(s for s in STEPS if s not in done)
        for rule in STEPS[step]:
            if rule not in seen.reported:
                emit(ELEMENTS.get(rule, step), rule, f"{why} in step {step}" + stderr, False)
        done.add(step)
    return all(step in done for step in STEPS)


def _read_results(results: Path, emit: Emit) -> _Attempt:
    """Emit the findings a child wrote and say how far it got."""
    seen = _Attempt()
    for line in results.read_text().splitlines() if results.is_file() else []:
        record = json.loads(line)
        if "finding" in record:
            emit(*record["finding"], record.get("values"))
            seen.reported.add(record["finding"][1])
        elif record.get("event") == "start":
            seen.current = record["step"]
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
    args = parser.parse_args(argv)
    with open(args.results, "w", encoding="utf-8") as out:

        def write(record: dict) -> None:
            out.write(json.dumps(record) + "\n")
            out.flush()

        def emit(
            element: str, rule: str, message: str, passed: bool, values: dict | None = None
        ) -> None:
            write({"finding": [element, rule, message, bool(passed)], "values": values})

        outcome = run_steps(
            args.fmu,
            args.workdir,
            emit,
            frozenset(filter(None, args.skip.split(","))),
            lambda step, event: write({"event": event, "step": step}),
        )
        write({"event": outcome})
    return 0  # a normal exit: the FMU's exit handlers run (and `clean-exit` reports if they crash)


if __name__ == "__main__":
    sys.exit(_child())
