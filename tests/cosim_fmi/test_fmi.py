"""cosim.fmi: one safe reader of modelDescription.xml that every host here uses, and the status names."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import pytest

import cosim.ssp.xmlsafe
from cosim.conformance.crosscheck import CrossCheckError, Interface
from cosim.conformance.hosts import compare_hosts
from cosim.conformance.waivers import generation_tool
from cosim.fmi.description import DescriptionError, description_root, model_description
from cosim.fmi.status import status_label, status_name
from cosim.ssp.archive import safe_extract

DTD_REFUSED = "XML with a document type declaration (DTD/entities) refused"


def with_dtd(fmu: Path, out: Path) -> Path:
    """A copy of `fmu` whose modelDescription.xml declares an entity."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w") as target:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "modelDescription.xml":
                dtd = b'<!DOCTYPE x [<!ENTITY e "e">]>\n'
                data = data.replace(b"<fmiModelDescription", dtd + b"<fmiModelDescription", 1)
            target.writestr(info, data)
    return out


def test_every_reader_refuses_a_dtd_with_the_same_reason(actuator_fmu, tmp_path):
    evil = with_dtd(actuator_fmu, tmp_path / "Evil.fmu")
    for read in (description_root, model_description):
        with pytest.raises(DescriptionError) as info:
            read(evil)
        assert str(info.value) == f"{evil}!modelDescription.xml: {DTD_REFUSED}"
        assert info.value.cause == DTD_REFUSED
    with pytest.raises(CrossCheckError) as info:
        Interface.of(evil)
    assert str(info.value) == f"{evil}: cannot read modelDescription.xml: {DTD_REFUSED}"
    with pytest.raises(DescriptionError, match=re.escape(DTD_REFUSED)):  # before any host runs
        compare_hosts(evil, {}, ["position"], 1e-3, 0.01)
    assert generation_tool(evil) == "" and "pythonfmu" in generation_tool(actuator_fmu)


def test_the_archive_and_its_extracted_folder_read_alike(actuator_fmu, tmp_path):
    folder = safe_extract(actuator_fmu, tmp_path / "x")
    a, b = model_description(actuator_fmu), model_description(folder, origin=actuator_fmu)
    assert a.guid == b.guid and [v.name for v in a.modelVariables] == [v.name for v in b.modelVariables]
    assert description_root(folder).get("guid") == a.guid
    (folder / "modelDescription.xml").unlink()
    with pytest.raises(DescriptionError) as info:
        model_description(folder, origin=actuator_fmu)
    assert str(info.value) == f"{actuator_fmu}!modelDescription.xml: file not found"


def test_an_oversized_description_is_refused_before_it_is_read(actuator_fmu, monkeypatch):
    monkeypatch.setattr(cosim.ssp.xmlsafe, "MAX_XML_BYTES", 1024)
    with pytest.raises(DescriptionError, match=r"modelDescription.xml: XML larger than 1024 bytes refused$"):
        description_root(actuator_fmu)


def test_what_fmpy_cannot_read_names_the_fmu_and_fmpys_reason(actuator_fmu, tmp_path):
    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(actuator_fmu) as source, zipfile.ZipFile(broken, "w") as target:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'fmiVersion="2.0"', b'fmiVersion="9.9"', 1)
            target.writestr(info, data)
    with pytest.raises(DescriptionError) as info:
        model_description(broken)
    assert str(info.value) == f"{broken}: modelDescription.xml: Unsupported FMI version: 9.9"
    assert info.value.cause == "Unsupported FMI version: 9.9"


def test_status_names():
    assert [status_name(s) for s in range(6)] == [
        "fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"]
    assert status_name(7) == "status 7" and status_name(-1) == "status -1"
    assert status_label(3) == "Error" and status_label(7) == "status 7"
