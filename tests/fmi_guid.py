"""Instantiating one of our FMUs with fmpy's FMU2Slave under a given GUID: what fmi2Instantiate returned
and what it logged (tests/python_fmus/test_guid.py, tests/c_fmus/test_guid_c.py)."""

from __future__ import annotations

from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.fmi.fmilog import release, routed_callbacks

WRONG_GUID = "{00000000-0000-0000-0000-000000000000}"


def instantiate_with(fmu: Path, guid: str, unzip_dir: Path) -> tuple[bool, list[tuple[int, str, str]]]:
    """(whether fmi2Instantiate gave an instance, the (status, category, message) it logged). A made
    instance is stepped once over 1 ms and freed."""
    md = read_model_description(str(fmu))
    folder = extract(str(fmu), unzipdir=str(unzip_dir))
    messages: list[tuple[int, str, str]] = []
    callbacks, key = routed_callbacks(lambda *m: messages.append(m))
    slave = FMU2Slave(guid=guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="guid_check")
    try:
        slave.instantiate(callbacks=callbacks, loggingOn=False)
    except Exception as exc:  # fmpy: "Failed to instantiate model" when fmi2Instantiate returns NULL
        assert "Failed to instantiate" in str(exc)
        slave.freeLibrary()
        release(key)
        return False, messages
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        slave.terminate()
    finally:
        slave.freeInstance()
        release(key)
    return True, messages


def assert_guid_checked(fmu: Path, tmp_path: Path, refusal: str) -> None:
    """`fmu` refuses WRONG_GUID with exactly one fmi2Error logged, `refusal` (with {wrong} and {guid}
    for the two GUIDs), and runs with its own GUID without an error."""
    guid = read_model_description(str(fmu)).guid
    made, messages = instantiate_with(fmu, WRONG_GUID, tmp_path / "wrong")
    assert not made
    assert [(status, category) for status, category, _ in messages] == [(3, "logStatusError")]  # fmi2Error
    assert messages[0][2] == refusal.format(wrong=WRONG_GUID, guid=guid)
    made, messages = instantiate_with(fmu, guid, tmp_path / "right")
    assert made and not [m for m in messages if m[0] >= 3]
