"""TripleStepControllerC's set-point planner (control/planner.py in C, issue 19 item 5) against the
Python one, bit for bit: the reference alone (the binary's triple_step_c_setpoint hook against
planner.TrajectoryPlanner: jumps, a jump during a plan, smooth motion, a varying battery voltage, the
controller's own model mismatched, braking times lengthened, the switch in feedback (`follow`) and
the warning), the u of the C FMU on the Python closed loop's inputs with `setpoint_planner` on, open
loop and with `setpoint_feedback` (nominal; resistance +35 % at 9 V with the battery unmeasured; a
jump during a running plan), the FMU state mid-plan; the refusals (a bad margin or braking time, a
target out of reach) and the warning; the all-C loop through the master in both modes, against the
plain-Python study's settling."""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import re
import time
import warnings

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from test_triple_step_c_cases import STAGES, refusal
from triple_step_c_runs import c_library, run_c, state_replay

from clutch_fmu.control.model import ControllerModel
from clutch_fmu.control.planner import TrajectoryPlanner
from clutch_fmu.control.settings import load_controller
from clutch_fmu.plant.dynamics import ActuatorDynamics
from clutch_fmu.python_fmus.controller_slave import triple_step_variables
from clutch_fmu.studies.closed_loop import holding_current, run_closed_loop
from clutch_fmu.studies.experiment import C_LOOP, load_loop
from clutch_fmu.studies.metrics import segment_metrics
from clutch_fmu.studies.mismatch import Mismatch
from clutch_fmu.studies.planner_study import SCENARIOS, compare
from clutch_fmu.studies.scenarios import Scenario, load_scenario

from fmi_host import Host

SETTINGS = load_controller()
TS = SETTINGS.sample_time
PLANNED = dataclasses.replace(SETTINGS, setpoint=dataclasses.replace(SETTINGS.setpoint, planner=True))
# 0 -> 10 mm at 50 ms, then 4 mm at 80 ms: the second jump while the first plan runs (replanned from
# the plan's state there)
JUMP_IN_PLAN = Scenario("jump-in-plan", "a set-point jump during a running plan", 0.4, "steps",
                        times=(0.0, 0.05, 0.08), values=(0.0, 0.010, 0.004))


@pytest.fixture(scope="module")
def fmu(fmu_dir):
    return fmu_dir / "TripleStepControllerC.fmu"


# -- the reference alone: the C hook against TrajectoryPlanner -------------------------------------------
def c_reference(fmu, r: np.ndarray, vbat: np.ndarray, changes: dict, states: np.ndarray | None = None
                ) -> tuple[int, np.ndarray]:
    """triple_step_c_setpoint: (status, (y*, y*', y*'', y*''') per sample) for the start values with
    `changes`, fed r [m] with the controller's vbat [V] (and `follow`'s observer states, n x 3)."""
    names = [v.name for v in triple_step_variables(SETTINGS)]
    n = len(changes)
    vrs = (ctypes.c_int * max(n, 1))(*[names.index(k) for k in changes])
    values = (ctypes.c_double * max(n, 1))(*[float(x) for x in changes.values()])
    r, vbat = np.ascontiguousarray(r, float), np.ascontiguousarray(vbat, float)
    x = np.ascontiguousarray(states if states is not None else np.zeros((len(r), 3)), float)
    out = np.zeros((len(r), 4))
    pointer = ctypes.POINTER(ctypes.c_double)
    status = c_library(fmu).triple_step_c_setpoint(vrs, values, n, r.ctypes.data_as(pointer),
                                                   vbat.ctypes.data_as(pointer), x.ctypes.data_as(pointer),
                                                   ctypes.c_int64(len(r)), out.ctypes.data_as(pointer))
    return status, out


def python_reference(r: np.ndarray, vbat: np.ndarray, changes: dict, states: np.ndarray | None = None
                     ) -> np.ndarray:
    """TrajectoryPlanner on the controller's model with the `model_*` changes, as TripleStepController
    builds it (the vbat of each sample set before its update; with setpoint_feedback `follow` on the
    states)."""
    model = {k[len("model_"):]: v for k, v in changes.items() if k.startswith("model_")}
    plant = SETTINGS.plant.replace(**model)
    sp = SETTINGS.setpoint
    planner = TrajectoryPlanner(ControllerModel(plant), TS, sp.jump_threshold,
                                changes.get("setpoint_duty_margin", sp.duty_margin), plant.battery_voltage,
                                changes.get("setpoint_braking_time", sp.braking_time))
    feedback = changes.get("setpoint_feedback", 0.0) != 0.0
    if feedback:
        planner.drive_margin = changes.get("setpoint_drive_margin", sp.drive_margin)
    planner.reset(r[0])
    out = np.empty((len(r), 4))
    for k, (rk, vk) in enumerate(zip(r, vbat, strict=True)):
        planner.voltage = vk
        out[k] = planner.follow(rk, tuple(states[k])) if feedback else planner.update(rk)
    return out


def reference_sequence() -> tuple[np.ndarray, np.ndarray]:
    """1.5 s of r [m]: jumps up and down, one during a plan (at 0.33 s), a full stroke, then a sine
    (smooth: not planned); vbat [V] wandering 11-13 V."""
    t = np.arange(1500) * TS
    r = np.select([t < 0.05, t < 0.2, t < 0.3, t < 0.33, t < 0.45, t < 0.6],
                  [0.0, 0.010, 0.011, 0.0, 0.008, 0.013], 0.008 + 0.002 * np.sin(2 * np.pi * 2 * (t - 0.6)))
    return r, 12.0 + np.sin(30.0 * t)


REFERENCE_CASES = {
    "nominal": {},
    # the controller's own model off the shipped data (its va, mass, friction, inductance)
    "model": {"model_armature_resistance": 0.25, "model_mass": 1.6, "model_coulomb_friction": 30.0,
              "model_inductance": 4e-4},
    # a short first braking time: lengthened (x1.25) until the blend stays within the margin
    "lengthened": {"setpoint_duty_margin": 0.7, "setpoint_braking_time": 3e-3},
    # the switch in feedback (`follow`) on states of a closed loop, at full and at 0.95 drive
    "feedback": {"setpoint_feedback": 1.0},
    "feedback-0.95": {"setpoint_feedback": 1.0, "setpoint_drive_margin": 0.95, "model_mass": 1.6},
}


@functools.cache
def loop_states() -> np.ndarray:
    """(x1, x2, x3) [m, m/s, A] per sample of reference_sequence's r through the feedback planner's
    Python closed loop (a plant's states, as an observer would give them)."""
    r, _ = reference_sequence()
    scenario = Scenario("reference-sequence", "reference_sequence's r", (len(r) - 1) * TS, "steps",
                        times=tuple(np.arange(len(r)) * TS), values=tuple(r))
    feedback = dataclasses.replace(PLANNED, setpoint=dataclasses.replace(PLANNED.setpoint, feedback=True))
    rec = run_closed_loop(scenario, "default", settings=feedback)
    return np.column_stack([rec["position"], rec["velocity"], rec["current"]])


@pytest.mark.parametrize("case", REFERENCE_CASES)
def test_the_reference_is_the_python_planners_bit_for_bit(fmu, case):
    changes = {"setpoint_planner": 1.0, **REFERENCE_CASES[case]}
    r, vbat = reference_sequence()
    states = loop_states() if case.startswith("feedback") else None
    status, got = c_reference(fmu, r, vbat, changes, states)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every blend within the margin
        want = python_reference(r, vbat, changes, states)
    assert status == 0
    assert np.array_equal(got, want), np.max(np.abs(got - want), axis=0)
    # it planned: moves at the model's saturated speeds, jerk fed forward, at rest on each target
    assert np.max(np.abs(want[:, 1])) > 0.1 and np.max(np.abs(want[:, 3])) > 1e3
    assert np.array_equal(want[190:200, 0], r[190:200]) and np.all(want[190:200, 1:] == 0.0)
    if case == "lengthened":  # the first jump's first braking time asks more than the margin (no warning:
        planner = TrajectoryPlanner(ControllerModel(SETTINGS.plant), TS, 1e-4, 0.7, vbat[50], 3e-3)
        assert planner._plan_with((0.0, 0.0, 0.0), 0.010, 3e-3)[1] > 0.7  # a longer one fitted)
    off = c_reference(fmu, r, vbat, {**changes, "setpoint_planner": 0.0})[1]
    assert np.max(np.abs(off[:300, 0] - got[:300, 0])) > 1e-3  # the parameter switches it


def test_a_blend_beyond_the_margin_warns_and_keeps_the_bits(fmu, capfd):
    """A braking time too short for the margin even after its last lengthening: Python warns, the C FMU
    logs the same numbers as an fmi2Warning message (logStatusWarning), and both use the last plan."""
    changes = {"setpoint_planner": 1.0, "setpoint_braking_time": 2e-4}
    t = np.arange(300) * TS
    r, vbat = np.where(t < 0.01, 0.0, 0.011), np.full(len(t), 12.0)
    with pytest.warns(UserWarning, match="needs duty") as caught:
        want = python_reference(r, vbat, changes)
    assert np.array_equal(c_reference(fmu, r, vbat, changes)[1], want)
    duty = re.search(r"needs duty (\S+) > margin 0.9 even over (\S+) s", str(caught[0].message)).groups()
    host = Host(fmu, "warn")
    try:
        host.initialize(setpoint_planner=True, setpoint_braking_time=2e-4)
        for k in range(20):
            host.set(position_ref=r[k])
            host.get("u")
            host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
    finally:
        host.close()
    log = capfd.readouterr().out
    assert (f"[WARNING] warn: set-point planner at t = 0.01 s: braking to 0.011 m needs duty {duty[0]} > "
            f"margin 0.9 even over {duty[1]} s") in log, log


@pytest.mark.parametrize("name", ["TripleStepControllerC", "TripleStepController"])
def test_both_fmus_log_every_blend_beyond_the_margin(fmu_dir, name, capfd):
    """Two jumps whose braking needs more than the margin: each FMU logs both, with their sample
    instants, as fmi2Warning messages (Python's own warnings would show the second not at all)."""
    host = Host(fmu_dir / f"{name}.fmu", "warn")
    try:
        host.initialize(setpoint_planner=True, setpoint_braking_time=2e-4)
        for k in range(300):
            host.set(position_ref=0.011 if 10 <= k < 150 else 0.0)
            host.get("u")
            host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
    finally:
        host.close()
    lines = [line for line in capfd.readouterr().out.splitlines() if "set-point planner at t =" in line]
    assert [line.split("t = ")[1].split(" s:")[0] for line in lines] == ["0.01", "0.15"], lines
    assert all("[WARNING] warn: " in line and "> margin 0.9 even over" in line for line in lines), lines


def test_the_hook_refuses_a_margin_the_fmi_set_would(fmu):
    """The setup's own check (fmi2Set refuses these first, by the declared min/max): status 1."""
    r, vbat = np.zeros(3), np.full(3, 12.0)
    assert c_reference(fmu, r, vbat, {"setpoint_planner": 1.0, "setpoint_duty_margin": 1.0})[0] == 0
    for bad in ({"setpoint_duty_margin": 1.5}, {"setpoint_duty_margin": 0.0}, {"setpoint_braking_time": 0.0}):
        assert c_reference(fmu, r, vbat, {"setpoint_planner": 1.0, **bad})[0] == 1, bad


# -- u through the FMU on the Python closed loop's inputs ---------------------------------------------------
# the plant: nominal (battery measured); resistance +35 % at 9 V, the battery unmeasured (vbat
# estimated); the same with the joint (vbat, R) estimate (supply.py: the model's va shifts each sample)
PLANTS = ("nominal", "R+35-9V", "R+35-9V-R-estimated")
CLOSED_LOOP_CASES = [(name, plant, feedback) for name in (*SCENARIOS, "jump-in-plan") for plant in PLANTS
                     for feedback in (False, True)]


@pytest.mark.parametrize("name,plant_case,feedback", CLOSED_LOOP_CASES,
                         ids=[f"{n}-{p}{'-feedback' if f else ''}" for n, p, f in CLOSED_LOOP_CASES])
def test_u_is_the_python_controllers_bit_for_bit(fmu, name, plant_case, feedback):
    """setpoint_planner on, the open-loop plan or the switch in feedback (setpoint_feedback): the C u
    equals the Python u sample for sample, on the nominal plant with the battery measured, and on a
    plant with resistance +35 % at 9 V that the controller does not measure (it plans with its
    estimate of vbat, and with resistance_estimated with its estimate of R too)."""
    scenario = JUMP_IN_PLAN if name == "jump-in-plan" else load_scenario(name)
    estimated = plant_case.endswith("R-estimated")
    settings = dataclasses.replace(PLANNED, setpoint=dataclasses.replace(PLANNED.setpoint, feedback=feedback))
    settings = dataclasses.replace(settings, battery=dataclasses.replace(settings.battery,
                                                                         resistance_estimated=estimated))
    if plant_case == "nominal":
        rec = run_closed_loop(scenario, "default", settings=settings)
        parameters = {"battery_voltage": SETTINGS.plant.battery_voltage}
    else:
        plant = Mismatch(resistance=0.35, battery_voltage=9.0).apply(SETTINGS.plant, "R+35%, 9 V")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a braking beyond the margin: the C FMU logs it
            rec = run_closed_loop(scenario, "default", settings=settings, plant_params=plant,
                                  measured_battery=False)
        parameters = {"battery_measured": False, "battery_voltage": 99.0, "resistance_estimated": estimated}
    parameters["setpoint_feedback"] = feedback
    got = run_c(fmu, 0, rec, setpoint_planner=True, **parameters)
    difference = np.abs(got - rec["u"])
    print(f"{name}: max |u_C - u_Python| = {difference.max():.3g} over {len(rec)} samples")
    assert np.array_equal(got, rec["u"]), (difference.max(), np.argmax(difference))
    assert np.sum(np.abs(rec["u"]) >= 0.85) > 10  # it drove near the margin
    shaped = run_c(fmu, 0, rec, setpoint_planner=False, **parameters)
    assert np.max(np.abs(shaped - got)) > 0.1  # the parameter reached the law


# the Python FMU with feedback: TrajectoryPlanner.snapshot leaves out follow's _target, _braking and
# planned_braking_time, so a state saved in the driving phase does not replay (planner.py: the lead's)
STATE_CASES = [("TripleStepController", False), ("TripleStepControllerC", False),
               ("TripleStepControllerC", True),
               ("TripleStepController", True)]


@pytest.mark.parametrize("name,feedback", STATE_CASES,
                         ids=["python", "c", "c-feedback", "python-feedback"])
def test_fmu_state_mid_plan(fmu_dir, name, feedback):
    """getFMUstate while a plan runs (with setpoint_feedback: in its driving phase), run on,
    setFMUstate (and a serialized copy): the rest of u again, bit for bit; and Python's u."""
    settings = dataclasses.replace(PLANNED, setpoint=dataclasses.replace(PLANNED.setpoint, feedback=feedback))
    rec = run_closed_loop(JUMP_IN_PLAN, "default", settings=settings)
    host = Host(fmu_dir / f"{name}.fmu", "state")
    try:
        host.initialize(setpoint_planner=True, setpoint_feedback=feedback, position_ref=rec["reference"][0],
                        position=rec["position"][0], current=rec["current"][0])
        head, first, again, copied = state_replay(host, rec, 65)  # 15 ms into the first plan
    finally:
        host.close()
    assert np.array_equal(again, first) and np.array_equal(copied, first)
    assert np.array_equal(np.concatenate([head, first])[:, 0], rec["u"])


# -- refusals -------------------------------------------------------------------------------------------
BAD_PLANNER = (({"setpoint_duty_margin": 1.5}, "setpoint_duty_margin"),
               ({"setpoint_duty_margin": 0.0}, "setpoint_duty_margin"),
               ({"setpoint_braking_time": 0.0}, "setpoint_braking_time"),
               ({"setpoint_drive_margin": 1.2}, "setpoint_drive_margin"))


@pytest.mark.parametrize("parameters,topic", BAD_PLANNER, ids=[f"{p}" for p, _ in BAD_PLANNER])
def test_a_bad_planner_parameter_is_refused_by_name(fmu_dir, fmu, parameters, topic, capfd):
    python_call, _ = refusal(fmu_dir / "TripleStepController.fmu", parameters)
    python_log = capfd.readouterr()
    c_call, _ = refusal(fmu, parameters)
    c_log = capfd.readouterr()
    assert "accepted" not in (python_call, c_call) and STAGES.index(c_call) <= STAGES.index(python_call)
    assert topic in c_log.out and topic in python_log.out + python_log.err, (c_log, python_log)
    assert len([line for line in c_log.out.splitlines() if topic in line]) == 1  # one line


@pytest.mark.parametrize("name", ["TripleStepController", "TripleStepControllerC"])
def test_a_target_out_of_reach_is_an_error_at_its_sample(fmu_dir, name, capfd):
    """At duty 0.2 the model never reaches 11 mm (the spring): the jump's sample fails (fmi2Error), the
    C message naming the time and the target."""
    host = Host(fmu_dir / f"{name}.fmu", "reach")
    failed_at = None
    try:
        host.initialize(setpoint_planner=True, setpoint_duty_margin=0.2)
        for k in range(20):
            host.set(position_ref=0.011 if k >= 10 else 0.0)
            try:
                host.get("u")
                host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
            except FMICallException:
                failed_at = k
                break
    finally:
        host.slave.freeInstance()
    log = capfd.readouterr()
    assert failed_at == 10
    assert "does not reach 0.011 m within 1 s at duty 0.2 of 12 V" in log.out + log.err
    if name.endswith("C"):
        assert "[ERROR] reach: set-point planner at t = 0.01 s: the model does not reach 0.011 m" in log.out


# -- the all-C loop through the master ------------------------------------------------------------------
MODES = {"off": {"setpoint_planner": False}, "planned": {"setpoint_planner": True},
         "feedback": {"setpoint_planner": True, "setpoint_feedback": True}}


def all_c_run(system, scenario: Scenario, mode: str) -> tuple[np.ndarray, float]:
    """The all-C loop (clutch_loop_c.ssd) on `scenario`, nominal plant, the controller's set-point
    `mode` (MODES): the recorded columns and the wall time of the run [s]."""
    x0 = scenario.initial_position
    start = {"Plant": C_LOOP.plant_start(x0, holding_current(ActuatorDynamics(SETTINGS.plant), x0)),
             "Controller": {"variant": 0, **MODES[mode]}}
    begin = time.perf_counter()
    result = system.run(scenario.stop_time, inputs={"position_ref": scenario.reference},
                        record=C_LOOP.recorded, start_values=start)
    return result.data, time.perf_counter() - begin


def settling_as_the_study(data: np.ndarray, scenario: Scenario, study: dict) -> float:
    """Each step of `data` (an all-C run) against the study's row (segment metrics of the plain-Python
    loop): settling within 1 ms, overshoot < 0.2 mm, steady error < 0.1 mm. Returns the worst settling [s]."""
    segments = scenario.segments()
    worst = 0.0
    for seg, m in zip(segments, segment_metrics(data["time"], data["reference"], data["position"], data["u"],
                                                segments), strict=True):
        want = study[(scenario.name, f"{seg.previous * 1e3:g}->{seg.target * 1e3:g}")]
        assert m.settling_time is not None and want.settling_time is not None
        assert abs(m.settling_time - want.settling_time) <= 1.0e-3 + 1e-9, (scenario.name, seg, m, want)
        assert m.overshoot < 2e-4 and m.steady_state_error < 1e-4, (scenario.name, seg, m)
        worst = max(worst, m.settling_time)
    return worst


def test_the_all_c_loop_settles_as_the_python_study(fmu_dir):
    """planner_study's nominal case (plain Python loop; the open-loop plan 11-103 ms per step), the
    open-loop plan and the switch in feedback, through the all-C loop and the master: the same settling
    per step as the study's (`settling_as_the_study`). Prints the run times of the three modes."""
    study = {mode: {(row["scenario"], row["step"]): row["planned"]
                    for row in compare("nominal", 0.9, 8e-3, feedback=mode == "feedback")}
             for mode in ("planned", "feedback")}
    timings = dict.fromkeys(MODES, 0.0)
    worst = dict.fromkeys(study, 0.0)
    with load_loop("default", fmu_dir, all_c=True) as system:
        for scenario in map(load_scenario, SCENARIOS):
            for mode in MODES:
                data, seconds = all_c_run(system, scenario, mode)
                timings[mode] += seconds
                if mode in study:
                    worst[mode] = max(worst[mode], settling_as_the_study(data, scenario, study[mode]))
    print("all-C loop: worst settling " + ", ".join(f"{mode} {t * 1e3:.0f} ms" for mode, t in worst.items())
          + "; run time " + ", ".join(f"{mode} {t:.3f} s" for mode, t in timings.items()))
    assert worst["planned"] <= 0.104
