"""Our pythonfmu FMUs refuse a GUID other than their modelDescription.xml's at fmi2Instantiate (pythonfmu's
library takes any: the status shim compares it) and log why, naming both; with their own they run."""

from __future__ import annotations

import pytest
from fmi_guid import assert_guid_checked, instantiate_with
from fmpy import read_model_description

from clutch_fmu.python_fmus.build import FMUS


@pytest.mark.parametrize("name", list(FMUS))
def test_a_wrong_guid_is_refused_and_the_right_one_runs(fmu_dir, tmp_path, name):
    assert_guid_checked(fmu_dir / f"{name}.fmu", tmp_path,
                        "fmi2Instantiate: GUID {wrong} does not match this FMU's {guid} "
                        "(its modelDescription.xml)")


def test_a_guid_differing_only_in_case_or_braces_is_refused(actuator_fmu, tmp_path):
    guid = read_model_description(str(actuator_fmu)).guid
    for other in (guid.upper() if guid != guid.upper() else guid.lower(), guid.strip("{}"), guid + " "):
        made, messages = instantiate_with(actuator_fmu, other, tmp_path / "x")
        assert not made and f"GUID {other} does not match" in messages[0][2]
