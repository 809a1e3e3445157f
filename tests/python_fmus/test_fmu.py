"""The ClutchActuator FMU under fmpy: a complete description, the same trajectory as the plain-Python
plant, valid outputs at initialization, honest state save/restore, and clear errors."""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from clutch_fmu.build import build_all
from clutch_fmu.plant.actuator import ActuatorPlant
from clutch_fmu.plant.parameters import PLANT_KEYS
from clutch_fmu.python_fmus.actuator_slave import DEFAULT_TOLERANCES

from fmi_host import Host

OUTPUTS = ("position", "velocity", "current", "spring_force", "friction_force", "stop_force")


def duty_profile(k: int) -> float:
    """A closed-loop-like duty: saturated travel, reversal, then small corrections every ms."""
    if k < 60:
        return 1.0
    if k < 110:
        return -0.3
    return 0.12 + 0.01 * math.sin(0.37 * k) + 0.004 * ((k * 7919) % 13 - 6) / 6


def load_profile(k: int) -> float:
    return 0.0 if k < 200 else 150.0


def test_fmu_validates_and_describes_everything(actuator_fmu):
    assert validate_fmu(str(actuator_fmu)) == []
    md = read_model_description(str(actuator_fmu))
    units = {u.name for u in md.unitDefinitions}
    reals = [v for v in md.modelVariables if v.type == "Real"]
    assert all(v.unit in units for v in reals)
    names = {v.name for v in md.modelVariables}
    assert set(PLANT_KEYS) <= names and {"u", "load_force", *OUTPUTS} <= names
    assert [o.variable.name for o in md.outputs] == list(OUTPUTS)
    assert {u.variable.name for u in md.initialUnknowns} == set(OUTPUTS)
    feedthrough = {o.variable.name: [d.name for d in o.dependencies] for o in md.outputs}
    assert feedthrough["position"] == [] and feedthrough["friction_force"] == ["load_force"]
    assert feedthrough["stop_force"] == ["load_force"]  # at rest on a stop it balances the load too
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and cs.canHandleVariableCommunicationStepSize
    with zipfile.ZipFile(actuator_fmu) as z:
        assert "numpy" in z.read("resources/requirements.txt").decode()


def test_build_is_reproducible(actuator_fmu, tmp_path):
    again = build_all(tmp_path, ["ClutchActuator"])[0]
    assert again.read_bytes() == actuator_fmu.read_bytes()


def test_fmu_reproduces_the_plain_python_plant(actuator_fmu, params):
    host = Host(actuator_fmu)
    host.initialize()
    plant = ActuatorPlant(params, tolerances=DEFAULT_TOLERANCES)
    fmu_rows, plain_rows = [], []
    for k in range(400):
        host.set(u=duty_profile(k), load_force=load_profile(k))
        host.slave.doStep(k * 1e-3, 1e-3)
        fmu_rows.append(host.get(*OUTPUTS))
        plant.time = k * 1e-3
        plant.advance(duty_profile(k), load_profile(k), 1e-3)
        plain_rows.append([*plant.y, plant.spring_force, plant.friction_force, plant.stop_force])
    host.close()
    fmu_rows, plain_rows = np.array(fmu_rows), np.array(plain_rows)
    assert fmu_rows[:, 0].max() > 5e-3  # it moved
    assert np.array_equal(fmu_rows, plain_rows)  # same code, same floating-point operations


@pytest.mark.parametrize("friction_model", [0, 1])
def test_end_stops_through_fmi(actuator_fmu, params, friction_model):
    """Held full duty with restitution 0.5 set as a start value: the FMU bounces and comes to rest on
    the upper stop as the plain-Python plant does; at rest the stop force is an output with direct
    feedthrough of the load (it balances thrust - spring - load; 0 once the load pulls it off)."""
    host = Host(actuator_fmu, f"stops{friction_model}")
    host.initialize(stop_restitution=0.5, friction_model=friction_model)
    model = "exact" if friction_model else "regularized"
    plant = ActuatorPlant(params.replace(stop_restitution=0.5), model, tolerances=DEFAULT_TOLERANCES)
    fmu_rows, plain_rows = [], []
    for k in range(300):
        host.set(u=1.0)
        host.slave.doStep(k * 1e-3, 1e-3)
        fmu_rows.append(host.get(*OUTPUTS))
        plant.time = k * 1e-3
        plant.advance(1.0, 0.0, 1e-3)
        plain_rows.append([*plant.y, plant.spring_force, plant.friction_force, plant.stop_force])
    assert np.array_equal(np.array(fmu_rows), np.array(plain_rows))
    position, speed, current = fmu_rows[-1][:3]
    assert (position, speed) == (params.stop_upper_position, 0.0)
    thrust = plant.model.thrust_per_ampere * current
    spring = plant.model.spring.force(position)
    for load in (100.0, thrust - spring + 1.0):  # pushed into the stop; then pulled off it
        host.set(load_force=load)
        expected = -(thrust - spring - load) if thrust - spring - load > 0.0 else 0.0
        assert host.get("stop_force")[0] == pytest.approx(expected, rel=1e-12, abs=0.0)
    host.close()


@pytest.mark.parametrize("changes", [
    {"armature_resistance": 0.2025, "spring_scale": 1.1},
    {"screw_lead": 0.0036, "rotor_inertia": 5.5e-5, "back_emf_constant": 0.05}])
def test_start_values_of_the_item3_parameters_reach_the_plant(actuator_fmu, params, changes):
    """Issue 19 item 3: armature resistance, spring scale, lead, inertia, Kv as start values: the FMU
    runs the plain-Python plant of the changed parameters, bit for bit, and not the nominal one."""
    host = Host(actuator_fmu)
    host.initialize(**changes)
    plant = ActuatorPlant(params.replace(**changes), tolerances=DEFAULT_TOLERANCES)
    nominal = ActuatorPlant(params, tolerances=DEFAULT_TOLERANCES)
    rows, plain, other = [], [], []
    for k in range(150):
        host.set(u=duty_profile(k), load_force=load_profile(k))
        host.slave.doStep(k * 1e-3, 1e-3)
        rows.append(host.get(*OUTPUTS))
        for p, out in ((plant, plain), (nominal, other)):
            p.time = k * 1e-3
            p.advance(duty_profile(k), load_profile(k), 1e-3)
            out.append([*p.y, p.spring_force, p.friction_force, p.stop_force])
    host.close()
    assert np.array_equal(np.array(rows), np.array(plain))
    assert np.max(np.abs(np.array(rows)[:, 0] - np.array(other)[:, 0])) > 1e-5


def test_a_resistance_that_makes_va_decrease_is_refused_at_initialization(actuator_fmu, capsys):
    host = Host(actuator_fmu, "plant")
    host.slave.setupExperiment(startTime=0.0)
    host.set(armature_resistance=1e-6)  # a legal value alone; the shifted map would fall somewhere
    host.slave.enterInitializationMode()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.slave.exitInitializationMode()
    assert "plant: [armature_resistance] 1e-06 Ohm makes va(x3) decrease" in capsys.readouterr().out
    host.slave.freeInstance()


def test_outputs_are_valid_at_initialization(actuator_fmu):
    host = Host(actuator_fmu)
    host.slave.setupExperiment(startTime=0.0)
    host.slave.enterInitializationMode()
    host.set(position_start=5e-3, current_start=2.0)
    during = host.get("position", "current", "spring_force")
    host.slave.exitInitializationMode()
    after = host.get(*OUTPUTS)
    host.close()
    spring_5mm = -0.86 * 125 + 17.97 * 25 - 33.08 * 5 + 2.38  # Fig. 4 polynomial at 5 mm, by hand
    assert during == pytest.approx([5e-3, 2.0, spring_5mm], rel=1e-12)
    # at rest within break-away (|141.4 - 178.7| N < Fc(5 mm) = 62.4 N) the friction holds the net force
    holding = 2 * math.pi / 0.004 * 0.045 * 2.0 - spring_5mm
    assert after == pytest.approx([5e-3, 0.0, 2.0, spring_5mm, holding, 0.0], rel=1e-12, abs=1e-15)


def test_step_size_independence_through_fmi(actuator_fmu):
    results = {}
    splits = {"1 ms": [1e-3] * 10, "10 ms": [1e-2], "irregular": [3e-4, 2.2e-3, 5e-4, 4e-3, 3e-3]}
    for name, split in splits.items():
        host = Host(actuator_fmu, name)
        host.initialize()
        t = 0.0
        for window in range(20):
            host.set(u=duty_profile(window * 10))
            for h in split:
                host.slave.doStep(t, h)
                t += h
        results[name] = np.array(host.get("position", "velocity", "current"))
        host.close()
    for name in ("10 ms", "irregular"):
        assert np.all(np.abs(results[name] - results["1 ms"]) < [1e-6, 1e-4, 0.05]), name


@pytest.mark.parametrize("friction_model", [0, 1])
def test_state_save_restore_and_serialization_are_exact(actuator_fmu, friction_model):
    host = Host(actuator_fmu)
    host.initialize(friction_model=friction_model)
    for k in range(150):
        host.set(u=duty_profile(k))
        host.slave.doStep(k * 1e-3, 1e-3)
    state = host.slave.getFMUstate()
    blob = host.slave.serializeFMUstate(state)

    def continue_run(h):
        rows = []
        for k in range(150, 200):
            h.set(u=duty_profile(k))
            h.slave.doStep(k * 1e-3, 1e-3)
            rows.append(h.get(*OUTPUTS))
        return rows

    first = continue_run(host)
    host.slave.setFMUstate(state)
    second = continue_run(host)
    host.slave.freeFMUstate(state)
    other = Host(actuator_fmu, "other", unzip_dir=host.unzip_dir)
    other.initialize()
    restored = other.slave.deSerializeFMUstate(blob)
    other.slave.setFMUstate(restored)
    third = continue_run(other)
    assert first == second == third  # bit for bit
    assert other.get_int("friction_model") == [friction_model]
    other.close()
    host.close()


def test_bad_values_give_fmi2error_naming_the_variable(actuator_fmu, capsys):
    host = Host(actuator_fmu, "plant")
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.set(mass=-1.0)
    assert "plant: [mass] must be > 0 kg, got -1.0" in capsys.readouterr().out
    host.initialize()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.set(u=math.nan)
    assert "plant: u = nan is not a finite number" in capsys.readouterr().out
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.set(position=1.0)
    assert "position is an output and cannot be set" in capsys.readouterr().out
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.set(inductance=1e-3)
    assert "inductance is a fixed parameter" in capsys.readouterr().out
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.slave.doStep(0.5, 1e-3)
    assert "doStep from t = 0.5 s, but the model is at t = 0.0 s" in capsys.readouterr().out
    host.set(u=0.2)  # the instance is still usable after an error status
    host.slave.doStep(0.0, 1e-3)
    assert host.get("current")[0] > 0.0
    host.close()


def test_errors_are_reported_with_debug_logging_off(actuator_fmu, capsys):
    host = Host(actuator_fmu, "quiet", logging=False)
    host.initialize()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.set(load_force=math.inf)
    assert "quiet: load_force = inf is not a finite number" in capsys.readouterr().out
    host.close()


def test_invalid_parameter_set_is_refused_at_initialization(actuator_fmu, capsys):
    host = Host(actuator_fmu, "plant")
    host.slave.setupExperiment(startTime=0.0)
    host.set(spring_c0=2000.0)  # a single legal value, but the spring then has no contact point
    host.slave.enterInitializationMode()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.slave.exitInitializationMode()
    assert "no contact point" in capsys.readouterr().out
    host.slave.freeInstance()


def test_many_instances_in_one_process(actuator_fmu):
    """pythonfmu 0.7.0 crashes at the second instance unless the entry module guards itself."""
    first = Host(actuator_fmu, "i0")
    for k in range(25):
        host = Host(actuator_fmu, f"i{k + 1}", unzip_dir=first.unzip_dir)
        host.initialize(position_start=0.6e-3 * k)  # within the end stops, -2...17 mm
        host.slave.doStep(0.0, 1e-3)
        assert host.get("position")[0] == pytest.approx(0.6e-3 * k, abs=1e-5)
        host.close()
    first.slave.freeInstance()


@pytest.mark.slow
def test_fmus_one_after_another_in_a_fresh_fmpy_process(fmu_dir):
    """A user's plain fmpy session: simulate_fmu deletes each extraction folder after the run; the next
    FMU (and the same one again) must still load its own shipped code."""
    import subprocess
    import sys

    script = (
        "import fmpy, sys\n"
        f"d = {str(fmu_dir)!r}\n"
        "plant, ref = {'u': 0.2}, {'position_ref': 0.005}\n"
        "for name, start in [('ClutchActuator', plant), ('TripleStepController', ref),\n"
        "                    ('ClutchActuator', plant), ('PIDController', ref)]:\n"
        "    r = fmpy.simulate_fmu(f'{d}/{name}.fmu', stop_time=0.01, step_size=1e-3, start_values=start)\n"
        "    print(name, len(r))\n"
        "assert 'clutch_fmu' not in sys.modules  # the FMUs ran their shipped copies, not the project's\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    names = ["ClutchActuator", "TripleStepController", "ClutchActuator", "PIDController"]
    assert result.stdout.split() == [x for name in names for x in (name, "11")]
