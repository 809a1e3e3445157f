"""Scenario files: the five of docs/specification.md#scenarios load in SI, references switch at the right
samples, bad files fail."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_fmu.errors import ParameterError
from clutch_fmu.studies.scenarios import Segment, load_scenario, scenario_names, scenarios_dir

from conftest import ROOT

NAMES = ["full-stroke", "sine-4rad", "step-0-10-11-0", "step-1-11", "step-11-12"]


def test_the_five_scenarios_load_with_stop_times_and_initial_positions():
    assert scenario_names() == NAMES
    assert scenarios_dir() == ROOT / "models" / "scenarios"
    expected = {"step-0-10-11-0": (1.25, 0.0), "step-1-11": (1.25, 0.001), "step-11-12": (1.25, 0.011),
                "full-stroke": (1.05, 0.0), "sine-4rad": (3.34, 0.006)}
    for name, (stop, x0) in expected.items():
        sc = load_scenario(name)
        assert sc.name == name and sc.description
        assert sc.stop_time == stop
        assert sc.initial_position == pytest.approx(x0, abs=1e-15)


def test_step_values_are_converted_to_metres():
    sc = load_scenario("step-0-10-11-0")
    assert sc.kind == "steps"
    assert sc.times == (0.0, 0.05, 0.45, 0.85)
    assert sc.values == pytest.approx((0.0, 0.010, 0.011, 0.0), abs=1e-15)


def test_step_reference_is_right_continuous_at_sampled_jump_times():
    sc = load_scenario("step-0-10-11-0")
    assert sc.reference(0.0) == 0.0
    assert sc.reference(0.049) == 0.0
    assert sc.reference(0.05 - 1e-9) == 0.0
    assert sc.reference(50 * 0.001) == pytest.approx(0.010)  # 0.05 reached by sampling switches
    assert sc.reference(0.45 - 1e-9) == pytest.approx(0.010)
    assert sc.reference(450 * 0.001) == pytest.approx(0.011)
    assert sc.reference(0.85 - 1e-9) == pytest.approx(0.011)
    assert sc.reference(850 * 0.001) == 0.0
    assert sc.reference(1.25) == 0.0


def test_reference_array_matches_reference_on_a_sampled_grid():
    for name in NAMES:
        sc = load_scenario(name)
        t = np.arange(int(round(sc.stop_time / 0.001)) + 1) * 0.001
        expected = np.array([sc.reference(float(tk)) for tk in t])
        np.testing.assert_array_equal(sc.reference_array(t), expected)
    t = np.arange(1251) * 0.001
    r = load_scenario("step-1-11").reference_array(t)
    assert np.flatnonzero(np.diff(r)).tolist() == [49, 449, 849]  # jumps land on samples 50, 450, 850
    assert r[50] == pytest.approx(0.011) and r[449] == pytest.approx(0.011) and r[450] == pytest.approx(0.001)


@pytest.mark.parametrize("name", scenario_names())
def test_input_signal_is_the_reference_bit_for_bit(name):
    """What the master is given (a held Signal for steps, sampled a block at a time by the C kernel)
    equals `reference` at every 1 ms step, on each jump and 1e-12 s before it."""
    scenario = load_scenario(name)
    t = np.concatenate([np.arange(0.0, scenario.stop_time + 1e-3, 1e-3), np.array(scenario.times),
                        np.array(scenario.times) - 1e-12, np.array(scenario.times) - 2e-12])
    expected = np.array([scenario.reference(x) for x in t])
    signal = scenario.input_signal
    assert np.array([signal(x) for x in t]).tobytes() == expected.tobytes()
    if scenario.kind == "steps":
        assert signal.values_at(t).tobytes() == expected.tobytes()


def test_segments_of_step_0_10_11_0():
    segs = load_scenario("step-0-10-11-0").segments()
    expected = [(0.05, 0.45, 0.010, 0.0), (0.45, 0.85, 0.011, 0.010), (0.85, 1.25, 0.0, 0.011)]
    assert len(segs) == 3
    for seg, want in zip(segs, expected, strict=True):
        assert isinstance(seg, Segment)
        assert (seg.start, seg.end, seg.target, seg.previous) == pytest.approx(want, abs=1e-15)


def test_segments_of_full_stroke():
    segs = load_scenario("full-stroke").segments()
    assert [(s.start, s.end) for s in segs] == [(0.05, 0.55), (0.55, 1.05)]
    assert [s.target for s in segs] == pytest.approx([0.013, 0.0], abs=1e-15)
    assert [s.previous for s in segs] == pytest.approx([0.0, 0.013], abs=1e-15)


def test_sine_reference():
    sc = load_scenario("sine-4rad")
    assert sc.kind == "sine" and sc.segments() == []
    assert (sc.offset, sc.amplitude) == pytest.approx((0.006, 0.005))
    assert sc.angular_frequency == 4.0 and sc.start == 0.2 and sc.metrics_from == 0.2
    assert sc.reference(0.0) == pytest.approx(0.006)
    assert sc.reference(0.19) == pytest.approx(0.006)
    assert sc.reference(0.2) == pytest.approx(0.006)
    assert sc.reference(0.2 + math.pi / 8) == pytest.approx(0.011)  # 4 rad/s * pi/8 s = pi/2
    assert sc.reference(0.2 + 3 * math.pi / 8) == pytest.approx(0.001)
    assert sc.reference(1.0) == pytest.approx(0.006 + 0.005 * math.sin(4.0 * 0.8))


def test_load_by_path(tmp_path):
    src = scenarios_dir() / "full-stroke.toml"
    copy = tmp_path / "full-stroke.toml"
    copy.write_text(src.read_text())
    assert load_scenario(copy) == load_scenario("full-stroke")
    assert load_scenario(str(copy)).stop_time == 1.05


def test_models_dir_override(tmp_path, monkeypatch):
    (tmp_path / "scenarios").mkdir()
    src = (scenarios_dir() / "step-1-11.toml").read_text()
    (tmp_path / "scenarios" / "step-1-11.toml").write_text(src)
    monkeypatch.setenv("CLUTCH_FMU_MODELS", str(tmp_path))
    assert scenario_names() == ["step-1-11"]
    assert load_scenario("step-1-11").initial_position == pytest.approx(0.001)


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(ParameterError) as info:
        load_scenario("step-0-10")
    message = str(info.value)
    assert "step-0-10" in message and "\n" not in message
    for name in NAMES:
        assert name in message


STEPS = (scenarios_dir() / "step-0-10-11-0.toml").read_text()
SINE = (scenarios_dir() / "sine-4rad.toml").read_text()


@pytest.mark.parametrize(("base", "old", "new", "key"), [
    (STEPS, "times = [0.0, 0.05, 0.45, 0.85]", "times = [0.0, 0.45, 0.05, 0.85]", "reference.times"),
    (STEPS, "times = [0.0, 0.05, 0.45, 0.85]", "times = [0.0, 0.05, 0.05, 0.85]", "reference.times"),
    (STEPS, "times = [0.0, 0.05, 0.45, 0.85]", "times = [0.01, 0.05, 0.45, 0.85]", "reference.times"),
    (STEPS, "times = [0.0, 0.05, 0.45, 0.85]", "times = [0.0, 0.05, 0.45, 1.25]", "reference.times"),
    (STEPS, "times = [0.0, 0.05, 0.45, 0.85]", "times = [0.0, 0.05, nan, 0.85]", "reference.times"),
    (STEPS, "times = [0.0, 0.05, 0.45, 0.85]", "times = []", "reference.times"),
    (STEPS, "values = [0.0, 10.0, 11.0, 0.0]", "values = [0.0, 10.0, 11.0]", "reference.values"),
    (STEPS, "values = [0.0, 10.0, 11.0, 0.0]", 'values = [0.0, "10", 11.0, 0.0]', "reference.values"),
    (STEPS, 'unit = "mm"', 'unit = "m"', "reference.unit"),
    (STEPS, 'unit = "mm"', "", "reference.unit"),
    (STEPS, 'kind = "steps"', 'kind = "ramp"', "reference.kind"),
    (STEPS, "stop_time = 1.25", "", "stop_time"),
    (STEPS, "stop_time = 1.25", "stop_time = 0.0", "stop_time"),
    (STEPS, "stop_time = 1.25", "stop_time = inf", "stop_time"),
    (STEPS, 'name = "step-0-10-11-0"', 'name = "step-0-10"', "name"),
    (STEPS, "stop_time = 1.25", "stop_time = 1.25\nstop = 2.0", "stop"),
    (SINE, "amplitude = 5.0", "", "reference.amplitude"),
    (SINE, "angular_frequency = 4.0", "angular_frequency = 0.0", "reference.angular_frequency"),
    (SINE, "metrics_from = 0.2", "metrics_from = 5.0", "metrics_from"),
    (SINE, "start = 0.2", "start = -0.1", "reference.start"),
])
def test_malformed_file_names_the_file_and_key(tmp_path, base, old, new, key):
    assert old in base
    name = "sine-4rad" if base is SINE else "step-0-10-11-0"
    path = tmp_path / f"{name}.toml"
    path.write_text(base.replace(old, new))
    with pytest.raises(ParameterError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message
    assert f"'{key}'" in message or f" {key}" in message
    assert "\n" not in message


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        load_scenario(tmp_path / "nothing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_scenario(bad)


def test_initial_position_from_the_file(tmp_path):
    """`initial_position` [mm] says where the plant starts; without it, the reference at t = 0."""
    text = (ROOT / "models" / "scenarios" / "step-1-11.toml").read_text()
    assert "initial_position = 1.0" in text
    path = tmp_path / "step-1-11.toml"
    path.write_text(text.replace("initial_position = 1.0", "initial_position = 2.5"))
    assert load_scenario(path).initial_position == pytest.approx(2.5e-3)
    path.write_text(text.replace("initial_position = 1.0", ""))
    assert load_scenario(path).initial_position == pytest.approx(1e-3)
    path.write_text(text.replace("initial_position = 1.0", 'initial_position = "one"'))
    with pytest.raises(ParameterError, match="initial_position"):
        load_scenario(path)


LOADERS = {  # a shipped file (under models/) and its loader, each through datafile.reject_unknown
    "scenario": ("scenarios/step-1-11.toml", "clutch_fmu.studies.scenarios:load_scenario"),
    "launch": ("launches/launch.toml", "clutch_fmu.studies.launch:load_launch"),
    "sweep": ("sweeps/robustness.toml", "clutch_fmu.studies.sweep_spec:load_spec"),
    "requirements": ("requirements/paper-spec.toml", "clutch_fmu.studies.verify:load_requirements"),
    "actuator": ("actuator.toml", "clutch_fmu.plant.parameters:load_actuator"),
    "controller": ("controller.toml", "clutch_fmu.control.settings:load_controller"),
    "driveline": ("driveline.toml", "clutch_fmu.c_fmus.driveline:load_driveline"),
}


@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_an_unknown_key_is_named_with_the_valid_ones_in_every_data_file(tmp_path, kind):
    import importlib
    import shutil

    relative, loader = LOADERS[kind]
    module, function = loader.split(":")
    path = tmp_path / relative.rsplit("/", 1)[-1]
    path.write_text("colour = 1\n" + (ROOT / "models" / relative).read_text())
    for data in ("actuator.toml", "va_map.csv"):  # what the plant and controller files point at
        if not (tmp_path / data).exists():
            shutil.copy(ROOT / "models" / data, tmp_path / data)
    with pytest.raises(ParameterError) as info:
        getattr(importlib.import_module(module), function)(path)
    message = str(info.value)
    head = f"{path}: unknown key(s) colour; valid: "
    assert message.startswith(head) and "\n" not in message, message
    valid = message[len(head):].split(", ")
    assert valid == sorted(valid) and "colour" not in valid and len(valid) >= 2
