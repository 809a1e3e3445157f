"""Dynamic conformance rules of an FMI 2.0 co-simulation FMU: its binary driven through fmpy's FMU2Slave.

The FMU is extracted with `cosim.ssp.archive.safe_extract`; every instance logs through
`cosim.master.fmilog.routed_callbacks` (its messages are kept for the findings, its sink is released when it
is freed). One library handle stays loaded for the whole check, so instances are made and freed on a
loaded library, as a master does.

`check_dynamic` runs the steps below in a child process (`python -m cosim.conformance.dynamic`): a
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
import collections
import gc
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable
from ctypes import CDLL, byref, c_size_t
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2Byte,
    fmi2FMUstate,
    fmi2Integer,
    fmi2Real,
    fmi2ValueReference,
)

from ..master.fmilog import release, routed_callbacks
from ..master.step_calls import STATUS_NAMES
from ..ssp.archive import safe_extract

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
STEPS_PER_RUN = 10
CYCLES, WARM_UP = 100, 10
# no-leak: what an instantiate/free cycle may leave behind, on average over CYCLES cycles (a
# waiver, conformance/waivers.py, may raise a limit for a known finding of a third-party part)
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


def status_name(status: int) -> str:
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else f"status {status}"


class FatalStatus(Exception):
    """An FMU call returned fmi2Fatal: nothing more may be called in this process."""


class Instance:
    """One instance on an FMU2Slave of the target; `call` returns the status, never raises."""

    def __init__(self, target: Target, slave: FMU2Slave, name: str):
        self.target, self.slave, self.name = target, slave, name
        self.log: collections.deque[str] = collections.deque(maxlen=6)
        self.callbacks, self._key = routed_callbacks(self._on_log)
        self.freed = False
        self.fatal = False
        slave.instanceName = name
        try:
            slave.instantiate(callbacks=self.callbacks, loggingOn=False)
        except Exception:
            release(self._key)
            self.freed = True
            raise RuntimeError(f"fmi2Instantiate returned NULL{self.detail()}") from None

    def _on_log(self, status: int, category: str, message: str) -> None:
        self.log.append(f"[{status_name(status)}] {message}")

    def detail(self) -> str:
        return f" (FMU log: {' | '.join(list(self.log)[-2:])})" if self.log else ""

    def call(self, function: str, *args) -> int:
        try:
            status = getattr(self.slave, function)(self.slave.component, *args)
        except FMICallException as exc:
            status = exc.status
        if status == FATAL:
            self.fatal = True
        return int(status)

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

    def free(self) -> None:
        """fmi2FreeInstance (not after fmi2Fatal: the FMU may not be called any more)."""
        if self.freed:
            return
        self.freed = True
        try:
            if not self.fatal:
                self.slave.fmi2FreeInstance(self.slave.component)
        finally:
            release(self._key)


class Target:
    """The extracted FMU: its interface from the model description and one loaded library."""

    def __init__(self, fmu: Path, workdir: Path):
        self.fmu = Path(fmu)
        self.directory = safe_extract(self.fmu, Path(workdir) / "fmu")
        md = read_model_description(str(self.directory / "modelDescription.xml"), validate=False)
        self.md = md
        self.cs = md.coSimulation
        self.identifier = self.cs.modelIdentifier
        self.library = self.directory / "binaries" / "linux64" / f"{self.identifier}.so"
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
        return FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=str(self.directory),
            modelIdentifier=self.identifier,
            instanceName="conformance",
        )

    def instance(self, name: str, own_library: bool = False) -> Instance:
        """An instance on the anchor library (one at a time) or, `own_library`, on its own FMU2Slave."""
        self.load()
        return Instance(self, self.slave() if own_library else self.anchor, name)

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
    element = f"binaries/linux64/{t.identifier}.so"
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
        Instance(t, t.anchor, f"cycle{done + 1}").free()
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
    t: Target, emit: Emit, rule: str, initialize: bool, action: Callable[[Instance], int], what: str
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
PROBES: dict[str, tuple[bool, Callable[[Target, Instance], int], Callable[[Target], str]]] = {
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


def _run(inst: Instance, t: Target, time: float, steps: int) -> tuple[str, list[list[float]]]:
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


def step_fmu_state(t: Target, emit: Emit) -> None:
    identity, serialize = "fmu-state-identity", "fmu-state-serialize"
    if not t.cs.canGetAndSetFMUstate:
        emit(ELEMENTS[identity], identity, "not applicable: canGetAndSetFMUstate=false", True)
        emit(ELEMENTS[serialize], serialize, "not applicable: canGetAndSetFMUstate=false", True)
        return
    before, after = 3, 4
    insts: list[Instance] = []
    state, copy = fmi2FMUstate(), fmi2FMUstate()
    try:
        a = t.instance("state-a")
        insts.append(a)
        if not a.init_or_report(emit, identity):
            emit(ELEMENTS[serialize], serialize, "not checked: initialization failed", False)
            return
        problem, _ = _run(a, t, t.start_time, before)
        saved_time = t.start_time + before * t.step_size
        _status, at_save = a.get_reals(t.real_outputs)
        if not problem and (status := a.call("fmi2GetFMUstate", byref(state))) > WARNING:
            problem = f"fmi2GetFMUstate returned {status_name(status)}{a.detail()}"
        if problem:
            emit(ELEMENTS[identity], identity, f"not checked: {problem}", False)
            emit(ELEMENTS[serialize], serialize, "not checked: no FMU state", False)
            return
        problem, first = _run(a, t, saved_time, after)
        if not problem and (status := a.call("fmi2SetFMUstate", state)) > WARNING:
            problem = f"fmi2SetFMUstate returned {status_name(status)}{a.detail()}"
        restored: list[float] = []
        if not problem:
            _status, restored = a.get_reals(t.real_outputs)
            problem, second = _run(a, t, saved_time, after)
        if problem:
            emit(ELEMENTS[identity], identity, problem, False)
        elif not _same(restored, at_save):
            emit(
                ELEMENTS[identity],
                identity,
                f"after fmi2SetFMUstate the outputs are {restored}, at the save they were {at_save}",
                False,
            )
        elif not all(_same(x, y) for x, y in zip(first, second, strict=True)):
            emit(
                ELEMENTS[identity],
                identity,
                f"save, {after} steps, restore, the same {after} steps: the outputs "
                f"differ by up to {_max_difference(first, second):.3g}",
                False,
            )
        else:
            moved = not _same(first[-1], at_save) if first and t.real_outputs else False
            emit(
                ELEMENTS[identity],
                identity,
                f"save at t = {saved_time:g} s, {after} steps, restore, the same {after} steps: "
                f"{len(t.real_outputs)} Real outputs identical bit for bit"
                + ("" if moved else " (they did not change over the steps: a weak check)"),
                True,
            )

        if not t.cs.canSerializeFMUstate:
            emit(ELEMENTS[serialize], serialize, "not applicable: canSerializeFMUstate=false", True)
            return
        size = c_size_t()
        problem = ""
        if (status := a.call("fmi2SerializedFMUstateSize", state, byref(size))) > WARNING:
            problem = f"fmi2SerializedFMUstateSize returned {status_name(status)}"
        else:
            buffer = (fmi2Byte * size.value)()
            if (status := a.call("fmi2SerializeFMUstate", state, buffer, size)) > WARNING:
                problem = f"fmi2SerializeFMUstate returned {status_name(status)}"
        if problem:
            emit(ELEMENTS[serialize], serialize, problem + a.detail(), False)
            return
        blob = bytes(buffer)
        b = t.instance("state-b", own_library=True)
        insts.append(b)
        if not b.init_or_report(emit, serialize, "a second instance: "):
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
            emit(ELEMENTS[serialize], serialize, problem, False)
        elif not all(_same(x, y) for x, y in zip(first, third, strict=True)) or len(third) != len(first):
            emit(
                ELEMENTS[serialize],
                serialize,
                f"a second instance after deserializing the {len(blob)}-byte state "
                f"differs from the original by up to "
                f"{_max_difference(first, third):.3g}",
                False,
            )
        else:
            emit(
                ELEMENTS[serialize],
                serialize,
                f"serialized ({len(blob)} bytes), deserialized into a second "
                f"instance: the same {after} steps, identical bit for bit",
                True,
            )
    finally:
        for inst, st in zip(insts, (state, copy), strict=False):
            if st.value and not inst.fatal and not inst.freed:
                inst.call("fmi2FreeFMUstate", byref(st))
        fatal = any(inst.fatal for inst in insts)
        for inst in insts:
            inst.free()
            if inst.slave is not t.anchor:
                inst.slave.freeLibrary()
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
            ran: set[str] = set()
            outcome = run_steps(fmu, Path(tmp), emit, progress=lambda step, event: ran.add(step))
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
            return
        done: set[str] = set()
        for attempt in range(len(STEPS)):
            results = Path(tmp) / f"results{attempt}.jsonl"
            workdir = Path(tmp) / f"run{attempt}"
            env = dict(os.environ)
            root = str(Path(__file__).resolve().parents[2])
            env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
            cmd = [
                sys.executable,
                "-X",
                "faulthandler",
                "-m",
                "cosim.conformance.dynamic",
                str(fmu),
                str(results),
                str(workdir),
                "--skip",
                ",".join(sorted(done)),
            ]
            try:
                proc = subprocess.run(
                    cmd, capture_output=True, text=True, errors="replace", env=env, timeout=timeout
                )
                returncode, output = proc.returncode, proc.stderr
            except subprocess.TimeoutExpired as exc:
                returncode = None
                output = (
                    exc.stderr.decode("utf-8", "replace")
                    if isinstance(exc.stderr, bytes)
                    else (exc.stderr or "")
                )
            current, ended, reported, outcome = None, set(), set(), None
            for line in results.read_text().splitlines() if results.is_file() else []:
                record = json.loads(line)
                if "finding" in record:
                    emit(*record["finding"], record.get("values"))
                    reported.add(record["finding"][1])
                elif record.get("event") == "start":
                    current = record["step"]
                elif record.get("event") == "end":
                    ended.add(record["step"])
                    current = None
                elif record.get("event") in ("complete", "fatal", "stopped"):
                    outcome = record["event"]
            done |= ended
            if outcome in ("complete", "stopped"):
                tail = _stderr_summary(output)
                emit(
                    "process exit",
                    "clean-exit",
                    "the host process exited with status 0"
                    if returncode == 0
                    else f"the host process failed at exit ({_exit_reason(returncode, timeout)})"
                    + (f" (stderr: {tail})" if tail else ""),
                    returncode == 0,
                )
                return
            if outcome != "fatal":  # the process died or hung in `current`
                why = _exit_reason(returncode, timeout)
                tail = _stderr_summary(output)
                step = current or next(s for s in STEPS if s not in done)
                for rule in STEPS[step]:
                    if rule not in reported:
                        emit(
                            ELEMENTS.get(rule, step),
                            rule,
                            f"{why} in step {step}" + (f" (stderr: {tail})" if tail else ""),
                            False,
                        )
                done.add(step)
            if all(step in done for step in STEPS):
                return


def _stderr_summary(text: str) -> str:
    """The gist of a dying child's stderr: faulthandler's fatal error and innermost frames, or the last
    lines."""
    lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
    fatal = next((line for line in lines if line.startswith("Fatal Python error")), None)
    if fatal is None:
        return " | ".join(lines[-3:])
    frames = [line for line in lines if line.startswith("File ")][:2]
    return "; ".join([fatal, *(f"in {frame[5:]}" for frame in frames)])


def _exit_reason(returncode: int | None, timeout: float) -> str:
    if returncode is None:
        return f"the FMU hung: no result within {timeout:g} s"
    if returncode < 0:
        try:
            return f"the host process crashed ({signal.Signals(-returncode).name})"
        except ValueError:
            return f"the host process was killed by signal {-returncode}"
    return f"the host process exited with status {returncode}"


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
