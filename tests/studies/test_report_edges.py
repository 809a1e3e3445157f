"""The report's Edges section (studies/report_edges.py): its numbers against independent runs and
closed forms (the stall current at full duty, a direct plant run, run_scenario's metrics, the
step response of the shaping filter by scipy). The section inside the quick report, with its
figures: tests/studies/test_report.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.signal import lti, step

from clutch_fmu.plant.actuator import REGULARIZED, ActuatorPlant
from clutch_fmu.studies import report_edges as edges
from clutch_fmu.studies.envelope import verify_envelope
from clutch_fmu.studies.envelope_spec import SAMPLE
from clutch_fmu.studies.experiment import Mismatch, load_loop, run_scenario
from clutch_fmu.studies.requirements import load_requirements


def stall_stop_force(params, side: int) -> float:
    """-(F) at rest on the stop with the current of duty side: va(i) = vbat side, F = (2 pi/h) Kt i - Fs."""
    m = ActuatorPlant(params).model
    current = brentq(lambda i: m.va(i)[0] - side * m.battery_voltage, -200.0, 200.0, xtol=1e-12)
    stop = params.stop_upper_position if side > 0 else params.stop_lower_position
    return -(m.thrust_per_ampere * current - m.spring.force(stop))


@pytest.mark.parametrize("side", [1, -1])
@pytest.mark.parametrize("restitution", [0.0, 0.5])
def test_the_impact_rests_on_the_stop_with_the_stall_force(params, side, restitution):
    """Driven at duty +-1 into a stop: it ends on the stop (no travel through it beyond the solver's
    1e-9 m), the resting stop force is the stall thrust against the spring (closed form, to 1e-6), a
    bounce only with e > 0 (measured: 99 and 121 um rebounds, at rest 9-10 ms after the impact)."""
    run = edges.impact_run(params, side, restitution)
    assert abs(run.position[-1] - run.stop_position) <= 1e-9
    assert np.max(side * (run.position - run.stop_position)) <= 1e-9  # never beyond the stop
    assert run.resting_force == pytest.approx(stall_stop_force(params, side), rel=1e-6)
    assert math.copysign(1.0, run.resting_force) == -side
    assert 0.05 < run.impact_speed < 1.0  # m/s, reached with the stop still ahead
    if restitution == 0.0:
        assert run.rebound <= 0.0 and run.at_rest() == pytest.approx(run.impact_time)
    else:
        assert run.rebound > 1e-6 and run.at_rest() > run.impact_time + 1e-3


@pytest.mark.parametrize("fraction", [None, 0.9])
def test_the_holding_travel_is_a_direct_plant_run(params, fraction):
    """The table's travel is max |x - x(start)| of a plant run here step by step (default friction)."""
    run = edges.holding_run(params, REGULARIZED, fraction)
    plant = ActuatorPlant(params)
    if fraction is None:
        plant.reset(8e-3, 0.0, 0.0)
        u = 0.0
    else:
        m = plant.model
        current = (m.spring.force(8e-3) + fraction * m.friction.level(8e-3)) / m.thrust_per_ampere
        plant.reset(8e-3, 0.0, current)
        u = m.va(current)[0] / m.battery_voltage
    x = [plant.y[0]]
    for _ in range(len(run.position) - 1):
        plant.advance(u, 0.0, 1e-3)
        x.append(plant.y[0])
    x = np.array(x)
    assert np.array_equal(x, run.position)
    start = 1000 if fraction is None else 0
    assert run.travel == np.max(np.abs(x[start:] - x[start]))
    assert run.travel < 1e-6  # issue 19: less than 1 um in 10 s
    if fraction is None:
        assert abs(x[0] - x[start]) > 4e-3  # it did move before coming to rest (8 -> 3.118 mm)


def test_the_battery_row_is_run_scenarios_worst(fmu_dir):
    """12 V measured and 14 V unmeasured: the row is the worst of run_scenario's metrics (fresh loops)."""
    scenarios = ("step-0-10-11-0", "step-11-12")
    rows = {}
    with load_loop("default", fmu_dir, all_c=True) as system:
        for v, measured in ((12.0, True), (14.0, False)):
            rows[v] = edges.battery_row(v, measured, scenarios, system)
    for v, measured in ((12.0, True), (14.0, False)):
        segments = [m for name in scenarios for m in run_scenario(
            name, "default", Mismatch(battery_voltage=v, battery_measured=measured), fmu_dir=fmu_dir,
            all_c=True).metrics]
        row = rows[v]
        assert row.settling == max(m.settling_time for m in segments)
        assert row.overshoot == max(m.overshoot for m in segments)
        assert row.steady == max(m.steady_state_error for m in segments)


def test_the_estimate_trace_starts_at_the_nominal_and_learns_the_plants_battery():
    """The controller starts from its 12 V; driven, it learns 14 V (within 0.2 V after the first step)."""
    t, x, v = edges.estimate_trace("step-0-10-11-0", 14.0)
    assert v[0] == 12.0
    assert abs(np.median(v[(t > 0.3) & (t < 0.5)]) - 14.0) < 0.2
    assert x.max() > 9.9e-3  # the 10 mm step was made


@pytest.mark.parametrize("size", [1e-3, 10e-3, 13e-3])
def test_shaped_settling_against_scipy(size):
    """The shaped reference's settling time against scipy's step response of p^4/(s + p)^4."""
    pole = 130.0
    t = np.linspace(0.0, 0.2, 20_001)
    _, y = step(lti([pole ** 4], np.poly([-pole] * 4)), T=t)
    outside = np.flatnonzero(size * np.abs(1.0 - y) >= 1e-4)
    assert edges.shaped_settling(size, pole) == pytest.approx(t[outside[-1]], abs=1.1e-5)


def test_the_envelope_reading_names_the_numbers(fmu_dir):
    """Two Monte Carlo samples of robustness.toml: the reading's fractions and ratios are the result's."""
    spec = load_requirements("robustness")
    cases = [c for c in spec.envelope.cases() if c.kind == SAMPLE][:2]
    result = verify_envelope(spec, spec.controller, fmu_dir, cases=cases)
    text = edges.envelope_reading(result)
    failing = [r for r in result.requirements if not r.requirement.aim and not r.passed]
    for r in failing:
        assert f"`{r.requirement.name}` (< {r.requirement.shown(r.requirement.bound)}) is met by " \
               f"{r.met['all']}/2 cases" in text
    steps = edges.step_medians(result)
    ratios = [s / t for _, _, t, s in steps]
    assert f"to {max(ratios):.2f} (" in text and f"from {min(ratios):.2f} (" in text
    if not failing:
        assert text.startswith("Every required requirement holds")
