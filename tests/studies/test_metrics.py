"""Metrics on synthetic signals whose answers are known by hand (docs/specification.md#metrics, SI)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from clutch_fmu.studies.metrics import (
    SegmentMetrics,
    SineMetrics,
    interpolated_settling_time,
    scenario_metrics,
    segment_metrics,
    settling_time,
    sine_metrics,
)
from clutch_fmu.studies.scenarios import Segment, load_scenario

DT = 0.001  # s
T = np.arange(1251) * DT  # 0 ... 1.25 s
SEG = Segment(start=0.05, end=0.45, target=0.010, previous=0.0)  # 0 -> 10 mm
LAST = Segment(start=0.45, end=1.25, target=0.0, previous=0.010)  # 10 -> 0 mm to the stop time


def _step_reference() -> np.ndarray:
    return np.where(T >= 0.45 - 1e-12, 0.0, np.where(T >= 0.05 - 1e-12, 0.010, 0.0))


def _one(r, y, u=None, segments=(SEG, LAST)) -> list[SegmentMetrics]:
    return segment_metrics(T, r, y, np.zeros_like(T) if u is None else u, list(segments))


def test_first_order_approach_settles_at_tau_ln_step_over_tolerance():
    tau = 0.02
    r = _step_reference()
    y = np.where(T >= 0.05, 0.010 * (1.0 - np.exp(-(T - 0.05) / tau)), 0.0)
    y = np.where(T < 0.45 - 1e-12, y, 0.0)
    first = _one(r, y)[0]
    expected = tau * math.log(0.010 / 1e-4)  # 0.0921 s
    assert first.settling_time is not None
    assert expected <= first.settling_time < expected + DT
    assert first.overshoot == 0.0
    # a 0.5 mm band settles earlier: tau * ln(20)
    loose = segment_metrics(T, r, y, np.zeros_like(T), [SEG, LAST], tolerance=5e-4)[0]
    assert tau * math.log(20.0) <= loose.settling_time < tau * math.log(20.0) + DT


def test_settling_is_zero_when_always_within_and_none_when_the_end_is_outside():
    r = _step_reference()
    inside = _one(r, r + 0.5e-4)
    assert [m.settling_time for m in inside] == [0.0, 0.0]
    never = _one(r, r + 0.5e-3 * np.sin(2 * np.pi * 10 * T + 0.3))  # sustained 0.5 mm oscillation
    assert [m.settling_time for m in never] == [None, None]
    leaves = r.copy()
    leaves[449] += 2e-4  # settled all along, then outside on the segment's last sample
    assert _one(r, leaves)[0].settling_time is None


def test_settling_uses_the_first_sample_after_the_last_one_outside():
    r = _step_reference()
    y = r.copy()
    y[100] += 3e-4  # t = 0.100 s outside, re-enters at 0.101 s
    y[60] -= 5e-4
    m = _one(r, y)[0]
    assert m.settling_time == pytest.approx(0.101 - 0.05, abs=1e-12)


def test_interpolated_settling_finds_the_crossing_between_samples():
    """A linear approach |e| = 0.55 mm - (0.1 m/s) t crosses the 0.1 mm band at 4.5 ms exactly: the
    sampled settling time says 5 ms (the sample after), the interpolated one 4.5 ms; on the first-order
    approach it lies within one sample below the sampled one and above the closed form tau ln(100)."""
    t = np.arange(21) * DT
    e = np.maximum(0.55e-3 - 0.1 * t, 0.0)
    assert settling_time(t, e, 0.0) == pytest.approx(5e-3, abs=1e-15)
    assert interpolated_settling_time(t, e, 0.0) == pytest.approx(4.5e-3, abs=1e-12)
    assert interpolated_settling_time(t, -e, 0.0) == pytest.approx(4.5e-3, abs=1e-12)  # either side
    assert interpolated_settling_time(t, np.full_like(t, 0.5e-4), 0.0) == 0.0
    assert interpolated_settling_time(t, np.full_like(t, 2e-4), 0.0) is None
    tau = 0.02
    r = _step_reference()
    y = np.where(T >= 0.05, 0.010 * (1.0 - np.exp(-(T - 0.05) / tau)), 0.0)
    y = np.where(T < 0.45 - 1e-12, y, 0.0)
    first = _one(r, y)[0]
    expected = tau * math.log(0.010 / 1e-4)
    assert first.settling_time - DT < first.settling_time_interpolated < first.settling_time
    # |e| is convex: its chord lies above it, so the chord crosses later, by (dt^2/8) e''/e' = 2.3 us
    assert expected < first.settling_time_interpolated < expected + 3e-6


def test_overshoot_of_a_known_peak_in_the_step_direction():
    r = _step_reference()
    bump = np.where((T >= 0.1) & (T <= 0.2), 0.3e-3 * np.sin(np.pi * (T - 0.1) / 0.1), 0.0)
    up = _one(r, r + bump)[0]  # peak 0.3 mm above 10 mm at t = 0.15 s
    assert up.overshoot == pytest.approx(0.3e-3, rel=1e-9)
    below = _one(r, r - bump)[0]  # stays below the target of an upward step
    assert below.overshoot == 0.0
    later = np.roll(bump, 400)  # the same bump at 0.5 ... 0.6 s, in the 10 -> 0 mm segment
    down = _one(r, r - later)[1]  # an excursion below 0 mm overshoots a downward step
    assert down.overshoot == pytest.approx(0.3e-3, rel=1e-9)
    assert _one(r, r + later)[1].overshoot == 0.0


def test_steady_state_error_is_the_mean_over_the_last_50_ms():
    r = _step_reference()
    constant = _one(r, r - 0.07e-3)
    assert [m.steady_state_error for m in constant] == pytest.approx([0.07e-3, 0.07e-3], rel=1e-9)
    y = r - np.where(T >= 0.4 - 1e-12, 0.02e-3, 1e-3)  # 1 mm off until 0.4 s, 0.02 mm in the window
    assert _one(r, y)[0].steady_state_error == pytest.approx(0.02e-3, rel=1e-9)
    y[420] = r[420] + 0.5e-3  # one of the 50 samples 0.5 mm off on the other side: mean of |e|
    assert _one(r, y)[0].steady_state_error == pytest.approx((49 * 0.02e-3 + 0.5e-3) / 50, rel=1e-9)


def test_dither_of_an_alternating_duty():
    a = 0.03
    u = a * (-1.0) ** np.arange(len(T))
    r = _step_reference()
    first, last = _one(r, r, u)
    assert first.dither == pytest.approx(100 * 2 * a / 0.1, rel=1e-12)  # 100 samples in [0.35, 0.45)
    assert last.dither == pytest.approx(101 * 2 * a / 0.1, rel=1e-12)  # [1.15, 1.25] includes the end
    u_quiet = np.where(T < 0.35 - 1e-12, u, 0.2)  # alternating before the window, constant in it
    # only the first difference of the window, |0.2 - u(0.349 s)| = 0.2 + a, counts
    assert _one(r, r, u_quiet)[0].dither == pytest.approx((0.2 + a) / 0.1, rel=1e-12)


def test_samples_belong_to_start_inclusive_end_exclusive_segments():
    r = _step_reference()
    y = r.copy()
    y[450] += 1e-3  # the first sample of LAST, not of SEG
    first, last = _one(r, y)
    assert first.settling_time == 0.0
    assert last.settling_time == pytest.approx(0.001, abs=1e-12)
    y = r.copy()
    y[1250] += 1e-3  # t == end == stop time belongs to the last segment
    assert _one(r, y)[1].settling_time is None


def test_sine_error_peak_and_rms():
    t = np.arange(2200) * DT  # 0 ... 2.199 s
    start = 0.2
    r = 0.006 + 0.005 * np.sin(4.0 * (t - start))
    e = np.where(t >= start - 1e-12, 0.3e-3 * np.sin(2 * np.pi * 5.0 * (t - start)), 5e-3)  # 10 periods
    m = sine_metrics(t, r, r - e, start)
    assert m.peak_error == pytest.approx(0.3e-3, rel=1e-9)  # the 5 mm before start is ignored
    assert m.rms_error == pytest.approx(0.3e-3 / math.sqrt(2.0), rel=1e-9)


def test_scenario_metrics_of_a_delayed_tracker():
    sc = load_scenario("step-0-10-11-0")
    r = sc.reference_array(T)
    y = np.concatenate([np.full(10, r[0]), r[:-10]])  # follows r 10 ms late
    metrics = scenario_metrics(sc, T, r, y, np.zeros_like(T))
    assert [(m.start, m.end) for m in metrics] == [(0.05, 0.45), (0.45, 0.85), (0.85, 1.25)]
    for m in metrics:
        assert m.settling_time == pytest.approx(0.010, abs=1e-12)
        assert m.overshoot == 0.0 and m.steady_state_error == 0.0 and m.dither == 0.0


def test_scenario_metrics_of_the_sine_start_at_metrics_from():
    sc = load_scenario("sine-4rad")
    t = np.arange(3341) * DT
    r = sc.reference_array(t)
    y = r - np.where(t < 0.2 - 1e-12, 1e-3, 0.04e-3)
    m = scenario_metrics(sc, t, r, y, np.zeros_like(t))
    assert isinstance(m, SineMetrics)
    assert m.peak_error == pytest.approx(0.04e-3) and m.rms_error == pytest.approx(0.04e-3)


def test_to_mm_dict_is_json_ready():
    seg = SegmentMetrics(start=0.05, end=0.45, target=0.010, settling_time=None, overshoot=0.3e-3,
                         steady_state_error=0.02e-3, dither=np.float64(5.0))
    d = seg.to_mm_dict()
    assert d == pytest.approx({"start_s": 0.05, "end_s": 0.45, "target_mm": 10.0, "settling_time_s": None,
                               "overshoot_mm": 0.3, "steady_state_error_mm": 0.02, "dither_per_s": 5.0})
    assert json.loads(json.dumps(d))["settling_time_s"] is None
    sine = SineMetrics(peak_error=0.043e-3, rms_error=0.02e-3).to_mm_dict()
    assert sine == pytest.approx({"peak_error_mm": 0.043, "rms_error_mm": 0.02})
    assert type(d["dither_per_s"]) is float


def test_mismatched_signal_lengths_are_rejected():
    with pytest.raises(ValueError, match="one length"):
        segment_metrics(T, T, T[:-1], T, [SEG])
