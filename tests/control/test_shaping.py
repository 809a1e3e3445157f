"""Input-shaping filter (34) and set-point generator (docs/paper-findings.md#observer-based-default)
against their continuous models.

The continuous references are the transfer functions themselves, simulated by scipy.signal.step /
lsim on a fine grid (10 points per sample, sample instants on the grid): G (position) and s G, s^2 G
(speed, acceleration). For (34), s^2 G has a feedthrough, so lsim's value at t_k is the right-limit
with r_k applied; the jerk with r held is the proper part of s^3 G, i.e. s^3 G - wn^2 s. Tolerances
are relative to the peak magnitude of each compared signal.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal as sig

from clutch_fmu.control.setpoint import SetpointGenerator
from clutch_fmu.control.shaping import InputShapingFilter
from clutch_fmu.errors import ClutchFmuError

TS = 1e-3  # s
XI = 0.9
POLE = 130.0  # rad/s
FINE = 10  # fine-grid points per sample


def shaping_tfs(wn: float, xi: float) -> list[tuple[list[float], list[float]]]:
    """(34) and the transfer functions of y', y'' (right-limit) and y''' (input held)."""
    den = [1.0, 2.0 * xi * wn, wn * wn]
    return [([wn * wn], den), ([wn * wn, 0.0], den), ([wn * wn, 0.0, 0.0], den),
            ([-2.0 * xi * wn**3, -(wn**4), 0.0], den)]


def setpoint_tfs(p: float) -> list[tuple[list[float], np.ndarray]]:
    """p^4 / (s + p)^4 and s^k times it, k = 1..3 (all strictly proper)."""
    den = np.poly([-p] * 4)
    return [([p**4] + [0.0] * k, den) for k in range(4)]


def continuous_step(tfs, n: int, ts: float) -> np.ndarray:
    """Unit-step responses of `tfs` at t = 0, ts, ..., n ts; one column per transfer function."""
    t = np.linspace(0.0, n * ts, n * FINE + 1)
    return np.column_stack([sig.step(tf, T=t)[1][::FINE] for tf in tfs])


def continuous_zoh(tfs, r: np.ndarray, ts: float) -> np.ndarray:
    """Responses of `tfs` at the sample instants to the samples r held constant over each sample."""
    n = len(r) - 1
    t = np.linspace(0.0, n * ts, n * FINE + 1)
    u = np.append(np.repeat(r[:-1], FINE), r[-1])
    return np.column_stack([sig.lsim(tf, u, t, interp=False)[1][::FINE] for tf in tfs])


def run(filt, r) -> np.ndarray:
    return np.array([filt.update(float(x)) for x in r])


def assert_peak_close(actual: np.ndarray, expected: np.ndarray, rtol: float) -> None:
    """Column-wise |actual - expected| <= rtol * peak |expected|."""
    for j in range(expected.shape[1]):
        peak = np.max(np.abs(expected[:, j]))
        err = np.max(np.abs(actual[:, j] - expected[:, j]))
        assert err <= rtol * peak, f"output {j}: error {err:.3g} vs peak {peak:.3g}"


# ----------------------------------------------------------------------------- input shaping (34)


@pytest.mark.parametrize("wn", [280.0, 800.0])
def test_shaping_dc_gain_is_one(wn):
    f = InputShapingFilter(wn, XI, TS)
    out = run(f, np.full(1000, 0.007))
    assert out[-1, 0] == pytest.approx(0.007, rel=1e-13)
    assert abs(out[-1, 1]) < 1e-12 and abs(out[-1, 2]) < 1e-9 and abs(out[-1, 3]) < 1e-6  # ulp-level rest
    f.reset(0.004)  # at rest on a value: stays there exactly
    assert np.all(run(f, np.full(50, 0.004)) == [0.004, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("wn", [280.0, 800.0])
def test_shaping_step_matches_continuous(wn):
    n = 200
    out = run(InputShapingFilter(wn, XI, TS), np.ones(n + 1))
    assert out[0, 0] == 0.0 and out[0, 2] == wn * wn  # y_0 before r_0 acts, y''_0 right after
    assert_peak_close(out, continuous_step(shaping_tfs(wn, XI), n, TS), 1e-9)


@pytest.mark.parametrize("wn", [280.0, 800.0])
def test_shaping_sampled_sine_matches_zoh_lsim(wn):
    t = np.arange(400) * TS
    r = 0.006 + 0.005 * np.sin(4.0 * t) + 0.001 * np.sin(150.0 * t + 0.3)  # m
    f = InputShapingFilter(wn, XI, TS)
    f.reset(r[0])
    expected = continuous_zoh(shaping_tfs(wn, XI), r - r[0], TS)  # rest on r[0]: shift by it
    expected[:, 0] += r[0]
    assert_peak_close(run(f, r), expected, 1e-9)


def test_shaping_outputs_at_t_k_do_not_see_r_k():
    a, b = InputShapingFilter(280.0, XI, TS), InputShapingFilter(280.0, XI, TS)
    run(a, [0.001, 0.002])
    run(b, [0.001, 0.002])
    ya, yb = a.update(0.005), b.update(-0.005)
    assert ya[:2] == yb[:2] and ya[2] != yb[2]


def test_shaping_group_delay_is_low_frequency_phase_slope():
    f = InputShapingFilter(280.0, XI, TS)
    num, den = shaping_tfs(280.0, XI)[0]
    w = np.array([1e-3, 2e-3])
    phase = np.unwrap(np.angle(sig.freqs(num, den, worN=w)[1]))
    assert f.group_delay == pytest.approx(-(phase[1] - phase[0]) / (w[1] - w[0]), rel=1e-6)
    assert f.group_delay == pytest.approx(6.43e-3, abs=1e-5)  # docs/paper-findings.md#dropping-fdd


def test_shaping_snapshot_restore_is_bit_identical():
    r = 0.005 * np.sin(30.0 * np.arange(300) * TS) + 0.002
    f = InputShapingFilter(800.0, XI, TS)
    run(f, r[:100])
    snap = f.snapshot()
    first = run(f, r[100:])
    g = InputShapingFilter(800.0, XI, TS)
    g.restore(snap)
    f.restore(snap)
    assert np.array_equal(run(g, r[100:]), first) and np.array_equal(run(f, r[100:]), first)


@pytest.mark.parametrize("args", [(0.0, XI, TS), (-280.0, XI, TS), (math.inf, XI, TS), (280.0, 0.0, TS),
                                  (280.0, -0.5, TS), (280.0, math.nan, TS), (280.0, XI, 0.0),
                                  (280.0, XI, -TS), (280.0, XI, math.inf)])
def test_shaping_rejects_invalid_arguments(args):
    with pytest.raises(ClutchFmuError):
        InputShapingFilter(*args)


def test_shaping_restore_rejects_wrong_length():
    with pytest.raises(ClutchFmuError):
        InputShapingFilter(280.0, XI, TS).restore((0.0, 0.0, 0.0))


def test_shaping_settles_to_exact_rest_without_subnormals():
    f = InputShapingFilter(280.0, XI, TS)
    f.reset(0.01)
    run(f, np.zeros(3000))  # undisturbed, the decay would stick at a subnormal state (~1e-322)
    assert f.snapshot() == (0.0, 0.0)


# ------------------------------------------------------------------------------- set-point generator


def test_setpoint_jump_is_rest_to_rest():
    g = SetpointGenerator(POLE, TS, 1e-3)
    g.reset(0.002)
    out = run(g, np.full(500, 0.012))  # 10 mm jump at the first sample
    assert abs(out[-1, 0] - 0.012) < 1e-9
    assert abs(out[-1, 1]) < 1e-9 and abs(out[-1, 2]) < 1e-7 and abs(out[-1, 3]) < 1e-5
    assert np.all(np.diff(out[:, 0]) >= 0.0) and out[:, 0].max() <= 0.012  # monotone, no overshoot
    assert out[0, 0] == 0.002 and out[50, 0] > 0.007  # starts at t_0, moves within the settling time


def test_setpoint_step_matches_continuous():
    n = 300
    g = SetpointGenerator(POLE, TS, 1e-3)
    out = run(g, np.full(n + 1, 0.01))
    assert_peak_close(out, 0.01 * continuous_step(setpoint_tfs(POLE), n, TS), 1e-9)


def test_setpoint_derivatives_match_central_differences():
    ts = 1e-5  # s
    g = SetpointGenerator(POLE, ts, 1e-3)
    r = np.full(8000, 0.01)
    r[:100] = 0.0  # at rest, then a 10 mm jump at t = 1 ms
    out = run(g, r)
    for j in range(3):
        central = (out[2:, j] - out[:-2, j]) / (2.0 * ts)
        deriv = out[1:-1, j + 1]
        err = np.max(np.abs(central[102:] - deriv[102:]))  # away from the jump sample
        assert err <= 1e-5 * np.max(np.abs(deriv)), f"derivative {j + 1}"  # O(ts^2 p^2) ~ 3e-7 expected


def test_setpoint_smooth_reference_passes_through_exactly():
    t = np.arange(2000) * TS
    r = 0.006 + 0.005 * np.sin(4.0 * (t + 0.1))  # m, steps of at most 2e-5 m per sample
    g = SetpointGenerator(POLE, TS, 1e-3)
    g.reset(r[0])
    out = run(g, r)
    assert np.array_equal(out[:, 0], r)
    d1 = np.diff(r, prepend=r[0]) / TS
    d2 = np.diff(d1, prepend=0.0) / TS
    d3 = np.diff(d2, prepend=0.0) / TS
    np.testing.assert_allclose(out[:, 1:], np.column_stack([d1, d2, d3]), rtol=1e-12, atol=0.0)
    assert abs(out[-1, 1] - 0.02 * math.cos(4.0 * (t[-1] + 0.1))) < 1e-4  # close to the true speed


def test_setpoint_jump_during_sine_is_shaped_and_sine_passes():
    n, kj = 600, 150
    t = np.arange(n) * TS
    sine = 0.006 + 0.005 * np.sin(4.0 * t)
    r = sine + np.where(np.arange(n) >= kj, 0.01, 0.0)
    g = SetpointGenerator(POLE, TS, 1e-3)
    g.reset(sine[0])
    out = run(g, r)
    # The jump sample's whole change goes to J: S holds over that sample, J = 10 mm + that increment.
    delta = sine[kj] - sine[kj - 1]
    s = np.where(np.arange(n) >= kj, sine - delta, sine)
    s1 = np.diff(s, prepend=sine[0]) / TS
    s2 = np.diff(s1, prepend=0.0) / TS
    s3 = np.diff(s2, prepend=0.0) / TS
    shaped = np.zeros((n, 4))
    shaped[kj:] = (0.01 + delta) * continuous_step(setpoint_tfs(POLE), n - 1 - kj, TS)
    expected = shaped + np.column_stack([s, s1, s2, s3])
    assert_peak_close(out, expected, 1e-9)
    assert np.array_equal(out[:kj, 0], r[:kj])  # before the jump: pure pass-through
    assert abs(out[-1, 0] - r[-1]) < 1e-9  # after it: settled on the reference again


def test_setpoint_settles_to_exact_rest_without_subnormals():
    g = SetpointGenerator(POLE, TS, 1e-3)
    out = run(g, np.full(8000, 0.01))  # undisturbed, the decay would stick at a subnormal (~1e-321)
    assert g.snapshot()[1:5] == (0.0, 0.0, 0.0, 0.0)
    assert tuple(out[-1]) == (0.01, 0.0, 0.0, 0.0)


def test_setpoint_snapshot_restore_is_bit_identical():
    r = 0.004 + 0.002 * np.sin(8.0 * np.arange(400) * TS)
    r[120:] += 0.008  # the snapshot is taken while the jump is being shaped
    g = SetpointGenerator(POLE, TS, 1e-3)
    run(g, r[:140])
    snap = g.snapshot()
    first = run(g, r[140:])
    h = SetpointGenerator(POLE, TS, 1e-3)
    h.restore(snap)
    g.restore(snap)
    assert np.array_equal(run(h, r[140:]), first) and np.array_equal(run(g, r[140:]), first)


@pytest.mark.parametrize("args", [(0.0, TS, 1e-3), (-POLE, TS, 1e-3), (math.nan, TS, 1e-3), (POLE, 0.0, 1e-3),
                                  (POLE, -TS, 1e-3), (POLE, math.inf, 1e-3), (POLE, TS, -1e-3),
                                  (POLE, TS, math.inf), (POLE, TS, math.nan)])
def test_setpoint_rejects_invalid_arguments(args):
    with pytest.raises(ClutchFmuError):
        SetpointGenerator(*args)


def test_setpoint_restore_rejects_wrong_length():
    with pytest.raises(ClutchFmuError):
        SetpointGenerator(POLE, TS, 1e-3).restore((0.0,) * 6)


@pytest.mark.parametrize(("coefficients", "rate"), [((1.0, 2.0 * XI), 280.0), ((1.0, 2.0 * XI), 900.0),
                                                    ((1.0, 4.0, 6.0, 4.0), 130.0)])
def test_the_scaled_companion_zoh_is_the_plain_exact_zoh(coefficients, rate):
    """The one ZOH home: the filters' scaled transition (zoh.companion_zoh) is the exact discretization
    of their unscaled chain (zoh.zoh), entry by entry."""
    from clutch_fmu.control.zoh import companion_zoh, zoh

    n = len(coefficients)
    a = np.diag(np.ones(n - 1), 1)
    a[n - 1] = [-c * rate ** (n - i) for i, c in enumerate(coefficients)]
    plain, _ = zoh(a, np.zeros(n), TS)
    scaled = np.array(companion_zoh(coefficients, rate, TS))
    np.testing.assert_allclose(scaled, plain, rtol=1e-9, atol=0.0)
    assert np.abs(np.linalg.eigvals(scaled)).max() < 1.0  # a stable filter
