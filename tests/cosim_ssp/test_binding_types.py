"""Bindings converted strictly to the variable's type; unit conversion for Real only; SSP's precedence of
binding levels; a system binding that names nothing is an error."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from ssp_files import (
    binding,
    elements,
    initialized_values,
    parameters,
    pid_component,
    ssd,
    write,
)

from cosim.errors import InterfaceError, SystemFileError
from cosim.master.fmu import VariableInfo
from cosim.master.plan import _binding_value
from cosim.master.system import System
from cosim.ssp.ssd import ParameterValue, read_ssd


def _pid(tmp_path, pid_c_fmu, values, version: str = "1.0", after: str = ""):
    text = ssd(elements(pid_component(pid_c_fmu, binding(parameters(values, version)))), version, after=after)
    return write(tmp_path, "s.ssd", text)


def _problems(path) -> list[str]:
    with pytest.raises(InterfaceError) as exc:
        System.load(path).close()
    return exc.value.problems


@pytest.mark.parametrize(("text", "expected"), [("1", True), ("true", True), ("0", False), ("false", False)])
def test_xs_boolean(tmp_path, pid_c_fmu, text, expected):
    path = _pid(tmp_path, pid_c_fmu, {"adc_enabled": ("Boolean", text), "literal_gains": ("Boolean", text)})
    assert initialized_values(path, {"PID": ["adc_enabled", "literal_gains"]}) == {
        "PID.adc_enabled": expected, "PID.literal_gains": expected}


def test_real_into_integer(tmp_path, pid_c_fmu):
    """1.5 into an Integer is an error (it was truncated to 1); 10.0 is the Integer 10."""
    path = _pid(tmp_path, pid_c_fmu, {"adc_bits": ("Real", "1.5")})
    assert _problems(path) == [f"{path}:4: parameter 'adc_bits': the Real value 1.5 is not an Integer "
                               "(variable 'adc_bits')"]
    path = _pid(tmp_path, pid_c_fmu, {"adc_bits": ("Real", "10.0")})
    assert initialized_values(path, {"PID": ["adc_bits"]}) == {"PID.adc_bits": 10}


def test_wrong_types(tmp_path, pid_c_fmu):
    path = _pid(tmp_path, pid_c_fmu, {"adc_enabled": ("Integer", "1"), "kp": ("Boolean", "true"),
                                    "adc_bits": ("String", "12"), "ki": ("String", "0.5")})
    assert _problems(path) == [
        f"{path}:4: parameter 'adc_enabled': the Integer value 1 is not a Boolean (variable 'adc_enabled')",
        f"{path}:4: parameter 'kp': a Boolean value 'True' cannot set the Real 'kp'",
        f"{path}:4: parameter 'adc_bits': the String value '12' is not an Integer (variable 'adc_bits')",
        f"{path}:4: parameter 'ki': a String value '0.5' cannot set the Real 'ki'",
    ]


def test_units_for_real_only(tmp_path, pid_c_fmu):
    """adc_max_mm is in mm: a value in m is converted, one in s is an error (the schema allows units on
    Real values only)."""
    path = _pid(tmp_path, pid_c_fmu, {"adc_max_mm": ("Real", "0.0125", "m"), "t_sample": ("Real", "2", "ms")},
                version="2.0", after='<ssd:Units><ssc:Unit name="ms"><ssc:BaseUnit s="1" factor="0.001"/>'
                '</ssc:Unit></ssd:Units>')
    values = initialized_values(path, {"PID": ["adc_max_mm", "t_sample"]})
    assert values["PID.adc_max_mm"] == pytest.approx(12.5, rel=1e-12)
    assert values["PID.t_sample"] == pytest.approx(0.002, rel=1e-12)
    path = _pid(tmp_path, pid_c_fmu, {"adc_max_mm": ("Real", "1", "s")})
    assert _problems(path) == [f"{path}:4: parameter 'adc_max_mm': unit s [s] cannot be converted to "
                               "mm [m x0.001]"]


def test_not_a_boolean_refused_by_the_reader(tmp_path, pid_c_fmu):
    path = _pid(tmp_path, pid_c_fmu, {"adc_enabled": ("Boolean", "yes")})
    with pytest.raises(SystemFileError, match=r"s.ssd:\d+: does not conform to the SSP 1.0 schema: .*yes"):
        read_ssd(path)


def test_higher_level_wins(tmp_path, pid_c_fmu):
    """SSP: a system's binding takes precedence over the component's own, the outer system over an inner."""
    component = pid_component(pid_c_fmu, binding(parameters({"kp": ("Real", "1"), "ki": ("Real", "1"),
                                                           "kd": ("Real", "1")})))
    sub = binding(parameters({"PID.ki": ("Real", "2"), "PID.kd": ("Real", "2")}))
    inner = f'<ssd:System name="Sub">{sub}{elements(component)}</ssd:System>'
    body = binding(parameters({"Sub.PID.kd": ("Real", "3")})) + elements(inner)
    path = write(tmp_path, "s.ssd", ssd(body))
    assert initialized_values(path, {"Sub.PID": ["kp", "ki", "kd"]}) == {
        "Sub.PID.kp": 1.0, "Sub.PID.ki": 2.0, "Sub.PID.kd": 3.0}


def test_system_binding_naming_nothing(tmp_path, pid_c_fmu):
    body = binding(parameters({"Pid.kp": ("Real", "3")})) + elements(pid_component(pid_c_fmu))
    path = write(tmp_path, "s.ssd", ssd(body))
    assert _problems(path) == [f"{path}:4: parameter 'Pid.kp': system 'sys' has no such connector, and no "
                               "component below it of that name"]


def test_prefix_is_prepended(tmp_path, pid_c_fmu):
    """SSP: a binding's prefix is prepended to the names of its source (a component's set at system level)."""
    body = binding(parameters({"kp": ("Real", "4.5")}), prefix="PID.") + elements(pid_component(pid_c_fmu))
    path = write(tmp_path, "s.ssd", ssd(body))
    assert initialized_values(path, {"PID": ["kp"]}) == {"PID.kp": 4.5}


def _enum_component(items):
    """A component whose FMU declares an Enumeration variable 'mode' with `items` (no project FMU has one)."""
    declared = SimpleNamespace(items=[SimpleNamespace(name=k, value=str(v)) for k, v in items.items()])
    description = SimpleNamespace(modelVariables=[SimpleNamespace(name="mode", declaredType=declared)])
    return SimpleNamespace(model=SimpleNamespace(description=description))


@pytest.mark.parametrize(("p_type", "value", "expected"), [
    ("Enumeration", "2", 2), ("Enumeration", "sport", 3), ("Integer", 1, 1),
])
def test_enumeration_by_number_or_item_name(p_type, value, expected):
    var = VariableInfo("mode", 7, "Enumeration", "parameter", "fixed", None, None, "1")
    p = ParameterValue("mode", p_type, value, None, "v.ssv:3")
    assert _binding_value(p, var, _enum_component({"eco": 1, "normal": 2, "sport": 3}), None) == expected


def test_enumeration_item_that_does_not_exist():
    var = VariableInfo("mode", 7, "Enumeration", "parameter", "fixed", None, None, "1")
    with pytest.raises(ValueError, match=r"'race' is no item of the Enumeration 'mode' \(items: eco=1, "
                                         r"sport=3\)"):
        _binding_value(ParameterValue("mode", "Enumeration", "race", None, "v.ssv:3"), var,
                       _enum_component({"eco": 1, "sport": 3}), None)
    with pytest.raises(ValueError, match=r"5 is no item"):
        _binding_value(ParameterValue("mode", "Enumeration", "5", None, "v.ssv:3"), var,
                       _enum_component({"eco": 1, "sport": 3}), None)


def test_string_binding():
    var = VariableInfo("label", 9, "String", "parameter", "fixed", None, None, "")
    text = ParameterValue("label", "String", " a b ", None, "v.ssv:3")
    assert _binding_value(text, var, None, None) == " a b "
    with pytest.raises(ValueError, match="the Real value 1.0 is not a String"):
        _binding_value(ParameterValue("label", "Real", 1.0, None, "v.ssv:3"), var, None, None)


def test_units_of_a_parameter_file(tmp_path, pid_c_fmu):
    """An .ssv's own ssv:Units define the units of its values."""
    write(tmp_path, "v.ssv", parameters({"t_sample": ("Real", "5", "ms")}, "2.0", inline=False).replace(
        "</ssv:Parameters>", '</ssv:Parameters><ssv:Units><ssc:Unit name="ms"><ssc:BaseUnit s="1" '
        'factor="0.001"/></ssc:Unit></ssv:Units>'))
    path = write(tmp_path, "s.ssd", ssd(elements(pid_component(pid_c_fmu, binding(source="v.ssv")))))
    assert initialized_values(path, {"PID": ["t_sample"]})["PID.t_sample"] == pytest.approx(0.005, rel=1e-12)
