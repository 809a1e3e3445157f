"""Issue 18 item 5: `clutch-fmu check --profile project` passes every C FMU of `c_fmus()` (linux64) with no
waiver: no error, no warning, no rule not run (strict: a warning would fail). The only findings that are
not ok are the sampled controllers' refused coarse steps (step-sizes, info: FMI 2.0 4.2.2 lets an FMU
refuse a step that spans its sample instant). A C FMU added to the registry is checked here too."""

from __future__ import annotations

import json

import pytest

from clutch_fmu import cli
from clutch_fmu.c_fmus import c_fmus
from cosim.conformance.rules import RULES

pytestmark = pytest.mark.slow


def test_every_c_fmu_passes_the_project_profile_without_waivers(fmu_dir, capsys):
    paths = [str(fmu_dir / f"{name}.fmu") for name in c_fmus()]
    status = cli.main(["check", *paths, "--profile", "project", "--no-waivers", "--strict",
                       "--format", "json", "--jobs", "2"])
    report = json.loads(capsys.readouterr().out)
    assert report["profile"] == "project"
    assert sorted(f["fmu"] for f in report["fmus"]) == sorted(paths)
    for fmu in report["fmus"]:
        counts = fmu["rules"]
        assert fmu["result"] == "pass", fmu
        assert counts["error"] == counts["warning"] == counts["not run"] == counts["waived"] == 0, fmu
        assert counts["ok"] + counts["info"] == len(RULES) - 1, fmu  # all but cross-check-reference
        rules = {f["rule"] for f in report["findings"] if f["fmu"] == fmu["fmu"]}
        assert rules == set(RULES) - {"cross-check-reference"}  # that one needs --reference DIR
    not_ok = [f for f in report["findings"] if f["status"] != "passed"]
    assert all(f["rule"] == "step-sizes" and f["severity"] == "info" and "spans the sample instant"
               in f["message"] for f in not_ok), not_ok
    assert not [f for f in report["findings"] if "waiver" in f]
    assert status == 0
