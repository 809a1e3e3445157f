"""The TripleStepController and PIDController FMUs under fmpy's FMU2Slave (no project code in the
FMI path): description, the closed loop against the plain-Python one, sampling, state, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from clutch_fmu.plant.dynamics import ActuatorDynamics
from clutch_fmu.studies.closed_loop import holding_current, run_closed_loop
from clutch_fmu.studies.scenarios import load_scenario

from fmi_host import Host, run_fmu_loop

VARIANT_CODES = {"default": 0, "paper": 1, "full": 2, "filtered": 3}


@pytest.fixture(scope="module")
def triple_fmu(fmu_dir):
    return fmu_dir / "TripleStepController.fmu"


@pytest.fixture(scope="module")
def pid_fmu(fmu_dir):
    return fmu_dir / "PIDController.fmu"


@pytest.mark.parametrize("name,u_inputs", [
    ("TripleStepController", ["position_ref", "position", "current", "battery_voltage"]),
    ("PIDController", ["position_ref", "position"]),
])
def test_controller_description_is_complete(fmu_dir, name, u_inputs):
    path = fmu_dir / f"{name}.fmu"
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    variables = {v.name: v for v in md.modelVariables}
    assert all(v.unit for v in md.modelVariables if v.type == "Real"), "every Real declares its unit"
    assert variables["u"].variability == "discrete" and variables["u"].causality == "output"
    assert variables["battery_voltage"].start == "12.0"
    outputs = {o.variable.name: [d.name for d in o.dependencies] for o in md.outputs}
    assert outputs["u"] == u_inputs
    assert "u" in [u.variable.name for u in md.initialUnknowns]


@pytest.mark.parametrize("controller,scenario", [
    ("default", "step-0-10-11-0"), ("paper", "step-1-11"), ("filtered", "step-11-12"), ("pid", "step-1-11"),
])
def test_fmu_loop_equals_plain_python_loop(fmu_dir, params, controller, scenario):
    """Bit for bit: the same code behind FMI, the same order of operations, no sensor noise."""
    sc = load_scenario(scenario)
    x0 = sc.initial_position
    i0 = holding_current(ActuatorDynamics(params), x0)
    fmu = fmu_dir / ("PIDController.fmu" if controller == "pid" else "TripleStepController.fmu")
    parameters = {} if controller == "pid" else {"variant": VARIANT_CODES[controller]}
    rows = np.array(run_fmu_loop(fmu_dir / "ClutchActuator.fmu", fmu, sc.reference, sc.stop_time,
                                 start_position=x0, start_current=i0, controller_parameters=parameters))
    plain = run_closed_loop(sc, controller)
    assert np.array_equal(rows[:, 1], plain["position"])
    assert np.array_equal(rows[:, 4], plain["u"])


def _step_reference(t: float) -> float:
    return 5e-3 if t >= 0.01 - 1e-12 else 0.0


def test_half_millisecond_steps_give_the_same_u_sequence(fmu_dir, triple_fmu):
    """u changes only at the 1 ms sample instants; 0.5 ms and 1 ms master steps agree within the
    plant solver's tolerance (ADC off, so a tolerance-sized difference cannot flip a count)."""
    tight = {"rtol": 1e-9, "atol_position": 1e-11, "atol_velocity": 1e-8, "atol_current": 1e-6}
    runs = {}
    for step in (1e-3, 5e-4):
        rows = run_fmu_loop(fmu_dir / "ClutchActuator.fmu", triple_fmu, _step_reference, 0.2, step,
                            controller_parameters={"adc_enabled": False}, plant_parameters=tight)
        runs[step] = np.array([r[4] for r in rows])
    half = runs[5e-4]
    assert np.array_equal(half[1::2], half[0:-1:2]), "u is held between samples"
    assert np.ptp(runs[1e-3]) > 0.5  # the step moves u: the comparison is not of constants
    assert np.max(np.abs(half[::2] - runs[1e-3])) < 1e-5


@pytest.mark.parametrize("step", [7e-4, 2e-3])
def test_a_step_spanning_a_sample_instant_is_refused(triple_fmu, capsys, step):
    host = Host(triple_fmu, "ctrl")
    host.initialize()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.slave.doStep(0.0, step) if step > 1e-3 else (host.slave.doStep(0.0, step),
                                                            host.slave.doStep(step, step))
    out = capsys.readouterr().out
    assert "spans the sample instant t = 0.001 s" in out and "sample_time = 0.001 s" in out
    host.close()


@pytest.mark.parametrize("fmu_name,parameters", [
    ("TripleStepController", {"variant": 0}), ("TripleStepController", {"variant": 1}), ("PIDController", {}),
    ("TripleStepController", {"sensor_noise": True}), ("PIDController", {"sensor_noise": True}),
])
def test_state_save_restore_and_serialize_are_exact(fmu_dir, fmu_name, parameters):
    """The saved state holds observer, filters, integrator and the sample clock."""
    host = Host(fmu_dir / f"{fmu_name}.fmu", "ctrl")
    other = Host(fmu_dir / f"{fmu_name}.fmu", "copy", unzip_dir=host.unzip_dir)
    host.slave.setupExperiment(startTime=0.0)
    host.set(**parameters)
    host.slave.enterInitializationMode()
    host.slave.exitInitializationMode()
    other.initialize(**parameters)

    def drive(h, k0, n):
        out = []
        for k in range(k0, k0 + n):
            t = k * 5e-4
            h.set(position_ref=_step_reference(t), position=2e-3 * (1 - math.exp(-20 * t)), current=3.0)
            out.append(h.get("u")[0])
            h.slave.doStep(t, 5e-4)
        return out

    drive(host, 0, 41)  # stops between samples: the sample clock is part of the state
    state = host.slave.getFMUstate()
    first = drive(host, 41, 60)
    host.slave.setFMUstate(state)
    assert drive(host, 41, 60) == first
    other.slave.setFMUstate(other.slave.deSerializeFMUstate(host.slave.serializeFMUstate(state)))
    assert drive(other, 41, 60) == first
    host.slave.freeFMUstate(state)
    host.close()
    other.close()


def test_variant_presets_and_host_values(triple_fmu):
    host = Host(triple_fmu, "ctrl")
    host.initialize(variant=1)
    assert host.get("k0", "k3", "omega_n") == [-1e6, 100.0, 280.0]
    host.close()
    host = Host(triple_fmu, "ctrl")
    host.initialize(variant=3, k3=120.0)
    assert host.get("k0", "k3", "omega_n") == [-2.197e6, 120.0, 900.0]  # k0 of (s + 130)^4
    host.close()


def test_outputs_are_valid_in_initialization(triple_fmu):
    """During initialization u previews the first sample; the first sample after it equals it."""
    host = Host(triple_fmu, "ctrl")
    host.slave.setupExperiment(startTime=0.0)
    host.set(position_ref=0.011, position=0.011, current=9.0)
    host.slave.enterInitializationMode()
    preview = host.get("u")[0]
    host.slave.exitInitializationMode()
    assert preview == host.get("u")[0]
    assert 0.05 < preview < 0.3  # the duty that holds 9 A against the spring, not a made-up 0
    host.close()


@pytest.mark.parametrize("parameters,message", [
    ({"k3": 0.3}, "k3 must be > 0.5"),
    ({"k0": 5.0}, "k0 must be < 0 (Routh, eq. 21)"),
    ({"k1": -1.0}, "k0 + k1*k2 must be > 0 (Routh, eq. 21)"),
    ({"model_mass": -1.0}, "[mass] must be > 0 kg"),
    ({"adc_enabled": False, "sensor_position_noise": 0.0}, "measurement noise must be > 0"),
])
def test_invalid_controller_parameters_give_fmi2error(triple_fmu, capsys, parameters, message):
    host = Host(triple_fmu, "ctrl")
    host.slave.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.set(**parameters)
        host.slave.enterInitializationMode()
        host.slave.exitInitializationMode()
    assert message in capsys.readouterr().out
    host.slave.freeInstance()


def test_bad_inputs_and_settings_are_refused(triple_fmu, pid_fmu, capsys):
    host = Host(triple_fmu, "ctrl")
    for name, value, message in (("variant", 7, "variant must be 0..3"),
                                 ("sample_time", -1e-3, "sample_time must be > 0 s")):
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            host.set(**{name: value})
        assert message in capsys.readouterr().out
    host.initialize()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.set(position=math.nan)
    assert "ctrl: position = nan is not a finite number" in capsys.readouterr().out
    host.close()
    pid = Host(pid_fmu, "pid")
    pid.slave.setupExperiment(startTime=0.0)
    pid.set(derivative_filter_time=0.0)
    pid.slave.enterInitializationMode()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        pid.slave.exitInitializationMode()
    assert "derivative_filter_time must be > 0 s" in capsys.readouterr().out
    pid.slave.freeInstance()


@pytest.mark.parametrize("controller", ["default", "pid"])
def test_fmu_sensor_noise_equals_the_plain_loop_noise(fmu_dir, params, controller):
    """With sensor_noise on (seed 1, 2 um and 50 mA rms from controller.toml) the FMU loop repeats the
    plain loop with PAPER_NOISE bit for bit: the noise is drawn inside the controller's sensors."""
    from clutch_fmu.studies.closed_loop import PAPER_NOISE

    sc = load_scenario("step-1-11")
    x0 = sc.initial_position
    i0 = holding_current(ActuatorDynamics(params), x0)
    fmu = fmu_dir / ("PIDController.fmu" if controller == "pid" else "TripleStepController.fmu")
    noisy = {"sensor_noise": True, "noise_seed": 1}
    rows = np.array(run_fmu_loop(fmu_dir / "ClutchActuator.fmu", fmu, sc.reference, 0.3, start_position=x0,
                                 start_current=i0, controller_parameters=noisy))
    plain = run_closed_loop(sc, controller, noise=PAPER_NOISE, stop_time=0.3)
    quiet = run_closed_loop(sc, controller, stop_time=0.3)
    assert np.array_equal(rows[:, 4], plain["u"])
    assert not np.array_equal(plain["u"], quiet["u"])  # the noise is there
