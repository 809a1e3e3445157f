"""What changes the meaning and is ignored gives one SspWarning line naming it, the file and the line:
annotations of an unknown type, signal dictionaries, variants in an archive. Known things stay silent."""

from __future__ import annotations

import warnings
import zipfile

import pytest
from ssp_files import (
    elements,
    pid_component,
    ssd,
    write,
)

from cosim.cli import main
from cosim.ssp.ssd import SspWarning, read_ssd

UNKNOWN = ('<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations '
           'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd">'
           '<oms:SimulationInformation><oms:FixedStepMaster description="oms-ma" stepSize="1e-2"/>'
           "</oms:SimulationInformation></oms:Annotations></ssc:Annotation></ssd:Annotations>")


def _read(path) -> tuple[list[str], object]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        structure = read_ssd(path)
    structure.close()
    return [str(w.message) for w in caught if issubclass(w.category, SspWarning)], structure


def test_unknown_annotation_type(tmp_path, pid_c_fmu):
    path = write(tmp_path, "s.ssd", ssd(elements(pid_component(pid_c_fmu)) + "\n" + UNKNOWN, "2.0"))
    messages, structure = _read(path)
    assert messages == [f"{path}:5: <Annotation>: annotation type 'org.openmodelica' is not known to the "
                        "master and ignored"]
    assert structure.warnings == messages


def test_known_annotations_are_silent(tmp_path, pid_c_fmu):
    """The OSP step size hint of every component here is read, so it gives no warning."""
    path = write(tmp_path, "s.ssd", ssd(elements(pid_component(pid_c_fmu))))
    assert _read(path)[0] == []


def test_signal_dictionary(tmp_path, pid_c_fmu):
    body = (elements(pid_component(pid_c_fmu), '\n<ssd:SignalDictionaryReference name="bus" dictionary="d">'
                     "</ssd:SignalDictionaryReference>")
            + '\n<ssd:SignalDictionaries><ssd:SignalDictionary name="d"><ssd:DictionaryEntry name="x">'
            "<ssc:Real/></ssd:DictionaryEntry></ssd:SignalDictionary></ssd:SignalDictionaries>")
    path = write(tmp_path, "s.ssd", ssd(body))
    messages, _ = _read(path)
    assert messages == [
        f"{path}:6: <SignalDictionaries>: signal dictionaries are not implemented; 'SignalDictionaries' "
        "ignored",
        f"{path}:5: <SignalDictionaryReference>: signal dictionaries are not implemented; 'bus' ignored",
    ]


def test_variants_in_an_archive(tmp_path, pid_c_fmu):
    text = ssd(elements(pid_component(pid_c_fmu, source="resources/PID.fmu")))
    archive = tmp_path / "s.ssp"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("SystemStructure.ssd", text)
        z.writestr("Variant2.ssd", text)
        z.write(pid_c_fmu, "resources/PID.fmu")
    messages, _ = _read(archive)
    assert messages == [f"{archive}: <SystemStructureDescription>: the archive holds variants "
                        "(Variant2.ssd); only SystemStructure.ssd is run"]


def test_cli_prints_one_line(tmp_path, pid_c_fmu, capsys):
    path = write(tmp_path, "s.ssd", ssd(elements(pid_component(pid_c_fmu)) + "\n" + UNKNOWN, "2.0"))
    assert main(["run", str(path), "--stop-time", "0.002", "--out", str(tmp_path / "r.csv"),
                 "--record", "PID.duty_percent"]) == 0
    err = capsys.readouterr().err
    assert err.splitlines() == [f"cosim: warning: {path}:5: <Annotation>: annotation type 'org.openmodelica' "
                                "is not known to the master and ignored"]


@pytest.mark.parametrize("version", ["1.0", "2.0"])
def test_warnings_can_be_errors(tmp_path, pid_c_fmu, version):
    """`SspWarning` is a category of its own: a caller can turn it into an error."""
    path = write(tmp_path, "s.ssd", ssd(elements(pid_component(pid_c_fmu)) + "\n" + UNKNOWN, version))
    with warnings.catch_warnings():
        warnings.simplefilter("error", SspWarning)
        with pytest.raises(SspWarning, match="org.openmodelica"):
            read_ssd(path)
