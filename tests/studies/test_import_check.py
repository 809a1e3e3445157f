"""README.md's numbers for an import of the all-C loop into another tool (section "In Dymola,
Simulink, OMSimulator", the block between the import-check markers) are a fresh run's, in both
orderings, and survive a perturbation of the size another host's rounding makes; the rise time they
show, against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from clutch_fmu.studies.import_check import BEGIN, CHECK_TIMES, check_runs, import_check_text, readme_block
from clutch_fmu.studies.metrics import rise_time
from clutch_fmu.studies.scenarios import Segment

from conftest import ROOT

README = (ROOT / "README.md").read_text(encoding="utf-8")
REGENERATE = "regenerate it: .venv/bin/python -m clutch_fmu.studies.import_check, paste into README.md"


@pytest.fixture(scope="module")
def runs(fmu_dir):
    return check_runs(fmu_dir)


def test_the_readme_shows_a_fresh_runs_numbers(runs):
    block = readme_block(README)
    assert block == import_check_text(runs), REGENERATE
    # the block is the README section's, with a row per check time and a row per step and ordering
    section = README.split("## In Dymola, Simulink, OMSimulator", 1)[1].split("\n## ", 1)[0]
    assert BEGIN in section
    rows = [line for line in block.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert len(rows) == len(CHECK_TIMES) + 2 * 3


def test_the_numbers_survive_a_rounding_sized_change(runs, fmu_dir):
    """A reference 1e-12 larger (relative): every digit shown stays; the position moves, by 1e-12 m at
    most (measured 6e-13 m Gauss-Seidel, 9.8e-13 m Jacobi; bound 1e-11 m)."""
    nudged = check_runs(fmu_dir, reference_factor=1.0 + 1e-12)
    assert import_check_text(nudged) == import_check_text(runs)
    for algorithm, run in runs.items():
        moved = np.max(np.abs(nudged[algorithm].position - run.position))
        assert 0.0 < moved < 1e-11, algorithm  # it did reach the loop, and stayed small


def test_the_orderings_differ_so_both_are_shown(runs):
    a, b = runs["gauss-seidel"], runs["jacobi"]
    assert np.max(np.abs(a.position - b.position)) > 1e-4  # m: more than the 1 um digit
    assert a.segments[0].settling_time != b.segments[0].settling_time


def test_the_rise_time_of_a_ramp_and_a_falling_step():
    t = np.arange(0, 1001) * 1e-3
    ramp = np.clip((t - 0.1) / 0.5, 0.0, 1.0) * 2e-3  # 0 -> 2 mm over 0.1..0.6 s
    # whole samples: within one 1 ms sample of the closed form (a level hit exactly is a rounding away)
    assert rise_time(t, ramp, Segment(0.0, 1.0, 2e-3, 0.0)) == pytest.approx(0.4, abs=1.001e-3)
    down = 11e-3 * np.exp(-np.maximum(t - 0.2, 0.0) / 0.05)  # 11 mm -> 0 from 0.2 s, tau 50 ms
    expected = 0.05 * np.log(0.9 / 0.1)  # from 90 % to 10 % of the way
    assert rise_time(t, down, Segment(0.2, 1.0, 0.0, 11e-3)) == pytest.approx(expected, abs=1.001e-3)
    assert rise_time(t, ramp * 0.5, Segment(0.0, 1.0, 2e-3, 0.0)) is None  # never past 90 %
    assert rise_time(t, ramp, Segment(0.0, 1.0, 0.0, 0.0)) is None  # no jump
