"""The vehicle launch (models/systems/launch.ssd): triple-step controller -> Python actuator plant ->
C VehicleDriveline, the driveline's release force back as the plant's load; `clutch-fmu run launch`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from clutch_fmu import cli
from clutch_fmu.datafile import models_dir
from clutch_fmu.errors import ParameterError
from clutch_fmu.plant.parameters import load_actuator
from clutch_fmu.plant.spring import SpringLoad
from clutch_fmu.studies.launch import RECORD, launch_table, load_launch, run_launch


@pytest.fixture(scope="module")
def default_launch(fmu_dir):
    return run_launch("launch", fmu_dir)


@pytest.fixture(scope="module")
def stalling_launch(fmu_dir):
    return run_launch("launch-stall", fmu_dir)


def test_the_default_launch_moves_locks_and_does_not_stall(default_launch):
    run, m = default_launch, default_launch.metrics
    d = run.data
    assert not m.engine_stalled and m.stall_time is None
    assert m.min_engine_speed > 1.2 * run.stall_speed  # a margin, not a near miss
    assert m.lockup_time is not None and 0.6 < m.lockup_time < 1.5  # during the 0.3..1.3 s engagement
    after = d["time"] >= m.lockup_time
    assert np.all(d["slip_speed"][after] == 0.0)  # locked for good: no chatter
    assert np.all(np.abs(d["slip_speed"][d["time"] < m.lockup_time - 0.01]) > 0.0)
    assert m.vehicle_speed_at_3s is not None and m.vehicle_speed_at_3s > 2.0  # m/s: it drives off
    assert np.all(np.diff(d["vehicle_speed"][after]) >= -1e-9)  # and keeps accelerating in first gear
    # the clutch heat integrated by the driveline and torque x slip of the 1 ms recording agree
    assert m.slip_energy > 500.0
    assert m.slip_energy_recorded == pytest.approx(m.slip_energy, rel=0.02)


def test_the_release_force_is_the_diaphragm_spring_of_the_actuator_data(default_launch):
    """The driveline feeds back Fs(x) of models/actuator.toml (one source for the spring), and the
    controller holds the bearing on its reference against it."""
    d = default_launch.data
    spring = SpringLoad.from_parameters(load_actuator())
    expected = np.array([spring.force(x) for x in d["position"]])
    assert np.max(np.abs(d["release_force"] - expected)) < 1e-9 * np.max(expected)
    assert np.max(expected) > 500.0  # N: a real load at 11 mm
    settled = d["time"] > 1.6
    assert np.max(np.abs(d["position"][settled] - d["clutch_ref"][settled])) < 0.1e-3  # m


def test_the_plant_leaves_its_own_spring_to_the_driveline(fmu_dir):
    from cosim.master.system import System

    launch = load_launch("launch")
    with System.load(
        models_dir() / "systems" / "launch.ssd",
        replace={"Controller": fmu_dir / "TripleStepController.fmu", "Plant": fmu_dir / "ClutchActuator.fmu",
                 "Driveline": fmu_dir / "VehicleDriveline.fmu"},
    ) as system:
        result = system.run(0.02, inputs={"clutch_ref": launch.clutch_reference, "throttle": launch.throttle},
                            record=["Plant.spring_force", "Plant.load_force", "Driveline.release_force"],
                            start_values={"Plant": {"position_start": launch.initial_position}})
    d = result.data
    assert np.all(d["Plant.spring_force"] == 0.0)  # external_spring from the ssd's ParameterBinding
    assert np.all(d["Plant.load_force"] > 500.0)
    assert np.array_equal(d["Plant.load_force"], d["Driveline.release_force"])


def test_an_aggressive_launch_with_little_throttle_stalls_and_says_so(stalling_launch):
    run, m = stalling_launch, stalling_launch.metrics
    assert m.engine_stalled and m.stall_time is not None and 0.3 < m.stall_time < 1.0
    assert m.min_engine_speed == 0.0  # it died and stayed dead
    assert m.vehicle_speed_at_3s is not None and m.vehicle_speed_at_3s < 0.5
    assert "STALLED at" in launch_table(run)


def test_run_launch_from_the_command_line(fmu_dir, tmp_path, capsys):
    out = tmp_path / "stall"
    assert cli.main(["run", "launch-stall", "--fmus", str(fmu_dir), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "engine stall        STALLED at" in printed
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["engine_stalled"] is True and metrics["launch"] == "launch-stall"
    header = (out / "results.csv").read_text().splitlines()[0]
    assert header.split(",") == ["time", *RECORD]  # plain names; the units beside, in results.json
    columns = {c["name"]: c["unit"] for c in json.loads((out / "results.json").read_text())["columns"]}
    assert (columns["time"], columns["clutch_ref"], columns["position"]) == ("s", "m", "m")
    assert columns["engine_speed"] == "rad/s" and columns["vehicle_speed"] == "m/s"
    data = np.genfromtxt(out / "results.csv", delimiter=",", skip_header=1)
    assert data.shape == (3001, 1 + len(RECORD))
    engine = data[:, 1 + list(RECORD).index("engine_speed")]
    assert metrics["stall_time_s"] == data[np.argmax(engine < metrics["stall_speed_rad_per_s"]), 0]
    assert (out / "figure.png").stat().st_size > 10_000
    # a launch runs the default controller on the nominal plant: other options are refused
    assert cli.main(["run", "launch", "--controller", "pid"]) == 2
    assert "--controller, --mismatch and --sensor-noise are for the clutch-loop" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (("unit = \"mm\"", "unit = \"m\""), "key 'clutch_reference.unit' must be 'mm', got 'm'"),
        (("gear = 1", "gear = -1"), "key 'gear' must be an integer >= 0, got -1"),
        (("times = [0.0, 0.3, 1.3]", "times = [0.0, 1.3, 0.3]"),
         "key 'clutch_reference.times' must start at 0 s"),
        (("stop_time = 5.0", "stop_time = 5.0\nbrake = 1"), "unknown key(s) brake"),
    ],
)
def test_a_bad_launch_file_is_one_line(tmp_path, edit, reason):
    text = (models_dir() / "launches" / "launch.toml").read_text()
    assert edit[0] in text
    path = tmp_path / "launch.toml"
    path.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(ParameterError) as info:
        load_launch(path)
    assert reason in str(info.value) and str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_an_unknown_launch_lists_the_known_ones():
    with pytest.raises(ParameterError, match="unknown launch 'lunch'; valid names: launch, launch-stall"):
        load_launch("lunch")
