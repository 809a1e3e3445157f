"""FMI cross-check artefacts: `clutch-fmu build --cross-check DIR` and `clutch-fmu check --reference DIR`."""

from __future__ import annotations

import argparse
import shutil
import sys
import types

import numpy as np
import pytest
from fmpy.util import read_csv, read_ref_opt_file

from clutch_fmu.build import all_specs
from clutch_fmu.cli import main
from clutch_fmu.studies.crosscheck_inputs import CASES, write_cross_check
from cosim.conformance.check import add_check_arguments, run_check
from cosim.conformance.crosscheck import (
    RULE,
    Artefacts,
    CrossCheckError,
    Experiment,
    compare,
    read_reference,
    reference_findings,
    write_signals,
)

SPECS = all_specs()  # the Python FMUs and the C ones
FMUS = list(SPECS)
OUTPUTS = {
    "ClutchActuator": ["position", "velocity", "current", "spring_force", "friction_force", "stop_force"],
    "TripleStepController": ["u", "velocity_estimate", "force_estimate", "battery_voltage_estimate",
                             "armature_resistance_estimate"],
    "PIDController": ["u"],
    "VehicleDriveline": ["engine_speed", "vehicle_speed", "clutch_slip_speed", "clutch_torque",
                         "clutch_capacity", "release_force", "engine_work", "clutch_heat", "driveline_loss",
                         "resistance_work", "kinetic_energy", "clutch_locked", "engine_stalled"],
    "ClutchActuatorC": ["pos_mm", "speed_mm_s", "current_A", "spring_force_N", "friction_force_N",
                        "stop_force_N"],
    "PIDControllerC": ["duty_percent"],
    "TripleStepControllerC": ["u", "velocity_estimate", "force_estimate", "battery_voltage_estimate",
                             "armature_resistance_estimate"],
}
INPUTS = {
    "ClutchActuator": ["u", "load_force"],
    "TripleStepController": ["position_ref", "position", "current", "battery_voltage"],
    "PIDController": ["position_ref", "position", "current", "battery_voltage"],
    "VehicleDriveline": ["clutch_position_mm", "throttle", "gear"],
    "ClutchActuatorC": ["duty_percent", "load_force_N"],
    "PIDControllerC": ["ref_mm", "pos_mm"],
    "TripleStepControllerC": ["position_ref", "position", "current", "battery_voltage"],
}


@pytest.fixture(scope="module")
def reference_dir(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("crosscheck")
    files = write_cross_check([fmu_dir / f"{name}.fmu" for name in FMUS], out)
    assert [f.model for f in files] == list(FMUS)
    return out


def copy_model(reference_dir, tmp_path, model):
    shutil.copytree(reference_dir / model, tmp_path / model)
    return Artefacts(tmp_path, model)


def check_args(*argv):
    parser = argparse.ArgumentParser()
    add_check_arguments(parser)
    return parser.parse_args([str(a) for a in argv])


def header(path):
    return path.read_text().splitlines()[0]


def test_every_fmu_has_a_case():
    assert set(CASES) == set(FMUS)


@pytest.mark.parametrize("model", list(FMUS))
def test_artefacts_have_the_cross_check_names_and_headers(reference_dir, model):
    files = Artefacts(reference_dir, model)
    assert sorted(p.name for p in files.folder.iterdir()) == sorted(
        [f"{model}_in.csv", f"{model}_ref.csv", f"{model}_ref.opt"])
    assert header(files.in_csv) == ",".join(f'"{n}"' for n in ["time", *INPUTS[model]])
    assert header(files.ref_csv) == ",".join(f'"{n}"' for n in ["time", *OUTPUTS[model]])
    inputs = read_csv(files.in_csv)  # fmpy's reader: the array simulate_fmu takes as input
    np.testing.assert_array_equal(inputs, CASES[model].inputs())  # written exactly
    reference = read_csv(files.ref_csv)
    experiment = CASES[model].experiment
    assert reference["time"][0] == experiment.start_time
    assert reference["time"][-1] == pytest.approx(experiment.stop_time)
    # the inputs move every output (a launch that does not stall; the resistance estimate is off at
    # the start values: its output is model_armature_resistance throughout)
    for name in OUTPUTS[model]:
        constant = {"engine_stalled": None, "armature_resistance_estimate": 0.15}
        if name in constant:
            assert constant[name] is None or np.all(reference[name] == constant[name]), name
        else:
            assert np.ptp(reference[name]) > 0, name
    duty = {"TripleStepController": ("u", 1.0), "TripleStepControllerC": ("u", 1.0),
            "PIDController": ("u", 1.0), "PIDControllerC": ("duty_percent", 100.0)}
    if model in duty:
        name, full = duty[model]
        assert {round(v, 6) for v in reference[name]} >= {full}  # saturated, and more than that
        assert len(set(reference[name])) > 50


@pytest.mark.parametrize("model", list(FMUS))
def test_opt_keys_parse(reference_dir, model):
    path = Artefacts(reference_dir, model).ref_opt
    opts = read_ref_opt_file(str(path))
    assert [line.split(",")[0] for line in path.read_text().splitlines()] == [
        "StartTime", "StopTime", "StepSize", "RelTol"]
    experiment = CASES[model].experiment
    assert opts == {"StartTime": experiment.start_time, "StopTime": experiment.stop_time,
                    "StepSize": experiment.step_size, "RelTol": experiment.rel_tol}
    assert Experiment.read(path) == experiment
    assert experiment.step_size == SPECS[model].default_step


@pytest.mark.slow
def test_the_fmus_pass_against_their_own_artefacts(fmu_dir, reference_dir, capsys):
    fmus = [fmu_dir / f"{name}.fmu" for name in FMUS]
    assert run_check(check_args("--static-only", "--reference", reference_dir, *fmus)) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if f": {RULE}: " in line]
    assert len(lines) == sum(len(v) for v in OUTPUTS.values())
    assert all(": ok: 0 of " in line for line in lines), lines


def test_a_tampered_reference_column_fails_naming_fmu_and_column(fmu_dir, reference_dir, tmp_path, capsys):
    model = "TripleStepController"
    files = copy_model(reference_dir, tmp_path, model)
    reference = read_csv(files.ref_csv)
    reference["force_estimate"] += 2 * np.ptp(reference["force_estimate"])  # far beyond the band
    write_signals(files.ref_csv, reference)
    fmu = fmu_dir / f"{model}.fmu"
    findings = reference_findings([fmu], tmp_path)
    assert {f.element: f.passed for f in findings} == {
        "output u": True, "output velocity_estimate": True, "output force_estimate": False,
        "output battery_voltage_estimate": True, "output armature_resistance_estimate": True}
    failed = next(f for f in findings if not f.passed)
    assert failed.fmu == fmu and failed.rule == RULE
    assert "301 of 301 samples" in failed.message and str(files.ref_csv) in failed.message
    assert run_check(check_args("--static-only", "--reference", tmp_path, fmu)) == 1
    out = capsys.readouterr().out
    assert f"{fmu}: output force_estimate: {RULE}: ERROR: " in out


def test_the_band_is_fmpys_ten_percent_of_the_range(fmu_dir, reference_dir):
    ref = read_reference(fmu_dir / "ClutchActuator.fmu", reference_dir)
    result = ref.reference.copy()
    span = np.ptp(result["position"])
    result["position"] += 0.09 * span  # inside: 10 % of the range
    result["current"] += 0.2 * np.ptp(result["current"])  # outside
    checks = {c.name: c for c in compare(result, ref)}
    assert checks["position"].passed and checks["position"].outliers == 0
    assert not checks["current"].passed and checks["current"].outliers > 0.1 * checks["current"].samples
    assert all(checks[n].passed for n in ("velocity", "spring_force", "friction_force"))


def test_the_band_falls_back_to_fmpy_util_without_scipy_ndimage_filters(fmu_dir, reference_dir, monkeypatch):
    ref = read_reference(fmu_dir / "PIDController.fmu", reference_dir)
    monkeypatch.setitem(sys.modules, "fmpy.cross_check", types.ModuleType("fmpy.cross_check"))
    result = ref.reference.copy()
    assert compare(result, ref)[0].passed
    result["u"] += 1.0
    assert not compare(result, ref)[0].passed


@pytest.mark.parametrize("victim", ["_ref.opt", "_ref.csv", "_in.csv"])
def test_a_missing_file_is_a_clear_error(fmu_dir, reference_dir, tmp_path, capsys, victim):
    model = "PIDController"
    files = copy_model(reference_dir, tmp_path, model)
    path = files.folder / f"{model}{victim}"
    path.unlink()
    with pytest.raises(CrossCheckError, match=f"{path}: cross-check file not found"):
        reference_findings([fmu_dir / f"{model}.fmu"], tmp_path)
    assert run_check(check_args("--reference", tmp_path, fmu_dir / f"{model}.fmu")) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith(f"check: error: {path}: cross-check file not found") and captured.out == ""
    assert len(captured.err.splitlines()) == 1


def test_a_missing_folder_or_column_is_a_clear_error(fmu_dir, reference_dir, tmp_path):
    fmu = fmu_dir / "ClutchActuator.fmu"
    with pytest.raises(CrossCheckError, match="no cross-check folder for ClutchActuator"):
        reference_findings([fmu], tmp_path)
    files = copy_model(reference_dir, tmp_path, "ClutchActuator")
    reference = read_csv(files.ref_csv)
    write_signals(files.ref_csv, reference[["time", "position", "current", "spring_force", "friction_force",
                                            "stop_force"]])
    with pytest.raises(CrossCheckError, match=r"_ref\.csv: output column\(s\) velocity missing"):
        reference_findings([fmu], tmp_path)
    shutil.copy(reference_dir / "ClutchActuator" / "ClutchActuator_ref.csv", files.ref_csv)
    write_signals(files.in_csv, read_csv(files.in_csv)[["time", "u"]])
    with pytest.raises(CrossCheckError, match=r"_in\.csv: input column\(s\) load_force missing"):
        reference_findings([fmu], tmp_path)


def test_a_failing_run_is_a_failed_finding_with_the_fmus_message(fmu_dir, reference_dir, tmp_path):
    files = copy_model(reference_dir, tmp_path, "PIDController")
    files.ref_opt.write_text(files.ref_opt.read_text().replace("StepSize, 0.001", "StepSize, 0.0015"))
    [finding] = reference_findings([fmu_dir / "PIDController.fmu"], tmp_path)
    assert not finding.passed and finding.element == "output u"
    assert "the simulation failed" in finding.message and "spans the sample instant" in finding.message


@pytest.mark.slow
def test_build_cross_check_option_writes_the_same_artefacts(reference_dir, tmp_path, capsys):
    assert main(["build", "--out", str(tmp_path / "fmus"), "--cross-check", str(tmp_path / "xc"),
                 "PIDController"]) == 0
    out = capsys.readouterr().out
    files, before = Artefacts(tmp_path / "xc", "PIDController"), Artefacts(reference_dir, "PIDController")
    assert f"wrote {files.in_csv}" in out
    for new, old in zip((files.in_csv, files.ref_csv, files.ref_opt),
                        (before.in_csv, before.ref_csv, before.ref_opt), strict=True):
        assert new.read_bytes() == old.read_bytes(), new.name  # deterministic
