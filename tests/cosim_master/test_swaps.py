"""Swapping units of the shipped clutch loop for C FMUs from "another tool", from the command line,
with no code change: `python -m cosim run models/systems/clutch_loop.ssd --replace UNIT=FMU --map
INNER=OUTER [--drop CONNECTOR]`. The master converts mm <-> m and percent <-> 1 by the units'
factors; each swap gives the trajectory of the unit it replaces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clutch_fmu.datafile import models_dir
from clutch_fmu.studies.scenarios import load_scenario
from cosim import cli

CLUTCH_LOOP = models_dir() / "systems" / "clutch_loop.ssd"
PLANT_MAP = {"duty_percent": "u", "pos_mm": "position", "current_A": "current"}
PID_MAP = {"ref_mm": "position_ref", "pos_mm": "position", "duty_percent": "u"}


def reference_csv(tmp_path: Path, scenario: str) -> tuple[Path, float]:
    """The scenario's steps as the CLI's --input file (held between rows), and its stop time."""
    s = load_scenario(scenario)
    rows = ["time,position_ref", *(f"{t!r},{v!r}" for t, v in zip(s.times, s.values, strict=True))]
    path = tmp_path / f"{scenario}.csv"
    path.write_text("\n".join(rows) + "\n")
    return path, s.stop_time


def ours(fmu_dir: Path, *units: str) -> list[str]:
    """--replace of units by our FMUs in the test's build (the shipped file points at ./fmus/)."""
    fmus = {"Plant": "ClutchActuator", "Controller": "TripleStepController"}
    return [a for u in units for a in ("--replace", f"{u}={fmu_dir / (fmus[u] + '.fmu')}")]


def run(capsys, tmp_path: Path, name: str, *options: str) -> tuple[np.ndarray, str]:
    out = tmp_path / f"{name}.csv"
    status = cli.main(["run", str(CLUTCH_LOOP), *options, "--out", str(out)])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    return np.genfromtxt(out, delimiter=",", names=True), captured.err  # the notes


def swap(unit: str, fmu: Path, mapping: dict[str, str], *drops: str) -> list[str]:
    args = ["--replace", f"{unit}={fmu}"]
    args += [a for inner, outer in mapping.items() for a in ("--map", f"{inner}={outer}")]
    return args + [a for d in drops for a in ("--drop", d)]


def test_the_c_pid_replaces_the_controller_from_the_command_line(fmu_dir, tmp_path, capsys):
    """PIDControllerC (mm, percent, no current input) in place of our PID FMU (sensor noise off):
    the same position trajectory to 1e-9 m; the Controller's current connector is dropped."""
    ref, stop = reference_csv(tmp_path, "step-1-11")
    common = ["--input", str(ref), "--stop-time", str(stop)]
    common += ours(fmu_dir, "Plant")
    python, _ = run(capsys, tmp_path, "pid", *common,
                    "--replace", f"Controller={fmu_dir / 'PIDController.fmu'}")
    c, notes = run(capsys, tmp_path, "pid_c", *common,
                 *swap("Controller", fmu_dir / "PIDControllerC.fmu", PID_MAP, "current"))
    assert "connector 'current' dropped" in notes
    assert len(python) == len(c) == round(stop / 1e-3) + 1
    assert np.ptp(python["position"]) > 5e-3  # it moved: 1 -> 11 mm
    assert np.max(np.abs(python["position"] - c["position"])) < 1e-9
    assert np.max(np.abs(python["u"] - c["u"])) < 1e-9


def test_without_the_drop_the_missing_input_is_named(fmu_dir, tmp_path, capsys):
    out = tmp_path / "x.csv"
    status = cli.main(["run", str(CLUTCH_LOOP), "--stop-time", "0.01", "--out", str(out),
                       *ours(fmu_dir, "Plant"), *swap("Controller", fmu_dir / "PIDControllerC.fmu", PID_MAP)])
    err = capsys.readouterr().err
    assert status == 2 and "unit 'Controller' (PIDControllerC.fmu) has no variable 'current'" in err
    assert len(err.splitlines()) == 1


@pytest.mark.parametrize(
    ("drop", "reason"),
    [
        ("u", "--drop Controller.u: other units read this output; only an input connector can be dropped"),
        ("voltage", "--drop Controller.voltage: component 'Controller' has no connector 'voltage'"),
    ],
)
def test_a_bad_drop_is_one_line(fmu_dir, tmp_path, capsys, drop, reason):
    out = tmp_path / "x.csv"
    mapping = dict(PID_MAP)
    status = cli.main(["run", str(CLUTCH_LOOP), "--stop-time", "0.01", "--out", str(out),
                       *ours(fmu_dir, "Plant"),
                       *swap("Controller", fmu_dir / "PIDControllerC.fmu", mapping, "current", drop)])
    err = capsys.readouterr().err
    assert status == 2 and reason in err and len(err.splitlines()) == 1, err


def test_the_c_actuator_replaces_the_plant_from_the_command_line(fmu_dir, tmp_path, capsys):
    """ClutchActuatorC (percent duty in, mm out, the same equations and Rosenbrock solver in C) in place
    of the Python plant under the triple-step controller: the same closed-loop trajectory to 1e-9 m
    (the two plants agree to rounding error, test_actuator_c.py)."""
    ref, stop = reference_csv(tmp_path, "step-0-10-11-0")
    common = ["--input", str(ref), "--stop-time", str(stop), *ours(fmu_dir, "Controller")]
    python, _ = run(capsys, tmp_path, "python_plant", *common, *ours(fmu_dir, "Plant"))
    c, _ = run(capsys, tmp_path, "c_plant", *common,
               *swap("Plant", fmu_dir / "ClutchActuatorC.fmu", PLANT_MAP))
    assert np.ptp(python["position"]) > 10e-3  # 0 -> 11 mm -> 0
    assert np.max(np.abs(python["position"] - c["position"])) < 1e-9
    assert np.max(np.abs(python["u"] - c["u"])) < 1e-6
