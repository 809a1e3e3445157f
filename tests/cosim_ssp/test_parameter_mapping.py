"""ssd:ParameterMapping (inline and .ssm) renames and transforms the bound values before they become start
values; an entry whose source or target does not exist is an error naming it."""

from __future__ import annotations

import pytest
from lxml import etree
from ssp_files import (
    binding,
    elements,
    initialized_values,
    mapping,
    parameters,
    pid_component,
    ssd,
    write,
)

from cosim.errors import InterfaceError, SystemFileError
from cosim.master.system import System
from cosim.ssp.ssd import ParameterValue, _apply_mapping, _mapping_entries, read_ssd

VALUES = {"kp": ("Real", "5"), "ki": ("Real", "0"), "adc_bits": ("Integer", "12"),
          "adc_enabled": ("Boolean", "true")}
READ = {"PID": ["kp", "ki", "adc_bits", "adc_enabled"]}


def _system(tmp_path, pid_c_fmu, entries: str, version: str = "1.0", values=None):
    text = ssd(elements(pid_component(pid_c_fmu, binding(parameters(values or VALUES, version),
                                                       mapping(entries, version)))), version)
    return write(tmp_path, "s.ssd", text)


@pytest.mark.parametrize("version", ["1.0", "2.0"])
def test_inline_mapping_swaps_the_values(tmp_path, pid_c_fmu, version):
    """The issue's case: without the mapping kp = 5, ki = 0; the mapping says the reverse."""
    path = _system(tmp_path, pid_c_fmu, '<ssm:MappingEntry source="kp" target="ki"/>'
                   '<ssm:MappingEntry source="ki" target="kp"/>', version)
    assert initialized_values(path, READ) == {"PID.kp": 0.0, "PID.ki": 5.0, "PID.adc_bits": 12,
                                              "PID.adc_enabled": True}


def test_mapping_from_an_ssm_file_with_transformations(tmp_path, pid_c_fmu):
    write(tmp_path, "m.ssm", mapping(
        '<ssm:MappingEntry source="gain" target="kp"><ssc:LinearTransformation factor="2.5" offset="-1"/>'
        '</ssm:MappingEntry>'
        '<ssm:MappingEntry source="bits" target="adc_bits"><ssc:IntegerMappingTransformation>'
        '<ssc:MapEntry source="1" target="8"/><ssc:MapEntry source="2" target="16"/>'
        '</ssc:IntegerMappingTransformation></ssm:MappingEntry>'
        '<ssm:MappingEntry source="adc" target="adc_enabled"><ssc:BooleanMappingTransformation>'
        '<ssc:MapEntry source="true" target="false"/><ssc:MapEntry source="false" target="true"/>'
        '</ssc:BooleanMappingTransformation></ssm:MappingEntry>', "2.0", inline=False))
    values = parameters({"gain": ("Real", "4"), "bits": ("Integer", "2"), "adc": ("Boolean", "1"),
                         "ki": ("Real", "0.75")})
    component = pid_component(pid_c_fmu, binding(values, mapping_source="m.ssm"))
    path = write(tmp_path, "s.ssd", ssd(elements(component)))
    # kp = 2.5 * 4 - 1; bits 2 -> 16; adc "1" (true) -> false; ki unmapped, by its own name
    assert initialized_values(path, READ) == {"PID.kp": 9.0, "PID.ki": 0.75, "PID.adc_bits": 16,
                                              "PID.adc_enabled": False}


def test_system_level_mapping_to_dotted_names(tmp_path, pid_c_fmu):
    body = (binding(parameters({"gain": ("Real", "3")}), mapping('<ssm:MappingEntry source="gain" '
                                                                  'target="PID.kd"/>'))
            + elements(pid_component(pid_c_fmu)))
    path = write(tmp_path, "s.ssd", ssd(body))
    assert initialized_values(path, {"PID": ["kd"]}) == {"PID.kd": 3.0}


def test_mapping_source_that_does_not_exist(tmp_path, pid_c_fmu):
    path = _system(tmp_path, pid_c_fmu, '<ssm:MappingEntry source="gain" target="kp"/>')
    with pytest.raises(SystemFileError) as exc:
        read_ssd(path)
    assert str(exc.value) == (f"{path}:4: <MappingEntry>: mapping entry source 'gain': the parameter "
                              "source has no such parameter (it has: kp, ki, adc_bits, adc_enabled)")


def test_mapping_target_that_does_not_exist(tmp_path, pid_c_fmu):
    path = _system(tmp_path, pid_c_fmu, '<ssm:MappingEntry source="kp" target="gain"/>')
    with pytest.raises(InterfaceError) as exc:
        System.load(path).close()
    assert exc.value.problems == [f"{path}:4 (mapped from {path}:4): parameter 'gain': unit 'PID' has no "
                                  "such variable"]


def test_mapped_value_without_a_map_entry(tmp_path, pid_c_fmu):
    path = _system(tmp_path, pid_c_fmu, '<ssm:MappingEntry source="adc_bits" target="adc_bits">'
                   '<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="8"/>'
                   '</ssc:IntegerMappingTransformation></ssm:MappingEntry>')
    with pytest.raises(SystemFileError, match=r"s.ssd:4: <MappingEntry>: mapping entry 'adc_bits': "
                       r"IntegerMappingTransformation has no MapEntry for the value '12'"):
        read_ssd(path)


def test_enumeration_mapping_by_item_names():
    """No project FMU has an Enumeration parameter: the mapping itself, on the values read."""
    entries = _mapping_entries(etree.fromstring(
        '<ssm:ParameterMapping xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
        'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0">'
        '<ssm:MappingEntry source="mode" target="gear_mode"><ssc:EnumerationMappingTransformation>'
        '<ssc:MapEntry source="eco" target="economy"/><ssc:MapEntry source="sport" target="dynamic"/>'
        '</ssc:EnumerationMappingTransformation></ssm:MappingEntry></ssm:ParameterMapping>'), "m.ssm")
    mapped = _apply_mapping([ParameterValue("mode", "Enumeration", "sport", None, "v.ssv:3"),
                             ParameterValue("other", "Real", 1.0, None, "v.ssv:4")], entries)
    assert [(p.name, p.value) for p in mapped] == [("other", 1.0), ("gear_mode", "dynamic")]
    assert mapped[1].origin == "m.ssm:1 (mapped from v.ssv:3)"


def test_linear_mapping_of_an_integer_must_stay_integral(tmp_path, pid_c_fmu):
    entry = ('<ssm:MappingEntry source="adc_bits" target="adc_bits"><ssc:LinearTransformation factor="0.5"/>'
             "</ssm:MappingEntry>")
    path = _system(tmp_path, pid_c_fmu, entry, values={"adc_bits": ("Integer", "12")})
    assert initialized_values(path, {"PID": ["adc_bits"]}) == {"PID.adc_bits": 6}
    path = _system(tmp_path, pid_c_fmu, entry, values={"adc_bits": ("Integer", "13")})
    with pytest.raises(SystemFileError) as exc:
        read_ssd(path)
    assert str(exc.value) == (f"{path}:4: <MappingEntry>: mapping entry 'adc_bits': the Integer 13 (from "
                              f"{path}:4) maps to 6.5, not an Integer")


def test_one_source_to_several_targets(tmp_path, pid_c_fmu):
    """OMSimulator's habit: one parameter of the .ssv mapped to several targets at system level; the
    unmapped ones by their own names."""
    write(tmp_path, "resources/p.ssv", parameters({"gains": ("Real", "30"), "PID.kd": ("Real", "0.5")},
                                                  inline=False))
    entries = ('<ssm:MappingEntry source="gains" target="PID.kp"/>'
               '<ssm:MappingEntry source="gains" target="PID.ki"/>')
    write(tmp_path, "resources/p.ssm", mapping(entries, inline=False))
    body = (binding(source="resources/p.ssv", mapping_source="resources/p.ssm")
            + elements(pid_component(pid_c_fmu)))
    path = write(tmp_path, "s.ssd", ssd(body))
    assert initialized_values(path, {"PID": ["kp", "ki", "kd"]}) == {"PID.kp": 30.0, "PID.ki": 30.0,
                                                                     "PID.kd": 0.5}
