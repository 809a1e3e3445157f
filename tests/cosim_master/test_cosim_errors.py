"""Error paths of the cosim master: every refusal or failure is ONE line naming the file or unit, the
element or variable and the reason; the CLI exits 1 with `cosim: <that line>`; a failed run keeps
the rows computed so far on disk; every FMU instance is terminated and freed and no temporary
`cosim_*` folder is left behind.

System files are written into tmp_path from the text of models/systems/clutch_loop.ssd with the
FMU sources pointing at the session's freshly built FMUs (absolute paths). Each test runs with a
private `tempfile.tempdir` so the leak check sees only this test's temporary folders (other test
sessions may run beside it) and an archive member escaping its extraction folder would land in a
place the test can look at.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import re
import tempfile
import time
import zipfile
from pathlib import Path

import pytest

import cosim.ssp.xmlsafe
from cosim import cli
from cosim.errors import CosimError, InterfaceError, SimulationError, SystemFileError
from cosim.master import fmu
from cosim.master.signals import read_csv
from cosim.master.system import System

from conftest import ROOT

LOOP_SSD = ROOT / "models" / "systems" / "clutch_loop.ssd"
REFERENCE_CSV = ROOT / "models" / "systems" / "clutch_reference.csv"
HEADER = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription name="{name}" version="1.0"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
"""


# -- helpers --------------------------------------------------------------------------------------
@pytest.fixture(autouse=True)
def private_tempdir(tmp_path, monkeypatch) -> Path:
    """tempfile's folder for this test: tmp_path/tmp (cosim creates its folders with tempfile)."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def cosim_temp_entries() -> set[str]:
    return {name for name in os.listdir(tempfile.gettempdir()) if name.startswith("cosim_")}


@contextlib.contextmanager
def no_leaks():
    """On leaving (also through an expected exception): no live FMU instance, no new cosim_ folder."""
    assert not fmu.LIVE_INSTANCES, "an earlier test left FMU instances alive"
    before = cosim_temp_entries()
    try:
        yield
    finally:
        assert not fmu.LIVE_INSTANCES, f"instances not freed: {[i.name for i in fmu.LIVE_INSTANCES]}"
        assert cosim_temp_entries() == before, f"temporary folders left: {cosim_temp_entries() - before}"


def one_line(exc: BaseException) -> str:
    message = str(exc)
    assert message and "\n" not in message and "\r" not in message, repr(message)
    return message


def cli_error(capsys, argv: list[str]) -> str:
    """Run the CLI expecting exit status 2 (a refused input); its one stderr line without the
    `cosim: error: ` prefix."""
    capsys.readouterr()
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and captured.err.endswith("\n"), repr(captured.err)
    assert lines[0].startswith("cosim: error: ")
    return lines[0][len("cosim: error: ") :]


def loop_text(fmu_dir: Path) -> str:
    """clutch_loop.ssd with its FMU sources pointing at `fmu_dir` (absolute paths)."""
    text = LOOP_SSD.read_text(encoding="utf-8")
    assert text.count('source="../../fmus/') == 2
    return text.replace('source="../../fmus/', f'source="{fmu_dir.resolve()}/')


def edited(text: str, *edits: tuple[str, str]) -> str:
    for old, new in edits:
        assert text.count(old) == 1, f"expected one {old!r}"
        text = text.replace(old, new)
    return text


def write(folder: Path, text: str, name: str = "system.ssd") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def line_of(text: str, needle: str) -> int:
    """The 1-based line of the only occurrence of `needle`."""
    assert text.count(needle) == 1, f"expected one {needle!r}"
    return text[: text.index(needle)].count("\n") + 1


def load_error(path: Path, error: type[CosimError], **kwargs) -> CosimError:
    with no_leaks(), pytest.raises(error) as info:
        System.load(path, **kwargs)
    one_line(info.value)
    return info.value


@pytest.fixture(scope="module")
def cfmu(actuator_mm_fmu) -> Path:
    """The C FMU ActuatorMM (duty_cycle [percent] -> stroke [mm], motor_current [A], ...)."""
    return actuator_mm_fmu


PLANT_POSITION = (  # the Plant's (the system's own position connector reads the same, without the next line)
    '<ssd:Connector name="position" kind="output"><ssc:Real unit="m"/></ssd:Connector>\n'
    '          <ssd:Connector name="current" kind="output">'
)
PLANT_TO_CONTROLLER_CURRENT = (
    'startElement="Plant" startConnector="current" endElement="Controller" endConnector="current"'
)


# -- 1. the system file itself --------------------------------------------------------------------
def test_malformed_xml_names_file_and_line(tmp_path, fmu_dir):
    # <ssc:Real> left open on this line
    broken = '<ssd:Connector name="current" kind="input"><ssc:Real unit="A"></ssd:Connector>'
    text = edited(
        loop_text(fmu_dir),
        ('<ssd:Connector name="current" kind="input"><ssc:Real unit="A"/></ssd:Connector>', broken),
    )
    path = write(tmp_path, text)
    exc = load_error(path, SystemFileError)
    line = line_of(text, broken)
    assert exc.line == line
    assert str(exc).startswith(f"{path}:{line}: not well-formed XML: ")
    assert "Real" in str(exc)


def test_schema_violation_names_file_line_and_element(tmp_path, fmu_dir):
    text = edited(loop_text(fmu_dir), ("<ssd:Elements>", "<ssd:Elements>\n      <ssd:Bogus/>"))
    path = write(tmp_path, text)
    exc = load_error(path, SystemFileError)
    line = line_of(text, "<ssd:Bogus/>")
    assert exc.line == line
    assert str(exc).startswith(f"{path}:{line}: does not conform to the SSP 1.0 schema: ")
    assert "Bogus" in str(exc) and "not expected" in str(exc)


def test_wrong_root_element(tmp_path):
    path = write(tmp_path, '<?xml version="1.0"?>\n<fmiModelDescription fmiVersion="2.0"/>\n')
    exc = load_error(path, SystemFileError)
    assert str(exc) == (
        f"{path}:2: root element is <fmiModelDescription>, not an SSP 1.0/2.0 "
        "<ssd:SystemStructureDescription>"
    )


# -- 2. components, variables, units, causality ---------------------------------------------------
def test_missing_fmu_file(tmp_path, fmu_dir):
    missing = tmp_path / "NoSuchActuator.fmu"
    text = edited(loop_text(fmu_dir), (str(fmu_dir.resolve() / "ClutchActuator.fmu"), str(missing)))
    system = write(tmp_path, text)
    exc = load_error(system, SystemFileError)
    assert re.fullmatch(rf"{re.escape(str(missing))}: FMU not found \(component 'Plant' at "
                        rf"{re.escape(str(system))}:\d+\)", str(exc)), str(exc)


def test_connection_to_a_variable_the_fmu_lacks(tmp_path, fmu_dir):
    old = 'startElement="Plant" startConnector="position" endElement="Controller"'
    new = 'startElement="Plant" startConnector="positon" endElement="Controller"'
    text = edited(loop_text(fmu_dir), (old, new))
    path = write(tmp_path, text)
    exc = load_error(path, InterfaceError)
    line = line_of(text, new)
    assert exc.problems == [
        f"{path}:{line}: connection Plant.positon -> Controller.position: "
        "unit 'Plant' (ClutchActuator.fmu) has no variable 'positon'"
    ]
    assert str(exc) == f"{path}: the system does not fit together: {exc.problems[0]}"


def test_connector_unit_that_does_not_fit_the_variable(tmp_path, fmu_dir):
    text = edited(loop_text(fmu_dir), (PLANT_POSITION, PLANT_POSITION.replace('unit="m"', 'unit="A"')))
    path = write(tmp_path, text)
    exc = load_error(path, InterfaceError)
    assert str(exc).startswith(f"{path}: the system does not fit together: ")
    assert len(exc.problems) == 1
    assert exc.problems == [
        "Plant.position: unit m [m] cannot be converted to A [A] (variable 'position' to its connector)"
    ]


def test_connection_between_different_quantities(tmp_path, fmu_dir):
    to_position = (
        'startElement="Plant" startConnector="current" endElement="Controller" endConnector="position"'
    )
    text = edited(loop_text(fmu_dir), (PLANT_TO_CONTROLLER_CURRENT, to_position))
    path = write(tmp_path, text)
    exc = load_error(path, InterfaceError)
    # Controller.position now has two connections (from Plant.position too): also refused, naming both
    first = line_of(text, 'startElement="Plant" startConnector="position" endElement="Controller"')
    assert exc.problems == [
        f"'Controller.position' is fed by 2 connections ({path}:{first}: connection Plant.position -> "
        f"Controller.position; {path}:{line_of(text, to_position)}: connection Plant.current -> "
        "Controller.position): an input takes its value from one",
        "Plant.current -> Controller.position: unit A [A] cannot be converted to m [m]",
    ]


def test_connection_from_an_input_to_an_input(tmp_path, fmu_dir):
    new = 'startElement="Controller" startConnector="position" endElement="Plant" endConnector="u"'
    text = edited(loop_text(fmu_dir), (PLANT_TO_CONTROLLER_CURRENT, new))
    path = write(tmp_path, text)
    exc = load_error(path, InterfaceError)
    where = f"{path}:{line_of(text, new)}: connection Controller.position -> Plant.u"
    # one message for the one mistake (it used to come twice: as causality and as connector kind)
    assert exc.problems == [
        f"{where}: 'Controller.position' is an input and 'Plant.u' is an input: a connection joins an end "
        "that gives the value (an output or parameter) to one that takes it (an input or parameter)"
    ]


# -- 3. steps ---------------------------------------------------------------------------------------
def test_step_not_a_multiple_of_the_base_step(tmp_path, fmu_dir):
    plant_hint = (
        '<osp:StepSizeHint value="0.001"/></ssc:Annotation>\n        </ssd:Annotations>\n'
        "      </ssd:Component>\n    </ssd:Elements>"
    )
    text = edited(
        loop_text(fmu_dir),
        (plant_hint, plant_hint.replace('"0.001"', '"0.0015"')),
        (
            '<ssd:DefaultExperiment startTime="0.0" stopTime="1.25"/>',
            '<ssd:DefaultExperiment startTime="0.0" stopTime="1.25"><ssd:Annotations>'
            '<ssc:Annotation type="com.opensimulationplatform"><osp:FixedStepAlgorithm baseStepSize="0.001"/>'
            "</ssc:Annotation></ssd:Annotations></ssd:DefaultExperiment>",
        ),
    )
    exc = load_error(write(tmp_path, text), InterfaceError)
    assert exc.problems == ["unit 'Plant': step 0.0015 s is not a multiple of the base step 0.001 s"]


# -- 4. algebraic loop ------------------------------------------------------------------------------
def controller_pair(fmu_dir: Path) -> str:
    """Two TripleStepControllers, each one's u (direct feedthrough of position) driving the other's
    position (scaled by 1 mm per unit of u, through a LinearTransformation)."""

    def component(name):
        return f"""      <ssd:Component name="{name}" source="{fmu_dir.resolve()}/TripleStepController.fmu">
        <ssd:Connectors>
          <ssd:Connector name="position" kind="input"><ssc:Real unit="m"/></ssd:Connector>
          <ssd:Connector name="u" kind="output"><ssc:Real unit="1"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:Annotations>
          <ssc:Annotation type="com.opensimulationplatform"><osp:StepSizeHint value="0.001"/></ssc:Annotation>
        </ssd:Annotations>
      </ssd:Component>
"""

    def connection(start, end):
        return f"""      <ssd:Connection startElement="{start}" startConnector="u"
          endElement="{end}" endConnector="position">
        <ssc:LinearTransformation factor="0.001" offset="0.0"/>
      </ssd:Connection>
"""

    return (
        HEADER.format(name="ControllerPair")
        + '  <ssd:System name="ControllerPair">\n    <ssd:Elements>\n'
        + component("Left")
        + component("Right")
        + "    </ssd:Elements>\n    <ssd:Connections>\n"
        + connection("Left", "Right")
        + connection("Right", "Left")
        + "    </ssd:Connections>\n  </ssd:System>\n"
        + '  <ssd:DefaultExperiment startTime="0.0" stopTime="0.01"/>\n</ssd:SystemStructureDescription>\n'
    )


def test_algebraic_loop_refused_by_gauss_seidel_run_by_jacobi(tmp_path, fmu_dir):
    path = write(tmp_path, controller_pair(fmu_dir))
    with no_leaks(), System.load(path) as system:
        with pytest.raises(CosimError) as info:
            system.run(0.01, record=["Left.u", "Right.u"], algorithm="gauss-seidel")
        message = one_line(info.value)
        assert message.startswith("algebraic loop through direct feedthrough: ")
        for name in ("Left.u", "Left.position", "Right.u", "Right.position"):
            assert name in message
        assert not fmu.LIVE_INSTANCES

        result = system.run(0.01, record=["Left.u", "Right.u"], algorithm="jacobi")
        assert len(result.data) == 11
        assert result.data["time"][-1] == pytest.approx(0.01)
        assert all(math.isfinite(v) for v in (*result.data["Left.u"], *result.data["Right.u"]))


# -- 5. an FMU failing mid-run ----------------------------------------------------------------------
def test_fmu_error_mid_run_names_unit_call_time_and_reason(tmp_path, fmu_dir):
    reference = read_csv(REFERENCE_CSV)["position_ref"]

    def position_ref(t: float) -> float:
        return math.nan if t >= 0.0995 else reference(t)

    out = tmp_path / "results" / "loop.csv"
    with no_leaks(), System.load(write(tmp_path, loop_text(fmu_dir))) as system:
        with pytest.raises(SimulationError) as info:
            system.run(0.3, inputs={"position_ref": position_ref}, out=out)
    exc = info.value
    message = one_line(exc)
    assert (exc.unit, exc.function, exc.status) == ("Controller", "fmi2SetReal", "fmi2Error")
    assert exc.time == pytest.approx(0.1, abs=1e-9)
    assert message.startswith("unit 'Controller': fmi2SetReal returned fmi2Error at t = 0.1 s (")
    assert "position_ref = nan is not a finite number" in message  # what the FMU logged

    with open(out, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["time", "position", "u"]
    times = [float(row[0]) for row in rows[1:]]
    assert times[-1] == pytest.approx(0.099)
    assert len(times) == round(times[-1] / 0.001) + 1 == 100
    assert times == pytest.approx([k * 0.001 for k in range(100)])
    assert all(math.isfinite(float(v)) for row in rows[1:] for v in row)


def test_cli_refuses_an_input_csv_with_nan(tmp_path, fmu_dir, capsys):
    signal = tmp_path / "reference.csv"
    signal.write_text("time,position_ref\n0.0,0.0\n0.05,0.010\n0.1,nan\n0.2,0.0\n", encoding="utf-8")
    out = tmp_path / "out.csv"
    system = write(tmp_path, loop_text(fmu_dir))
    with no_leaks():
        message = cli_error(capsys, ["run", str(system), "--stop-time", "0.3", "--input", str(signal),
                                     "--out", str(out)])
    assert message == f"{signal}:4: 'nan' is not a finite number"
    assert not out.exists()


# -- 6. untrusted archives and XML ------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["parent", "absolute"])
def test_ssp_with_a_member_outside_the_archive(tmp_path, fmu_dir, private_tempdir, kind):
    # the extraction folder is private_tempdir/cosim_ssp_*: '../' would land in private_tempdir
    escaped = private_tempdir / "cosim_evil.txt" if kind == "parent" else tmp_path / "absolute_evil.txt"
    member = "../cosim_evil.txt" if kind == "parent" else str(escaped)
    archive = tmp_path / "evil.ssp"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("SystemStructure.ssd", loop_text(fmu_dir))
        z.writestr(member, "written outside the extraction folder")
    assert zipfile.ZipFile(archive).namelist()[1] == member  # zipfile kept the name as given
    exc = load_error(archive, SystemFileError)
    assert str(exc) == f"{archive}: archive member '{member}' points outside the archive"
    assert not escaped.exists()
    assert not (tmp_path / "cosim_evil.txt").exists()


def test_fmu_with_a_member_outside_the_archive(tmp_path, fmu_dir, private_tempdir):
    evil = tmp_path / "EvilActuator.fmu"
    member = "../../cosim_fmu_evil.txt"  # from private_tempdir/cosim_fmus_*/fmuN_*/
    with zipfile.ZipFile(fmu_dir / "ClutchActuator.fmu") as source, zipfile.ZipFile(evil, "w") as target:
        for info in source.infolist():
            target.writestr(info, source.read(info))
        target.writestr(member, "written outside the extraction folder")
    text = edited(loop_text(fmu_dir), (str(fmu_dir.resolve() / "ClutchActuator.fmu"), str(evil)))
    exc = load_error(write(tmp_path, text), SystemFileError)
    assert str(exc) == f"{evil}: archive member '{member}' points outside the archive"
    assert not (private_tempdir / "cosim_fmu_evil.txt").exists()
    assert not (tmp_path / "cosim_fmu_evil.txt").exists()


BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE ssd:SystemStructureDescription [
  <!ENTITY lol "lol">
  <!ENTITY lol1 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
  <!ENTITY lol2 "&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;">
  <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
  <!ENTITY lol4 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
  <!ENTITY lol5 "&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;">
  <!ENTITY lol6 "&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;">
  <!ENTITY lol7 "&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;">
  <!ENTITY lol8 "&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;">
  <!ENTITY lol9 "&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;">
]>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    name="&lol9;" version="1.0"/>
"""


def test_entity_bomb_refused_quickly(tmp_path):
    path = write(tmp_path, BILLION_LAUGHS)
    start = time.perf_counter()
    exc = load_error(path, SystemFileError)
    assert time.perf_counter() - start < 1.0
    assert str(exc) == f"{path}: XML with a document type declaration (DTD/entities) refused"


def dtd_fmu(tmp_path: Path, fmu_dir: Path) -> tuple[Path, Path]:
    """A copy of ClutchActuator.fmu whose modelDescription.xml declares an entity; and a system using it."""
    evil = tmp_path / "DtdActuator.fmu"
    with zipfile.ZipFile(fmu_dir / "ClutchActuator.fmu") as source, zipfile.ZipFile(evil, "w") as target:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(
                    b"<fmiModelDescription", b'<!DOCTYPE x [<!ENTITY e "e">]>\n<fmiModelDescription', 1
                )
            target.writestr(info, data)
    text = edited(loop_text(fmu_dir), (str(fmu_dir.resolve() / "ClutchActuator.fmu"), str(evil)))
    return evil, write(tmp_path, text)


def test_fmu_model_description_with_a_dtd_refused(tmp_path, fmu_dir):
    _, system = dtd_fmu(tmp_path, fmu_dir)
    exc = load_error(system, SystemFileError)
    assert "modelDescription.xml" in str(exc)
    assert str(exc).endswith("XML with a document type declaration (DTD/entities) refused")


def test_fmu_model_description_error_names_the_fmu(tmp_path, fmu_dir):
    evil, system = dtd_fmu(tmp_path, fmu_dir)
    with pytest.raises(SystemFileError) as info:
        System.load(system)
    assert str(info.value).startswith(f"{evil}!modelDescription.xml: ")


def test_oversized_ssd_refused(tmp_path, fmu_dir, monkeypatch):
    monkeypatch.setattr(cosim.ssp.xmlsafe, "MAX_XML_BYTES", 1024)
    path = write(tmp_path, loop_text(fmu_dir))
    assert path.stat().st_size > 1024
    exc = load_error(path, SystemFileError)
    assert str(exc).startswith(f"{path}: XML larger than ")
    assert str(exc).endswith(" refused")


# -- 7. swapping a unit's FMU -----------------------------------------------------------------------
def test_swap_without_a_map_lists_every_mismatch(tmp_path, fmu_dir, cfmu):
    text = loop_text(fmu_dir)
    path = write(tmp_path, text)
    exc = load_error(path, InterfaceError, replace={"Plant": (cfmu, {})})
    missing = {}
    for problem in exc.problems:
        match = re.search(r"unit 'Plant' \(ActuatorMM\.fmu\) has no variable '(\w+)'$", problem)
        assert match, problem
        assert problem.startswith(f"{path}:")
        missing.setdefault(match.group(1), []).append(problem)
    assert set(missing) == {"u", "position", "current"}
    assert len(exc.problems) == 4  # position twice: to the controller and to the system output
    line = line_of(text, 'startElement="Controller" startConnector="u" endElement="Plant"')
    assert missing["u"] == [
        f"{path}:{line}: connection Controller.u -> Plant.u: "
        "unit 'Plant' (ActuatorMM.fmu) has no variable 'u'"
    ]
    assert str(exc) == f"{path}: the system does not fit together: " + "; ".join(exc.problems)


def test_swap_with_a_partial_map_lists_the_rest(tmp_path, fmu_dir, cfmu):
    path = write(tmp_path, loop_text(fmu_dir))
    exc = load_error(path, InterfaceError, replace={"Plant": (cfmu, {"stroke": "position"})})
    assert len(exc.problems) == 2
    assert exc.problems[0].endswith("connection Plant.current -> Controller.current: "
                                    "unit 'Plant' (ActuatorMM.fmu) has no variable 'current'")
    assert exc.problems[1].endswith("connection Controller.u -> Plant.u: "
                                    "unit 'Plant' (ActuatorMM.fmu) has no variable 'u'")


def test_swap_of_a_unit_the_system_lacks(tmp_path, fmu_dir, cfmu):
    exc = load_error(write(tmp_path, loop_text(fmu_dir)), InterfaceError, replace={"Plnt": cfmu})
    assert exc.problems == ["--replace Plnt: the system has no unit 'Plnt' (units: Controller, Plant)"]


def test_cli_prints_every_swap_mismatch_on_one_line(tmp_path, fmu_dir, cfmu, capsys):
    path = write(tmp_path, loop_text(fmu_dir))
    with no_leaks(), pytest.raises(InterfaceError) as info:
        System.load(path, replace={"Plant": cfmu})
    out = tmp_path / "out.csv"
    run = ["run", str(path), "--stop-time", "0.01", "--input", str(REFERENCE_CSV), "--out", str(out)]
    with no_leaks():
        message = cli_error(capsys, [*run, "--replace", f"Plant={cfmu}"])
    assert message == str(info.value)
    for problem in info.value.problems:
        assert problem in message
    with no_leaks():
        message = cli_error(capsys, [*run, "--replace", f"Plnt={cfmu}", "--map", "stroke=position"])
    assert message.endswith(": --replace Plnt: the system has no unit 'Plnt' (units: Controller, Plant)")
    assert not out.exists()

    # the complete map: the same command runs (the refusals above are about the map, not the FMU)
    maps = ["--map", "duty_cycle=u", "--map", "stroke=position", "--map", "motor_current=current"]
    with no_leaks():
        assert cli.main([*run, "--replace", f"Plant={cfmu}", *maps]) == 0
    assert len(out.read_text(encoding="utf-8").splitlines()) == 1 + 11


# -- 8. run arguments -------------------------------------------------------------------------------
REF = {"position_ref": 0.0}


@pytest.mark.parametrize(
    ("arguments", "expected"),
    [
        (
            {"inputs": {"position_ref": 0.0, "position_rf": 0.0}},
            "unknown system input(s) position_rf; the system has position_ref",
        ),
        ({"inputs": REF, "record_interval": 0.0015},
         "record interval 0.0015 s is not a multiple of the base step 0.001 s"),
        ({"inputs": REF, "stop_time": 0.0}, "stop time 0.0 s is not after the start time 0.0 s"),
        ({"inputs": REF, "stop_time": -0.5}, "stop time -0.5 s is not after the start time 0.0 s"),
        ({}, "system input(s) position_ref have no signal (give --input or inputs=)"),
        (
            {"inputs": REF, "algorithm": "newton"},
            "unknown algorithm 'newton': choose one of gauss-seidel, jacobi",
        ),
    ],
    ids=["unknown-input", "record-interval", "stop-at-start", "stop-before-start", "missing-signal",
         "unknown-algorithm"],
)
def test_bad_run_arguments(tmp_path, fmu_dir, arguments, expected):
    arguments = {"stop_time": 0.01, **arguments}
    with no_leaks(), System.load(write(tmp_path, loop_text(fmu_dir))) as system:
        with pytest.raises(CosimError) as info:
            system.run(out=tmp_path / "out.csv", **arguments)
        assert not fmu.LIVE_INSTANCES
    assert one_line(info.value) == expected


def test_unknown_record_name_lists_valid_examples(tmp_path, fmu_dir, capsys):
    path = write(tmp_path, loop_text(fmu_dir))
    with no_leaks(), System.load(path) as system:
        with pytest.raises(CosimError) as info:
            system.run(0.01, inputs=REF, record=["Plant.position", "Plant.positon"])
        recordable = system.recordable()
    message = one_line(info.value)
    match = re.fullmatch(
        r"cannot record 'Plant\.positon': no such system output or unit variable "
        r"\(e\.g\. (.+), \.\.\.\)",
        message,
    )
    assert match, message
    examples = match.group(1).split(", ")
    assert len(examples) >= 3 and all(name in recordable for name in examples)
    assert "Plant.position" in recordable

    with no_leaks():
        assert cli_error(capsys, ["run", str(path), "--stop-time", "0.01", "--input", str(REFERENCE_CSV),
                                  "--record", "Plant.positon", "--out", str(tmp_path / "o.csv")]) == message


def test_recording_an_unconnected_system_output_is_refused(tmp_path, fmu_dir):
    """A system output connector nothing feeds: a clear error, not a KeyError from inside the run."""
    text = loop_text(fmu_dir).replace(
        '<ssd:Connector name="position" kind="output">',
        '<ssd:Connector name="spare" kind="output"><ssc:Real unit="m"/></ssd:Connector>'
        '<ssd:Connector name="position" kind="output">', 1)
    path = write(tmp_path, text)
    with System.load(path) as system, pytest.raises(CosimError, match="cannot record system output 'spare'"):
        system.run(0.01, inputs={"position_ref": 0.0}, record=["spare"])
    assert not fmu.LIVE_INSTANCES
