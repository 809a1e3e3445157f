"""A sweep's size is checked from the spec before anything is planned: too many runs, bad `samples`
and a grid whose product is enormous are one line (exit 2) at once; `--max-runs N` raises the limit."""

from __future__ import annotations

from pathlib import Path

import pytest

import clutch_fmu.build
from clutch_fmu import cli
from clutch_fmu.errors import ClutchFmuError, ParameterError
from clutch_fmu.studies import sweep as sweep_module
from clutch_fmu.studies.sweep_spec import MAX_RUNS, PARAMETERS, SweepSpec, check_size, load_spec

MONTE_CARLO = """\
kind = "monte-carlo"
samples = {samples}
seed = 1
scenarios = ["step-11-12"]
controllers = ["pid"]

[parameters.mass]
unit = "%"
distribution = "uniform"
low = -20
high = 20
"""


def grid(values: int, controllers: str = '"pid"') -> str:
    listed = ", ".join(str(v) for v in range(values))
    return (f'kind = "grid"\nscenarios = ["step-11-12"]\ncontrollers = [{controllers}]\n\n'
            f'[parameters.mass]\nunit = "%"\nvalues = [{listed}]\n')


@pytest.fixture
def no_planning(monkeypatch):
    """Planning, expanding the points and building FMUs fail the test: a refusal must come first."""

    def reached(*_args, **_kwargs):
        raise AssertionError("planning reached")

    monkeypatch.setattr(sweep_module, "plan_jobs", reached)
    monkeypatch.setattr(SweepSpec, "points", reached)
    monkeypatch.setattr(clutch_fmu.build, "ensure_built", reached)


def run_cli(spec: Path, tmp_path: Path, *extra: str) -> int:
    return cli.main(["sweep", str(spec), "--serial", "--no-progress", "--out", str(tmp_path / "out"), *extra])


@pytest.mark.parametrize("samples", [10_000_000, 10**12])
def test_huge_monte_carlo_is_one_line_before_planning(tmp_path, capsys, no_planning, samples):
    spec = tmp_path / "huge.toml"
    spec.write_text(MONTE_CARLO.format(samples=samples))
    assert run_cli(spec, tmp_path) == 2
    err = capsys.readouterr().err
    assert err == (f"clutch-fmu: error: {spec}: {samples} runs ({samples} samples x 1 scenario x 1 "
                   f"controller) exceed the limit of {MAX_RUNS} runs; raise it with --max-runs N\n")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text", ["1e12", "1.5", "true", "-3", "0", '"10"'])
def test_samples_must_be_a_positive_integer(tmp_path, capsys, no_planning, text):
    spec = tmp_path / "bad.toml"
    spec.write_text(MONTE_CARLO.format(samples=text))
    assert run_cli(spec, tmp_path) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"clutch-fmu: error: {spec}: key 'samples' must be an integer >= 1, got "), err


def test_grid_product_beyond_64_bits_is_one_line(tmp_path, capsys, no_planning):
    """Every parameter an axis of 7000 values: 7000**5 = 1.7e19 points already exceed an int64."""
    values = ", ".join(str(v) for v in range(7000))
    tables = "".join(f'\n[parameters.{name}]\nunit = "{info.unit}"\nvalues = [{values}]\n'
                     for name, info in PARAMETERS.items())
    spec = tmp_path / "grid.toml"
    spec.write_text('kind = "grid"\nscenarios = ["step-11-12"]\ncontrollers = ["pid", "default"]\n' + tables)
    count = 7000**len(PARAMETERS) * 2
    assert count > 2**63 and len(PARAMETERS) >= 5
    assert run_cli(spec, tmp_path) == 2
    axes = " x ".join(f"7000 {name}" for name in PARAMETERS)
    assert capsys.readouterr().err == (
        f"clutch-fmu: error: {spec}: {count} runs ({axes} values x 1 scenario x 2 controllers) exceed the "
        f"limit of {MAX_RUNS} runs; raise it with --max-runs N\n")


def test_max_runs_refuses_above_and_accepts_at_the_limit(tmp_path, capsys, monkeypatch):
    four = tmp_path / "four.toml"  # 2 mass values x 1 scenario x 2 controllers
    four.write_text(grid(2, '"pid", "default"'))
    three = tmp_path / "three.toml"  # 3 mass values x 1 scenario x 1 controller
    three.write_text(grid(3))

    with pytest.raises(ParameterError, match="4 runs"):
        check_size(load_spec(four), 3)
    assert check_size(load_spec(four), 4) == 4
    spec = load_spec(three)
    assert check_size(spec, 3) == 3
    jobs = sweep_module.plan_jobs(spec, tmp_path)
    assert [j.index for j in jobs] == [0, 1, 2] and [j.values["mass"] for j in jobs] == [0.0, 0.01, 0.02]

    planned: list[int] = []

    def plan(spec, fmu_dir, replace=None, all_c=False, kernel=None):  # reached planning: stop there
        planned.append(spec.run_count())
        raise ClutchFmuError("stopped at planning")

    monkeypatch.setattr(sweep_module, "plan_jobs", plan)
    monkeypatch.setattr(clutch_fmu.build, "ensure_built", lambda fmus, names: tmp_path)
    assert run_cli(four, tmp_path, "--max-runs", "3") == 2
    assert capsys.readouterr().err == (
        f"clutch-fmu: error: {four}: 4 runs (2 mass values x 1 scenario x 2 controllers) exceed the limit of "
        "3 runs; raise it with --max-runs N\n")
    assert planned == []
    assert run_cli(three, tmp_path, "--max-runs", "3") == 2
    assert capsys.readouterr().err == "clutch-fmu: error: stopped at planning\n"
    assert planned == [3]


def test_max_runs_must_be_positive(tmp_path, capsys, no_planning):
    spec = tmp_path / "three.toml"
    spec.write_text(grid(3))
    assert run_cli(spec, tmp_path, "--max-runs", "0") == 2
    assert capsys.readouterr().err == "clutch-fmu: error: --max-runs must be >= 1, got 0\n"


def test_the_python_api_checks_before_planning(tmp_path, no_planning):
    spec = tmp_path / "four.toml"
    spec.write_text(grid(2, '"pid", "default"'))
    with pytest.raises(ParameterError, match=r"4 runs .* limit of 3 runs"):
        sweep_module.sweep(load_spec(spec), tmp_path, serial=True, progress=False, max_runs=3)
