"""Our C FMUs (cfmu.c) refuse a GUID other than their modelDescription.xml's at fmi2Instantiate and log
why, naming both; with their own they run."""

from __future__ import annotations

import pytest
from fmi_guid import WRONG_GUID, instantiate_with
from fmpy import read_model_description

from clutch_fmu.c_fmus import c_fmus


@pytest.mark.parametrize("name", list(c_fmus()))
def test_a_wrong_guid_is_refused_and_the_right_one_runs(fmu_dir, tmp_path, name):
    fmu = fmu_dir / f"{name}.fmu"
    guid = read_model_description(str(fmu)).guid
    made, messages = instantiate_with(fmu, WRONG_GUID, tmp_path / "wrong")
    assert not made
    assert [(status, category) for status, category, _ in messages] == [(3, "logStatusError")]  # fmi2Error
    assert messages[0][2] == f"fmi2Instantiate: GUID {WRONG_GUID} does not match this binary's {guid}"
    made, messages = instantiate_with(fmu, guid, tmp_path / "right")
    assert made and not [m for m in messages if m[0] >= 3]
