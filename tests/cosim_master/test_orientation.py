"""Connections in either orientation: the connectors' kinds decide which end gives the value, not which
end is called start. Output -> input, system input -> component input, component output -> system
output, and parameter -> parameter (a system parameter connector's bound value, a calculatedParameter)
propagated during initialization; suppressUnitConversion; two connections into one input refused
naming both; one message per mistake.

FMUs: the clutch loop's (written end-to-start it gives the very same numbers), and the Signals test
model (x_out = gain x_in, gain_x10 = 10 gain, a calculatedParameter) whose answers are closed form.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from cosim_systems import clutch_loop
from typed_systems import SIGNALS, element, link, ssd, typed_connector

from clutch_fmu.c_fmus.build import build_c_fmu
from cosim.errors import InterfaceError
from cosim.master import fmu as master_fmu
from cosim.master.signals import read_csv
from cosim.master.system import System

from conftest import ROOT

REFERENCE_CSV = ROOT / "models" / "systems" / "clutch_reference.csv"


@pytest.fixture(scope="module")
def signals_fmu(tmp_path_factory) -> Path:
    return build_c_fmu(SIGNALS, tmp_path_factory.mktemp("signals"))


def reversed_connections(text: str) -> str:
    """Every connection written end-to-start (start and end attributes swapped)."""

    def swap(match: re.Match) -> str:
        attributes = dict(re.findall(r'(\w+)="([^"]*)"', match.group(1)))
        swapped = {("end" + k[5:] if k.startswith("start") else "start" + k[3:]): v
                   for k, v in attributes.items()}
        order = ("startElement", "startConnector", "endElement", "endConnector")
        return "<ssd:Connection " + " ".join(f'{k}="{swapped[k]}"' for k in order if k in swapped)

    out, count = re.subn(r"<ssd:Connection ((?:\w+=\"[^\"]*\"\s*)+)", swap, text)
    assert count == 5
    return out


def test_clutch_loop_written_end_to_start_runs_the_same(tmp_path, fmu_dir):
    forward = tmp_path / "forward.ssd"
    backward = tmp_path / "backward.ssd"
    forward.write_text(clutch_loop(fmu_dir), encoding="utf-8")
    backward.write_text(reversed_connections(clutch_loop(fmu_dir)), encoding="utf-8")
    assert 'startElement="Controller" startConnector="position_ref"' in backward.read_text(encoding="utf-8")
    inputs = read_csv(REFERENCE_CSV)
    runs = []
    for path in (forward, backward):
        with System.load(path) as system:
            record = ["position", "Controller.u", "Plant.current"]
            runs.append(system.run(0.3, inputs=inputs, record=record).data)
    assert np.ptp(runs[0]["position"]) > 5e-3  # it moved
    for name in ("position", "Controller.u", "Plant.current"):
        assert np.array_equal(runs[0][name], runs[1][name]), name


def gain_chain(fmu: Path, suppress: bool, x_out_unit: str = "mm", x_in_unit: str = "m") -> str:
    """x (m) -> A.x_in; A.x_out (connector in x_out_unit) -> B.x_in (connector in x_in_unit)."""
    return ssd(
        [typed_connector("x", "input", "Real", "m")],
        [element("A", fmu, [typed_connector("x_out", "output", "Real", x_out_unit)]),
         element("B", fmu, [typed_connector("x_in", "input", "Real", x_in_unit)])],
        [link("A.x_in", ".x"), link("B.x_in", "A.x_out", suppress=suppress)],  # both end-to-start
    )


@pytest.mark.parametrize(("suppress", "factor"), [(False, 1.0), (True, 1000.0)])
def test_suppress_unit_conversion(tmp_path, signals_fmu, suppress, factor):
    """A.x_out in m is shown in mm by its connector; into B.x_in's connector in m it is converted back
    (factor 1), unless the connection suppresses the conversion: then the number in mm goes on as m."""
    path = tmp_path / "gain.ssd"
    path.write_text(gain_chain(signals_fmu, suppress), encoding="utf-8")
    with System.load(path) as system:
        data = system.run(0.05, inputs={"x": lambda t: t}, record=["B.x_in", "B.x_out"],
                          start_values={"A": {"gain": 2.0}, "B": {"gain": 3.0}}).data
    t = data["time"]
    assert np.ptp(t) == pytest.approx(0.05)
    assert data["B.x_in"] == pytest.approx(factor * 2.0 * t, rel=1e-12, abs=1e-15)
    assert data["B.x_out"] == pytest.approx(factor * 6.0 * t, rel=1e-12, abs=1e-15)


def test_suppressed_conversion_between_different_quantities_is_no_error(tmp_path, signals_fmu):
    """The system input x declared in A into A.x_in (m): refused, unless the connection suppresses the
    conversion; then the number goes on as it is."""

    def system(suppress: bool) -> str:
        return ssd([typed_connector("x", "input", "Real", "A")], [element("A", signals_fmu, [])],
                   [link(".x", "A.x_in", suppress=suppress)])

    refused = tmp_path / "refused.ssd"
    refused.write_text(system(False), encoding="utf-8")
    with pytest.raises(InterfaceError) as info:
        System.load(refused)
    assert info.value.problems == [
        "x -> A.x_in: unit A [A] cannot be converted to m [m] (connector to variable 'x_in')"]
    allowed = tmp_path / "allowed.ssd"
    allowed.write_text(system(True), encoding="utf-8")
    with System.load(allowed) as system_:
        data = system_.run(0.02, inputs={"x": 0.5}, record=["A.x_in", "A.x_out"],
                           start_values={"A": {"gain": 2.0}}).data
    assert list(data["A.x_in"]) == [0.5, 0.5, 0.5]
    assert list(data["A.x_out"]) == [1.0, 1.0, 1.0]


def parameter_system(fmu: Path, gain: float) -> str:
    """System parameter 'gain' (bound to `gain`) -> A.gain (written end-to-start); A.gain_x10
    (calculatedParameter) -> B.gain; x -> A.x_in, A.x_out -> B.x_in."""
    bindings = (
        '<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" '
        f'name="p"><ssv:Parameters><ssv:Parameter name="gain"><ssv:Real value="{gain!r}"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )
    return ssd(
        [typed_connector("x", "input", "Real", "m"), typed_connector("gain", "parameter", "Real", "1")],
        [element("A", fmu, []), element("B", fmu, [])],
        [link("A.gain", ".gain"), link("A.gain_x10", "B.gain"), link(".x", "A.x_in"),
         link("A.x_out", "B.x_in")],
        bindings=bindings,
    )


def test_parameter_connections_propagate_at_initialization(tmp_path, signals_fmu):
    """gain 4 -> A.gain; A.gain_x10 = 40 -> B.gain: B.x_out = 40 * 4 x."""
    path = tmp_path / "parameters.ssd"
    path.write_text(parameter_system(signals_fmu, 4.0), encoding="utf-8")
    with System.load(path) as system:
        links = [lk for lk in system.plan.links if lk.parameter]
        assert {(lk.source.component, lk.target.component, lk.target.variable) for lk in links} == {
            (None, "A", "gain"), ("A", "B", "gain")}
        data = system.run(0.03, inputs={"x": lambda t: t}, record=["A.x_out", "B.x_out"]).data
    t = data["time"]
    assert data["A.x_out"] == pytest.approx(4.0 * t, rel=1e-12, abs=1e-15)
    assert data["B.x_out"] == pytest.approx(160.0 * t, rel=1e-12, abs=1e-15)


def test_two_connections_into_one_input_name_both(tmp_path, signals_fmu):
    text = ssd(
        [typed_connector("x", "input", "Real", "m")],
        [element("A", signals_fmu, []), element("B", signals_fmu, [])],
        [link(".x", "A.x_in"), link("A.x_out", "B.x_in"), link("B.x_in", ".x")],
    )
    path = tmp_path / "twice.ssd"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InterfaceError) as info:
        System.load(path)
    assert not master_fmu.LIVE_INSTANCES
    lines = text.splitlines()
    first = next(i for i, s in enumerate(lines, 1) if 'startConnector="x_out"' in s)
    second = next(i for i, s in enumerate(lines, 1) if 'startElement="B"' in s)
    assert info.value.problems == [
        f"'B.x_in' is fed by 2 connections ({path}:{first}: connection A.x_out -> B.x_in; "
        f"{path}:{second}: connection B.x_in -> (system).x): an input takes its value from one"
    ]


@pytest.mark.parametrize(
    ("start", "end", "reason"),
    [
        ("A.x_out", "B.k_twice", "'A.x_out' is an output and 'B.k_twice' is an output: a connection joins an "
         "end that gives the value (an output or parameter) to one that takes it (an input or parameter)"),
        ("A.x_out", "B.gain", "'A.x_out' is an output and 'B.gain' is a parameter: a parameter takes its "
         "value from a parameter or calculatedParameter (once, at initialization)"),
        ("A.gain", ".x", "system input 'x' is an input and 'A.gain' is a parameter: a parameter takes its "
         "value from a parameter or calculatedParameter (once, at initialization)"),
    ],
    ids=["output-output", "output-parameter", "parameter-system-input"],
)
def test_a_connection_without_a_direction_is_one_message(tmp_path, signals_fmu, start, end, reason):
    text = ssd([typed_connector("x", "input", "Real", "m")],
               [element("A", signals_fmu, []), element("B", signals_fmu, [])], [link(start, end)])
    path = tmp_path / "wrong.ssd"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InterfaceError) as info:
        System.load(path)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "<ssd:Connection " in s)
    shown = lambda e: e if not e.startswith(".") else "(system)" + e  # noqa: E731
    assert info.value.problems == [f"{path}:{line}: connection {shown(start)} -> {shown(end)}: {reason}"]


def test_nested_system_connections_in_either_orientation(tmp_path, signals_fmu):
    """Root parameter 'gain' (bound 5) -> Sub.gain -> Sub.C.gain; root input x -> Sub.x -> Sub.C.x_in;
    Sub.C.x_out -> Sub.y -> root output y; every connection written end-to-start."""
    bindings = (
        '<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" '
        'name="p"><ssv:Parameters><ssv:Parameter name="gain"><ssv:Real value="5.0"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )
    sub = (
        '<ssd:System name="Sub"><ssd:Connectors>'
        + typed_connector("x", "input", "Real", "mm") + typed_connector("gain", "parameter", "Real", "1")
        + typed_connector("y", "output", "Real", "m")
        + "</ssd:Connectors><ssd:Elements>" + element("C", signals_fmu, []) + "</ssd:Elements>\n"
        + "<ssd:Connections>\n"
        + "\n".join([link("C.gain", ".gain"), link("C.x_in", ".x"), link(".y", "C.x_out")])
        + "\n</ssd:Connections></ssd:System>"
    )
    text = ssd(
        [typed_connector("x", "input", "Real", "m"), typed_connector("gain", "parameter", "Real", "1"),
         typed_connector("y", "output", "Real", "m")],
        [sub],
        [link("Sub.gain", ".gain"), link("Sub.x", ".x"), link(".y", "Sub.y")],
        bindings=bindings,
    )
    path = tmp_path / "nested.ssd"
    path.write_text(text, encoding="utf-8")
    with System.load(path) as system:
        assert list(system.plan.components) == ["Sub.C"]
        record = ["y", "Sub.C.x_in", "Sub.C.gain"]
        data = system.run(0.02, inputs={"x": lambda t: 1.0 + t}, record=record).data
    assert list(data["Sub.C.gain"]) == [5.0, 5.0, 5.0]
    assert data["Sub.C.x_in"] == pytest.approx([1.0, 1.01, 1.02], rel=1e-12)  # m -> mm -> m: identity
    assert data["y"] == pytest.approx([5.0, 5.05, 5.1], rel=1e-12)


def test_a_start_value_for_a_system_parameter_connector_feeds_its_parameters(tmp_path, signals_fmu):
    path = tmp_path / "parameters.ssd"
    path.write_text(parameter_system(signals_fmu, 4.0), encoding="utf-8")
    with System.load(path) as system:
        values = system.start_values({"gain": "6"})
        assert values == {"A": {"gain": 6.0}}
        data = system.run(0.02, inputs={"x": lambda t: t}, record=["A.gain", "B.gain", "B.x_out"],
                          start_values=values).data
    assert list(data["A.gain"]) == [6.0] * 3 and list(data["B.gain"]) == [60.0] * 3  # 10 * 6
    assert data["B.x_out"] == pytest.approx(360.0 * data["time"], rel=1e-12, abs=1e-15)
