"""The all-C loop and launch are the Python ones: models/systems/clutch_loop_c.ssd (TripleStepControllerC,
ClutchActuatorC: mm and percent duty at the plant, converted by the master from the system file's
ssd:Units) against clutch_loop.ssd with our Python FMUs, and launch_c.ssd against launch.ssd; and the
command line that runs them (`clutch-fmu run --all-c`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from clutch_fmu import cli
from clutch_fmu.studies.experiment import Mismatch, loop_fmus, run_scenario
from clutch_fmu.studies.launch import run_launch
from cosim.master.system import System
from cosim.ssp.ssd import read_ssd

SCENARIO = "step-0-10-11-0"
# Measured (2026-12-24, every variant on step-0-10-11-0): position 9.4e-17 m, u 4.9e-15, current
# 3.6e-13 A apart at most: the C plant runs the Python plant's solver steps to rounding, the C
# controller the Python law to 1e-13. The bounds leave a factor of 100 on the position and the
# C controller's own contract (1e-12 on u) on the duty.
POSITION_BOUND = 1e-14  # m
U_BOUND = 1e-12
CURRENT_BOUND = 1e-10  # A


@pytest.mark.parametrize("variant", ["default", "paper", "full", "filtered", "pid"])
def test_the_all_c_loop_is_the_python_loop(fmu_dir, variant):
    """Every controller: the triple-step variants in TripleStepControllerC, pid in PIDControllerC (mm
    and percent, through its map; measured 2.2e-16 m, 7.4e-15 in u against our PID FMU's loop)."""
    python = run_scenario(SCENARIO, variant, fmu_dir=fmu_dir)
    c = run_scenario(SCENARIO, variant, fmu_dir=fmu_dir, all_c=True)
    np.testing.assert_array_equal(c.data["time"], python.data["time"])
    assert np.max(np.abs(c.data["position"] - python.data["position"])) <= POSITION_BOUND
    assert np.max(np.abs(c.data["u"] - python.data["u"])) <= U_BOUND
    assert np.max(np.abs(c.data["velocity"] - python.data["velocity"])) <= 1e3 * POSITION_BOUND  # m/s
    assert np.max(np.abs(c.data["current"] - python.data["current"])) <= CURRENT_BOUND
    assert np.ptp(python.data["position"]) > 9e-3 and np.ptp(python.data["u"]) > 1.0  # the loop did move
    # the same metrics, as `clutch-fmu run` prints them
    for ours, theirs in zip(c.metrics, python.metrics, strict=True):
        assert ours.settling_time == theirs.settling_time
        assert ours.overshoot == pytest.approx(theirs.overshoot, abs=POSITION_BOUND)
        assert ours.steady_state_error == pytest.approx(theirs.steady_state_error, abs=POSITION_BOUND)


@pytest.mark.parametrize("seed", [None, 7])
def test_the_all_c_loop_is_the_python_loop_with_noisy_sensors(fmu_dir, seed):
    """`run --sensor-noise --all-c`: the C controller's seeded draws are numpy's (measured: 1e-17 m,
    u identical), the FMU's default seed and another."""
    python = run_scenario(SCENARIO, "default", fmu_dir=fmu_dir, sensor_noise=True, noise_seed=seed)
    c = run_scenario(SCENARIO, "default", fmu_dir=fmu_dir, sensor_noise=True, noise_seed=seed, all_c=True)
    ideal = run_scenario(SCENARIO, "default", fmu_dir=fmu_dir, all_c=True)
    assert np.max(np.abs(c.data["position"] - python.data["position"])) <= POSITION_BOUND
    assert np.max(np.abs(c.data["u"] - python.data["u"])) <= U_BOUND
    assert np.max(np.abs(c.data["u"] - ideal.data["u"])) > 1e-3  # the noise did reach the law


def test_the_all_c_loop_is_the_python_loop_under_jacobi_too(fmu_dir):
    """libcosim's ordering (each FMU steps, then values cross): the C controller samples at the same
    call as the Python one, so the loops agree as under Gauss-Seidel (measured 7.7e-17 m, 4.2e-15)."""
    from clutch_fmu.studies.experiment import load_loop
    from clutch_fmu.studies.scenarios import load_scenario

    scenario = load_scenario(SCENARIO)
    runs = []
    for all_c in (False, True):
        with load_loop("default", fmu_dir, all_c=all_c) as system:
            runs.append(system.run(scenario.stop_time, inputs={"position_ref": scenario.reference},
                                   record=["position", "u"], algorithm="jacobi").data)
    python, c = runs
    assert np.max(np.abs(c["position"] - python["position"])) <= POSITION_BOUND
    assert np.max(np.abs(c["u"] - python["u"])) <= U_BOUND


@pytest.mark.parametrize("text", ["mass=+20%,friction=-50%",
                                  "resistance=+35%,inertia=+10%,lead=-5%,spring=x1.1,kt=+5%,kv=-5%"])
def test_a_plant_mismatch_reaches_the_c_plant_under_its_own_names(fmu_dir, text):
    """The mismatch's parameters (mass, friction, resistance, ...: the C plant's names are the Python
    plant's), and step-11-12's start at 11 mm, held by the current whose thrust balances the spring
    there (ClutchActuatorC's pos_start_mm and current_start_A)."""
    mismatch = Mismatch.parse(text)
    python = run_scenario("step-11-12", "default", mismatch, fmu_dir=fmu_dir)
    c = run_scenario("step-11-12", "default", mismatch, fmu_dir=fmu_dir, all_c=True)
    nominal = run_scenario("step-11-12", "default", fmu_dir=fmu_dir, all_c=True)
    assert abs(c.data["position"][0] - 11e-3) < 1e-12 and c.data["current"][0] > 1.0  # held at 11 mm
    assert np.max(np.abs(c.data["position"] - python.data["position"])) <= POSITION_BOUND
    assert np.max(np.abs(c.data["u"] - python.data["u"])) <= U_BOUND
    assert np.max(np.abs(nominal.data["position"] - c.data["position"])) > 1e-6  # the mismatch mattered


def test_the_all_c_launch_is_the_python_launch(fmu_dir):
    python, c = run_launch("launch", fmu_dir), run_launch("launch", fmu_dir, all_c=True)
    a, b = python.metrics, c.metrics
    # measured: the lock-up at the same step, energies and speeds 1e-15 relative apart
    assert b.lockup_time == a.lockup_time and not b.engine_stalled
    assert b.slip_energy == pytest.approx(a.slip_energy, rel=1e-12)
    assert b.slip_energy_recorded == pytest.approx(a.slip_energy_recorded, rel=1e-12)
    assert b.vehicle_speed_at_3s == pytest.approx(a.vehicle_speed_at_3s, rel=1e-12)
    assert b.min_engine_speed == pytest.approx(a.min_engine_speed, rel=1e-12)
    for column in ("position", "current", "u", "release_force", "engine_speed"):
        scale = max(1.0, float(np.max(np.abs(python.data[column]))))
        assert np.max(np.abs(c.data[column] - python.data[column])) <= 1e-12 * scale, column


def _shipped(name: str):
    from clutch_fmu.datafile import models_dir

    return models_dir() / "systems" / name


def test_the_system_files_name_only_c_fmus_with_their_units_defined():
    """What another tool reads: every component a C FMU, every connector's unit in ssd:Units (mm and
    % by their factors), the loop's system connectors those of clutch_loop.ssd, no warning."""
    from clutch_fmu.c_fmus import c_fmus

    for name in ("clutch_loop_c.ssd", "launch_c.ssd"):
        structure = read_ssd(_shipped(name))
        components = structure.root.components.values()
        assert {c.source.stem for c in components} <= set(c_fmus())
        used = {k.unit for c in components for k in c.connectors.values()}
        assert used <= set(structure.units), name
        assert (structure.units["mm"].factor, structure.units["%"].factor) == (1e-3, 1e-2)
        assert structure.warnings == []
    c_loop, loop = read_ssd(_shipped("clutch_loop_c.ssd")), read_ssd(_shipped("clutch_loop.ssd"))
    shipped = {n: (k.kind, k.unit) for n, k in loop.root.connectors.items()}
    assert {n: (k.kind, k.unit) for n, k in c_loop.root.connectors.items() if n in shipped} == shipped


def test_cosim_runs_the_all_c_loop_file_converting_mm_and_percent(fmu_dir):
    """The reference step arrives in mm at the plant and the controller's duty in percent (a missed
    conversion would put the plant 1000x off 5 mm)."""
    with System.load(_shipped("clutch_loop_c.ssd"),
                     replace={"Plant": fmu_dir / "ClutchActuatorC.fmu",
                              "Controller": fmu_dir / "TripleStepControllerC.fmu"}) as system:
        data = system.run(0.3, inputs={"position_ref": lambda t: 5e-3},
                          record=["position", "Plant.pos_mm", "Plant.duty_percent", "u"]).data
    assert abs(data["position"][-1] - 5e-3) < 1e-4
    np.testing.assert_allclose(data["Plant.pos_mm"], 1e3 * data["position"], rtol=1e-15)
    np.testing.assert_allclose(data["Plant.duty_percent"], 100.0 * data["u"], rtol=1e-15)


def test_run_all_c_writes_the_runs_files(fmu_dir, tmp_path):
    for controller in ("default", "pid"):
        out = tmp_path / controller
        assert cli.main(["run", SCENARIO, "--all-c", "--controller", controller, "--fmus", str(fmu_dir),
                         "--out", str(out), "--in-process"]) == 0
        metrics = json.loads((out / "metrics.json").read_text())
        python = run_scenario(SCENARIO, controller, fmu_dir=fmu_dir)
        settling = [m.settling_time for m in python.metrics]
        assert [s["settling_time_s"] for s in metrics["segments"]] == settling
        written = {p.name for p in out.iterdir()}
        assert written >= {"results.csv", "results.json", "metrics.json", "figure.png"}
    assert loop_fmus("default", all_c=True) == ["ClutchActuatorC", "TripleStepControllerC"]
    assert loop_fmus("pid", all_c=True) == ["ClutchActuatorC", "PIDControllerC"]
    assert loop_fmus("pid", {"Controller": "x.fmu"}, all_c=True) == ["ClutchActuatorC"]


def test_verify_all_c_gives_the_python_loops_verdicts(fmu_dir, capsys):
    """`clutch-fmu verify --all-c`: the paper spec through the all-C loop, the Python loop's verdicts
    and measurements (to the loops' agreement)."""
    from clutch_fmu.studies.verify import verify

    python, c = verify(None, None, fmu_dir), verify(None, None, fmu_dir, all_c=True)
    assert [(o.requirement.name, o.scenario, o.step, o.passed) for o in c] == \
        [(o.requirement.name, o.scenario, o.step, o.passed) for o in python]
    for ours, theirs in zip(c, python, strict=True):
        assert ours.measured == pytest.approx(theirs.measured, abs=POSITION_BOUND), ours
    assert cli.main(["verify", "--all-c", "--fmus", str(fmu_dir), "--in-process"]) == 0
    assert f"{len(c)} checks: all passed" in capsys.readouterr().out


def test_the_c_pid_swaps_into_the_all_c_loop_as_into_the_python_plants(fmu_dir):
    """What the refusal of pid points to: the C PID swapped into clutch_loop_c.ssd (its mm and percent
    against the C plant's, through the SI system connectors) runs as with the Python plant."""
    from clutch_fmu.studies.scenarios import load_scenario

    scenario = load_scenario(SCENARIO)
    pid_map = {"ref_mm": "position_ref", "pos_mm": "position", "duty_percent": "u"}
    pid = (fmu_dir / "PIDControllerC.fmu", pid_map, ("current",))
    runs = []
    for name, plant in (("clutch_loop.ssd", "ClutchActuator"), ("clutch_loop_c.ssd", "ClutchActuatorC")):
        units = {"Plant": fmu_dir / f"{plant}.fmu", "Controller": pid}
        with System.load(_shipped(name), replace=units) as loop:
            runs.append(loop.run(scenario.stop_time, inputs={"position_ref": scenario.reference},
                                 record=["position", "u"]).data)
    python, c = runs
    assert np.max(np.abs(c["position"] - python["position"])) <= POSITION_BOUND  # measured 1.6e-17 m
    assert np.max(np.abs(c["u"] - python["u"])) <= U_BOUND
    assert abs(c["position"][int(0.4 / 1e-3)] - 10e-3) < 5e-4  # the PID did take it to 10 mm


# a grid with a failing variant (a negative mass) and another spring, both controllers
SWEEP = """\
kind = "grid"
scenarios = ["step-11-12"]
controllers = ["default", "pid"]
parameters.mass = {unit = "%", values = [-150, 20]}
parameters.spring_scale = {unit = "1", values = [1.0, 1.1]}
"""


def test_sweep_all_c_gives_the_python_sweeps_table(fmu_dir, tmp_path):
    """`clutch-fmu sweep --all-c`: the same rows (a failed variant, the negative mass, fails in both)
    with the same metrics, to the loops' agreement."""
    import csv

    spec = tmp_path / "grid.toml"
    spec.write_text(SWEEP)
    tables = []
    for extra in ([], ["--all-c"]):
        out = tmp_path / ("c" if extra else "python")
        argv = ["sweep", str(spec), "--fmus", str(fmu_dir), "--out", str(out), "--serial", "--no-progress",
                *extra]
        assert cli.main(argv) == 0
        with open(out / "results.csv", encoding="utf-8", newline="") as handle:
            tables.append(list(csv.DictReader(handle)))
    python, c = tables
    assert len(c) == len(python) == 8
    assert [r["status"] for r in c] == [r["status"] for r in python]
    assert [r["status"] for r in c].count("ok") == 4
    for ours, theirs in zip(c, python, strict=True):
        assert ours.keys() == theirs.keys()
        for key, value in theirs.items():
            if key == "error" or ours[key] == value:
                continue
            assert float(ours[key]) == pytest.approx(float(value), rel=1e-9, abs=POSITION_BOUND), key
