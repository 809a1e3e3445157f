"""`clutch-fmu sweep`: spec files, the table (serial = Dask, seeded), failed variants, and the
master's instance reuse (fmi2Reset gives what a fresh instance gives, bit for bit)."""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np
import pytest

from clutch_fmu.plant.parameters import load_actuator
from clutch_fmu.plant.spring import SpringLoad
from clutch_fmu.studies.experiment import Mismatch, run_scenario
from clutch_fmu.studies.sweep import add_sweep_arguments, run_metrics, run_sweep
from clutch_fmu.studies.sweep_spec import load_spec
from cosim.errors import SimulationError
from cosim.master.fmu import LIVE_INSTANCES
from cosim.master.system import System

ROOT = Path(__file__).resolve().parents[2]
LOOP = ROOT / "models" / "systems" / "clutch_loop.ssd"

GRID = """\
kind = "grid"
scenarios = ["step-11-12"]
controllers = ["default", "pid"]

[parameters.mass]
unit = "%"
values = [-150, 0, 20]

[parameters.spring_scale]
unit = "1"
values = [1.0, 1.1]
"""

MONTE_CARLO = """\
kind = "monte-carlo"
samples = 3
seed = {seed}
scenarios = ["step-11-12"]
controllers = ["pid"]
sensor_noise = true

[parameters.mass]
unit = "%"
distribution = "uniform"
low = -20
high = 20

[parameters.inductance]
unit = "%"
distribution = "normal"
mean = 0
std = 10
"""


def sweep(spec: Path, out: Path, fmu_dir: Path, *extra: str) -> int:
    parser = argparse.ArgumentParser()
    add_sweep_arguments(parser)
    return run_sweep(parser.parse_args([str(spec), "--fmus", str(fmu_dir), "--out", str(out), *extra]))


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def grid_runs(tmp_path_factory, fmu_dir):
    """The GRID sweep on a LocalCluster of 2 workers and serially."""
    root = tmp_path_factory.mktemp("sweep")
    spec = root / "grid.toml"
    spec.write_text(GRID)
    assert sweep(spec, root / "dask", fmu_dir, "--workers", "2") == 0
    assert sweep(spec, root / "serial", fmu_dir, "--serial", "--no-progress") == 0
    return root


@pytest.mark.slow
def test_distributed_table_is_the_serial_table(grid_runs, capsys):
    dask_csv = (grid_runs / "dask" / "results.csv").read_bytes()
    assert dask_csv == (grid_runs / "serial" / "results.csv").read_bytes()
    rows = read_rows(grid_runs / "dask" / "results.csv")
    assert [int(r["run"]) for r in rows] == list(range(12))
    assert (grid_runs / "dask" / "summary.png").stat().st_size > 10_000
    sidecar = (grid_runs / "dask" / "results.json").read_text()
    assert sidecar == (grid_runs / "serial" / "results.json").read_text()
    assert not LIVE_INSTANCES  # the serial sweep freed its cached systems


@pytest.mark.slow
def test_failed_variants_are_rows_and_the_others_finish(grid_runs, fmu_dir):
    rows = read_rows(grid_runs / "serial" / "results.csv")
    failed = [r for r in rows if r["status"] == "error"]
    assert {float(r["mass"]) for r in failed} == {-1.5} and len(failed) == 4
    assert all("ParameterError" in r["error"] and "must be" in r["error"] for r in failed)
    assert all(r["settling_time"] == "" for r in failed)
    good = [r for r in rows if r["status"] == "ok"]
    assert len(good) == 8
    for r in good:
        assert r["error"] == ""
        assert all(math.isfinite(float(r[k])) for k in ("overshoot", "steady_state_error", "dither"))
        assert float(r["settling_time"]) > 0.0
    # a row from a worker's reused instances is what a fresh load gives, bit for bit
    def pick(spring_scale: str) -> dict[str, str]:
        return next(r for r in good if (r["controller"], r["mass"], r["spring_scale"]) == ("default", "0.2",
                                                                                              spring_scale))

    row = pick("1.1")
    fresh = run_metrics(run_scenario("step-11-12", "default", Mismatch(mass=0.2, spring_scale=1.1), fmu_dir))
    keys = ("settling_time", "overshoot", "steady_state_error", "dither")
    assert {k: float(row[k]) for k in keys} == {k: fresh[k] for k in keys}
    spring = pick("1.0")
    assert float(spring["steady_state_error"]) != float(row["steady_state_error"])  # the spring factor acts


def test_monte_carlo_is_seeded(tmp_path, fmu_dir):
    tables = []
    for i, seed in enumerate((7, 7)):
        spec = tmp_path / f"mc{i}.toml"
        spec.write_text(MONTE_CARLO.format(seed=seed))
        assert sweep(spec, tmp_path / f"out{i}", fmu_dir, "--serial", "--no-progress") == 0
        tables.append((tmp_path / f"out{i}" / "results.csv").read_bytes())
    assert tables[0] == tables[1]
    rows = read_rows(tmp_path / "out0" / "results.csv")
    assert all(r["status"] == "ok" for r in rows)
    points = load_spec(tmp_path / "mc0.toml").points()
    table_points = [(float(r["mass"]), float(r["inductance"])) for r in rows]
    assert table_points == [(p["mass"], p["inductance"]) for p in points]
    assert all(-0.2 <= p["mass"] < 0.2 for p in points)
    assert len({r["noise_seed"] for r in rows}) == 3  # one noise seed per run
    other = tmp_path / "mc8.toml"
    other.write_text(MONTE_CARLO.format(seed=8))
    assert load_spec(other).points() != points


def _loop_run(system: System, mass: float | None = None):
    c_plant = system.plan.units["Plant"].model.identifier == "ClutchActuatorC"
    plant = {"pos_start_mm": 10.0} if c_plant else {"position_start": 0.01}
    if mass is not None:
        plant["mass"] = mass
    return system.run(0.3, inputs={"position_ref": lambda t: 0.011 if t >= 0.05 else 0.01},
                      record=["Plant.position", "Plant.current", "Controller.u"],
                      start_values={"Plant": plant}).data


@pytest.mark.parametrize("fmus", [("ClutchActuator", "TripleStepController"),
                                  ("ClutchActuatorC", "PIDControllerC")])
def test_instance_reuse_gives_fresh_results(fmu_dir, fmus):
    plant, controller = fmus
    replace = {"Plant": fmu_dir / f"{plant}.fmu", "Controller": fmu_dir / f"{controller}.fmu"}
    if plant == "ClutchActuatorC":
        replace = {
            "Plant": (replace["Plant"], {"duty_percent": "u", "pos_mm": "position", "current_A": "current"}),
            "Controller": (replace["Controller"], {"ref_mm": "position_ref", "pos_mm": "position",
                                                   "duty_percent": "u"}, ["current"]),
        }
    fresh = {}
    for mass in (None, 1.3):
        with System.load(LOOP, replace=replace) as system:
            fresh[mass] = _loop_run(system, mass)
            assert not LIVE_INSTANCES  # default: freed after the run
    assert not np.array_equal(fresh[None]["Plant.position"], fresh[1.3]["Plant.position"])
    with System.load(LOOP, replace=replace, reuse_instances=True) as system:
        first = _loop_run(system)
        kept = set(LIVE_INSTANCES)
        assert len(kept) == 2
        runs = [first, _loop_run(system, 1.3), _loop_run(system)]
        assert set(LIVE_INSTANCES) == kept  # reset, not instantiated again
        with pytest.raises(SimulationError, match="Plant.*fmi2SetReal.*mass"):
            _loop_run(system, -1.0)
        after = _loop_run(system)
        survivors = set(LIVE_INSTANCES)
        assert len(survivors) == 2 and len(survivors & kept) == 1  # the failed plant was replaced
        assert next(iter(survivors & kept)).name == "Controller"
    assert not LIVE_INSTANCES
    for got, want in zip([*runs, after], [fresh[None], fresh[1.3], fresh[None], fresh[None]], strict=True):
        for name in want.dtype.names:
            assert np.array_equal(got[name], want[name]), name


def test_mismatch_spring_and_inductance():
    m = Mismatch.parse("spring=x1.1,inductance=+20%")
    assert (m.spring_scale, m.inductance) == (1.1, 0.2)
    assert Mismatch.parse("spring=-10%").spring_scale == pytest.approx(0.9)
    assert m.label() == "spring x1.1, inductance +20%"
    nominal = load_actuator()
    changed = m.apply(nominal)
    assert changed.spring_scale == 1.1 and changed.inductance == nominal.inductance * 1.2
    spring, scaled = SpringLoad.from_parameters(nominal), SpringLoad.from_parameters(changed)
    assert scaled.x0 == spring.x0  # contact point kept, bit for bit
    assert scaled.force(0.01) == pytest.approx(1.1 * spring.force(0.01), rel=1e-15)
    with pytest.raises(ValueError, match="spring"):
        Mismatch.parse("spring=1.1")


HEAD = 'kind = "grid"\nscenarios = ["step-11-12"]\ncontrollers = ["pid"]\n'
BAD_SPECS = {  # case: (file text, the key the error must name)
    "unknown key": (HEAD + "repeats = 3\n", "repeats"),
    "unknown parameter": (HEAD + '[parameters.weight]\nunit = "%"\nvalues = [1]\n', "parameters.weight"),
    "unknown controller": (HEAD.replace('"pid"', '"lqr"'), "controllers"),
    "unknown scenario": (HEAD.replace('"step-11-12"', '"step-9"'), "scenarios"),
    "grid without values": (HEAD + '[parameters.mass]\nunit = "%"\n', "parameters.mass.values"),
    "empty grid values": (HEAD + '[parameters.mass]\nunit = "%"\nvalues = []\n', "parameters.mass.values"),
    "wrong unit": (HEAD + '[parameters.battery_voltage]\nunit = "mV"\nvalues = [12]\n',
                   "parameters.battery_voltage.unit"),
    "monte carlo without seed": (HEAD.replace('"grid"', '"monte-carlo"') + 'samples = 2\n[parameters.mass]\n'
                                 'unit = "%"\ndistribution = "uniform"\nlow = -1\nhigh = 1\n', "seed"),
    "not toml": ("kind = \n", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_SPECS))
def test_bad_spec_is_a_one_line_error(tmp_path, fmu_dir, capsys, case):
    text, key = BAD_SPECS[case]
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    assert sweep(spec, tmp_path / "out", fmu_dir, "--serial") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(spec) in err and key in err, err
    assert not (tmp_path / "out").exists()


def test_shipped_sweeps_load():
    robustness = load_spec("robustness")
    assert robustness.run_count() == 54 and robustness.controllers == ("default", "pid")
    assert robustness.grid["mass"] == (-0.2, 0.0, 0.2)
    assert robustness.grid["battery_voltage"] == (10.0, 12.0, 14.0)
    mc = load_spec(ROOT / "models" / "sweeps" / "tolerance-mc.toml")
    assert mc.kind == "monte-carlo" and len(mc.points()) == mc.samples == 40
