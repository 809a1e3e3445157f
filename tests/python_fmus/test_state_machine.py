"""The pythonfmu FMUs defend the FMI state machine (issue 17, item 6): a non-finite or wrong
communication point is fmi2Error and the time check stays armed; initialization calls in step mode
are fmi2Error with the state unchanged."""

from __future__ import annotations

import hashlib
import json
import math
from ctypes import byref, c_void_p

import pytest
from fmpy.fmi1 import FMICallException

from fmi_host import Host

ERROR = r"status 3 \(error\)"
FMUS = ("ClutchActuator", "TripleStepController", "PIDController")


def stepping(fmu_dir, name: str) -> Host:
    host = Host(fmu_dir / f"{name}.fmu", "inst")
    host.initialize()
    return host


@pytest.mark.parametrize("name", FMUS)
@pytest.mark.parametrize(("t", "h", "reason"), [
    (math.nan, 1e-3, "communication point nan s is not finite"),
    (math.inf, 1e-3, "communication point inf s is not finite"),
    (0.0, math.nan, "communication step size nan s is not finite"),
    (0.0, math.inf, "communication step size inf s is not finite"),
    (123.0, 1e-3, "doStep from t = 123.0 s, but the model is at t = 0.0 s"),
])
def test_a_bad_communication_point_is_refused_and_the_check_stays_armed(fmu_dir, capsys, name, t, h, reason):
    host = stepping(fmu_dir, name)
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.doStep(t, h)
    assert f"inst: {'doStep: ' if 'finite' in reason else ''}{reason}" in capsys.readouterr().out
    host.slave.doStep(0.0, 1e-3)  # the correct next step works
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.doStep(123.0, 1e-3)  # and a wrong one after it is refused again
    assert "doStep from t = 123.0 s, but the model is at t = 0.001 s" in capsys.readouterr().out
    host.slave.doStep(1e-3, 1e-3)
    host.close()


def test_the_plant_time_is_untouched_by_a_refused_step(actuator_fmu):
    host = Host(actuator_fmu, "plant")
    host.initialize()
    host.set(u=0.5)
    for k in range(3):
        host.slave.doStep(k * 1e-3, 1e-3)
    before = host.get("position", "velocity", "current")
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.doStep(math.nan, 1e-3)
    assert host.get("position", "velocity", "current") == before
    host.slave.doStep(3e-3, 1e-3)
    assert host.slave.getRealStatus(2) == pytest.approx(4e-3)  # fmi2LastSuccessfulTime
    assert host.get("position")[0] > before[0]
    host.close()


@pytest.mark.parametrize("name", FMUS)
@pytest.mark.parametrize("call", ["setupExperiment", "enterInitializationMode", "exitInitializationMode"])
def test_initialization_calls_in_step_mode_are_refused(fmu_dir, capsys, name, call):
    host = stepping(fmu_dir, name)
    host.slave.doStep(0.0, 1e-3)
    host.slave.doStep(1e-3, 1e-3)
    with pytest.raises(FMICallException, match=ERROR):
        getattr(host.slave, call)()
    function = f"fmi2{call[0].upper()}{call[1:]}"
    assert f"inst: {function}: not allowed in phase 'stepping'" in capsys.readouterr().out
    host.slave.doStep(2e-3, 1e-3)  # not reset to t = 0: the model is still at 2 ms
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.doStep(0.0, 1e-3)
    host.close()


def test_initialization_calls_out_of_order_are_refused(actuator_fmu, capsys):
    host = Host(actuator_fmu, "plant")
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.exitInitializationMode()  # not entered
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.setupExperiment(startTime=math.nan)
    assert "plant: fmi2SetupExperiment: start time nan s is not finite" in capsys.readouterr().out
    host.slave.setupExperiment(startTime=0.5)
    host.slave.enterInitializationMode()
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.setupExperiment(startTime=1.0)
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.enterInitializationMode()
    host.slave.exitInitializationMode()
    host.slave.doStep(0.5, 1e-3)  # the start time of the accepted setupExperiment
    host.close()


# -- the FMU state: format tag, checksum, own fields only, all or nothing; only issued pointers -------
def stepped(fmu_dir, name: str = "ClutchActuator", steps: int = 3) -> Host:
    host = stepping(fmu_dir, name)
    if name == "ClutchActuator":
        host.set(u=0.5)
    for k in range(steps):
        host.slave.doStep(k * 1e-3, 1e-3)
    return host


def reseal(blob: bytes, edit) -> bytes:
    """The serialized state with its JSON payload edited and a correct checksum (a crafted state)."""
    tag, _, payload = blob.split(b"\n", 2)
    state = json.loads(payload)
    edit(state)
    payload = json.dumps(state).encode()
    return b"\n".join([tag, hashlib.sha256(payload).hexdigest().encode(), payload])


def set_value(name, value):
    def edit(state):
        state["values"][name] = value
    return edit


def assert_still_works(host: Host, before: list[float], time: float) -> None:
    assert host.get("position", "velocity", "current") == before
    host.slave.doStep(time, 1e-3)  # the time did not move either
    assert host.get("position")[0] != before[0]


def corrupt(blob: bytes) -> bytes:
    flipped = bytearray(blob)
    flipped[-5] ^= 0x01
    return bytes(flipped)


def add_attribute(state):
    state["values"]["plant"] = None


def drop_variable(state):
    del state["values"]["current"]


def bad_mode(state):
    state["model"]["mode"] = 7


def bad_phase(state):
    state["phase"] = "flying"


def extra_field(state):
    state["__class__"] = "x"


@pytest.mark.parametrize(("make", "reason"), [
    (corrupt, "checksum mismatch (corrupted bytes)"),
    (lambda blob: b"\x00" + blob[1:], "format tag"),
    (lambda blob: b"{}", "no format tag"),
    (lambda blob: reseal(blob, set_value("position", math.inf)), "position = inf is not a valid Real"),
    (lambda blob: reseal(blob, set_value("friction_model", 0.5)), "friction_model = 0.5 is not a valid"),
    (lambda blob: reseal(blob, add_attribute), "unknown: ['plant']"),
    (lambda blob: reseal(blob, drop_variable), "values are not exactly this FMU's variables"),
    (lambda blob: reseal(blob, bad_mode), "mode 7"),
    (lambda blob: reseal(blob, bad_phase), "unknown phase 'flying'"),
    (lambda blob: reseal(blob, extra_field), "not an FMU state of this slave"),
])
def test_crafted_or_corrupted_state_bytes_are_refused(fmu_dir, capsys, make, reason):
    host = stepped(fmu_dir)
    state = host.slave.getFMUstate()
    blob = host.slave.serializeFMUstate(state)
    assert blob.startswith(b"clutch-fmu-state/1 ClutchActuator\n")
    before = host.get("position", "velocity", "current")
    capsys.readouterr()
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.deSerializeFMUstate(make(blob))
    out = capsys.readouterr().out
    assert "inst: fmi2DeSerializeFMUstate: invalid FMU state" in out and reason in out
    assert_still_works(host, before, 3e-3)
    host.slave.setFMUstate(host.slave.deSerializeFMUstate(blob))  # the genuine bytes still restore
    assert host.get("position", "velocity", "current") == before
    host.slave.freeFMUstate(state)
    host.close()


def test_a_state_of_another_fmu_is_refused(fmu_dir, capsys):
    plant, ctrl = stepped(fmu_dir), stepped(fmu_dir, "PIDController")
    blob = ctrl.slave.serializeFMUstate(ctrl.slave.getFMUstate())
    with pytest.raises(FMICallException, match=ERROR):
        plant.slave.deSerializeFMUstate(blob)
    assert "is not b'clutch-fmu-state/1 ClutchActuator'" in capsys.readouterr().out
    plant.slave.doStep(3e-3, 1e-3)
    plant.close()
    ctrl.close()


def test_a_failed_restore_is_not_half_applied(fmu_dir, capsys):
    """A state of valid values whose model snapshot fails: nothing of it is applied (all or nothing)."""
    host = stepped(fmu_dir)
    blob = host.slave.serializeFMUstate(host.slave.getFMUstate())
    twin = stepped(fmu_dir)
    crafted = reseal(blob, lambda s: (s["values"].update(position=0.25, mass=9.0), s["model"].update(mode=7)))
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.deSerializeFMUstate(crafted)
    assert "mode 7" in capsys.readouterr().out
    for k in range(3, 6):  # the instance goes on exactly as its untouched twin
        for h in (host, twin):
            h.slave.doStep(k * 1e-3, 1e-3)
        assert host.get("position", "velocity", "current", "mass") == twin.get(
            "position", "velocity", "current", "mass")
    host.close()
    twin.close()


def test_freed_and_foreign_state_pointers_are_refused(fmu_dir, capsys):
    host, other = stepped(fmu_dir), stepped(fmu_dir)
    before = host.get("position", "velocity", "current")
    state, foreign = host.slave.getFMUstate(), other.slave.getFMUstate()
    freed = host.slave.getFMUstate()
    host.slave.freeFMUstate(c_void_p(freed.value))  # fmpy sets the pointer it frees to NULL: a copy
    for call, args in (("setFMUstate", ()), ("freeFMUstate", ()), ("serializeFMUstate", ())):
        for pointer in (freed, foreign):
            with pytest.raises(FMICallException, match=ERROR):
                getattr(host.slave, call)(pointer, *args)
            assert "was not handed out by this instance" in capsys.readouterr().out
    host.slave.setFMUstate(state)  # its own, issued state still works
    assert_still_works(host, before, 3e-3)
    host.slave.setFMUstate(state)
    host.slave.freeFMUstate(c_void_p(state.value))
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.setFMUstate(state)  # now freed
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.freeFMUstate(state)  # no double free
    host.slave.freeFMUstate(c_void_p(None))  # FMI 2.0: a NULL state is ignored
    other.slave.setFMUstate(foreign)  # the other instance's state is its own there
    other.slave.freeFMUstate(foreign)
    host.close()
    other.close()


@pytest.mark.parametrize("fast", [True, False])
def test_crafted_state_is_refused_without_fast_calls_too(fmu_dir, capsys, monkeypatch, fast):
    """Without the shim's fast calls (CLUTCH_FMU_FAST_CALLS=0) pythonfmu makes a state of any bytes:
    it is an invalid marker that fmi2SetFMUstate refuses, and pointers are still checked."""
    if fast:
        monkeypatch.delenv("CLUTCH_FMU_FAST_CALLS", raising=False)
    else:
        monkeypatch.setenv("CLUTCH_FMU_FAST_CALLS", "0")
    host = stepped(fmu_dir)
    before = host.get("position", "velocity", "current")
    state = host.slave.getFMUstate()
    crafted = reseal(host.slave.serializeFMUstate(state), set_value("position", math.inf))
    capsys.readouterr()
    if fast:
        with pytest.raises(FMICallException, match=ERROR):
            host.slave.deSerializeFMUstate(crafted)
        assert "fmi2DeSerializeFMUstate: invalid FMU state: position = inf" in capsys.readouterr().out
    else:
        marker = host.slave.deSerializeFMUstate(crafted)
        with pytest.raises(FMICallException, match=ERROR):
            host.slave.setFMUstate(marker)
        assert "fmi2SetFMUstate: invalid FMU state: position = inf" in capsys.readouterr().out
        host.slave.freeFMUstate(marker)
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.setFMUstate(c_void_p(state.value + 64))
    assert_still_works(host, before, 3e-3)
    host.slave.freeFMUstate(state)
    host.close()


def test_get_fmu_state_into_an_existing_state(actuator_fmu):
    """fmi2GetFMUstate with *state set: pythonfmu hands out a new pointer; only that one is valid after."""
    host = Host(actuator_fmu, "plant")
    host.initialize()
    host.set(u=0.5)
    state = host.slave.getFMUstate()
    old = state.value
    host.slave.doStep(0.0, 1e-3)
    assert host.slave.fmi2GetFMUstate(host.slave.component, byref(state)) == 0
    saved = host.get("position")
    host.slave.doStep(1e-3, 1e-3)
    if state.value != old:
        with pytest.raises(FMICallException, match=ERROR):
            host.slave.setFMUstate(c_void_p(old))
    host.slave.setFMUstate(state)
    assert host.get("position") == saved
    host.slave.freeFMUstate(state)
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.fmi2GetFMUstate(host.slave.component, byref(c_void_p(old + 8)))  # not one of its states
    host.slave.doStep(1e-3, 1e-3)
    host.close()
