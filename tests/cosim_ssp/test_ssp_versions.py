"""SSP 1.0 and 2.0 system, parameter and mapping files, each validated against its own version's schema;
nested system files of the other version; a version neither 1.0 nor 2.0 refused."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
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

from cosim.errors import SystemFileError
from cosim.ssp.ssd import read_ssd

PID_VALUES = {"PID": ["kp", "adc_bits", "adc_enabled"]}


@pytest.mark.parametrize("version", ["1.0", "2.0"])
def test_either_version_loads_and_its_bindings_land(tmp_path, pid_c_fmu, version):
    values = parameters({"kp": ("Real", "123.5"), "adc_bits": ("Integer", "10"),
                         "adc_enabled": ("Boolean", "false")}, version)
    path = write(tmp_path, "s.ssd", ssd(elements(pid_component(pid_c_fmu, binding(values))), version))
    assert read_ssd(path).version == version
    assert initialized_values(path, PID_VALUES) == {"PID.kp": 123.5, "PID.adc_bits": 10,
                                                    "PID.adc_enabled": False}


@pytest.mark.parametrize(("outer", "inner"), [("1.0", "2.0"), ("2.0", "1.0")])
def test_files_of_the_other_version_load(tmp_path, pid_c_fmu, outer, inner):
    """An .ssv and an .ssm of one version bound in a system file of the other."""
    write(tmp_path, "v.ssv", parameters({"a": ("Real", "7.25"), "b": ("Integer", "9")}, inner, inline=False))
    write(tmp_path, "m.ssm", mapping('<ssm:MappingEntry source="a" target="kp"/>'
                                     '<ssm:MappingEntry source="b" target="adc_bits"/>', inner, inline=False))
    path = write(tmp_path, "s.ssd", ssd(elements(pid_component(
        pid_c_fmu, binding(source="v.ssv", mapping_source="m.ssm"))), outer))
    values = initialized_values(path, {"PID": ["kp", "adc_bits"]})
    assert values == {"PID.kp": 7.25, "PID.adc_bits": 9}


@pytest.mark.parametrize(("outer", "inner"), [("1.0", "2.0"), ("2.0", "1.0")])
def test_nested_system_file_of_the_other_version(tmp_path, pid_c_fmu, outer, inner):
    """A component whose source is another .ssd: its system runs as a subsystem; the component's own
    bindings come after the nested file's (they win)."""
    sub = ssd('<ssd:Connectors><ssd:Connector name="gain" kind="parameter"><ssc:Real/></ssd:Connector>'
              "</ssd:Connectors>"
              + binding(parameters({"PID.kp": ("Real", "2.5"), "PID.adc_bits": ("Integer", "8")}, inner))
              + elements(pid_component(pid_c_fmu)), inner, name="inner")
    write(tmp_path, "sub/inner.ssd", sub)
    top = ssd(elements(
        '<ssd:Component name="Ctrl" source="sub/inner.ssd" type="application/x-ssp-definition">'
        + binding(parameters({"PID.adc_bits": ("Integer", "11")}, outer)) + "</ssd:Component>"), outer)
    path = write(tmp_path, "top.ssd", top)
    structure = read_ssd(path)
    assert structure.root.systems["Ctrl"].version == inner
    assert structure.root.systems["Ctrl"].components["PID"].origin == str(tmp_path / "sub" / "inner.ssd")
    values = initialized_values(path, {"Ctrl.PID": ["kp", "adc_bits"]})
    assert values == {"Ctrl.PID.kp": 2.5, "Ctrl.PID.adc_bits": 11}


def test_ssp_archive_of_version_2(tmp_path, pid_c_fmu):
    text = ssd(elements(pid_component(pid_c_fmu, binding(source="resources/v.ssv"),
                                      source="resources/PID.fmu")), "2.0")
    archive = tmp_path / "s.ssp"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("SystemStructure.ssd", text)
        z.writestr("resources/v.ssv", parameters({"kp": ("Real", "0.5")}, "2.0", inline=False))
        z.write(pid_c_fmu, "resources/PID.fmu")
    assert initialized_values(archive, {"PID": ["kp"]}) == {"PID.kp": 0.5}


def test_other_versions_refused(tmp_path, pid_c_fmu):
    path = write(tmp_path, "s.ssd", ssd(elements(pid_component(pid_c_fmu)), "3.0"))
    with pytest.raises(SystemFileError) as exc:
        read_ssd(path)
    assert str(exc.value) == (f"{path}:2: <SystemStructureDescription>: version='3.0': only SSP 1.0 and "
                              "2.0 files are read")


def test_each_file_against_its_own_schema(tmp_path, pid_c_fmu):
    """A 2.0 element (ssc:Float64) in a 1.0 file fails the 1.0 schema; a 2.0 file the 2.0 schema."""
    body = elements(f'<ssd:Component name="PID" source="{pid_c_fmu}"><ssd:Connectors>'
                    '<ssd:Connector name="kp" kind="parameter"><ssc:Float64/></ssd:Connector>'
                    "</ssd:Connectors></ssd:Component>")
    one = write(tmp_path, "one.ssd", ssd(body, "1.0"))
    with pytest.raises(SystemFileError, match=r"one.ssd:\d+: does not conform to the SSP 1.0 schema: .*Fl"):
        read_ssd(one)
    bad = write(tmp_path, "two.ssd", ssd('<ssd:Bogus/>' + elements(pid_component(pid_c_fmu)), "2.0"))
    with pytest.raises(SystemFileError, match=r"two.ssd:\d+: does not conform to the SSP 2.0 schema: .*Bog"):
        read_ssd(bad)
    ssv = write(tmp_path, "v.ssv", parameters({"kp": ("Real", "1")}, "2.1", inline=False))
    path = write(tmp_path, "s.ssd", ssd(elements(pid_component(pid_c_fmu, binding(source="v.ssv"))), "2.0"))
    with pytest.raises(SystemFileError) as exc:
        read_ssd(path)
    assert str(exc.value).startswith(f"{ssv}:")
    assert "does not conform to the SSP 2.0 schema" in str(exc.value)


def test_nested_archive_with_relative_sources(tmp_path, pid_c_fmu):
    """A component whose source is an .ssp: extracted, its FMU found relative to its own SystemStructure.ssd,
    removed again when the structure is closed."""
    inner = ssd(binding(parameters({"PID.kd": ("Real", "0.125")}, "2.0"))
                + elements(pid_component(pid_c_fmu, source="resources/pid.fmu")), "2.0", name="inner")
    with zipfile.ZipFile(tmp_path / "ctrl.ssp", "w") as z:
        z.writestr("SystemStructure.ssd", inner)
        z.write(pid_c_fmu, "resources/pid.fmu")
    path = write(tmp_path, "top.ssd", ssd(elements('<ssd:Component name="Ctrl" source="ctrl.ssp"/>')))
    structure = read_ssd(path)
    folder = Path(structure.workdir.name)
    assert structure.root.systems["Ctrl"].components["PID"].source.is_relative_to(folder)
    structure.close()
    assert not folder.exists()
    assert initialized_values(path, {"Ctrl.PID": ["kd"]}) == {"Ctrl.PID.kd": 0.125}


def test_nested_file_that_includes_itself(tmp_path, pid_c_fmu):
    path = write(tmp_path, "top.ssd", ssd(elements('<ssd:Component name="Me" source="top.ssd"/>')))
    with pytest.raises(SystemFileError) as exc:
        read_ssd(path)
    assert str(exc.value) == f"{path}:4: <Component>: component 'Me': system file 'top.ssd' includes itself"


def test_a_2_0_file_is_validated_without_importing_pyssp_standard(tmp_path, pid_c_fmu):
    """Only pyssp-standard's schema files are used: importing the package would pull pint and xmlschema
    into every process that reads a system file (measured: 0.4 s and 20 MiB more per bench child)."""
    import subprocess
    import sys

    path = write(tmp_path, "s.ssd", ssd(elements(pid_component(pid_c_fmu)), "2.0"))
    code = ("import sys; from cosim.ssp.ssd import read_ssd; s = read_ssd(sys.argv[1]); s.close(); "
            "print(sorted(m for m in ('pyssp_standard', 'pint', 'xmlschema') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
