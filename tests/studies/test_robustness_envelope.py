"""The robustness envelope as a CI requirement (issue 19 item 5): `models/requirements/robustness.toml`,
all 328 cases (128 corners, 200 seeded samples) through the FMUs and the master (the all-C loop), as
`clutch-fmu verify` runs them. The requirements the default controller meets are a gate; the one it
does not meet yet (within 1.2 T_min) is a strict xfail, so the day it passes this file must change."""

from __future__ import annotations

import pytest

from clutch_fmu.studies.envelope import verify_envelope
from clutch_fmu.studies.envelope_spec import CORNER, SAMPLE
from clutch_fmu.studies.requirements import load_requirements

from conftest import ROOT

SHIPPED = ROOT / "models" / "requirements" / "robustness.toml"
MET = ("settles", "overshoot", "steady-error")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def envelope(fmu_dir):
    spec = load_requirements(SHIPPED)
    result = verify_envelope(spec, spec.controller, fmu_dir)
    return {r.requirement.name: r for r in result.requirements}, result


def test_the_envelope_has_every_corner_and_sample(envelope):
    _, result = envelope
    kinds = [c.case.kind for c in result.cases]
    assert kinds.count(CORNER) == 128 and kinds.count(SAMPLE) == 200


@pytest.mark.parametrize("name", MET)
def test_every_case_meets(envelope, name):
    by_name, _ = envelope
    r = by_name[name]
    assert not r.requirement.aim
    assert r.passed and r.met["all"] == r.total["all"], f"{name}: {r.met} of {r.total}, worst {r.worst}"


@pytest.mark.xfail(strict=True, reason="issue 19 item 5: the default controller is not within 1.2 T_min "
                   "(the shaping takes 1.4-5.4 T_min; docs/architecture.md#set-point-planner)")
def test_every_case_settles_within_1_2_t_min(envelope):
    by_name, _ = envelope
    r = by_name["settling"]
    assert r.requirement.relative and r.requirement.bound == 1.2
    assert r.passed, f"settling: {r.met} of {r.total}, worst {r.worst}"
