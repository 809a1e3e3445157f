"""Requirement checks (`clutch-fmu verify`): the shipped paper-spec holds for the default controller and
is missed by the paper's law as printed; JUnit failures sit exactly where the outcomes failed; bad
requirement files fail on load naming file and key; swapping in the same FMUs changes nothing."""

from __future__ import annotations

import argparse
import xml.etree.ElementTree as ET

import pytest

from clutch_fmu.errors import ParameterError
from clutch_fmu.studies.verify import (
    DEFAULT_REQUIREMENTS,
    add_verify_arguments,
    junit_cases,
    load_requirements,
    replacements,
    run_verify,
    verify,
)
from cosim.junit import Case, junit_xml, write_junit

from conftest import ROOT

SPEC = ROOT / "models" / "requirements" / "paper-spec.toml"
STEP_SCENARIOS = ("step-0-10-11-0", "step-1-11", "step-11-12", "full-stroke")
SEGMENTS = {"step-0-10-11-0": 3, "step-1-11": 3, "step-11-12": 3, "full-stroke": 2}

# one scenario; the default controller settles steps 1 and 3 of step-0-10-11-0 in ~0.108 s, step 2 in
# ~0.047 s: a 0.1 s bound fails two of three, the steady error passes all
MIXED = """\
description = "a mix of passes and failures"
scenarios = ["step-0-10-11-0"]

[requirements.fast]
metric = "settling_time"
bound = 0.1
unit = "s"
source = "test: tighter than the paper"

[requirements.steady-error]
metric = "steady_state_error"
bound = 0.1
unit = "mm"
source = "paper Sec. II-B"
"""

VALID = """\
description = "test"
controller = "default"
scenarios = ["step-11-12", "sine-4rad"]

[requirements.settling]
metric = "settling_time"
bound = 0.15
unit = "s"
source = "paper Sec. II-B"

[requirements.peak]
metric = "peak_error"
bound = 0.5
unit = "mm"
source = "paper Sec. V-B"
"""


def write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def parse_args(*argv):
    return add_verify_arguments(argparse.ArgumentParser(prog="clutch-fmu verify")).parse_args(list(argv))


@pytest.fixture(scope="module")
def default_outcomes(fmu_dir):
    return verify(SPEC, None, fmu_dir)


@pytest.fixture(scope="module")
def paper_outcomes(fmu_dir):
    return verify(SPEC, "paper", fmu_dir)


def test_the_shipped_spec_loads_in_si_with_sources():
    spec = load_requirements()
    assert spec.path == SPEC and spec.name == "paper-spec" and spec.controller == "default"
    assert spec.scenarios == STEP_SCENARIOS
    got = {r.name: (r.metric, r.bound, r.unit, r.scenarios) for r in spec.requirements}
    assert got == {
        "settling": ("settling_time", pytest.approx(0.15, abs=1e-15), "s", STEP_SCENARIOS),
        "steady-error": ("steady_state_error", pytest.approx(1e-4, abs=1e-15), "mm", STEP_SCENARIOS),
        "overshoot": ("overshoot", pytest.approx(2e-4, abs=1e-15), "mm", STEP_SCENARIOS),
    }
    sources = {r.name: r.source for r in spec.requirements}
    assert "Sec. II-B" in sources["settling"] and "Sec. II-B" in sources["steady-error"]
    assert "issue 3" in sources["overshoot"]


def test_the_default_controller_meets_every_requirement_on_every_step(default_outcomes):
    assert len(default_outcomes) == 3 * sum(SEGMENTS.values())
    cells = {(o.requirement.name, o.scenario, o.step) for o in default_outcomes}
    assert cells == {(r, s, k) for r in ("settling", "steady-error", "overshoot")
                     for s in STEP_SCENARIOS for k in range(1, SEGMENTS[s] + 1)}
    for o in default_outcomes:
        assert o.passed and o.failure() is None, o
        assert o.measured is not None and 0.0 <= o.measured < o.bound, o
        assert o.controller == "default" and o.seconds > 0.0


def test_the_paper_law_misses_settling_and_steady_error_on_every_step(paper_outcomes):
    failed = [o for o in paper_outcomes if not o.passed]
    assert {o.requirement.name for o in failed} == {"settling", "steady-error", "overshoot"}
    for name in ("settling", "steady-error"):
        for scenario in STEP_SCENARIOS:
            mine = [o for o in paper_outcomes if o.requirement.name == name and o.scenario == scenario]
            assert len(mine) == SEGMENTS[scenario] and not any(o.passed for o in mine), (name, scenario)
    for o in failed:
        assert o.measured is None or o.measured >= o.bound, o
        text = o.failure()
        assert f"requirement {o.requirement.name}: {o.requirement.source}" in text
        assert f"required < {o.requirement.shown(o.bound)}" in text and o.scenario in text
    steady = next(o for o in failed if o.requirement.name == "steady-error")
    assert f"steady_state_error = {steady.measured * 1e3:.3f} mm, required < 0.100 mm" in steady.failure()


def test_run_verify_returns_0_on_a_pass_and_1_on_a_miss(fmu_dir, tmp_path, capsys):
    path = write(tmp_path, MIXED.replace("bound = 0.1\n", "bound = 0.15\n", 1))
    assert run_verify(parse_args(str(path), "--fmus", str(fmu_dir))) == 0
    out = capsys.readouterr().out
    results = [line.split()[-1] for line in out.splitlines()[2:-1]]
    assert "controller default" in out and results == ["PASS"] * 6 and "FAIL" not in out
    assert out.rstrip().endswith("6 checks: all passed")
    assert run_verify(parse_args(str(path), "--fmus", str(fmu_dir), "--controller", "paper")) == 1
    out = capsys.readouterr().out
    results = [line.split()[-1] for line in out.splitlines()[2:-1]]
    assert "controller paper" in out and results == ["FAIL"] * 6
    assert "6 checks: 0 passed, 6 FAILED (fast 3, steady-error 3)" in out
    assert "never" in out and "< 0.150 s" in out and "< 0.100 mm" in out


def test_run_verify_returns_2_when_it_cannot_verify(tmp_path, capsys):
    path = write(tmp_path, MIXED.replace('metric = "settling_time"', 'metric = "settle"'))
    assert run_verify(parse_args(str(path))) == 2
    err = capsys.readouterr().err
    assert err.startswith("clutch-fmu: error: ") and str(path) in err and len(err.splitlines()) == 1


def test_junit_failures_sit_exactly_where_the_outcomes_failed(fmu_dir, tmp_path, capsys):
    spec = write(tmp_path, MIXED)
    report = tmp_path / "ci" / "verify.xml"
    assert run_verify(parse_args(str(spec), "--fmus", str(fmu_dir), "--junit", str(report))) == 1
    assert f"wrote {report}" in capsys.readouterr().out
    outcomes = verify(spec, fmu_dir=fmu_dir)
    assert [o.passed for o in outcomes if o.requirement.name == "fast"] == [False, True, False]
    root = ET.parse(report).getroot()
    suite = root.find("testsuite")
    cases = suite.findall("testcase")
    assert suite.get("tests") == str(len(cases)) == str(len(outcomes)) == "6"
    assert suite.get("failures") == root.get("failures") == "2" and suite.get("errors") == "0"
    failed_xml = {(c.get("classname"), c.get("name")) for c in cases if c.find("failure") is not None}
    failed = {(f"spec.{o.requirement.name}", o.case_name) for o in outcomes if not o.passed}
    assert failed_xml == failed == {("spec.fast", "step-0-10-11-0 step 1 (0.050 s, to 10 mm)"),
                                    ("spec.fast", "step-0-10-11-0 step 3 (0.850 s, to 0 mm)")}
    assert {(c.get("classname"), c.get("name")) for c in cases} == {
        (f"spec.{o.requirement.name}", o.case_name) for o in outcomes}
    by_name = {(c.get("classname"), c.get("name")): c for c in cases}
    for o in outcomes:
        if o.passed:
            continue
        failure = by_name[(f"spec.{o.requirement.name}", o.case_name)].find("failure")
        measured = f"{o.measured:.3f} s"
        assert failure.get("message") == f"settling_time = {measured}, required < 0.100 s"
        assert failure.text == o.failure() and "test: tighter than the paper" in failure.text
    assert all(float(c.get("time")) > 0.0 for c in cases)


def test_the_paper_outcomes_as_junit_fail_every_case(paper_outcomes, tmp_path):
    cases = junit_cases("paper-spec", paper_outcomes)
    path = write_junit(tmp_path / "paper.xml", "paper-spec (paper)", cases)
    cases = ET.parse(path).getroot().find("testsuite").findall("testcase")
    failed = [(c.get("classname"), c.get("name")) for c in cases if c.find("failure") is not None]
    assert failed == [(f"paper-spec.{o.requirement.name}", o.case_name)
                      for o in paper_outcomes if not o.passed]
    assert len(failed) == len(paper_outcomes) == 33


def test_the_junit_writer_escapes_markup_and_characters_xml_cannot_carry(tmp_path):
    nasty = 'a <b> & "c" \x1b[31m\x00 \ud800 \u00e9'
    path = write_junit(tmp_path / "x.xml", nasty, [Case(nasty, "k.<&>", 0.25, f"first {nasty}\nsecond line"),
                                                   Case("ok", "k.ok", 0.5)])
    root = ET.parse(path).getroot()
    escaped = 'a <b> & "c" \\x1b[31m\\x00 \\ud800 \u00e9'
    assert root.get("name") == escaped and root.get("tests") == "2" and root.get("failures") == "1"
    bad, good = root.find("testsuite").findall("testcase")
    assert bad.get("name") == escaped and bad.get("classname") == "k.<&>" and float(bad.get("time")) == 0.25
    assert bad.find("failure").get("message") == f"first {escaped}"
    assert bad.find("failure").text == f"first {escaped}\nsecond line"
    assert good.find("failure") is None and float(root.get("time")) == 0.75
    assert junit_xml("empty", []).startswith(b"<?xml version='1.0' encoding='utf-8'?>")
    with pytest.raises(ValueError, match="time must be >= 0 s"):
        junit_xml("s", [Case("n", "c", -1.0)])


@pytest.mark.parametrize(
    ("old", "new", "key", "reason"),
    [
        ('metric = "settling_time"', 'metric = "settle"', "[requirements.settling] metric",
         "unknown metric 'settle'"),
        ("bound = 0.15\n", "", "[requirements.settling]", "missing key 'bound'"),
        ('unit = "mm"', 'unit = "m"', "[requirements.peak] unit", "must be 'mm' for peak_error, got 'm'"),
        ('unit = "s"', 'unit = "ms"', "[requirements.settling] unit", "must be 's' for settling_time"),
        ("bound = 0.15", "bound = -0.15", "[requirements.settling] bound", "must be > 0 s"),
        ("bound = 0.15", 'bound = "fast"', "[requirements.settling] bound", "must be a number"),
        ('source = "paper Sec. V-B"\n', "", "[requirements.peak]", "missing key 'source'"),
        ('source = "paper Sec. V-B"', 'source = "x"\ncolour = "red"', "[requirements.peak]",
         "unknown key(s) colour"),
        ('"step-11-12", ', '"step-11-12", "step-9", ', "scenarios", "unknown scenario 'step-9'"),
        ('"step-11-12", ', "", "[requirements.settling] metric", "measured on steps scenarios"),
        ('source = "paper Sec. V-B"', 'source = "x"\nscenarios = ["step-11-12"]', "[requirements.peak] "
         "scenarios", "not on step-11-12"),
        ('controller = "default"', 'controller = "fuzzy"', "controller", "unknown controller 'fuzzy'"),
        ('description = "test"', 'description = "test"\nname = "x"', "", "unknown key(s) name"),
    ],
)
def test_a_malformed_requirements_file_names_the_file_and_the_key(tmp_path, old, new, key, reason):
    assert old in VALID
    load_requirements(write(tmp_path, VALID))  # the base is fine
    path = write(tmp_path, VALID.replace(old, new, 1), "bad.toml")
    with pytest.raises(ParameterError) as info:
        load_requirements(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}"), message
    assert reason in message and "\n" not in message


def test_missing_and_broken_files_are_refused(tmp_path):
    with pytest.raises(ParameterError, match="requirements file not found"):
        load_requirements(tmp_path / "none.toml")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_requirements(write(tmp_path, "description = "))
    with pytest.raises(ParameterError, match=r"needs \[requirements.NAME\] tables"):
        load_requirements(write(tmp_path, 'description = "d"\nscenarios = ["step-1-11"]\n'))


def test_swapping_in_the_same_fmus_gives_the_same_outcomes(fmu_dir, tmp_path):
    spec = write(tmp_path, MIXED)
    plain = verify(spec, fmu_dir=fmu_dir)
    notes: list[str] = []
    swapped = verify(spec, fmu_dir=fmu_dir, notes=notes, replace={
        "Plant": fmu_dir / "ClutchActuator.fmu", "Controller": (fmu_dir / "TripleStepController.fmu", {})})
    assert notes == []
    assert [(o.requirement.name, o.step, o.measured, o.passed) for o in swapped] == [
        (o.requirement.name, o.step, o.measured, o.passed) for o in plain]


def test_a_swapped_fmu_without_a_start_variable_is_noted(fmu_dir, tmp_path, capsys):
    spec = write(tmp_path, MIXED)
    args = parse_args(str(spec), "--fmus", str(fmu_dir), "--controller", "paper",
                      "--replace", f"Controller={fmu_dir / 'PIDController.fmu'}")
    assert run_verify(args) == 1  # the PID controller is too slow for a 0.1 s settling bound
    captured = capsys.readouterr()
    out = captured.out
    assert "note: --replace Controller: PIDController.fmu has no variable 'variant'" in captured.err
    assert f"Controller swapped for {fmu_dir / 'PIDController.fmu'}" in out


def test_replace_and_map_keep_command_line_order(capsys):
    args = parse_args("--replace", "Plant=a.fmu", "--map", "x=position", "--replace", "Controller=b.fmu",
                      "--map", "y=u", "--map", "z=current")
    assert replacements(args.swaps) == {"Plant": ("a.fmu", {"x": "position"}, set()),
                                        "Controller": ("b.fmu", {"y": "u", "z": "current"}, set())}
    assert replacements(parse_args().swaps or []) == {}
    args = parse_args("--replace", "Controller=c.fmu", "--map", "y=u", "--drop", "current")
    assert replacements(args.swaps) == {"Controller": ("c.fmu", {"y": "u"}, {"current"})}
    for argv in (["--map", "x=y"], ["--replace", "Plant"], ["--drop", "current"]):
        with pytest.raises(SystemExit) as info:
            parse_args(*argv)
        assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--map x=y must follow the --replace it belongs to" in err and "expects NAME=FMU" in err
    assert "--drop current must follow the --replace it belongs to" in err


def test_an_unknown_controller_is_refused(tmp_path):
    with pytest.raises(ParameterError, match="--controller: unknown controller 'fuzzy'"):
        verify(write(tmp_path, MIXED), "fuzzy")


def test_clutch_fmu_verify_command_passes_on_our_fmus(fmu_dir, tmp_path, capsys):
    """What CI runs: `clutch-fmu verify` (paper-spec, default controller) exits 0 and writes JUnit."""
    import xml.etree.ElementTree as ET

    from clutch_fmu import cli

    junit = tmp_path / "verify.xml"
    assert cli.main(["verify", "--fmus", str(fmu_dir), "--junit", str(junit)]) == 0, capsys.readouterr().err
    assert "33 checks: all passed" in capsys.readouterr().out
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite.get("tests") == "33" and suite.get("failures") == "0"


def test_the_c_pid_swapped_in_misses_what_our_pid_misses(fmu_dir, capsys):
    """`verify --controller pid` on our PID FMU and `verify --replace Controller=PIDControllerC.fmu
    --map ... --drop current` on the C PID (mm, percent, no current input): the same measurements to
    1e-9 and the same verdicts on every requirement, scenario and step."""
    ours = verify(DEFAULT_REQUIREMENTS, "pid", fmu_dir)
    args = parse_args("--fmus", str(fmu_dir), "--controller", "pid",
                      "--replace", f"Controller={fmu_dir / 'PIDControllerC.fmu'}",
                      "--map", "ref_mm=position_ref", "--map", "pos_mm=position", "--map", "duty_percent=u",
                      "--drop", "current")
    theirs = verify(DEFAULT_REQUIREMENTS, "pid", fmu_dir, replacements(args.swaps))
    assert len(ours) == len(theirs) == 33
    assert [(o.requirement.name, o.scenario, o.step, o.passed) for o in ours] == [
        (o.requirement.name, o.scenario, o.step, o.passed) for o in theirs]
    assert not all(o.passed for o in theirs)  # the PID misses the paper's bounds, as the paper says
    for a, b in zip(ours, theirs, strict=True):
        assert (a.measured is None and b.measured is None) or abs(a.measured - b.measured) < 1e-9
    assert run_verify(args) == 1
    assert f"Controller swapped for {fmu_dir / 'PIDControllerC.fmu'}" in capsys.readouterr().out


def test_the_report_and_the_sweep_read_the_spec_bounds_from_paper_spec(tmp_path, monkeypatch):
    """One home for the bounds: tighten settling in a copy of models/ and every user follows."""
    import shutil

    from clutch_fmu.studies.experiment import Mismatch, Run
    from clutch_fmu.studies.metrics import SegmentMetrics
    from clutch_fmu.studies.report import summarize
    from clutch_fmu.studies.requirements import paper_spec
    from clutch_fmu.studies.scenarios import load_scenario
    from clutch_fmu.studies.sweep import run_metrics
    from clutch_fmu.studies.sweep_output import columns

    step = SegmentMetrics(0.0, 0.4, 0.01, 0.12, 0.0, 0.05e-3, 1.0)  # settles in 0.12 s
    run = Run(load_scenario("step-1-11"), "default", Mismatch(), None, [step, step])
    assert paper_spec().settling_time == 0.15 and paper_spec().steady_state_error == pytest.approx(0.1e-3)
    assert paper_spec().met_by(step) and summarize([step]).spec and run_metrics(run)["meets_spec"]
    models = tmp_path / "models"
    shutil.copytree(ROOT / "models", models)
    spec = models / "requirements" / "paper-spec.toml"
    spec.write_text(spec.read_text().replace("bound = 0.15", "bound = 0.1"))
    monkeypatch.setenv("CLUTCH_FMU_MODELS", str(models))
    assert paper_spec().settling_time == 0.1 and not paper_spec().met_by(step)
    assert not summarize([step]).spec and not run_metrics(run)["meets_spec"]
    assert dict((n, d) for n, _, d in columns(False))["meets_spec"] == (
        "every step settles < 0.1 s with steady error < 0.1 mm")


def test_run_scenario_swaps_the_plant_for_the_c_plant(fmu_dir):
    """run_scenario's `replace` (what `verify --replace` uses): the C plant through its map follows the
    Python plant's position; the start values it has no variable for are noted, once each, and the
    column it has no variable for (the speed) is NaN."""
    import numpy as np

    from clutch_fmu.studies.bench import C_PLANT_MAP
    from clutch_fmu.studies.experiment import run_scenario

    ours = run_scenario("step-0-10-11-0", fmu_dir=fmu_dir)
    notes: list[str] = []
    replace = {"Plant": (fmu_dir / "ClutchActuatorC.fmu", C_PLANT_MAP)}
    for _ in range(2):
        theirs = run_scenario("step-0-10-11-0", fmu_dir=fmu_dir, replace=replace, notes=notes)
    assert notes == [f"--replace Plant: ClutchActuatorC.fmu has no variable '{name}'; its start value "
                     f"({name} = {value!r}) is not set"
                     for name, value in (("position_start", 0.0), ("current_start", 0.0))]
    assert np.isnan(theirs.data["velocity"]).all() and not np.isnan(ours.data["velocity"]).any()
    assert np.abs(theirs.data["position"] - ours.data["position"]).max() < 1e-9  # m
    assert np.abs(theirs.data["current"] - ours.data["current"]).max() < 1e-6  # A
    assert [m.settling_time for m in theirs.metrics] == pytest.approx([m.settling_time for m in ours.metrics])


def test_the_controller_names_map_to_fmus_and_start_values_in_one_place():
    from clutch_fmu.control.settings import VARIANTS
    from clutch_fmu.studies.experiment import controller_fmu, controller_start_values, loop_replacements

    assert [controller_start_values(c) for c in VARIANTS] == [{"variant": k} for k in range(4)]
    assert controller_start_values("pid") == {} and controller_fmu("pid") == "PIDController.fmu"
    assert {controller_fmu(c) for c in VARIANTS} == {"TripleStepController.fmu"}
    assert loop_replacements("full", ROOT) == {"Plant": ROOT / "ClutchActuator.fmu",
                                               "Controller": ROOT / "TripleStepController.fmu"}
    with pytest.raises(ParameterError, match="unknown controller 'lqr'"):
        controller_fmu("lqr")
