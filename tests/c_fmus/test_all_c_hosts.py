"""The all-C loop (models/systems/clutch_loop_c.ssd) in third-party SSP readers: libcosim's
(CosimExecution.from_ssp_file) and Ecos's, on the file flattened as they need it (no system
connectors, the FMUs beside it). Neither converts by the file's ssd:Units: the controller reads the
plant's millimetres as metres and the run goes elsewhere (recorded here, so a host that starts
converting is noticed). With the two conversions written as ssc:LinearTransformation (the README's
"x 0.001" and "x 100", what a user without unit conversion puts in), both give our master's Jacobi run
(Ecos bit for bit, libcosim to rounding)."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from cosim_systems import flat_clutch_loop

from clutch_fmu.datafile import models_dir
from cosim.master.system import System

STEP, STOP = 1e-3, 0.3
START = {("Plant", "pos_start_mm"): 1.0, ("Controller", "position_ref"): 5e-3}
RECORD = [("Plant", "pos_mm"), ("Controller", "u")]
UNITS = (("Plant", "ClutchActuatorC"), ("Controller", "TripleStepControllerC"))
CONVERSIONS = {  # connection (start, end) -> the factor a host without unit conversion needs
    ('startElement="Plant" startConnector="pos_mm"', 'endElement="Controller" endConnector="position"'): 1e-3,
    ('startElement="Controller" startConnector="u"', 'endElement="Plant" endConnector="duty_percent"'): 100.0,
}


def flat_system(folder: Path, fmu_dir: Path, transformed: bool) -> tuple[Path, dict[str, Path]]:
    """folder/SystemStructure.ssd (the flattened all-C loop; `transformed`: the conversions as
    ssc:LinearTransformation) with the FMUs beside it."""
    folder.mkdir()
    text = flat_clutch_loop(models_dir() / "systems" / "clutch_loop_c.ssd")
    if transformed:
        for (start, end), factor in CONVERSIONS.items():
            plain = f"<ssd:Connection {start} {end}/>"
            assert plain in text, plain
            text = text.replace(plain, f'<ssd:Connection {start} {end}><ssc:LinearTransformation '
                                       f'factor="{factor!r}"/></ssd:Connection>')
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(text)
    fmus = {unit: Path(shutil.copy(fmu_dir / f"{name}.fmu", folder / f"{name}.fmu")) for unit, name in UNITS}
    return ssd, fmus


def ours(ssd: Path) -> dict[str, np.ndarray]:
    with System.load(ssd) as system:
        start = {"Plant": {"pos_start_mm": 1.0}, "Controller": {"position_ref": 5e-3}}
        data = system.run(STOP, algorithm="jacobi", record=[f"{u}.{v}" for u, v in RECORD],
                          start_values=start).data
    return {name: data[name] for name in data.dtype.names}


@pytest.fixture(scope="module")
def reference(fmu_dir, tmp_path_factory) -> dict[str, np.ndarray]:
    """Our master's Jacobi run of the units-only file (it converts by ssd:Units): 1 mm -> 5 mm."""
    ssd, _ = flat_system(tmp_path_factory.mktemp("allc_hosts") / "units", fmu_dir, transformed=False)
    run = ours(ssd)
    assert abs(run["Plant.pos_mm"][-1] - 5.0) < 0.1
    return run


def test_our_master_reads_the_transformations_as_the_units(fmu_dir, tmp_path, reference):
    ssd, _ = flat_system(tmp_path / "transformed", fmu_dir, transformed=True)
    run = ours(ssd)
    for name in reference:
        np.testing.assert_array_equal(run[name], reference[name], err_msg=name)


def _ecos(ssd: Path, fmus: dict[str, Path], tmp_path: Path) -> dict[str, np.ndarray]:
    from ecos_host import run_ecos_ssp

    archive = tmp_path / f"{ssd.parent.name}.ssp"  # Ecos reads zipped .ssp files
    with zipfile.ZipFile(archive, "w") as zf:
        for member in (ssd, *fmus.values()):
            zf.write(member, member.name)
    return run_ecos_ssp(archive, fmus, START, STEP, STOP, RECORD)


def _libcosim(ssd: Path, fmus: dict[str, Path], tmp_path: Path) -> dict[str, np.ndarray]:
    from libcosim_host import run_libcosim_ssp

    return run_libcosim_ssp(ssd.parent, START, STEP, STOP, RECORD)


HOSTS = {"ecos": _ecos, "libcosim": _libcosim}


@pytest.mark.parametrize("host", [pytest.param(name, marks=pytest.mark.hosts(name)) for name in HOSTS])
def test_the_hosts_run_the_transformed_loop_as_our_master(host, fmu_dir, tmp_path, reference):
    ssd, fmus = flat_system(tmp_path / "transformed", fmu_dir, transformed=True)
    judge = HOSTS[host](ssd, fmus, tmp_path)
    np.testing.assert_allclose(judge["time"], reference["time"], rtol=0, atol=1e-12)  # Ecos: a float sum
    # measured: Ecos bit for bit, libcosim to 5e-15 mm (rounding)
    for name in ("Plant.pos_mm", "Controller.u"):
        np.testing.assert_allclose(judge[name], reference[name], rtol=0, atol=1e-12, err_msg=host)


@pytest.mark.parametrize("host", [pytest.param(name, marks=pytest.mark.hosts(name)) for name in HOSTS])
def test_the_hosts_do_not_convert_by_the_units(host, fmu_dir, tmp_path, reference):
    """The controller gets 1 (mm) as 1 m, far above the 5 mm reference: full reverse duty; the plant
    ends near its start instead of at 5 mm."""
    ssd, fmus = flat_system(tmp_path / "units", fmu_dir, transformed=False)
    judge = HOSTS[host](ssd, fmus, tmp_path)
    assert np.all(judge["Controller.u"][1:] == -1.0) or np.max(np.abs(judge["Controller.u"])) < 0.01
    assert abs(judge["Plant.pos_mm"][-1] - reference["Plant.pos_mm"][-1]) > 3.0
