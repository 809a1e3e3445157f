"""Our C FMUs (cfmu.c) refuse a GUID other than their modelDescription.xml's at fmi2Instantiate and log
why, naming both; with their own they run."""

from __future__ import annotations

import pytest
from fmi_guid import assert_guid_checked

from clutch_fmu.c_fmus import c_fmus


@pytest.mark.parametrize("name", list(c_fmus()))
def test_a_wrong_guid_is_refused_and_the_right_one_runs(fmu_dir, tmp_path, name):
    assert_guid_checked(fmu_dir / f"{name}.fmu", tmp_path,
                        "fmi2Instantiate: GUID {wrong} does not match this binary's {guid}")
