"""The dynamic rules besides the runs: the binary's interface, the GUID check, the calls the standard
forbids the master (`PROBES`), the FMU state, and the instantiate/free cycles with their leak
measurement (`LEAK_LIMITS`, `leak_verdict`, which waivers raise).

Leak tolerances (100 instantiate/free cycles after 10 warm-up cycles, measured in the child):
open file descriptors +0; resident memory (/proc/self/statm) +256 KiB, i.e. less than one 4 KiB page
per instance on average; Python objects tracked by the garbage collector +100, i.e. less than one per
instance, and sys.path entries +0 (these two only see FMUs that run Python code in the host's
interpreter, like pythonfmu's).
"""

from __future__ import annotations

import gc
import math
import os
import sys
from collections.abc import Callable
from ctypes import CDLL, byref, c_size_t

from fmpy.fmi2 import (
    fmi2Byte,
    fmi2FMUstate,
)

from ..fmi.description import binary_member
from ..fmi.status import ERROR, WARNING, status_name
from .exports import FMI2_CS_FUNCTIONS
from .target import (
    CYCLE,
    ELEMENTS,
    NO_INSTANCE,
    RUN_FAILED,
    CheckedInstance,
    Emit,
    FatalStatus,
    Target,
)

WRONG_GUID = "{00000000-0000-0000-0000-000000000000}"  # guid-checked: a GUID no FMU has
CYCLES, WARM_UP = 100, 10
CYCLE_RULES = ("repeated-instantiate", "no-leak")  # the rules of the instantiate/free cycles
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
        for rule in CYCLE_RULES:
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
            for rule in CYCLE_RULES:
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


