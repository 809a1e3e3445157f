"""The robustness envelope (`envelope_spec.py`, `envelope.py`, models/requirements/robustness.toml):
the shipped file loads, malformed ones fail naming file and key, the corners are every combination of
the bounds, the Monte Carlo is seeded bit for bit, and a small envelope through verify gives the pass
fractions counted independently from its runs and T_min."""

from __future__ import annotations

import argparse
import itertools
import math
import xml.etree.ElementTree as ET
from dataclasses import replace

import pytest

from clutch_fmu.errors import ParameterError
from clutch_fmu.plant.parameters import load_actuator
from clutch_fmu.studies.envelope import CaseResult, requirement_result, verify_envelope
from clutch_fmu.studies.envelope_spec import CORNER, SAMPLE, Case
from clutch_fmu.studies.experiment import Mismatch, run_scenario
from clutch_fmu.studies.fastest import fastest_step
from clutch_fmu.studies.metrics import SegmentMetrics
from clutch_fmu.studies.requirements import load_requirements
from clutch_fmu.studies.scenarios import load_scenario
from clutch_fmu.studies.sweep_spec import PARAMETERS
from clutch_fmu.studies.verify import add_verify_arguments, run_verify

from conftest import ROOT

SHIPPED = ROOT / "models" / "requirements" / "robustness.toml"
SMALL_NAMES = ("settling", "overshoot", "loose", "spec")

SMALL = """\
description = "a small envelope"
controller = "default"
scenarios = ["step-11-12"]

[envelope]
battery = "measured"
corners = true
samples = 2
seed = 7

[envelope.parameters.mass]
unit = "%"
low = -20
high = 20

[envelope.parameters.battery_voltage]
unit = "V"
low = 10
high = 14

[requirements.settling]
metric = "settling_time"
bound = 1.2
unit = "T_min"
source = "issue 19 item 5"

[requirements.overshoot]
metric = "overshoot"
bound = 0.2
unit = "mm"
source = "issue 3"

[requirements.loose]
metric = "settling_time"
bound = 6.0
unit = "T_min"
source = "test: between the cases"

[requirements.spec]
metric = "settling_time"
bound = 0.15
unit = "s"
aim = true
fraction = 0.95
cases = "samples"
source = "paper Sec. II-B"
"""


def write(tmp_path, text, name="envelope.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_shipped_envelope_loads_with_its_box_and_requirements():
    spec = load_requirements(SHIPPED)
    env = spec.envelope
    assert env is not None and not env.battery_measured and env.all_c
    assert env.samples == 200 and env.seed is not None and env.corners
    box = {"mass": (-0.2, 0.2), "friction": (-0.5, 0.5), "spring_scale": (0.9, 1.1),
           "inductance": (-0.3, 0.3), "battery_voltage": (9.0, 16.0), "resistance": (-0.35, 0.35),
           "inertia": (-0.1, 0.1)}
    for name, (low, high) in box.items():
        assert env.bounds[name] == pytest.approx((low, high))
    assert list(env.bounds) == [p for p in PARAMETERS if p in env.bounds]  # canonical order
    by_name = {r.name: r for r in spec.requirements}
    assert by_name["settles"].bound == 0.5 and not by_name["settles"].relative
    assert by_name["settling"].relative and by_name["settling"].bound == 1.2 and not by_name["settling"].aim
    assert by_name["overshoot"].bound == pytest.approx(2e-4)
    assert by_name["steady-error"].bound == pytest.approx(1e-4)
    assert by_name["settling-aim"].aim and by_name["settling-aim"].bound == 1.1
    spec_aim = by_name["nominal-spec"]
    assert spec_aim.aim and spec_aim.fraction == 0.95 and spec_aim.cases == "samples"
    assert not spec_aim.relative
    assert len(env.cases()) == 2 ** len(env.bounds) + 200


@pytest.mark.parametrize("old, new, key", [
    ("low = -20\n", "", "[envelope.parameters.mass]: missing key 'low'"),
    ('unit = "%"\nlow = -20', 'unit = "V"\nlow = -20', "[envelope.parameters.mass] unit"),
    ("[envelope.parameters.mass]", "[envelope.parameters.weight]", "[envelope.parameters.weight]"),
    ("high = 20", "high = -30", "[envelope.parameters.mass] high"),
    ("samples = 2", "samples = -1", "[envelope] samples"),
    ("seed = 7\n", "", "[envelope]: missing key 'seed'"),
    ('battery = "measured"', 'battery = "guessed"', "[envelope] battery"),
    ("corners = true", "corners = true\nshuffle = 1", "[envelope] shuffle"),
    ('bound = 0.2\nunit = "mm"', 'bound = 0.2\nunit = "T_min"', "[requirements.overshoot] unit"),
    ("fraction = 0.95", "fraction = 1.5", "[requirements.spec] fraction"),
    ('cases = "samples"', 'cases = "some"', "[requirements.spec] cases"),
    ("aim = true", 'aim = "yes"', "[requirements.spec] aim"),
    ('scenarios = ["step-11-12"]', 'scenarios = ["sine-4rad"]', "scenarios"),
])
def test_a_malformed_envelope_file_names_the_file_and_the_key(tmp_path, old, new, key):
    assert old in SMALL
    path = write(tmp_path, SMALL.replace(old, new, 1))
    with pytest.raises(ParameterError) as info:
        load_requirements(path)
    text = str(info.value)
    assert "\n" not in text and text.startswith(str(path)) and key in text, text


def test_envelope_keys_are_refused_in_a_file_without_an_envelope(tmp_path):
    text = SMALL.split("[envelope]")[0] + SMALL[SMALL.index("[requirements.spec]"):]
    with pytest.raises(ParameterError, match=r"\[requirements.spec\] (aim|fraction|cases): only in a file"):
        load_requirements(write(tmp_path, text))


def test_the_corners_are_every_combination_of_the_bounds_once():
    env = load_requirements(SHIPPED).envelope
    corners = env.corner_points()
    names = list(env.bounds)
    assert len(corners) == 2 ** len(names) == 128  # 7 parameters: all corners, none left out
    combos = [tuple(c[n] for n in names) for c in corners]
    assert combos == list(itertools.product(*(env.bounds[n] for n in names)))  # the last varies fastest
    assert len(set(combos)) == len(combos)
    cases = env.cases()
    assert [c.kind for c in cases[:128]] == [CORNER] * 128 and cases[0].mismatch.battery_voltage == 9.0
    assert cases[0].mismatch.resistance == pytest.approx(-0.35) and cases[-1].kind == SAMPLE
    assert not cases[0].mismatch.battery_measured


def test_the_monte_carlo_is_seeded_bit_for_bit_and_inside_the_box(tmp_path):
    env = load_requirements(SHIPPED).envelope
    first, again = env.sample_points(), load_requirements(SHIPPED).envelope.sample_points()
    assert len(first) == 200
    assert [[v.hex() for v in p.values()] for p in first] == [[v.hex() for v in p.values()] for p in again]
    for p in first:
        for name, (low, high) in env.bounds.items():
            assert low <= p[name] < high
    other = load_requirements(write(tmp_path, SHIPPED.read_text().replace("seed = 2019", "seed = 2020")))
    assert other.envelope.sample_points() != first
    # a parameter left out: the others' draws stay as they were (a stream per parameter)
    inductance = '[envelope.parameters.inductance]\nunit = "%"\nlow = -30\nhigh = 30\n'
    assert inductance in SHIPPED.read_text()
    fewer = SHIPPED.read_text().replace(inductance, "")
    reduced = load_requirements(write(tmp_path, fewer, "fewer.toml")).envelope.sample_points()
    assert [p["mass"] for p in reduced] == [p["mass"] for p in first]


def _case(kind: str, settling: list[float | None], t_min: list[float]) -> CaseResult:
    segments = [SegmentMetrics(0.05 + i, 0.45 + i, 0.012, s, 1e-5, 1e-6, 0.0) for i, s in enumerate(settling)]
    case = Case(kind, 0, {}, Mismatch())
    return CaseResult(case, {"step-11-12": segments}, {"step-11-12": t_min})


def test_the_t_min_bounds_read_the_interpolated_settling_time(tmp_path):
    """The shipped file bounds the band's crossing between samples against T_min (a continuous time):
    a step settled at the sample 11 ms but crossing at 10.4 ms meets 1.05 T_min of a 10 ms T_min only
    on the interpolated metric."""
    shipped = {r.name: r for r in load_requirements(SHIPPED).requirements}
    assert shipped["settling"].metric == "settling_time_interpolated" and shipped["settling"].relative
    assert shipped["settling-aim"].metric == "settling_time_interpolated"
    assert shipped["settles"].metric == "settling_time"  # absolute bounds: the sampled time, as paper-spec
    text = SMALL.replace('metric = "settling_time"\nbound = 1.2',
                         'metric = "settling_time_interpolated"\nbound = 1.05')
    spec = load_requirements(write(tmp_path, text))
    interpolated = next(r for r in spec.requirements if r.name == "settling")
    sampled = replace(interpolated, metric="settling_time")
    segment = SegmentMetrics(0.05, 0.45, 0.012, 0.011, 1e-5, 1e-6, 0.0, settling_time_interpolated=0.0104)
    case = CaseResult(Case(CORNER, 0, {}, Mismatch()), {"step-11-12": [segment] * 3},
                      {"step-11-12": [0.010] * 3})
    assert case.meets(interpolated) and not case.meets(sampled)
    with pytest.raises(ParameterError, match="unit: must be 's'"):
        load_requirements(write(tmp_path, text.replace('unit = "T_min"', 'unit = "ms"', 1), "bad.toml"))


def test_a_case_meets_a_requirement_when_every_step_does(tmp_path):
    spec = load_requirements(write(tmp_path, SMALL))
    by_name = {r.name: r for r in spec.requirements}
    good = _case(CORNER, [0.011, 0.011, 0.011], [0.010, 0.010, 0.010])  # 1.1 T_min on every step
    slow = _case(SAMPLE, [0.011, 0.013, 0.011], [0.010, 0.010, 0.010])  # 1.3 T_min on step 2
    never = _case(SAMPLE, [0.011, None, 0.011], [0.010, 0.010, 0.010])  # step 2 never settles
    assert good.meets(by_name["settling"]) and not slow.meets(by_name["settling"])
    assert not never.meets(by_name["settling"]) and not never.meets(by_name["loose"])
    assert slow.worst(by_name["settling"]) == (pytest.approx(1.3), "step-11-12", 2)
    assert math.isinf(never.worst(by_name["settling"])[0])
    result = requirement_result(by_name["settling"], [good, slow, never])
    assert (result.met, result.total) == ({"corners": 1, "samples": 0, "all": 1},
                                          {"corners": 1, "samples": 2, "all": 3})
    assert not result.passed and "step-11-12 step 2" in result.worst[1]
    # an aim on 95 % of the samples: both samples settle within 0.15 s but one never does
    aim = requirement_result(by_name["spec"], [good, slow, never])
    assert aim.fraction("samples") == 0.5 and not aim.passed
    missed = slow.missed(spec.requirements)
    assert missed == ["settling: step-11-12 step 2: 1.30 T_min, required < 1.20 T_min"]
    # a run that failed misses every requirement of its scenario, with its error
    failed = CaseResult(Case(SAMPLE, 3, {}, Mismatch()), {"step-11-12": "ChildFailed: the process crashed"},
                        {"step-11-12": [0.010, 0.010, 0.010]})
    assert not any(failed.meets(r) for r in spec.requirements)
    assert "settling: step-11-12 (run failed: ChildFailed: the process crashed): never" in \
        failed.missed(spec.requirements)[0]
    assert requirement_result(by_name["overshoot"], [good, failed]).worst[1].endswith("(run failed)")


@pytest.fixture(scope="module")
def small(fmu_dir, tmp_path_factory):
    path = write(tmp_path_factory.mktemp("envelope"), SMALL)
    spec = load_requirements(path)
    return spec, verify_envelope(spec, "default", fmu_dir)


def test_a_small_envelope_gives_the_fractions_its_runs_and_t_min_give(small, fmu_dir):
    spec, result = small
    assert [c.case.kind for c in result.cases] == [CORNER] * 4 + [SAMPLE] * 2
    scenario = load_scenario("step-11-12")
    expected = {}
    for c in result.cases:
        run = run_scenario("step-11-12", "default", c.case.mismatch, fmu_dir=fmu_dir, all_c=True)
        params = c.case.mismatch.apply(load_actuator())
        t_min = [fastest_step(params, s.previous, s.target).settling_time for s in scenario.segments()]
        assert c.t_min["step-11-12"] == t_min
        assert [m.settling_time for m in c.metrics["step-11-12"]] == [m.settling_time for m in run.metrics]
        for r in spec.requirements:
            ok = all(getattr(m, r.metric) is not None
                     and getattr(m, r.metric) < (r.bound * t if r.relative else r.bound)
                     for m, t in zip(run.metrics, t_min, strict=True))
            expected.setdefault(r.name, []).append((c.case.kind, ok))
    for r in result.requirements:
        flags = expected[r.requirement.name]
        assert r.met == {"corners": sum(ok for k, ok in flags if k == CORNER),
                         "samples": sum(ok for k, ok in flags if k == SAMPLE),
                         "all": sum(ok for _, ok in flags)}
    met = {r.requirement.name: r.met["all"] for r in result.requirements}
    # the measured battery, 10-14 V: overshoot far below 0.2 mm (0.02 mm measured); the tighter bound is
    # met by no more cases than the looser one (today 0 of 6 within 1.2 T_min, 5 of 6 within 6 T_min)
    assert met["overshoot"] == 6 and met["settling"] <= met["loose"]
    assert result.passed == all(r.passed for r in result.requirements if not r.requirement.aim)


def test_verify_prints_the_fractions_and_writes_them_to_junit(small, fmu_dir, tmp_path, capsys):
    spec, result = small
    parser = add_verify_arguments(argparse.ArgumentParser())
    report = tmp_path / "envelope.xml"
    args = parser.parse_args([str(spec.path), "--fmus", str(fmu_dir), "--junit", str(report)])
    assert run_verify(args) == (0 if result.passed else 1)
    out = capsys.readouterr().out
    for r in result.requirements:
        line = next(row for row in out.splitlines() if row.strip().startswith(r.requirement.name + " "))
        assert f"{r.met['corners']}/4 (" in line and f"{r.met['samples']}/2 (" in line, line
    steps = [row.split() for row in out.split("per step, over the cases:")[1].splitlines()[2:5]]
    for step, row in enumerate(steps, start=1):
        settled = sum(c.metrics["step-11-12"][step - 1].settling_time is not None for c in result.cases)
        within = sum(c.values(result.requirements[0].requirement)[step - 1][2] < 1.2 for c in result.cases)
        # the columns: ..., settles, < 1.20 T_min (settling), < 6.00 T_min (loose)
        assert row[:2] == ["step-11-12", str(step)] and row[-3:-1] == [f"{settled}/6", f"{within}/6"], row
    failed = {r.requirement.name for r in result.requirements if not r.passed and not r.requirement.aim}
    assert (f"FAILED ({', '.join(sorted(failed, key=list(SMALL_NAMES).index))})" in out) == bool(failed)
    cases = ET.parse(report).getroot().iter("testcase")
    by_class: dict[str, list] = {}
    for case in cases:
        by_class.setdefault(case.get("classname"), []).append(case)
    assert len(by_class["envelope.requirements"]) == 4
    assert len(by_class["envelope.corners"]) == 4 and len(by_class["envelope.samples"]) == 2
    assert failed == {c.get("name") for c in by_class["envelope.requirements"]
                      if c.find("failure") is not None}
    failing_cases = {c.case.label for c in result.cases if c.missed(spec.requirements)}
    assert failing_cases == {c.get("name") for group in ("envelope.corners", "envelope.samples")
                             for c in by_class[group] if c.find("failure") is not None}
