"""The status shim's fast calls (fmu/shim/status_shim.c): fmi2GetReal, fmi2SetReal and fmi2DoStep
call the slave's methods directly instead of through pythonfmu's glue. They must be taken when they
can be, and change nothing a host sees: values, statuses, messages, the last successful time, and
the instance that fmi2Reset makes anew. Each case runs both ways: `fast` (the default) and
`pythonfmu` (CLUTCH_FMU_FAST_CALLS=0). Every Host extracts its own copy of the FMU, so each copy's
shim reads the environment afresh."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime

from clutch_fmu.studies.scenarios import load_scenario

from fmi_host import Host, plant_and_controller

MODES = ("fast", "pythonfmu")


@pytest.fixture(params=MODES)
def mode(request, monkeypatch) -> str:
    if request.param == "pythonfmu":
        monkeypatch.setenv("CLUTCH_FMU_FAST_CALLS", "0")
    else:
        monkeypatch.delenv("CLUTCH_FMU_FAST_CALLS", raising=False)
    return request.param


def slave_registry(host: Host):
    """The FMU's slave_base module (the one its shim asks for the slave's methods)."""
    resources = Path(host.unzip_dir) / "resources"
    package = next(p.name for p in resources.iterdir() if p.name.startswith("clutch_fmu_"))
    return sys.modules[f"{package}.python_fmus.slave_base"]


def closed_loop(fmu_dir: Path, steps: int = 400) -> np.ndarray:
    """Plant and triple-step controller at 1 ms on step-0-10-11-0, by hand through fmpy."""
    reference = load_scenario("step-0-10-11-0").reference
    plant, ctrl = plant_and_controller(fmu_dir / "ClutchActuator.fmu", fmu_dir / "TripleStepController.fmu",
                                       controller_inputs={"position_ref": reference(0.0)})
    rows = []
    for k in range(steps):
        t = k * 1e-3
        position, current = plant.get("position", "current")
        ctrl.set(position_ref=reference(t), position=position, current=current)
        (u,) = ctrl.get("u")
        plant.set(u=u)
        plant.slave.doStep(t, 1e-3)
        ctrl.slave.doStep(t, 1e-3)
        rows.append((position, current, u, *plant.get("velocity", "spring_force", "friction_force"),
                     *ctrl.get("velocity_estimate", "force_estimate")))
    plant.close()
    ctrl.close()
    return np.array(rows)


def test_the_shim_takes_the_slaves_methods_unless_told_not_to(actuator_fmu, mode):
    host = Host(actuator_fmu, "plant")
    pending = getattr(slave_registry(host)._constructed, "slave", None)
    if mode == "fast":
        assert pending is None  # claimed by the shim right after fmi2Instantiate
    else:
        # left for a shim that never asked: this host's slave (not another live instance's)
        assert pending is not None and pending() is not None and pending().instance_name == "plant"
    host.close()


def test_a_copy_loaded_after_a_host_removed_its_folder_still_gets_the_fast_calls(fmu_dir, mode):
    """fmpy's simulate_fmu deletes its extraction folder; the next copy of an FMU of the same package
    (here the controller's) imports the package again. A slave made after that (here the plant's) must
    register in the fresh slave_base, where the shim asks, not in the removed copy's (then `fast` would
    silently fall back to pythonfmu's glue, or take the methods of another live instance). In a fresh
    Python: the first import of the package must be the removed copy's."""
    import subprocess

    script = (
        "import sys\n"
        "from pathlib import Path\n"
        "from fmpy import simulate_fmu\n"
        "sys.path[:0] = [sys.argv[2], str(Path(sys.argv[2]).parent)]\n"
        "import test_fast_calls as t\n"
        "fmus = Path(sys.argv[1])\n"
        "simulate_fmu(str(fmus / 'ClutchActuator.fmu'), stop_time=0.002, step_size=1e-3)\n"
        "controller = t.Host(fmus / 'TripleStepController.fmu', 'controller')\n"
        "plant = fmus / 'ClutchActuator.fmu'\n"
        "t.test_the_shim_takes_the_slaves_methods_unless_told_not_to(plant, sys.argv[3])\n"
        "controller.close()\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", script, str(fmu_dir), str(Path(__file__).parent), mode],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-2000:]


def test_both_ways_give_the_same_closed_loop_bit_for_bit(fmu_dir, monkeypatch):
    runs = {}
    for mode in MODES:
        if mode == "pythonfmu":
            monkeypatch.setenv("CLUTCH_FMU_FAST_CALLS", "0")
        else:
            monkeypatch.delenv("CLUTCH_FMU_FAST_CALLS", raising=False)
        runs[mode] = closed_loop(fmu_dir)
    assert np.abs(runs["fast"][:, 0]).max() > 1e-3  # the loop moved (10 mm step at 0.1 s)
    assert np.array_equal(runs["fast"], runs["pythonfmu"])


def test_errors_keep_their_status_message_and_last_successful_time(fmu_dir, mode, capsys):
    plant = Host(fmu_dir / "ClutchActuator.fmu", "plant")
    plant.initialize()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        plant.set(u=math.nan)
    assert "plant: u = nan is not a finite number" in capsys.readouterr().out
    plant.set(u=0.3)
    plant.slave.doStep(0.0, 1e-3)
    assert plant.slave.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(1e-3, abs=1e-15)
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        plant.slave.doStep(0.5, 1e-3)
    assert "doStep from t = 0.5 s, but the model is at t = 0.001 s" in capsys.readouterr().out
    assert plant.slave.getRealStatus(fmi2LastSuccessfulTime) == 0.5  # pythonfmu's rule: the step's start
    plant.slave.doStep(1e-3, 1e-3)  # still usable
    assert plant.get("current")[0] > 0.0
    plant.close()

    ctrl = Host(fmu_dir / "TripleStepController.fmu", "controller")
    ctrl.initialize()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        ctrl.slave.doStep(0.0, 1.5e-3)
    assert "spans the sample instant t = 0.001 s" in capsys.readouterr().out
    ctrl.close()


def test_reset_gives_the_fast_calls_the_new_instance(fmu_dir, mode):
    """pythonfmu's fmi2Reset makes a new Python object: the shim must follow it, not the old one."""
    plant = Host(fmu_dir / "ClutchActuator.fmu", "plant")
    trajectories = []
    for run in range(2):
        if run:
            plant.slave.reset()
        plant.initialize()
        rows = []
        for k in range(50):
            plant.set(u=0.5 if k < 25 else -0.2)
            plant.slave.doStep(k * 1e-3, 1e-3)
            rows.append(plant.get("position", "velocity", "current"))
        trajectories.append(np.array(rows))
    assert trajectories[0][-1, 0] > 0.0
    assert np.array_equal(trajectories[0], trajectories[1])
    if mode == "fast":
        assert getattr(slave_registry(plant)._constructed, "slave", None) is None  # claimed again
    plant.close()
