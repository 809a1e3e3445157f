"""`pip install .` works anywhere: the wheel (not an editable install) in a fresh venv, run from an
empty folder, builds the FMUs into the user's cache and runs the shipped data (models/ travels inside
the package as clutch_fmu/models/), writing nothing but the named outputs.

Slow (about a minute here: the wheel, a venv whose dependencies pip takes from the local mirror, the
build of six FMUs and four commands); `-m "not slow"` leaves it out.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from clutch_fmu import __version__
from clutch_fmu.build import all_specs
from clutch_fmu.studies.experiment import run_scenario, write_run

from conftest import ROOT

pytestmark = pytest.mark.slow

SOURCES = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "src", "cosim", "models")


def sh(cmd: list[str | Path], cwd: Path, env: dict[str, str] | None = None,
       timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def files_under(folder: Path) -> set[str]:
    """Every file below folder, bytecode caches left out (Python's, not ours)."""
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


def approx_json(value):
    if isinstance(value, dict):
        return {k: approx_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [approx_json(v) for v in value]
    if isinstance(value, float):
        return pytest.approx(value, rel=1e-9, abs=1e-12)
    return value


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv, wheel): the wheel built from a copy of the sources and installed into a fresh venv."""
    root = tmp_path_factory.mktemp("install")
    source = root / "source"
    source.mkdir()
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "models")  # no models/ copy in src/
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, source / name, ignore=skip if name != "models" else None)
        else:
            shutil.copy2(path, source / name)
    result = sh([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", root / "dist", source], root)
    assert result.returncode == 0, result.stderr
    (wheel,) = (root / "dist").glob("clutch_fmu-*.whl")
    result = sh([sys.executable, "-m", "venv", root / "venv"], root)
    assert result.returncode == 0, result.stderr
    venv = root / "venv"
    result = sh([venv / "bin" / "python", "-m", "pip", "install", "-q", wheel], root, timeout=1200)
    assert result.returncode == 0, result.stderr
    return venv, wheel


def test_the_wheel_carries_the_data_and_both_commands(installed):
    import zipfile

    venv, wheel = installed
    names = zipfile.ZipFile(wheel).namelist()
    shipped = {n.removeprefix("clutch_fmu/models/") for n in names if n.startswith("clutch_fmu/models/")}
    assert shipped == {p.relative_to(ROOT / "models").as_posix() for p in (ROOT / "models").rglob("*")
                       if p.is_file()}
    assert "cosim/master/kernel.c" in names  # the C stepping kernel's source, compiled on first use
    for command in ("clutch-fmu", "cosim"):
        result = sh([venv / "bin" / command, "--version"], venv)
        assert (result.returncode, result.stdout) == (0, f"{command} {__version__}\n"), result.stderr


def test_the_installed_package_builds_and_runs_from_an_empty_folder(installed, tmp_path, fmu_dir):
    venv, _ = installed
    site = next((venv / "lib").glob("python3*/site-packages"))
    before = files_under(site)
    work, cache = tmp_path / "work", tmp_path / "cache"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("CLUTCH_FMU_") and k != "PYTHONPATH"}
    env["XDG_CACHE_HOME"] = str(cache)
    bin_ = venv / "bin"
    fmus = cache / "clutch-fmu" / __version__ / "fmus"

    build = sh([bin_ / "clutch-fmu", "build"], work, env)
    assert build.returncode == 0, build.stderr
    assert build.stdout.splitlines() == [f"built {fmus / name}.fmu" for name in all_specs()]
    assert build.stderr == f"building {', '.join(all_specs())} into {fmus}/\n"

    run = sh([bin_ / "clutch-fmu", "run"], work, env)
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""  # built already: no progress, no warning
    assert len(list((cache / "cosim").glob("kernel-*.so"))) == 1  # the run compiled the C kernel there
    out = work / "out" / "step-0-10-11-0-default"
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "metrics.json", "results.csv",
                                                              "results.json"]
    assert (out / "figure.png").stat().st_size > 10_000
    # the same numbers as this (editable) checkout's run of the same scenario
    ours = run_scenario("step-0-10-11-0", "default", fmu_dir=fmu_dir)
    write_run(ours, tmp_path / "editable")
    expected = json.loads((tmp_path / "editable" / "metrics.json").read_text())
    assert json.loads((out / "metrics.json").read_text()) == approx_json(expected)
    settling = [s["settling_time_s"] for s in expected["segments"]]
    assert settling == pytest.approx([0.108, 0.047, 0.110], abs=2e-3)

    check = sh([bin_ / "clutch-fmu", "check"], work, env)  # the shipped waiver file is found
    assert check.returncode == 0, check.stdout + check.stderr
    assert check.stdout.count(": no-leak: WAIVED:") == 3 and "conformance-waivers.toml" in check.stdout

    launch = sh([bin_ / "clutch-fmu", "run", "launch", "--out", "out/launch"], work, env)
    assert launch.returncode == 0, launch.stderr
    assert json.loads((work / "out" / "launch" / "metrics.json").read_text())["engine_stalled"] is False

    cosim = sh([bin_ / "cosim", "run", site / "clutch_fmu" / "models" / "systems" / "clutch_loop.ssd",
                "--input", site / "clutch_fmu" / "models" / "systems" / "clutch_reference.csv",
                "--replace", f"Plant={fmus / 'ClutchActuator.fmu'}",
                "--replace", f"Controller={fmus / 'TripleStepController.fmu'}", "--out", "out/loop.csv"],
               work, env)
    assert cosim.returncode == 0, cosim.stderr
    assert "1251 rows -> out/loop.csv" in cosim.stdout

    assert files_under(site) == before  # nothing written into the installed package
    assert sorted(p.name for p in work.iterdir()) == ["out"]
    assert sorted(p.name for p in (work / "out").iterdir()) == ["launch", "loop.csv", "loop.json",
                                                                 "step-0-10-11-0-default"]
    assert [p.name for p in (cache / "clutch-fmu").iterdir()] == [__version__]  # (matplotlib caches there)
    assert [p.name for p in (cache / "clutch-fmu" / __version__).iterdir()] == ["fmus"]
    assert sorted(p.name for p in fmus.iterdir()) == sorted(f"{n}.fmu" for n in all_specs())
