"""The command-line convention of `clutch-fmu` and `cosim` (cosim/exits.py), subcommand by subcommand:
exit 0 success, 1 a simulation, check or requirement failed, 2 a usage or input error; results on
stdout, progress, warnings and the one-line error on stderr; no folder the user did not name as an
output; FMUs of a `--fmus DIR` used as they are; rebuilds only in the project's build folder."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from clutch_fmu import __version__, cli
from clutch_fmu.build import all_specs, default_fmu_dir
from clutch_fmu.datafile import MODELS_ENV, models_dir
from cosim import cli as cosim_cli

from conftest import ROOT

NOWHERE = "nowhere"  # a folder name that never exists in the test's cwd
LOOP = ROOT / "models" / "systems" / "clutch_loop.ssd"
REFERENCE = ROOT / "models" / "systems" / "clutch_reference.csv"


@pytest.fixture
def cwd(tmp_path, monkeypatch, fmu_dir):
    """An empty working folder; the project's build folder is a folder of links to the session's FMUs
    (so no test writes into the checkout's fmus/)."""
    own = tmp_path / "own-fmus"
    own.mkdir()
    for name in all_specs():
        (own / f"{name}.fmu").symlink_to(fmu_dir / f"{name}.fmu")
    monkeypatch.setenv("CLUTCH_FMU_FMUS", str(own))
    work = tmp_path / "work"
    work.mkdir()
    (work / "empty").mkdir()
    monkeypatch.chdir(work)
    return work


def entries(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


# (argv, exit status, a part of the one stderr line): each subcommand with a bad input
CLUTCH_CASES = {
    "no command": ([], 2, "the following arguments are required: COMMAND"),
    "unknown command": (["simulate"], 2, "invalid choice: 'simulate'"),
    "bad --models": (["--models", NOWHERE, "run"], 2, f"{NOWHERE}: models folder not found"),
    "build unknown FMU": (["build", "NoSuch", "--out", NOWHERE], 2,
                          "unknown FMU(s) NoSuch; known: ClutchActuator"),
    "demo --fmus missing": (["demo", "--fmus", NOWHERE], 2, f"{NOWHERE}: FMU folder not found"),
    "demo bad --duty": (["demo", "--duty", "half"], 2, "argument --duty: invalid float value: 'half'"),
    "analyze unknown variant": (["analyze", "--variant", "bogus"], 2, "unknown variant(s) bogus"),
    "analyze missing controller file": (["analyze", "--controller", "no.toml"], 2, "no.toml"),
    "run unknown scenario": (["run", "no-such"], 2, "unknown scenario 'no-such'; valid names: full-stroke"),
    "run unknown controller": (["run", "--controller", "bang-bang"], 2, "unknown controller 'bang-bang'"),
    "run bad --battery": (["run", "--battery", "maybe"], 2, "argument --battery: invalid choice: 'maybe'"),
    "run bad --resistance": (["run", "--resistance", "hot"], 2,
                             "argument --resistance: invalid choice: 'hot'"),
    "run --fmus missing": (["run", "--fmus", NOWHERE], 2, f"{NOWHERE}: FMU folder not found"),
    "run --fmus without the FMUs": (["run", "--fmus", "empty"], 2,
                                    "empty: no ClutchActuator.fmu, TripleStepController.fmu"),
    "run launch with a controller": (["run", "launch", "--controller", "pid"], 2,
                                     "a launch runs the default controller"),
    "run launch --fmus without the FMUs": (
        ["run", "launch", "--fmus", "empty"], 2,
        "empty: no TripleStepController.fmu, ClutchActuator.fmu, VehicleDriveline.fmu"),
    "report --fmus missing": (["report", "--quick", "--fmus", NOWHERE], 2,
                              f"{NOWHERE}: FMU folder not found"),
    "check missing FMU": (["check", "nosuch.fmu"], 2, "FMU not found: nosuch.fmu"),
    "check missing waiver file": (["check", "--static-only", "--waivers", "no.toml", "@fmu"], 2,
                                  "no.toml: waiver file not found"),
    "bench --repeat 0": (["bench", "--repeat", "0"], 2, "--repeat must be >= 1, got 0"),
    "bench --scaling-repeats 0": (["bench", "--scaling-repeats", "0"], 2,
                                  "--scaling-repeats must be >= 1, got 0"),
    "bench --fmus missing": (["bench", "--repeat", "1", "--fmus", NOWHERE], 2,
                             f"{NOWHERE}: FMU folder not found"),
    "sweep unknown name": (["sweep", "no-such"], 2, "unknown sweep 'no-such'"),
    "sweep missing file": (["sweep", "no.toml"], 2, "no.toml"),
    "sweep --workers 0": (["sweep", "robustness", "--workers", "0"], 2, "--workers must be >= 1, got 0"),
    "sweep --fmus missing": (["sweep", "robustness", "--fmus", NOWHERE], 2,
                             f"{NOWHERE}: FMU folder not found"),
    "verify unknown name": (["verify", "no-such"], 2, "no-such"),
    "verify missing file": (["verify", "no.toml"], 2, "no.toml"),
    "verify --fmus missing": (["verify", "--fmus", NOWHERE], 2, f"{NOWHERE}: FMU folder not found"),
    "verify --map first": (["verify", "--map", "a=b"], 2,
                           "--map a=b must follow the --replace it belongs to"),
}


@pytest.mark.parametrize("case", sorted(CLUTCH_CASES))
def test_every_clutch_fmu_subcommand_refuses_bad_input_by_the_convention(cwd, fmu_dir, capsys, case):
    argv, status, reason = CLUTCH_CASES[case]
    argv = [str(fmu_dir / "ClutchActuatorC.fmu") if a == "@fmu" else a for a in argv]
    before = entries(cwd)
    assert cli.main(argv) == status
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("clutch-fmu: error: ") and reason in lines[0], lines[0]
    assert entries(cwd) == before  # nothing created, not even the default out/
    assert MODELS_ENV not in os.environ


def loop_on(fmu_dir: Path) -> str:
    """clutch_loop.ssd with its FMU sources in fmu_dir."""
    return LOOP.read_text(encoding="utf-8").replace('source="../../fmus/', f'source="{fmu_dir}/')


def bad_plant_loop(folder: Path, fmu_dir: Path) -> Path:
    """The clutch loop on fmu_dir's FMUs with the plant's mass bound to -1 kg: the FMU refuses it."""
    head, plant = loop_on(fmu_dir).split('name="Plant"')
    binding = ('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
               '<ssv:ParameterSet version="1.0" name="bad"><ssv:Parameters><ssv:Parameter name="mass">'
               '<ssv:Real value="-1.0" unit="kg"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'
               '</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>')
    path = folder / "bad_plant.ssd"
    plant = plant.replace("<ssd:Annotations>", binding + "<ssd:Annotations>", 1)
    path.write_text(head + 'name="Plant"' + plant, encoding="utf-8")
    return path


COSIM_CASES = {
    "no command": ([], 2, "the following arguments are required: COMMAND"),
    "run without --out": (["run", "@loop"], 2, "the following arguments are required: --out"),
    "missing system file": (["run", "no.ssd", "--out", f"{NOWHERE}/o.csv"], 2, "no.ssd"),
    "missing input file": (["run", "@loop", "--input", "no.csv", "--out", f"{NOWHERE}/o.csv"], 2,
                           "no.csv: input file not found"),
    "--map before --replace": (["run", "@loop", "--map", "a=b", "--out", f"{NOWHERE}/o.csv"], 2,
                               "--map a=b must follow the --replace it belongs to"),
    "--replace without =": (["run", "@loop", "--replace", "Plant", "--out", f"{NOWHERE}/o.csv"], 2,
                            "--replace expects NAME=FMU, got 'Plant'"),
    "unknown unit": (["run", "@loop", "--replace", "Plnt=x.fmu", "--out", f"{NOWHERE}/o.csv"], 2,
                     "the system has no unit 'Plnt'"),
    "bad algorithm": (["run", "@loop", "--algorithm", "newton", "--out", "o.csv"], 2,
                      "argument --algorithm: invalid choice: 'newton'"),
}


@pytest.mark.parametrize("case", sorted(COSIM_CASES))
def test_cosim_run_refuses_bad_input_by_the_convention(cwd, tmp_path, fmu_dir, capsys, case):
    argv, status, reason = COSIM_CASES[case]
    loop = tmp_path / "loop.ssd"
    loop.write_text(loop_on(fmu_dir), encoding="utf-8")
    argv = [str(loop) if a == "@loop" else a for a in argv]
    assert cosim_cli.main(argv) == status
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert captured.out == "" and len(lines) == 1, captured
    assert lines[0].startswith("cosim: error: ") and reason in lines[0], lines[0]
    assert entries(cwd) == ["empty"]


def test_an_fmu_failing_in_cosim_run_exits_1(cwd, tmp_path, fmu_dir, capsys):
    system = bad_plant_loop(tmp_path, fmu_dir)
    out = cwd / "o.csv"
    assert cosim_cli.main(["run", str(system), "--input", str(REFERENCE), "--stop-time", "0.1",
                           "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.splitlines()) == 1
    assert captured.err.startswith("cosim: error: unit 'Plant': fmi2SetReal returned fmi2Error")
    assert "[mass] must be > 0 kg, got -1.0" in captured.err


def test_a_missed_requirement_and_a_failed_check_exit_1(cwd, fmu_dir, capsys):
    assert cli.main(["verify", "--controller", "paper", "--fmus", str(fmu_dir)]) == 1
    captured = capsys.readouterr()
    assert "FAILED" in captured.out and captured.err == ""
    assert cli.main(["check", "--no-waivers", str(fmu_dir / "PIDController.fmu")]) == 1
    captured = capsys.readouterr()
    assert ": no-leak: ERROR:" in captured.out and captured.err == ""


@pytest.mark.parametrize(("main", "name"), [(cli.main, "clutch-fmu"), (cosim_cli.main, "cosim")])
def test_version(main, name, capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"{name} {__version__}\n"


@pytest.mark.parametrize("name", ["clutch-fmu", "cosim"])
def test_the_console_scripts_are_installed(name):
    script = Path(sys.executable).parent / name
    result = subprocess.run([str(script), "--version"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and result.stdout == f"{name} {__version__}\n", result


def test_fmus_given_with_fmus_are_used_as_they_are_stale_ones_with_a_warning(cwd, fmu_dir, capsys):
    """A user's plant FMU older than the package sources: one warning line, the same file afterwards
    (never rebuilt from the nominal data), the run's results on stdout."""
    mine = cwd / "mine"
    mine.mkdir()
    for name in ("ClutchActuator", "TripleStepController"):
        shutil.copy2(fmu_dir / f"{name}.fmu", mine / f"{name}.fmu")
    plant = mine / "ClutchActuator.fmu"
    os.utime(plant, (946684800, 946684800))  # 2000-01-01
    content = plant.read_bytes()
    assert cli.main(["run", "step-11-12", "--fmus", "mine", "--out", "out/r"]) == 0
    captured = capsys.readouterr()
    warnings = captured.err.splitlines()
    assert len(warnings) == 1, warnings
    assert warnings[0].startswith("clutch-fmu: warning: mine: ClutchActuator.fmu older than the package "
                                  "sources, used as they are")
    assert "settling [s]" in captured.out and "building" not in captured.out + captured.err
    assert plant.read_bytes() == content and plant.stat().st_mtime == 946684800
    assert entries(cwd) == ["empty", *entries_of("mine", mine), "out", "out/r",
                            "out/r/figure.png", "out/r/metrics.json", "out/r/results.csv",
                            "out/r/results.json"]


def entries_of(prefix: str, folder: Path) -> list[str]:
    return [prefix, *(f"{prefix}/{e}" for e in entries(folder))]


def test_the_project_build_folder_is_filled_when_missing_progress_on_stderr(tmp_path, monkeypatch, capsys):
    own = tmp_path / "build" / "fmus"  # not there yet: the project's own folder is created and built
    monkeypatch.setenv("CLUTCH_FMU_FMUS", str(own))
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "step-11-12", "--out", "r"]) == 0
    captured = capsys.readouterr()
    assert captured.err == f"building ClutchActuator, TripleStepController into {own}/\n"
    assert captured.out.startswith("step-11-12, controller default") and "building" not in captured.out
    assert sorted(p.name for p in own.iterdir()) == ["ClutchActuator.fmu", "TripleStepController.fmu"]
    mtimes = [p.stat().st_mtime_ns for p in sorted(own.iterdir())]
    assert cli.main(["run", "step-11-12", "--out", "r"]) == 0  # up to date: nothing built
    assert "building" not in capsys.readouterr().err
    assert [p.stat().st_mtime_ns for p in sorted(own.iterdir())] == mtimes


def test_build_prints_results_on_stdout_and_progress_on_stderr(tmp_path, capsys):
    assert cli.main(["build", "PIDControllerC", "--out", str(tmp_path / "b")]) == 0
    captured = capsys.readouterr()
    assert captured.out == f"built {tmp_path / 'b' / 'PIDControllerC.fmu'}\n"
    assert captured.err == f"building PIDControllerC into {tmp_path / 'b'}/\n"


def test_models_option_reads_a_copy_of_the_data(cwd, tmp_path, fmu_dir, capsys, monkeypatch):
    """--models DIR: a scenario that exists only in the user's copy runs (the FMUs carry the nominal
    plant either way); the variable is set only while the command runs."""
    mine = tmp_path / "my-models"
    shutil.copytree(ROOT / "models", mine)
    text = (mine / "scenarios" / "step-11-12.toml").read_text(encoding="utf-8")
    assert 'name = "step-11-12"' in text
    (mine / "scenarios" / "my-step.toml").write_text(text.replace('name = "step-11-12"', 'name = "my-step"'),
                                                     encoding="utf-8")
    assert cli.main(["run", "my-step", "--fmus", str(fmu_dir), "--out", "o"]) == 2
    assert "unknown scenario 'my-step'" in capsys.readouterr().err
    assert cli.main(["--models", str(mine), "run", "my-step", "--fmus", str(fmu_dir), "--out", "o"]) == 0
    assert capsys.readouterr().out.startswith("my-step, controller default")
    assert MODELS_ENV not in os.environ
    monkeypatch.setenv(MODELS_ENV, str(mine))
    assert models_dir() == mine
    assert cli.main(["run", "my-step", "--fmus", str(fmu_dir), "--out", "o"]) == 0


def test_the_default_build_folder(tmp_path, monkeypatch):
    """A checkout builds into its fmus/; a user's data folder gets its own folder under the cache, so
    FMUs built from two data sets never mix; $CLUTCH_FMU_FMUS names the folder outright."""
    monkeypatch.delenv("CLUTCH_FMU_FMUS", raising=False)
    monkeypatch.delenv(MODELS_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert default_fmu_dir() == ROOT / "fmus"
    monkeypatch.setenv(MODELS_ENV, str(tmp_path / "a"))
    a = default_fmu_dir()
    monkeypatch.setenv(MODELS_ENV, str(tmp_path / "b"))
    b = default_fmu_dir()
    assert a.parent == b.parent == tmp_path / "cache" / "clutch-fmu" / __version__ and a != b
    assert a.name.startswith("fmus-") and b.name.startswith("fmus-")
    monkeypatch.setenv("CLUTCH_FMU_FMUS", str(tmp_path / "x"))
    assert default_fmu_dir() == tmp_path / "x"
