"""The corpus builder: model_variables.h from a hand-written description, and its refusals."""

from __future__ import annotations

import pytest
from conformance_corpus.builder import Case, Replace, build_case, c_name, variables_header

from clutch_fmu.errors import BuildError

XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="M" guid="{g}">
  <CoSimulation modelIdentifier="M"/>
  <TypeDefinitions>
    <SimpleType name="E">
      <Enumeration><Item name="a" value="3"/><Item name="b" value="5"/></Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="k" valueReference="0" causality="parameter" variability="tunable">
      <Real start="2" min="0" max="9"/></ScalarVariable>
    <ScalarVariable name="gain.k" valueReference="0" causality="calculatedParameter" variability="tunable"
      initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="mode" valueReference="1" causality="input" variability="discrete">
      <Enumeration declaredType="E" start="5"/></ScalarVariable>
    <ScalarVariable name="on" valueReference="2" causality="input" variability="discrete">
      <Boolean start="true"/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>
"""


def test_aliases_share_one_entry_and_an_enumeration_is_an_integer():
    header = variables_header(XML.encode(), "M.xml")
    assert "#define CFMU_N_VARIABLES 3" in header and '#define CFMU_GUID "{g}"' in header
    assert "#define VR_k 0" in header and "#define VR_gain_k 0" in header
    assert '{"k", CFMU_REAL, CFMU_PARAMETER, 1, 2.0, 0.0, 9.0, 0},' in header  # the settable one owns it
    assert '{"mode", CFMU_INTEGER, CFMU_INPUT, 0, 5.0, 3.0, 5.0, 0},' in header  # min/max from the items
    assert '{"on", CFMU_BOOLEAN, CFMU_INPUT, 0, 1.0, -HUGE_VAL, HUGE_VAL, 0},' in header


def test_c_names():
    assert [c_name(n) for n in ("der(h)", "lag.y", "a[1].b", "1x")] == ["der_h", "lag_y", "a_1_b", "v_1x"]


@pytest.mark.parametrize("old, new, reason", [
    ('valueReference="2"', 'valueReference="7"', r"value references \[0, 1, 7\] are not 0..2"),
    ('<Boolean start="true"/>', '<String start="x"/>', "on is a String: cfmu has no String variables"),
    ('valueReference="2"', 'valueReference="1"', "value reference 1 has variables of different base types"),
    ('<CoSimulation modelIdentifier="M"/>', "", "no CoSimulation element"),
])
def test_a_description_cfmu_cannot_serve_is_refused_in_one_line(old, new, reason):
    with pytest.raises(BuildError, match=reason) as error:
        variables_header(XML.replace(old, new).encode(), "M.xml")
    assert str(error.value).startswith("M.xml: ") and "\n" not in str(error.value)


def test_a_replacement_must_match_exactly_once(tmp_path):
    case = Case("Broken", "reference_dahlquist", "", "", "", {}, (Replace("cfmu.c", "no such text", ""),))
    with pytest.raises(BuildError, match="Broken: cfmu.c: 'no such text' occurs 0 times, not once"):
        build_case(case, tmp_path)
    twice = Case("Twice", "reference_dahlquist", "", "", "", {}, (Replace("model.c", "c->v[VR_der_x]", ""),))
    with pytest.raises(BuildError, match="occurs 2 times"):
        build_case(twice, tmp_path)
