"""The static rules on small hand-written modelDescriptions: FMI 2.0 2.2.7's alias restrictions, 2.2.8's
dependencies (a parameter named there: a warning) and InitialUnknowns (an extra entry: a warning, a
missing one: an error)."""

from __future__ import annotations

import pytest
from lxml import etree

from cosim.conformance.rules import WARNING
from cosim.conformance.static import (
    dependency_problems,
    initial_unknowns_problems,
    read_description,
    value_reference_problems,
)

UNITS = '<UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit><Unit name="s"><BaseUnit s="1"/></Unit>' \
        "</UnitDefinitions>"


def description(variables: str, structure: str = "") -> etree._Element:
    return etree.fromstring(
        '<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{g}">'
        '<CoSimulation modelIdentifier="m"/>' + UNITS +
        f"<ModelVariables>{variables}</ModelVariables><ModelStructure>{structure}</ModelStructure>"
        "</fmiModelDescription>")


def sv(name: str, vr: int, causality: str = "local", variability: str = "continuous", body: str = "<Real/>",
       initial: str = "") -> str:
    initial = f' initial="{initial}"' if initial else ""
    return (f'<ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}" '
            f'variability="{variability}"{initial}>{body}</ScalarVariable>')


TUNABLE = sv("p", 1, "parameter", "tunable", '<Real start="2" unit="m"/>')
ALIASES = {  # case: (variables, the reason of the problem; "" = a valid alias set)
    "a tunable parameter and a continuous alias": (
        TUNABLE + sv("y", 1, body='<Real unit="m"/>'),
        ""),
    "an output and a local, neither with a start": (
        sv("y", 1, "output", body="<Real/>") + sv("z", 1, body="<Real/>"), ""),
    "a Real and an Integer share a number": (
        sv("x", 1, "parameter", "fixed", '<Real start="1"/>') + sv("n", 1, "parameter", "fixed",
                                                                   '<Integer start="1"/>'), ""),
    "constants of one start": (
        sv("c", 1, "local", "constant", '<Real start="3"/>') + sv("d", 1, "output", "constant",
                                                                  '<Real start="3"/>'), ""),
    "two parameters": (
        sv("a", 1, "parameter", "fixed", '<Real start="1"/>') + sv("b", 1, "parameter", "fixed",
                                                                   '<Real start="1"/>'),
        "at most one may be"),
    "an input and a local with a start": (
        sv("u", 1, "input", body='<Real start="0"/>') + sv("x", 1, body='<Real start="0"/>', initial="exact"),
        "at most one may be"),
    "a parameter and the independent variable": (
        sv("time", 0, "independent") + sv("p", 0, "parameter", "fixed", '<Real start="0"/>'),
        "aliased to the independent variable"),
    "a constant and a variable": (
        sv("c", 1, "local", "constant", '<Real start="3"/>') + sv("y", 1, "output"),
        "a constant can only be aliased to constants"),
    "constants of different starts": (
        sv("c", 1, "local", "constant", '<Real start="3"/>') + sv("d", 1, "local", "constant",
                                                                  '<Real start="4"/>'),
        "identical start values"),
    "different units": (
        TUNABLE + sv("y", 1, body='<Real unit="s"/>'),
        "their units differ (m, s)"),
}


@pytest.mark.parametrize("case", ALIASES)
def test_alias_sets_follow_fmi_2_section_2_2_7(case):
    variables, reason = ALIASES[case]
    problems = value_reference_problems(read_description(description(variables)))
    if not reason:
        assert problems == []
    else:
        (problem,) = problems
        assert "not an alias set" in problem[1] and reason in problem[1] and len(problem) == 2  # an error


OUTPUTS = (sv("time", 0, "independent") + sv("u", 1, "input", body='<Real start="0"/>')
           + sv("k", 2, "parameter", "fixed", '<Real start="1"/>') + sv("w", 3, "local")
           + sv("y", 4, "output"))


@pytest.mark.parametrize(("dependencies", "levels"), [
    ("1 2", []),  # the independent variable and an input: knowns
    ("2 3", [WARNING]),  # and a fixed parameter: outside the knowns, harmless
    ("4", ["error"]),  # a local that is no state
    ("9", ["error"]),  # no such variable
    ("3 2", ["error", WARNING]),  # not increasing (and the parameter)
])
def test_an_output_may_name_a_parameter_in_its_dependencies_as_a_warning(dependencies, levels):
    structure = (f'<Outputs><Unknown index="5" dependencies="{dependencies}"/></Outputs>'
                 '<InitialUnknowns><Unknown index="5"/></InitialUnknowns>')
    problems = dependency_problems(read_description(description(OUTPUTS, structure)))
    assert [p[2] if len(p) > 2 else "error" for p in problems] == levels, problems
    if WARNING in levels:
        assert any('dependency 3 ("k", causality parameter, variability fixed' in p[1] and "harmless" in p[1]
                   for p in problems)


def test_initial_unknowns_in_excess_warn_and_missing_ones_fail():
    variables = sv("y", 1, "output") + sv("z", 2, "output", body='<Real start="1"/>', initial="exact")
    extra = '<InitialUnknowns><Unknown index="1"/><Unknown index="2"/></InitialUnknowns>'
    ((element, message, level),) = initial_unknowns_problems(read_description(description(variables, extra)))
    assert level == WARNING and element.endswith("[index=2]") and "in excess" in message
    missing = '<InitialUnknowns><Unknown index="2"/></InitialUnknowns>'
    problems = initial_unknowns_problems(read_description(description(variables, missing)))
    assert [(p[0], len(p)) for p in problems] == [('ModelStructure/InitialUnknowns/Unknown[index=2]', 3),
                                                 ('ScalarVariable "y"', 2)]  # the extra: a warning


def test_a_display_unit_its_unit_lacks_is_ignored_a_warning_and_one_without_unit_an_error():
    from cosim.conformance.static import unit_definition_problems

    ignored = sv("x", 1, "output", body='<Real unit="m" displayUnit="mm"/>')
    ((_, message, level),) = unit_definition_problems(read_description(description(ignored)))
    assert level == WARNING and 'displayUnit "mm" is not a DisplayUnit of unit "m": ignored' in message
    orphan = sv("x", 1, "output", body='<Real displayUnit="mm"/>')
    (problem,) = unit_definition_problems(read_description(description(orphan)))
    assert len(problem) == 2 and 'displayUnit "mm" without a unit' in problem[1]


def test_names_are_unique_and_the_independent_variable_is_one_real():
    from cosim.conformance.static import independent_problems, name_problems

    twice = sv("x", 1, "output") + sv("y", 2) + sv("x", 3)
    ((element, message),) = name_problems(read_description(description(twice)))
    assert element == 'ScalarVariable "x"' and "also that of ScalarVariable 1" in message
    assert name_problems(read_description(description(OUTPUTS))) == []
    two_clocks = sv("time", 0, "independent") + sv("t2", 1, "independent", body="<Integer/>")
    problems = independent_problems(read_description(description(two_clocks)))
    assert [p[0] for p in problems] == ['ScalarVariable "t2"'] * 2
    assert "a second independent variable" in problems[0][1] and "is a Integer, not a Real" in problems[1][1]
    assert independent_problems(read_description(description(OUTPUTS))) == []


def test_a_truncated_or_foreign_win64_binary_is_named_not_a_crash():
    """read_pe (the win64-binary rule's reader) says what is wrong with bytes that are no PE image."""
    from cosim.conformance.exports import read_pe

    with pytest.raises(ValueError, match="no MZ header"):
        read_pe(b"\x7fELF\x02\x01\x01" + bytes(64))
    with pytest.raises(ValueError, match="truncated or corrupt PE image"):
        read_pe(b"MZ" + bytes(10))
    with pytest.raises(ValueError, match="no PE signature"):
        read_pe(b"MZ" + bytes(0x3A) + (0x40).to_bytes(4, "little") + b"XX\0\0" + bytes(64))
