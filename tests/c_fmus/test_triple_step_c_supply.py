"""TripleStepControllerC's joint estimate of battery voltage and armature resistance (part "supply",
control/supply.py) against the Python controller on the same inputs: u and both estimates
(battery_voltage_estimate, armature_resistance_estimate) sample by sample, with the battery unmeasured
and measured, ideal sensors and seeded noise; the FMU state keeps the estimate; bad clamps are refused
as by the Python FMU. Off (the default), the outputs are the model's resistance and nothing changes
(tests/control/test_supply.py proves the bits in Python)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_triple_step_c_cases import TS, assert_same_u, refusal

from clutch_fmu.control.sensors import SensorNoise
from clutch_fmu.control.settings import load_controller
from clutch_fmu.control.triple_step import TripleStepController
from clutch_fmu.studies.closed_loop import run_closed_loop
from clutch_fmu.studies.mismatch import Mismatch
from clutch_fmu.studies.scenarios import load_scenario

from fmi_host import Host

SETTINGS = load_controller()
# corner 85 of the envelope (models/requirements/robustness.toml), where vbat alone overshoots 0.494 mm
CORNER_85 = Mismatch(mass=0.2, friction=-0.5, battery_voltage=16.0, battery_measured=False, spring_scale=0.9,
                     inductance=0.3, resistance=-0.35, inertia=0.1)


def estimating(measured: bool = False):
    battery = dataclasses.replace(SETTINGS.battery, measured=measured, resistance_estimated=True)
    return dataclasses.replace(SETTINGS, battery=battery)


def python_estimates(settings, rec, noise, vbat):
    """(vbat, R) the Python controller used at each sample of `rec` (fed its inputs open loop)."""
    ctrl = TripleStepController(settings, noise=noise)
    ctrl.reset(rec["reference"][0], rec["position"][0], rec["current"][0])
    out = np.empty((len(rec), 2))
    for k, (r, x1, x3) in enumerate(zip(rec["reference"], rec["position"], rec["current"], strict=True)):
        ctrl.sample(r, x1, x3, vbat)
        out[k] = ctrl.vbat, ctrl.resistance
    return out


def c_run(fmu, rec, first: int = 0, host: Host | None = None, **parameters) -> np.ndarray:
    """(u, battery_voltage_estimate, armature_resistance_estimate) of the FMU on the inputs of `rec`."""
    own = host is None
    host = host or Host(fmu, "supply")
    try:
        if own:
            host.slave.setupExperiment(startTime=0.0)
            host.set(position_ref=rec["reference"][0], position=rec["position"][0], current=rec["current"][0],
                     **{"resistance_estimated": True, **parameters})
            host.slave.enterInitializationMode()
            host.slave.exitInitializationMode()
        got = np.empty((len(rec) - first, 3))
        for k in range(first, len(rec)):
            host.set(position_ref=rec["reference"][k], position=rec["position"][k], current=rec["current"][k])
            got[k - first] = host.get("u", "battery_voltage_estimate", "armature_resistance_estimate")
            host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
        return got
    finally:
        if own:
            host.close()


CASES = [("step-1-11", CORNER_85, None), ("full-stroke", Mismatch(resistance=0.35, battery_voltage=9.0), 3),
         ("step-11-12", Mismatch(resistance=-0.35, battery_voltage=14.0, battery_measured=True), None)]


@pytest.mark.parametrize("scenario,mismatch,seed", CASES, ids=["corner85", "R+35-9V-noise", "R-35-measured"])
def test_the_supply_estimate_is_pythons(fmu_dir, scenario, mismatch, seed):
    measured = mismatch.battery_measured
    settings = estimating(measured)
    plant = mismatch.apply(SETTINGS.plant)
    noise = SensorNoise(2e-6, 0.05, seed) if seed is not None else None
    rec = run_closed_loop(load_scenario(scenario), "default", settings=settings, noise=noise,
                          plant_params=plant, measured_battery=measured)
    vbat = plant.battery_voltage if measured else 50.0  # unmeasured: the input is not read
    python = python_estimates(settings, rec, noise, vbat)
    got = c_run(fmu_dir / "TripleStepControllerC.fmu", rec, battery_measured=measured, battery_voltage=vbat,
                **({"sensor_noise": True, "noise_seed": seed} if seed is not None else {}))
    assert_same_u(got[:, 0], rec)
    assert np.max(np.abs(got[:, 1] - python[:, 0])) <= 1e-12 * 16.0
    assert np.max(np.abs(got[:, 2] - python[:, 1])) <= 1e-12 * 0.3
    # it did estimate: R moved off the model's 0.15 Ohm towards the plant's
    truth = plant.armature_resistance
    assert abs(python[-1, 1] / truth - 1.0) < 0.1 < abs(0.15 / truth - 1.0)


@pytest.mark.parametrize("name", ["TripleStepController", "TripleStepControllerC"])
def test_fmu_state_keeps_the_supply_estimate(fmu_dir, name):
    """getFMUstate mid-run, run on, setFMUstate: the rest of u and of both estimates again, bit for bit."""
    settings = estimating()
    rec = run_closed_loop(load_scenario("full-stroke"), "default", settings=settings, stop_time=0.3,
                          plant_params=CORNER_85.apply(SETTINGS.plant), measured_battery=False)
    host = Host(fmu_dir / f"{name}.fmu", "state")
    try:
        host.slave.setupExperiment(startTime=0.0)
        host.set(position_ref=rec["reference"][0], position=rec["position"][0], current=rec["current"][0],
                 battery_measured=False, resistance_estimated=True)
        host.slave.enterInitializationMode()
        host.slave.exitInitializationMode()
        head = c_run(None, rec[:60], host=host)  # the step at 50 ms: the estimates move
        state = host.slave.getFMUstate()
        first = c_run(None, rec, 60, host=host)
        host.slave.setFMUstate(state)
        again = c_run(None, rec, 60, host=host)
    finally:
        host.close()
    assert np.array_equal(again, first)
    assert abs(head[-1, 2] - 0.15) > 0.01  # moving when the state was taken
    assert_same_u(np.concatenate([head, first])[:, 0], rec)


def test_off_the_output_is_the_model_resistance(fmu_dir):
    rec = run_closed_loop(load_scenario("step-1-11"), "default", stop_time=0.1)
    for name in ("TripleStepController", "TripleStepControllerC"):
        got = c_run(fmu_dir / f"{name}.fmu", rec, resistance_estimated=False, model_armature_resistance=0.2)
        assert np.all(got[:, 2] == 0.2)


BAD = (({"resistance_estimated": True, "resistance_minimum": 0.3, "resistance_maximum": 0.2},
        "resistance_maximum"),
       ({"variant": 1, "resistance_minimum": 0.0}, "resistance_minimum"))


@pytest.mark.parametrize("parameters,topic", BAD, ids=[t for _p, t in BAD])
def test_bad_clamps_are_refused_as_by_the_python_fmu(fmu_dir, parameters, topic, capfd):
    python_call, _ = refusal(fmu_dir / "TripleStepController.fmu", parameters)
    python_log = capfd.readouterr()
    c_call, _ = refusal(fmu_dir / "TripleStepControllerC.fmu", parameters)
    c_log = capfd.readouterr()
    assert python_call == c_call == "initialization", (c_log, python_log)
    assert topic in c_log.out + c_log.err and topic in python_log.out + python_log.err, (c_log, python_log)


