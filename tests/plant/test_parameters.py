"""Parameter data: the shipped file loads; bad files and values fail with file, key and reason."""

from __future__ import annotations

import math
import shutil

import pytest

from clutch_fmu.errors import ParameterError
from clutch_fmu.plant.parameters import load_actuator

from conftest import ROOT


def test_shipped_file_loads_with_si_values(params):
    assert params.mass == 1.0 and params.screw_lead == 0.004 and params.inductance == 2e-4
    assert params.spring_c3 == pytest.approx(-0.86e9)  # -0.86 N/mm^3 converted to SI
    assert len(params.voltage_map.current) > 10


@pytest.fixture
def model_copy(tmp_path):
    for name in ("actuator.toml", "va_map.csv"):
        shutil.copy(ROOT / "models" / name, tmp_path / name)
    return tmp_path / "actuator.toml"


def _edit(path, old, new):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("old,new,message", [
    ("[mass]\nvalue = 1.0", "[mass]\nvalue = -1.0", r"\[mass\] must be > 0 kg, got -1.0"),
    ("[inductance]\nvalue = 2.0e-4", "[inductance]\nvalue = nan", r"\[inductance\] value must be finite"),
    ('[mass]\nvalue = 1.0\nunit = "kg"', '[mass]\nvalue = 1.0\nunit = "g"',
     r"\[mass\] unit must be 'kg', got 'g'"),
    ("[screw_lead]", "[screw_leed]", r"missing key \[screw_lead\]"),
    ('[mass]\nvalue = 1.0', '[mass]\nvalue = "heavy"', r"\[mass\] value must be a number"),
    ("[spring_c0]\nvalue = 2.38", "[spring_c0]\nvalue = 2000.0", r"spring_c0..spring_c3.*no contact point"),
    # end stops (issue 19 item 1): the spring map checked over the whole stroke, the stops' data
    ("[stop_upper_position]\nvalue = 17.0e-3", "[stop_upper_position]\nvalue = 19.5e-3",
     r"\[spring_c0..spring_c3\] spring load Fs turns negative within the stroke \(-186.4 N at 19.5 mm"),
    ("[stop_lower_position]\nvalue = -2.0e-3", "[stop_lower_position]\nvalue = 17.0e-3",
     r"\[stop_lower_position\] must be below \[stop_upper_position\]"),
    ("[stop_restitution]\nvalue = 0.0", "[stop_restitution]\nvalue = 1.2",
     r"\[stop_restitution\] must be <= 1"),
    ("[stop_restitution]\nvalue = 0.0", "[stop_restitution]\nvalue = -0.1",
     r"\[stop_restitution\] must be >= 0"),
    ('[stop_restitution]\nvalue = 0.0\nunit = "1"', '[stop_restitution]\nvalue = 0.0\nunit = "%"',
     r"\[stop_restitution\] unit must be '1'"),
    ("[stop_rest_speed]", "[stop_rest_sped]", r"missing key \[stop_rest_speed\]"),
])
def test_bad_parameter_file_names_file_and_key(model_copy, old, new, message):
    _edit(model_copy, old, new)
    with pytest.raises(ParameterError, match=message) as info:
        load_actuator(model_copy)
    assert str(model_copy) in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_file_and_bad_voltage_map(model_copy, tmp_path):
    with pytest.raises(ParameterError, match="parameter file not found"):
        load_actuator(tmp_path / "nowhere.toml")
    _edit(tmp_path / "va_map.csv", "-80,", "-150,")  # breaks the increasing order
    with pytest.raises(ParameterError, match=r"va_map.csv: current must be strictly increasing"):
        load_actuator(model_copy)


def test_replace_validates(params):
    assert params.replace(mass=1.2).mass == 1.2
    with pytest.raises(ParameterError, match=r"\[viscous_friction\] must be >= 0"):
        params.replace(viscous_friction=-5.0)
    with pytest.raises(ParameterError, match="unknown parameter"):
        params.replace(colour=1.0)
    assert math.isfinite(params.replace(coulomb_friction=0.0).coulomb_friction)


@pytest.mark.parametrize("load,kind,folder", [
    ("clutch_fmu.studies.scenarios:load_scenario", "scenario", "scenarios"),
    ("clutch_fmu.studies.launch:load_launch", "launch", "launches"),
    ("clutch_fmu.studies.sweep_spec:load_spec", "sweep", "sweeps"),
    ("clutch_fmu.studies.verify:load_requirements", "requirements file", "requirements"),
])
def test_data_files_by_name_or_path(load, kind, folder, tmp_path):
    """Every loader of a models/ subfolder takes a bare name or a path: an unknown name lists the
    valid ones, a missing path is named as not found."""
    import importlib

    module, function = load.split(":")
    loader = getattr(importlib.import_module(module), function)
    shipped = sorted(p.stem for p in (ROOT / "models" / folder).glob("*.toml"))
    with pytest.raises(ParameterError, match=f"unknown {kind} 'no-such'; valid names: {', '.join(shipped)}$"):
        loader("no-such")
    missing = tmp_path / "missing.toml"
    with pytest.raises(ParameterError, match=f"{missing}: .*file not found"):
        loader(str(missing))
    loader(shipped[0])  # a shipped name loads


def test_a_spring_that_pulls_inside_the_stroke_is_refused(model_copy):
    """Fs = 1e10 (x - 2 mm)(x - 5 mm)(x - 8 mm) N: rising through zero at x0 = 2 mm and positive at the
    upper stop, but negative between 5 and 8 mm (its minimum, -103.9 N at 6.732 mm): refused."""
    coefficients = {"spring_c0": -800.0, "spring_c1": 6.6e5, "spring_c2": -1.5e8, "spring_c3": 1e10}
    for key, value in coefficients.items():
        text = model_copy.read_text()
        start = text.index(f"[{key}]\nvalue = ")
        end = text.index("\n", start + len(key) + 3 + 8)
        model_copy.write_text(text[:start] + f"[{key}]\nvalue = {value!r}" + text[end:])
    message = r"\[spring_c0..spring_c3\] spring load Fs turns negative within the stroke \(-103.9 N at 6.73"
    with pytest.raises(ParameterError, match=message) as info:
        load_actuator(model_copy)
    assert str(model_copy) in str(info.value) and "\n" not in str(info.value)


def test_the_same_file_loads_once_and_an_edit_of_either_file_is_seen(model_copy):
    """A sweep loads actuator.toml for every run: the same bytes give the same (frozen) object, an edit
    of the same size at once (no mtime to tell) or of the voltage map gives the new values."""
    first = load_actuator(model_copy)
    assert load_actuator(model_copy) is first
    text = model_copy.read_text()
    mass = f"value = {first.mass!r}"
    assert mass in text and len(repr(first.mass)) == 3  # "1.0": the edit below keeps the size
    _edit(model_copy, mass, "value = 2.0")
    edited = load_actuator(model_copy)
    assert (edited.mass, first.mass) == (2.0, 1.0)
    table = model_copy.parent / "va_map.csv"
    rows = table.read_text().splitlines()
    rows[-1] = ",".join(rows[-1].split(",")[:1] + [str(float(rows[-1].split(",")[1]) + 1.0)])
    table.write_text("\n".join(rows) + "\n")
    with pytest.warns(UserWarning, match="differs from the resistance of va_map.csv"):  # its end slope moved
        remapped = load_actuator(model_copy)
    assert remapped.voltage_map != edited.voltage_map and remapped.mass == 2.0
