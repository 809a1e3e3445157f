"""libcosim (the Open Simulation Platform's co-simulation library, through libcosimpy) judges the clutch
loop: its fixed-step run of the plant and a controller FMU equals, to 1e-9 m, a plain fmpy FMU2Slave
loop in the same (Jacobi) ordering, and the loop reaches the 5 mm reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from libcosim_host import run_fmpy_jacobi, run_libcosim, time_libcosim, time_libcosim_run

from fmi_host import run_fmu_loop

CONTROLLERS = ["TripleStepController", "PIDController"]
CONNECTIONS = [("plant", "position", "ctrl", "position"), ("plant", "current", "ctrl", "current"),
               ("ctrl", "u", "plant", "u")]
START = {("plant", "position_start"): 1e-3, ("plant", "current_start"): 0.0, ("ctrl", "position_ref"): 5e-3}
RECORD = [("plant", "position"), ("plant", "current"), ("ctrl", "u")]
STEP, STOP = 1e-3, 0.3

pytestmark = pytest.mark.hosts("libcosim")


def loop(fmu_dir: Path, controller: str) -> dict[str, Path]:
    return {"plant": fmu_dir / "ClutchActuator.fmu", "ctrl": fmu_dir / f"{controller}.fmu"}


@pytest.fixture(scope="module", params=CONTROLLERS)
def runs(request, fmu_dir) -> tuple[str, dict[str, np.ndarray], dict[str, np.ndarray]]:
    fmus = loop(fmu_dir, request.param)
    return (request.param, run_libcosim(fmus, CONNECTIONS, START, STEP, STOP, RECORD),
            run_fmpy_jacobi(fmus, CONNECTIONS, START, STEP, STOP, RECORD))


def test_libcosim_equals_the_fmpy_jacobi_loop(runs):
    _, judge, ours = runs
    assert len(judge["time"]) == round(STOP / STEP) + 1
    np.testing.assert_array_equal(judge["time"], ours["time"])
    assert judge["time"][-1] == pytest.approx(STOP, abs=1e-12)
    np.testing.assert_allclose(ours["plant.position"], judge["plant.position"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours["plant.current"], judge["plant.current"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(ours["ctrl.u"], judge["ctrl.u"], rtol=0, atol=1e-9)


def test_the_loop_moves_to_the_reference(runs):
    _, judge, _ = runs
    position = judge["plant.position"]
    assert position[0] == 1e-3
    assert abs(position[-1] - 5e-3) < 1e-4
    assert np.ptp(judge["ctrl.u"]) > 0.1


def test_the_judge_tells_gauss_seidel_from_jacobi(runs, fmu_dir):
    """A Gauss-Seidel loop (controller sees the plant's outputs at the same point) differs visibly, so
    the 1e-9 agreement above is a statement about the ordering, not a tolerance wide enough for both."""
    controller, judge, _ = runs
    rows = run_fmu_loop(fmu_dir / "ClutchActuator.fmu", fmu_dir / f"{controller}.fmu", lambda t: 5e-3,
                        STOP, STEP, start_position=1e-3)
    seidel = np.array([row[1] for row in rows])
    assert np.max(np.abs(seidel - judge["plant.position"])) > 1e-6


def test_time_libcosim_measures_the_run(fmu_dir):
    """The timed run is the whole run: every one of its 50 steps recorded, on the trajectory of the
    fmpy Jacobi loop (a timing of a run that stopped early, or never stepped, fails here)."""
    fmus, stop = loop(fmu_dir, "PIDController"), 0.05
    seconds, timed = time_libcosim_run(fmus, CONNECTIONS, START, STEP, stop, RECORD)
    reference = run_fmpy_jacobi(fmus, CONNECTIONS, START, STEP, stop, RECORD)
    assert seconds > 0.0 and len(timed["time"]) == len(reference["time"]) == 51
    np.testing.assert_array_equal(timed["time"], reference["time"])  # 0 .. 50 ms, libcosim's ns grid
    for key in ("plant.position", "ctrl.u"):
        np.testing.assert_allclose(timed[key], reference[key], rtol=0, atol=1e-9, err_msg=key)
    assert np.ptp(timed["ctrl.u"]) > 0.1  # the controller acted within the timed run
    assert time_libcosim(fmus, CONNECTIONS, START, STEP, stop) > 0.0  # the plain timing, no recording


def test_our_master_in_jacobi_order_matches_libcosim(runs, fmu_dir, tmp_path):
    """cosim's jacobi algorithm on the same FMUs, from an SSD, agrees with libcosim to 1e-9 m."""
    from cosim_systems import clutch_loop

    from cosim.master.system import System

    controller, judge, _ = runs
    path = tmp_path / "loop.ssd"
    path.write_text(clutch_loop(fmu_dir, controller=controller))
    with System.load(path) as system:
        result = system.run(STOP, inputs={"position_ref": 5e-3}, algorithm="jacobi",
                            record=["Plant.position", "Plant.current", "Controller.u"],
                            start_values={"Plant": {"position_start": 1e-3, "current_start": 0.0}})
    data = result.data
    np.testing.assert_allclose(data["time"], judge["time"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(data["Plant.position"], judge["plant.position"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(data["Controller.u"], judge["ctrl.u"], rtol=0, atol=1e-9)


def test_shipped_clutch_loop_in_libcosims_ssp_reader_matches_our_master(fmu_dir, tmp_path):
    """models/systems/clutch_loop.ssd, flattened (libcosim's SSP reader takes no system-level
    connectors), read by libcosim itself (from_ssp_file) and by our master (jacobi): 1e-9 m apart."""
    import shutil

    from cosim_systems import flat_clutch_loop
    from libcosim_host import run_libcosim_ssp

    from cosim.master.system import System

    root = Path(__file__).resolve().parents[2]
    folder = tmp_path / "flat"
    folder.mkdir()
    shipped = root / "models" / "systems" / "clutch_loop.ssd"
    (folder / "SystemStructure.ssd").write_text(flat_clutch_loop(shipped))
    for name in ("ClutchActuator", "TripleStepController"):
        shutil.copy(fmu_dir / f"{name}.fmu", folder / f"{name}.fmu")
    start = {("Plant", "position_start"): 1e-3, ("Controller", "position_ref"): 5e-3}
    judge = run_libcosim_ssp(folder, start, STEP, STOP, [("Plant", "position"), ("Controller", "u")])
    with System.load(folder / "SystemStructure.ssd") as system:
        starts = {"Plant": {"position_start": 1e-3}, "Controller": {"position_ref": 5e-3}}
        ours = system.run(STOP, algorithm="jacobi", record=["Plant.position", "Controller.u"],
                          start_values=starts)
    assert abs(judge["Plant.position"][-1] - 5e-3) < 1e-4  # the loop moved to the reference
    np.testing.assert_allclose(ours.data["Plant.position"], judge["Plant.position"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.data["Controller.u"], judge["Controller.u"], rtol=0, atol=1e-9)
