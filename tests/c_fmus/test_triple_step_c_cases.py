"""TripleStepControllerC against the Python controller on every case the issue names: every scenario
of models/scenarios/ and every plant mismatch of the report, each variant, ideal sensors; the
sampling rule in a Jacobi calling order (read before set) against the Python FMU; and the errors.

"u equal to 1e-12 (relative)": relative to u's full scale (the duty ratio, |u| <= 1), so an absolute
bound of 1e-12 on each sample. A bound relative to each sample's own |u| is ill-posed where the
law's terms cancel (u ~ 1e-5 at rest is the sum of terms ~ 0.1 rounded in another order: measured
2.6e-12 of such a sample, 5e-15 absolute). Measured: at most 6.0e-15 over the 52 cases below."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from triple_step_c_runs import run_c

from clutch_fmu.control.sensors import SensorNoise
from clutch_fmu.control.settings import VARIANTS, load_controller
from clutch_fmu.control.triple_step import TripleStepController
from clutch_fmu.studies.closed_loop import run_closed_loop
from clutch_fmu.studies.experiment import Mismatch
from clutch_fmu.studies.report import ROBUSTNESS_MISMATCHES, ROBUSTNESS_SCENARIOS
from clutch_fmu.studies.scenarios import load_scenario, scenario_names

from fmi_host import Host

SETTINGS = load_controller()
TS = SETTINGS.sample_time
FULL_SCALE_TOLERANCE = 1e-12  # |u_C - u_Python| per sample, u's full scale being 1


@pytest.fixture(scope="module")
def fmu(fmu_dir):
    return fmu_dir / "TripleStepControllerC.fmu"


def drive(fmu, variant: int, rec: np.ndarray, vbat: float) -> np.ndarray:
    """u of the FMU fed the recorded reference, position and current sample by sample (set, get,
    step: the Gauss-Seidel order of the master), the battery voltage `vbat` [V]."""
    return run_c(fmu, variant, rec, battery_voltage=vbat)


def assert_same_u(got: np.ndarray, rec: np.ndarray) -> float:
    difference = float(np.max(np.abs(got - rec["u"])))
    assert difference <= FULL_SCALE_TOLERANCE, difference
    print(f"max |u_C - u_Python| = {difference:.2g}")
    assert np.ptp(rec["u"]) > 0.05  # the law worked: a weak case would pass anything
    return difference


@pytest.mark.parametrize("scenario", scenario_names())
@pytest.mark.parametrize("variant", VARIANTS)
def test_every_scenario_and_variant(fmu, scenario, variant):
    rec = run_closed_loop(load_scenario(scenario), variant)
    assert_same_u(drive(fmu, VARIANTS.index(variant), rec, SETTINGS.plant.battery_voltage), rec)


@pytest.mark.parametrize("mismatch,measured", ROBUSTNESS_MISMATCHES,
                         ids=[f"{m}{'' if b else '-unmeasured'}" for m, b in ROBUSTNESS_MISMATCHES])
@pytest.mark.parametrize("scenario", ROBUSTNESS_SCENARIOS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_every_mismatch_of_the_report(fmu, mismatch, measured, scenario, variant):
    """The report's robustness runs: the plant perturbed, the controller nominal; the battery voltage
    the controller reads is the plant's (measured) or its nominal one."""
    plant = Mismatch.parse(mismatch, measured).apply(SETTINGS.plant, mismatch)
    rec = run_closed_loop(load_scenario(scenario), variant, plant_params=plant, measured_battery=measured)
    if measured:
        assert_same_u(drive(fmu, VARIANTS.index(variant), rec, plant.battery_voltage), rec)
    else:  # not read: a wrong input would show (the default variant estimates vbat, the others assume 12 V)
        got = run_c(fmu, VARIANTS.index(variant), rec, battery_voltage=99.0, battery_measured=False)
        assert_same_u(got, rec)


@pytest.mark.parametrize("vbat,seed", [(9.0, None), (15.5, 3)])
def test_the_battery_estimate_is_pythons(fmu, vbat, seed):
    """An unmeasured battery (battery.py): the C controller's estimate (battery_voltage_estimate) and u
    are the Python controller's on the same inputs, ideal and with seeded sensor noise (measured:
    identical)."""
    settings = dataclasses.replace(SETTINGS, battery=dataclasses.replace(SETTINGS.battery, measured=False))
    noise = SensorNoise(2e-6, 0.05, seed) if seed is not None else None
    rec = run_closed_loop(load_scenario("step-0-10-11-0"), "default", settings=settings, noise=noise,
                          plant_params=SETTINGS.plant.replace(battery_voltage=vbat))
    ctrl = TripleStepController(settings, noise=noise)
    ctrl.reset(rec["reference"][0], rec["position"][0], rec["current"][0])
    estimates = []
    for r, x1, x3 in zip(rec["reference"], rec["position"], rec["current"], strict=True):
        ctrl.sample(r, x1, x3, 12.0)
        estimates.append(ctrl.vbat)
    assert abs(np.median(estimates[100:]) - vbat) < 0.1  # it did estimate the plant's voltage
    host = Host(fmu, "battery")
    try:
        host.slave.setupExperiment(startTime=0.0)
        host.set(position_ref=rec["reference"][0], position=rec["position"][0], current=rec["current"][0],
                 battery_measured=False, battery_voltage=50.0,
                 **({"sensor_noise": True, "noise_seed": seed} if seed is not None else {}))
        host.slave.enterInitializationMode()
        host.slave.exitInitializationMode()
        got = np.empty((len(rec), 2))
        for k in range(len(rec)):
            host.set(position_ref=rec["reference"][k], position=rec["position"][k], current=rec["current"][k])
            got[k] = host.get("u", "battery_voltage_estimate")
            host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
    finally:
        host.close()
    assert_same_u(got[:, 0], rec)
    assert np.max(np.abs(got[:, 1] - np.array(estimates))) <= 1e-12 * vbat


@pytest.mark.parametrize("name", ["TripleStepController", "TripleStepControllerC"])
def test_fmu_state_keeps_the_battery_estimate(fmu_dir, name):
    """getFMUstate mid-run (the estimate still moving), run on, setFMUstate and a serialized copy: the
    rest of u and of battery_voltage_estimate again, bit for bit, in the Python and the C FMU."""
    settings = dataclasses.replace(SETTINGS, battery=dataclasses.replace(SETTINGS.battery, measured=False))
    rec = run_closed_loop(load_scenario("full-stroke"), "default", settings=settings, stop_time=0.3,
                          plant_params=SETTINGS.plant.replace(battery_voltage=15.0))
    host = Host(fmu_dir / f"{name}.fmu", "state")

    def run(first: int, last: int) -> np.ndarray:
        out = np.empty((last - first, 2))
        for k in range(first, last):
            host.set(position_ref=rec["reference"][k], position=rec["position"][k], current=rec["current"][k])
            out[k - first] = host.get("u", "battery_voltage_estimate")
            host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
        return out

    try:
        host.slave.setupExperiment(startTime=0.0)
        host.set(position_ref=rec["reference"][0], position=rec["position"][0], current=rec["current"][0],
                 battery_measured=False)
        host.slave.enterInitializationMode()
        host.slave.exitInitializationMode()
        head = run(0, 52)  # the step at 50 ms: the estimate leaves 12 V
        state = host.slave.getFMUstate()
        serialized = host.slave.serializeFMUstate(state)
        first = run(52, len(rec))
        host.slave.setFMUstate(state)
        again = run(52, len(rec))
        host.slave.setFMUstate(host.slave.deSerializeFMUstate(serialized))
        copied = run(52, len(rec))
    finally:
        host.close()
    assert np.array_equal(again, first) and np.array_equal(copied, first)
    assert abs(head[-1, 1] - 15.0) > 0.1 and abs(first[-1, 1] - 15.0) < 0.2  # learnt after the state
    assert_same_u(np.concatenate([head, first])[:, 0], rec)


# -- the sampling rule in another calling order --------------------------------------------------------
def jacobi_order(fmu, rec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A Jacobi master's order: after each step read u (the sample is taken with the inputs still
    there), then set the new inputs and read again. Returns (first reads, second reads)."""
    host = Host(fmu, "jacobi")
    try:
        host.initialize(position_ref=rec["reference"][0], position=rec["position"][0],
                        current=rec["current"][0])
        first, second = np.empty(len(rec)), np.empty(len(rec))
        for k in range(len(rec)):
            first[k] = host.get("u")[0]
            host.set(position_ref=rec["reference"][k], position=rec["position"][k], current=rec["current"][k])
            second[k] = host.get("u")[0]
            host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
        return first, second
    finally:
        host.close()


def test_the_first_read_at_a_sample_instant_takes_the_sample_as_in_python(fmu_dir, fmu):
    """Both FMUs take a sample instant's sample at the first fmi2GetReal: inputs set after it do not
    change u, and the C and Python FMUs give the same u in this order too."""
    rec = run_closed_loop(load_scenario("step-0-10-11-0"), "default", stop_time=0.3)
    c_first, c_second = jacobi_order(fmu, rec)
    py_first, py_second = jacobi_order(fmu_dir / "TripleStepController.fmu", rec)
    assert np.array_equal(c_first, c_second) and np.array_equal(py_first, py_second)
    assert np.max(np.abs(c_first - py_first)) <= FULL_SCALE_TOLERANCE
    # the inputs of the previous instant were used: not the Gauss-Seidel run's u
    assert np.max(np.abs(c_first - rec["u"])) > 1e-3


def test_a_jacobi_master_runs_the_c_and_python_loops_alike(fmu_dir, fmu):
    from clutch_fmu.studies.experiment import loop_system_path
    from cosim.master.system import System

    sc = load_scenario("step-0-10-11-0")
    runs = {}
    for name, controller in (("python", fmu_dir / "TripleStepController.fmu"), ("c", fmu)):
        replace = {"Controller": controller, "Plant": fmu_dir / "ClutchActuator.fmu"}
        with System.load(loop_system_path(), replace=replace) as system:
            runs[name] = system.run(0.4, inputs={"position_ref": sc.reference}, algorithm="jacobi",
                                    record=["position", "u"],
                                    start_values={"Plant": {"position_start": sc.initial_position}}).data
    assert np.max(np.abs(runs["c"]["u"] - runs["python"]["u"])) <= FULL_SCALE_TOLERANCE
    assert np.max(np.abs(runs["c"]["position"] - runs["python"]["position"])) <= 1e-12
    assert np.ptp(runs["python"]["position"]) > 0.005


# -- errors: the same refusals, at the same call, for the same reason --------------------------------
def refusal(fmu, parameters: dict) -> tuple[str, str]:
    """(the FMI call that failed, the FMU's log text) for `parameters` set before initialization."""
    messages: list[str] = []
    host = Host(fmu, "refuse")
    try:
        host.slave.setupExperiment(startTime=0.0)
        try:
            host.set(**parameters)
        except FMICallException:
            return "set", " ".join(messages)
        try:
            host.slave.enterInitializationMode()
            host.slave.exitInitializationMode()
        except FMICallException:
            return "initialization", " ".join(messages)
        return "accepted", ""
    finally:
        host.slave.freeInstance()


STAGES = ("set", "initialization", "accepted")
BAD_PARAMETERS = (
    ({"variant": 7}, "variant"),
    ({"observer_substeps": 0}, "observer_substeps"),
    ({"sample_time": 0.0}, "sample_time"),
    ({"model_mass": 0.0}, "mass"),
    ({"adc_position_bits": 30}, "bits"),
    ({"adc_current_min": 50.0, "adc_current_max": -50.0}, "ADC ranges"),
    ({"model_mass": -1.0}, "mass"),
    ({"observer_force_noise": 0.0, "observer_voltage_noise": 0.0, "observer_disturbance_noise": 0.0,
      "sensor_position_noise": 0.0, "sensor_current_noise": 0.0, "adc_enabled": False}, "noise"),
    ({"battery_measured": False, "battery_minimum": 15.0, "battery_maximum": 10.0}, "battery_maximum"),
    ({"variant": 1, "battery_minimum": 0.0}, "battery_minimum"),
)


@pytest.mark.parametrize("parameters,topic", BAD_PARAMETERS, ids=[t for _p, t in BAD_PARAMETERS])
def test_bad_parameters_are_refused_as_by_the_python_fmu(fmu_dir, fmu, parameters, topic, capfd):
    python_call, _ = refusal(fmu_dir / "TripleStepController.fmu", parameters)
    python_log = capfd.readouterr()
    c_call, _ = refusal(fmu, parameters)
    c_log = capfd.readouterr()
    assert python_call != "accepted", python_log
    # the same call, or earlier: the C layer also holds fmi2Set to the declared min/max, which
    # pythonfmu does not (adc_position_bits = 30 > max 24: refused at set in C, at initialization in
    # Python); a rule of the Python fmi2Set (> 0) is the C fmi2Set's too (CfmuVariable.above_min)
    assert STAGES.index(c_call) <= STAGES.index(python_call), (c_log, python_log)
    assert topic in c_log.out + c_log.err and topic in python_log.out + python_log.err, (c_log, python_log)
