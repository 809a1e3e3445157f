"""`clutch-fmu build --no-python --out DIR`: the C FMUs, the all-C systems beside them (.ssd and .ssp) and
the reference input; nothing in it needs Python (no pythonfmu resources, no libpython among any
binary's needed libraries, a win64 DLL in every FMU), and a copy of the folder elsewhere runs from its
own location in our master, giving the numbers of the shipped all-C systems."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.util import read_csv

from clutch_fmu import cli
from clutch_fmu.c_fmus import c_fmus
from clutch_fmu.no_python import local_sources
from clutch_fmu.plant.dynamics import ActuatorDynamics
from clutch_fmu.plant.parameters import load_actuator
from clutch_fmu.studies.closed_loop import holding_current
from clutch_fmu.studies.import_check import check_runs, import_check_text, readme_block
from clutch_fmu.studies.launch import load_launch, run_launch
from cosim.conformance.exports import FMI2_CS_FUNCTIONS, IMAGE_FILE_MACHINE_AMD64, read_pe

from conftest import ROOT

SYSTEMS = ("clutch_loop_c.ssd", "launch_c.ssd")
# what a C FMU's linux64 library may need: the C library and libm, nothing of Python's
ALLOWED_NEEDED = {"libc.so.6", "libm.so.6"}


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("no_python") / "clutch-c"
    assert cli.main(["build", "--no-python", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def copied(folder, tmp_path_factory) -> Path:
    """The folder copied somewhere else (as to another machine): its files only, no link back."""
    return Path(shutil.copytree(folder, tmp_path_factory.mktemp("elsewhere") / "copy"))


def test_the_folder_holds_the_c_fmus_the_systems_and_the_input(folder):
    names = {p.name for p in folder.iterdir()}
    fmus = {f"{name}.fmu" for name in c_fmus()}
    archives = {s.replace(".ssd", ".ssp") for s in SYSTEMS}
    assert names == fmus | set(SYSTEMS) | archives | {"clutch_reference.csv", "README.txt"}
    for system in SYSTEMS:
        text = (folder / system).read_text()
        assert 'source="../' not in text and 'source="ClutchActuatorC.fmu"' in text  # beside it
        with zipfile.ZipFile(folder / system.replace(".ssd", ".ssp")) as archive:
            members = set(archive.namelist())
        assert "SystemStructure.ssd" in members
        assert {m for m in members if m != "SystemStructure.ssd"} <= {f"resources/{f}" for f in fmus}


def _needed(library: Path) -> set[str]:
    """The NEEDED entries of an ELF shared library's dynamic section (binutils' readelf)."""
    readelf = shutil.which("readelf")
    assert readelf is not None, "readelf (binutils, installed with gcc) is needed to read the libraries"
    out = subprocess.run([readelf, "-d", str(library)], capture_output=True, text=True, check=True).stdout
    return {line.split("[", 1)[1].split("]", 1)[0] for line in out.splitlines() if "(NEEDED)" in line}


def test_nothing_in_the_folder_needs_python(folder, tmp_path):
    for name in c_fmus():
        fmu = folder / f"{name}.fmu"
        md = read_model_description(str(fmu))
        assert md.coSimulation.needsExecutionTool is False, name
        with zipfile.ZipFile(fmu) as archive:
            members = archive.namelist()
            # pythonfmu keeps its Python code and the slave's module under resources/
            assert not [m for m in members if m.startswith("resources/")], name
            assert not [m for m in members if m.endswith((".py", ".pyc", ".pyd"))], name
            assert "pythonfmu" not in archive.read("modelDescription.xml").decode().lower(), name
            binaries = [m for m in members if m.startswith("binaries/") and not m.endswith("/")]
            for member in binaries:
                # pythonfmu's export library NEEDs no libpython (it dlopens it by name, 106 mentions of
                # "python" in its bytes): so no name of Python at all, besides the NEEDED entries below
                assert b"python" not in archive.read(member).lower(), member
            library = tmp_path / f"{name}.so"
            library.write_bytes(archive.read(f"binaries/linux64/{name}.so"))
        needed = _needed(library)
        assert needed and needed <= ALLOWED_NEEDED, (name, needed)


@pytest.mark.hosts("mingw")
def test_every_fmu_has_a_win64_dll(folder):
    for name in c_fmus():
        with zipfile.ZipFile(folder / f"{name}.fmu") as archive:
            pe = read_pe(archive.read(f"binaries/win64/{name}.dll"))
        assert pe.machine == IMAGE_FILE_MACHINE_AMD64 and pe.is_dll, name
        assert set(FMI2_CS_FUNCTIONS) <= set(pe.exports), name


def _cosim(*args: object, cwd: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "cosim", "run", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr


def test_the_copied_loop_runs_from_its_own_place_as_the_shipped_one(copied, fmu_dir, tmp_path):
    """`cosim run` on the copy's .ssd and .ssp, from an unrelated working folder: the shipped
    clutch_loop_c.ssd's run bit for bit (the same sources build the same binaries)."""
    from clutch_fmu.datafile import models_dir
    from clutch_fmu.studies.scenarios import load_scenario
    from cosim.master.system import System

    for name in ("clutch_loop_c.ssd", "clutch_loop_c.ssp"):
        _cosim(copied / name, "--input", copied / "clutch_reference.csv", "--out", tmp_path / f"{name}.csv",
               cwd=tmp_path)
    reference = load_scenario("step-0-10-11-0").reference  # what clutch_reference.csv holds
    with System.load(models_dir() / "systems" / "clutch_loop_c.ssd",
                     replace={"Plant": fmu_dir / "ClutchActuatorC.fmu",
                              "Controller": fmu_dir / "TripleStepControllerC.fmu"}) as system:
        shipped = system.run(inputs={"position_ref": reference}).data
    for name in ("clutch_loop_c.ssd", "clutch_loop_c.ssp"):
        ours = read_csv(str(tmp_path / f"{name}.csv"))
        assert len(ours) == 1251 and abs(ours["position"][-1]) < 1e-4
        for column in ("position", "u", "velocity", "current"):
            np.testing.assert_array_equal(ours[column], shipped[column], err_msg=f"{name}: {column}")


def test_the_copied_folder_gives_the_readme_numbers(copied, fmu_dir):
    assert import_check_text(check_runs(system_file=copied / "clutch_loop_c.ssd")) == \
        import_check_text(check_runs(fmu_dir))


def test_the_folders_readme_shows_the_projects_numbers(folder):
    """README.txt's numbers, run at build time on the folder's own loop, are README.md's."""
    ours = (folder / "README.txt").read_text(encoding="utf-8")
    assert readme_block(ours) == readme_block((ROOT / "README.md").read_text(encoding="utf-8"))
    assert "Plant.pos_mm -> Controller.position (x 0.001" in ours


def test_the_copied_launch_runs_as_clutch_fmu_run_launch_all_c(copied, fmu_dir, tmp_path):
    """launch_c.ssd of the copy with the launch file's profiles as an input CSV (linear between their
    knots) and the start state `run launch` sets: `run_launch(all_c=True)`'s run."""
    launch = load_launch("launch")
    knots = sorted({*launch.clutch_reference.times, *launch.throttle.times, launch.stop_time})
    rows = [f"{t!r},{launch.clutch_reference(t)!r},{launch.throttle(t)!r}" for t in knots]
    csv = tmp_path / "launch.csv"
    csv.write_text("time,clutch_ref,throttle\n" + "\n".join(rows) + "\n")
    x0 = launch.initial_position
    current = holding_current(ActuatorDynamics(load_actuator()), x0)
    _cosim(copied / "launch_c.ssd", "--input", csv, "--interpolation", "linear", "--stop-time", 2.0,
           "--start", f"Plant.pos_start_mm={x0 * 1e3!r}", "--start", f"Plant.current_start_A={current!r}",
           "--start", f"Driveline.gear={launch.gear}", "--out", tmp_path / "launch_out.csv", cwd=tmp_path)
    ours = read_csv(str(tmp_path / "launch_out.csv"))
    run = run_launch("launch", fmu_dir, all_c=True).data
    n = len(ours)
    assert n == 2001 and ours["vehicle_speed"][-1] > 1.0  # it drove off
    for column in ("position", "engine_speed", "vehicle_speed"):
        np.testing.assert_allclose(ours[column], run[column][:n], rtol=1e-9, atol=1e-12, err_msg=column)


def test_local_sources_keeps_the_file_but_the_fmu_paths():
    text = ('<?xml version="1.0"?>\n<ssd:SystemStructureDescription>\n'
            '<ssd:Component name="P" source="../../fmus/A.fmu" type="x"/>\n'
            '<ssd:Component\n   source="B.fmu" name="Q"/>\n</ssd:SystemStructureDescription>\n')
    out = local_sources(text)
    assert 'source="A.fmu" type="x"' in out and 'source="B.fmu" name="Q"' in out
    assert out.splitlines()[1].startswith("<!-- Written by clutch-fmu build")
    assert out.replace(out.splitlines()[1] + "\n", "").replace('"A.fmu"', '"../../fmus/A.fmu"') == text


def test_build_no_python_needs_a_folder_and_c_fmus_only(tmp_path, capsys):
    assert cli.main(["build", "--no-python"]) == 2
    assert "--out DIR" in capsys.readouterr().err
    assert cli.main(["build", "--no-python", "--out", str(tmp_path / "x"), "TripleStepController"]) == 2
    assert "TripleStepController not a C FMU (they need Python)" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
