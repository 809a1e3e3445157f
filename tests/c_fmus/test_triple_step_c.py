"""TripleStepControllerC (hand-written C, SI, the Python FMU's interface) against the Python
TripleStepController: the u sequence on step-0-10-11-0, driven open loop with the plant outputs that
the Python closed loop recorded (ideal sensors, ADC on), sample by sample, for each variant; with the
seeded sensor noise on, on every scenario, each variant and two seeds; through the master in place of
the Python FMU (ideal and noisy); the FMU state with noise; the observer gain alone.

The C FMU is built here from its CFmuSpec (`c_fmus.triple_step_c`; also in the `c_fmus()` registry)."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description
from triple_step_c_runs import c_library, run_c

from clutch_fmu.c_fmus.triple_step_c import triple_step_c_spec
from clutch_fmu.control.sensors import SensorNoise
from clutch_fmu.control.settings import VARIANTS, load_controller
from clutch_fmu.python_fmus.controller_slave import triple_step_variables
from clutch_fmu.studies.closed_loop import run_closed_loop
from clutch_fmu.studies.scenarios import load_scenario, scenario_names

from fmi_host import Host

TS = load_controller().sample_time


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return triple_step_c_spec().build(tmp_path_factory.mktemp("triple_step_c"))


def test_interface_is_the_python_fmus(fmu):
    """Same names, causalities, units and start values as the Python TripleStepController FMU."""
    md = read_model_description(str(fmu))
    want = triple_step_variables(load_controller())
    assert len(md.modelVariables) == len(want)
    for g, w in zip(md.modelVariables, want, strict=True):
        assert (g.name, g.causality, g.unit, g.type) == (w.name, w.causality, w.unit, w.type)
        if w.start is not None:
            start = g.start.lower() == "true" if w.type == "Boolean" else float(g.start)
            assert start == w.start


# measured max |u_C - u_Python| per sample [1] (u in [-1, 1], so relative to full scale): 5e-15 for
# default (with scipy's raw solve_discrete_are gain, 3e-11 off the Riccati fixed point: 9e-14), 4e-15
# for the shaping variants
TOLERANCE = 1e-13


@pytest.mark.parametrize("variant", VARIANTS)
def test_u_equals_the_python_controllers(fmu, variant):
    rec = run_closed_loop(load_scenario("step-0-10-11-0"), variant)
    got = run_c(fmu, VARIANTS.index(variant), rec)
    want = rec["u"]
    assert np.max(np.abs(got - want)) <= TOLERANCE
    assert np.sum(np.abs(want) == 1.0) > 5 and np.sum(np.abs(want) < 0.5) > 100  # saturated and linear
    assert np.ptp(rec["position"]) > 0.005  # the step was made


def test_variants_differ(fmu):
    """The variant parameter changes the law (an unconnected parameter would pass the test above)."""
    rec = run_closed_loop(load_scenario("step-0-10-11-0"), "default")
    assert np.max(np.abs(run_c(fmu, 0, rec) - run_c(fmu, 1, rec))) > 1e-3


# -- seeded sensor noise: the C draws (numpy_normal.h) are numpy's, so u follows the Python's -----------
SCENARIOS = scenario_names()
SEEDS = (1, 12345)
NOISE_TOLERANCE = 1e-12  # relative to max |u|; measured: max abs 5.3e-15, relative 1.4e-14 (40 runs)


def noisy_python(scenario: str, variant: str, seed: int) -> np.ndarray:
    """The Python controller in closed loop with the sensor noise the FMU's start values give."""
    observer = load_controller().observer
    noise = SensorNoise(observer.position_noise, observer.current_noise, seed)
    return run_closed_loop(load_scenario(scenario), variant, noise=noise)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_u_with_sensor_noise_equals_the_python_controllers(fmu, scenario, variant, seed):
    rec = noisy_python(scenario, variant, seed)
    got = run_c(fmu, VARIANTS.index(variant), rec, sensor_noise=True, noise_seed=seed)
    want = rec["u"]
    assert np.max(np.abs(got - want)) <= NOISE_TOLERANCE * np.max(np.abs(want))
    assert np.max(np.abs(want)) > 0.1


def test_sensor_noise_changes_u_and_follows_the_seed(fmu):
    """The switch and the seed act (the test above would also pass if both sides ignored them): the
    ideal run, seed 1 and seed 2 all differ, and seed 1 is the Python's."""
    rec = noisy_python("step-0-10-11-0", "default", 1)
    ideal = run_c(fmu, 0, rec)
    seed1 = run_c(fmu, 0, rec, sensor_noise=True, noise_seed=1)
    seed2 = run_c(fmu, 0, rec, sensor_noise=True, noise_seed=2)
    assert np.max(np.abs(seed1 - rec["u"])) <= NOISE_TOLERANCE
    assert np.max(np.abs(seed1 - ideal)) > 1e-3 and np.max(np.abs(seed1 - seed2)) > 1e-3


def test_fmu_state_with_noise_replays_u_bit_for_bit(fmu):
    """getFMUstate mid-run, run on, setFMUstate (then a serialized copy): the rest of u again, bit for
    bit, so the generator's state is part of the FMU state (its draws would run on otherwise)."""
    rec = noisy_python("step-0-10-11-0", "default", 3)
    host = Host(fmu, "state")

    def run(first: int, last: int) -> np.ndarray:
        out = np.empty(last - first)
        for k in range(first, last):
            host.set(position_ref=rec["reference"][k], position=rec["position"][k], current=rec["current"][k])
            out[k - first] = host.get("u")[0]
            host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
        return out

    try:
        host.slave.setupExperiment(startTime=0.0)
        host.set(position_ref=rec["reference"][0], position=rec["position"][0], current=rec["current"][0],
                 sensor_noise=True, noise_seed=3)
        host.slave.enterInitializationMode()
        host.slave.exitInitializationMode()
        mid = len(rec) // 3
        head = run(0, mid)
        state = host.slave.getFMUstate()
        serialized = host.slave.serializeFMUstate(state)
        first = run(mid, len(rec))
        host.slave.setFMUstate(state)
        again = run(mid, len(rec))
        host.slave.setFMUstate(host.slave.deSerializeFMUstate(serialized))
        copied = run(mid, len(rec))
    finally:
        host.close()
    assert np.array_equal(again, first) and np.array_equal(copied, first)
    whole = np.concatenate([head, first])
    assert np.max(np.abs(whole - rec["u"])) <= NOISE_TOLERANCE  # and it is the noisy run


def test_a_negative_noise_seed_is_refused_as_in_the_python_fmu(fmu, fmu_dir):
    """Both refuse noise_seed = -1 with fmi2Error, naming it and its bound 0: the C FMU at the set (cfmu
    checks every set against the variable's min), the Python FMU when it builds its noise (exit of
    initialization), "noise_seed must be >= 0". Setup's own check, behind the set's, through the
    gain hook (which sets values without cfmu's checks)."""
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    from cosim.master import fmilog

    logs = {}
    for name, path in (("c", fmu), ("python", fmu_dir / "TripleStepController.fmu")):
        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        log: list[str] = []
        callbacks, key = fmilog.routed_callbacks(lambda status, category, text, log=log: log.append(text))
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="seed")
        slave.instantiate(callbacks=callbacks)
        try:
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.setBoolean([vr["sensor_noise"]], [True])
            with pytest.raises(FMICallException) as info:
                slave.setInteger([vr["noise_seed"]], [-1])
                slave.exitInitializationMode()
            assert info.value.status == 3
        finally:
            slave.freeInstance()
            fmilog.release(key)
        logs[name] = log
    assert logs["c"] == ["fmi2SetInteger: noise_seed = -1 is outside [0, inf]"]
    assert len(logs["python"]) == 1 and logs["python"][0].endswith("noise_seed must be >= 0, got -1")
    assert gain_hook(fmu, {"sensor_noise": 1.0, "noise_seed": 5.0}) is not None
    assert gain_hook(fmu, {"sensor_noise": 1.0, "noise_seed": -1.0}) is None


# -- the observer gain alone: C (its own expm and Riccati iteration) against observer.observer_gain --------
MODEL_CHANGES = ({}, {"model_mass": 1.6, "model_inductance": 3e-4}, {"model_spring_c1": -30000.0},
                 {"observer_linearization_position": 0.012, "observer_force_noise": 50.0},
                 {"adc_enabled": 0.0, "sensor_current_noise": 0.2},
                 {"model_armature_resistance": 0.2025}, {"model_spring_scale": 1.1})  # issue 19 item 3


def python_gain(changes: dict) -> np.ndarray:
    import dataclasses

    from clutch_fmu.control.model import ControllerModel
    from clutch_fmu.control.observer import observer_gain
    from clutch_fmu.control.sensors import Sensors
    from clutch_fmu.plant.parameters import from_values

    settings = load_controller()
    plant = {k: v for k, v in settings.plant.values().items()}
    plant.update({k[len("model_"):]: v for k, v in changes.items() if k.startswith("model_")})
    params = from_values(plant, settings.plant.voltage_map, "test")
    observer = dataclasses.replace(settings.observer, **{k[len("observer_"):]: v for k, v in changes.items()
                                                         if k.startswith("observer_")})
    if "sensor_current_noise" in changes:
        observer = dataclasses.replace(observer, current_noise=changes["sensor_current_noise"])
    adc = dataclasses.replace(settings.adc, enabled=bool(changes.get("adc_enabled", settings.adc.enabled)))
    sensors = Sensors(adc)
    k, _ = observer_gain(ControllerModel(params), observer, settings.sample_time,
                         (sensors.position_adc.noise_variance, sensors.current_adc.noise_variance))
    return k


def gain_hook(fmu, changes: dict) -> np.ndarray | None:
    """triple_step_c_observer_gain: K (4x2) for the start values with `changes`, None if refused."""
    import ctypes

    names = [v.name for v in triple_step_variables(load_controller())]
    n = len(changes)
    vrs = (ctypes.c_int * max(n, 1))(*[names.index(k) for k in changes])
    values = (ctypes.c_double * max(n, 1))(*changes.values())
    out = (ctypes.c_double * 8)()
    if c_library(fmu).triple_step_c_observer_gain(vrs, values, n, out) != 0:
        return None
    return np.array(out[:]).reshape(4, 2)


@pytest.mark.parametrize("changes", MODEL_CHANGES, ids=lambda c: ",".join(c) or "nominal")
def test_observer_gain_equals_the_python_one(fmu, changes):
    got = gain_hook(fmu, changes)
    assert got is not None
    want = python_gain(changes)
    assert np.array_equal(got, want)  # the same operations in the same order (control/small_matrix.py)
    if changes:
        assert np.max(np.abs(want - python_gain({})) / np.abs(want)) > 1e-4  # the change matters


ESTIMATES = ("Controller.velocity_estimate", "Controller.force_estimate")


# -- closed loop through the master, in place of the Python TripleStepController FMU ---------------------
@pytest.mark.parametrize("noise", [{"sensor_noise": False}, {"sensor_noise": True, "noise_seed": 7}],
                         ids=["ideal", "noisy"])
def test_closed_loop_equals_the_python_fmu(fmu_dir, fmu, tmp_path, noise):
    from lxml import etree

    from clutch_fmu.datafile import models_dir
    from cosim.master.system import System

    ssd = "http://ssp-standard.org/SSP1/SystemStructureDescription"
    root = etree.fromstring((models_dir() / "systems" / "clutch_loop.ssd").read_bytes())
    for comp in root.iterfind(".//ssd:Component", {"ssd": ssd}):
        comp.set("source", str(fmu_dir / comp.get("source").rsplit("/", 1)[-1]))
    path = tmp_path / "clutch_loop.ssd"
    path.write_bytes(etree.tostring(root, xml_declaration=True, encoding="UTF-8"))
    sc = load_scenario("step-0-10-11-0")
    runs = {}
    cases = [("python", fmu_dir / "TripleStepController.fmu", noise), ("c", fmu, noise)]
    if noise["sensor_noise"]:
        cases.append(("c_ideal", fmu, {"sensor_noise": False}))
    for name, replacement, controller in cases:
        starts = {"Plant": {"position_start": sc.initial_position}, "Controller": controller}
        with System.load(path, replace={"Controller": replacement}) as s:
            runs[name] = s.run(sc.stop_time, inputs={"position_ref": sc.reference},
                               record=["position", "u", *ESTIMATES], start_values=starts).data
    python, c = runs["python"], runs["c"]
    assert len(c) == len(python) == round(sc.stop_time / TS) + 1
    assert np.max(np.abs(c["u"] - python["u"])) <= TOLERANCE
    assert np.max(np.abs(c["position"] - python["position"])) <= 1e-12
    for name, scale in zip(ESTIMATES, (0.1, 100.0), strict=True):  # m/s, N
        assert np.max(np.abs(c[name] - python[name])) <= 1e-12 * scale
    assert np.ptp(python["position"]) > 0.005 and np.any(np.abs(python["u"]) == 1.0)
    if "c_ideal" in runs:  # the noise was on in both
        assert np.max(np.abs(c["u"] - runs["c_ideal"]["u"])) > 1e-3


# -- the sampling rule ---------------------------------------------------------------------------------
def test_half_sample_steps_hold_u_and_a_spanning_step_is_refused(fmu):
    """Steps of sample_time / 2: u changes only at the sample instants and equals the 1 ms run's; a
    step over two sample times is refused (fmi2Error)."""
    from fmpy.fmi1 import FMICallException

    rec = run_closed_loop(load_scenario("step-0-10-11-0"), "default", stop_time=0.3)
    want = run_c(fmu, 0, rec)
    host = Host(fmu, "half")
    try:
        host.slave.setupExperiment(startTime=0.0)
        host.set(position_ref=rec["reference"][0], position=rec["position"][0], current=rec["current"][0])
        host.slave.enterInitializationMode()
        host.slave.exitInitializationMode()
        got, between = np.empty(len(rec)), np.empty(len(rec) - 1)
        for k in range(len(rec)):
            host.set(position_ref=rec["reference"][k], position=rec["position"][k], current=rec["current"][k])
            got[k] = host.get("u")[0]
            host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS / 2)
            if k + 1 < len(rec):
                host.set(position_ref=0.02, position=0.0)  # inputs between samples do not count
                between[k] = host.get("u")[0]
                host.slave.doStep(currentCommunicationPoint=(k + 0.5) * TS, communicationStepSize=TS / 2)
        assert np.array_equal(got, want)
        assert np.array_equal(between, want[:-1])
        with pytest.raises(FMICallException):
            host.slave.doStep(currentCommunicationPoint=len(rec) * TS, communicationStepSize=2 * TS)
    finally:
        host.close()
