"""TripleStepControllerC (hand-written C, SI, the Python FMU's interface) against the Python
TripleStepController: the u sequence on step-0-10-11-0, driven open loop with the plant outputs that
the Python closed loop recorded (ideal sensors, ADC on), sample by sample, for each variant.

The C FMU is not in the registry of `clutch-fmu build` yet (`c_fmus.triple_step_c`): built here."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description

from clutch_fmu.c_fmus.triple_step_c import triple_step_c_spec
from clutch_fmu.control.settings import VARIANTS, load_controller
from clutch_fmu.python_fmus.controller_slave import triple_step_variables
from clutch_fmu.studies.closed_loop import run_closed_loop
from clutch_fmu.studies.scenarios import load_scenario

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


def run_c(fmu, variant: int, rec: np.ndarray) -> np.ndarray:
    host = Host(fmu, "tsc")
    try:
        host.slave.setupExperiment(startTime=0.0)
        host.set(variant=variant, position_ref=rec["reference"][0], position=rec["position"][0],
                 current=rec["current"][0])
        host.slave.enterInitializationMode()
        host.slave.exitInitializationMode()
        out = np.empty(len(rec))
        for k in range(len(rec)):
            host.set(position_ref=rec["reference"][k], position=rec["position"][k], current=rec["current"][k])
            out[k] = host.get("u")[0]
            host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
        return out
    finally:
        host.close()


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


# -- the observer gain alone: C (its own expm and Riccati iteration) against observer.observer_gain --------
MODEL_CHANGES = ({}, {"model_mass": 1.6, "model_inductance": 3e-4}, {"model_spring_c1": -30000.0},
                 {"observer_linearization_position": 0.012, "observer_force_noise": 50.0},
                 {"adc_enabled": 0.0, "sensor_current_noise": 0.2})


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


@pytest.mark.parametrize("changes", MODEL_CHANGES, ids=lambda c: ",".join(c) or "nominal")
def test_observer_gain_equals_the_python_one(fmu, tmp_path, changes):
    import ctypes
    import zipfile

    with zipfile.ZipFile(fmu) as z:
        z.extract("binaries/linux64/TripleStepControllerC.so", tmp_path)
    lib = ctypes.CDLL(str(tmp_path / "binaries/linux64/TripleStepControllerC.so"))
    names = [v.name for v in triple_step_variables(load_controller())]
    n = len(changes)
    vrs = (ctypes.c_int * max(n, 1))(*[names.index(k) for k in changes])
    values = (ctypes.c_double * max(n, 1))(*changes.values())
    out = (ctypes.c_double * 8)()
    assert lib.triple_step_c_observer_gain(vrs, values, n, out) == 0
    got = np.array(out[:]).reshape(4, 2)
    want = python_gain(changes)
    assert np.max(np.abs(got - want) / np.abs(want)) <= 1e-12
    if changes:
        assert np.max(np.abs(want - python_gain({})) / np.abs(want)) > 1e-4  # the change matters


ESTIMATES = ("Controller.velocity_estimate", "Controller.force_estimate")


# -- closed loop through the master, in place of the Python TripleStepController FMU ---------------------
def test_closed_loop_equals_the_python_fmu(fmu_dir, fmu, tmp_path):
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
    for name, replacement in (("python", fmu_dir / "TripleStepController.fmu"), ("c", fmu)):
        starts = {"Plant": {"position_start": sc.initial_position}, "Controller": {"sensor_noise": False}}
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
