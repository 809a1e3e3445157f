"""SSP 2.0 features the master does not run are refused with one line naming the feature, the file, the
line and the element."""

from __future__ import annotations

import pytest
from ssp_files import elements, ssd, write

from cosim.errors import SystemFileError
from cosim.ssp.ssd import read_ssd


def refusal(path) -> str:
    """The one line read_ssd refuses the file with."""
    with pytest.raises(SystemFileError) as exc:
        read_ssd(path)
    return str(exc.value)


def _component(pid_c_fmu, connectors: str) -> str:
    return elements(f'<ssd:Component name="PID" source="{pid_c_fmu}"><ssd:Connectors>{connectors}'
                    "</ssd:Connectors></ssd:Component>")


CASES = {
    "float64": (
        '<ssd:Connector name="kp" kind="parameter"><ssc:Float64/></ssd:Connector>',
        "<Float64>: connector 'kp': the FMI 3.0 type Float64 is not supported by the master",
    ),
    "int32": (
        '<ssd:Connector name="adc_bits" kind="parameter"><ssc:Int32/></ssd:Connector>',
        "<Int32>: connector 'adc_bits': the FMI 3.0 type Int32 is not supported by the master",
    ),
    "binary": (
        '<ssd:Connector name="blob" kind="input"><ssc:Binary/></ssd:Connector>',
        "<Binary>: connector 'blob': the FMI 3.0 type Binary is not supported by the master",
    ),
    "array": (
        '<ssd:Connector name="kp" kind="parameter"><ssc:Real/><ssc:Dimension size="3"/></ssd:Connector>',
        "<Dimension>: connector 'kp': arrays (dimensions) are not supported by the master",
    ),
    "clock type": (
        '<ssd:Connector name="tick" kind="input"><ssc:Clock intervalVariability="constant"/></ssd:Connector>',
        "<Clock>: connector 'tick': clocks are not supported by the master",
    ),
    "structural parameter": (
        '<ssd:Connector name="n" kind="structuralParameter"><ssc:Integer/></ssd:Connector>',
        "<Connector>: connector 'n': structural parameters (kind 'structuralParameter') are not supported "
        "by the master",
    ),
}


@pytest.mark.parametrize("case", CASES)
def test_connector_features_refused(tmp_path, pid_c_fmu, case):
    connector, reason = CASES[case]
    path = write(tmp_path, "s.ssd", ssd(_component(pid_c_fmu, connector), "2.0"))
    assert refusal(path) == f"{path}:4: {reason}"


def test_array_connection_refused(tmp_path, pid_c_fmu):
    body = (_component(pid_c_fmu, '<ssd:Connector name="ref_mm" kind="input"><ssc:Real/></ssd:Connector>')
            + '\n<ssd:Connections><ssd:Connection startElement="PID" startConnector="ref_mm" '
            'endElement="PID" endConnector="ref_mm" startIndices="1" endIndices="1"/></ssd:Connections>')
    path = write(tmp_path, "s.ssd", ssd(body, "2.0"))
    assert refusal(path) == (f"{path}:5: <Connection>: connection PID.ref_mm: arrays "
                              "(startIndices/endIndices) are not supported by the master")


def test_mapping_transformation_on_a_connection_refused(tmp_path, pid_c_fmu):
    body = (_component(pid_c_fmu, '<ssd:Connector name="adc_enabled" kind="parameter"><ssc:Boolean/>'
                       "</ssd:Connector>")
            + '\n<ssd:Connections><ssd:Connection startElement="PID" startConnector="adc_enabled" '
            'endElement="PID" endConnector="adc_enabled">\n<ssc:BooleanMappingTransformation>'
            '<ssc:MapEntry source="true" target="false"/></ssc:BooleanMappingTransformation>'
            "</ssd:Connection></ssd:Connections>")
    path = write(tmp_path, "s.ssd", ssd(body, "1.0"))
    assert refusal(path) == (f"{path}:6: <BooleanMappingTransformation>: connection PID.adc_enabled: "
                              "BooleanMappingTransformation on a connection is not supported by the master")


@pytest.mark.parametrize(("typed", "reason"), [
    ('<ssv:Real value="1 2 3"/>', "<Real>: parameter 'kp': array values are not supported by the master"),
    ('<ssv:Float64 value="1.5"/>', "<Float64>: parameter 'kp': the FMI 3.0 type Float64 is not supported "
                                   "by the master"),
])
def test_parameter_features_refused(tmp_path, pid_c_fmu, typed, reason):
    values = (f'<ssv:ParameterSet version="2.0" name="v"><ssv:Parameters>\n<ssv:Parameter name="kp">{typed}'
              "</ssv:Parameter></ssv:Parameters></ssv:ParameterSet>")
    body = elements(f'<ssd:Component name="PID" source="{pid_c_fmu}"><ssd:ParameterBindings>'
                    "<ssd:ParameterBinding>"
                    f"<ssd:ParameterValues>{values}</ssd:ParameterValues></ssd:ParameterBinding>"
                    "</ssd:ParameterBindings></ssd:Component>")
    path = write(tmp_path, "s.ssd", ssd(body, "2.0"))
    assert refusal(path) == f"{path}:5: {reason}"


def test_parameter_file_inside_the_fmu_refused(tmp_path, pid_c_fmu):
    body = elements(f'<ssd:Component name="PID" source="{pid_c_fmu}"><ssd:ParameterBindings>\n'
                    '<ssd:ParameterBinding source="resources/p.ssv" sourceBase="component"/>'
                    "</ssd:ParameterBindings></ssd:Component>")
    path = write(tmp_path, "s.ssd", ssd(body, "2.0"))
    assert refusal(path) == (f"{path}:5: <ParameterBinding>: parameter binding: sourceBase='component' "
                              "(a parameter file inside the FMU) is not supported by the master")
