"""Linear analysis of the sampled closed loop (control/analysis.py) against docs/paper-findings.md
(sections fourfold pole, dropping fDD, the printed law oscillates) and against small-signal simulations
of the actual `TripleStepController` + `ActuatorPlant`.

The simulations run without ADC and with every Coulomb term of the plant and of the controller's model
zeroed (coulomb_friction, motor_friction_torque and load_friction_slope, which adds a Coulomb level of
45 N at 8 mm): at 0.05 mm amplitude stick/slip dominates otherwise and no linear model applies (with
friction, the paper variant started 0.05 mm off sits at -1.4 x that offset after 1 s, linear: +0.12).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import curve_fit

from clutch_fmu.cli import main
from clutch_fmu.control.analysis import (
    closed_loop_poles,
    continuous_error_poles,
    nominal_error_polynomial,
    observer_model,
    zoh,
)
from clutch_fmu.control.settings import VARIANTS, load_controller
from clutch_fmu.control.shaping import InputShapingFilter
from clutch_fmu.control.triple_step import TripleStepController
from clutch_fmu.errors import ParameterError
from clutch_fmu.plant.actuator import ActuatorPlant, SolverTolerances

X = 8e-3          # m, operating point
OFFSET = 5e-5     # m, 0.05 mm small signal


@pytest.fixture(scope="module")
def settings():
    return load_controller()


@pytest.fixture(scope="module")
def linear_settings(settings):
    """No ADC, no Coulomb friction anywhere (plant and controller model): the small-signal check."""
    plant = settings.plant.replace(coulomb_friction=0.0, motor_friction_torque=0.0, load_friction_slope=0.0)
    return replace(settings, adc=replace(settings.adc, enabled=False)).with_plant(plant)


def model_a1_a2(settings):
    ctrl = TripleStepController(settings, "paper")
    return ctrl.model.a1(X, 0.0), ctrl.model.a2()


# -- continuous nominal error dynamics (docs/paper-findings.md#dropping-fdd) -----------------------
def test_gains_45_with_fdd_place_the_error_dynamics_at_minus_100(settings):
    gains = settings.variants["paper"]
    a1, a2 = model_a1_a2(settings)
    c = nominal_error_polynomial(gains, a1, a2, full=True)
    np.testing.assert_allclose(c, [1.0, 400.0, 6e4, 4e6, 1e8], rtol=1e-12)      # (s + 100)^4
    # a 4-fold root: p and its first three derivatives vanish at -100 (relative to their scale)
    poly = np.poly1d(c)
    for order in range(4):
        d = poly.deriv(order) if order else poly
        scale = np.polyval(np.abs(d.coeffs), 100.0)
        assert abs(d(-100.0)) < 1e-6 * scale
    # numerically the roots of a 4-fold root are only good to ~eps^(1/4): 1e-4 relative
    roots = continuous_error_poles(gains, a1, a2, full=True)
    np.testing.assert_allclose(roots, -100.0, rtol=1e-3)


def test_dropping_fdd_makes_the_nominal_error_dynamics_unstable(settings):
    gains = settings.variants["paper"]
    a1, a2 = model_a1_a2(settings)
    c = nominal_error_polynomial(gains, a1, a2, full=False)
    assert c[1] == pytest.approx(-a2) and 1.4 < c[1] < 1.6                   # -A2 ~ 1.5 1/s
    np.testing.assert_allclose(c[2:], [6e4, 4e6, 1e8], rtol=1e-12)
    roots = continuous_error_poles(gains, a1, a2, full=False)
    unstable = roots[roots.real > 0.0]
    assert len(unstable) == 2
    s = unstable[unstable.imag > 0.0][0]
    assert s.real == pytest.approx(32.0, rel=0.03) and s.imag == pytest.approx(248.0, rel=0.03)


# -- the sampled loop ---------------------------------------------------------------------------
def test_default_is_well_damped(settings):
    loop = closed_loop_poles(settings, "default", X)
    assert len(loop.poles) == 3 + 5
    assert all(p.stable for p in loop.poles)
    assert min(p.damping for p in loop.poles) > 0.5               # measured 0.617 (91.8 rad/s)
    assert loop.least_damped().frequency == pytest.approx(91.8, rel=0.05)


def test_paper_is_lightly_damped_near_the_simulated_52_rad_s(settings):
    pair = closed_loop_poles(settings, "paper", X).least_damped()
    assert pair.stable
    assert 0.03 < pair.damping < 0.08                            # measured 0.057
    # measured 50.6 (docs/paper-findings.md#the-printed-law-oscillates)
    assert 48.0 < pair.frequency < 53.0


def test_filter_lag_decides(settings):
    # omega_n = 900, (s + 130)^4: the same law (39)-(40) is well damped (measured least damping 0.495);
    # fDD kept at omega_n = 280 is unstable (71 Hz)
    filtered = closed_loop_poles(settings, "filtered", X)
    assert all(p.stable and p.damping > 0.4 for p in filtered.poles)
    full = closed_loop_poles(settings, "full", X).least_damped()
    assert not full.stable and full.damping < 0.0
    assert 430.0 < full.frequency < 460.0


def test_linear_pieces_are_the_controllers_own(settings):
    ctrl = TripleStepController(settings, "default")
    ad, _ = zoh(*observer_model(ctrl.model, settings.observer.linearization_position,
                                settings.plant.battery_voltage), settings.sample_time)
    np.testing.assert_allclose(ad, ctrl.observer.transition, rtol=1e-12, atol=1e-15)
    # one exact ZOH step of the filter (34) from a unit state, input 0
    gains = settings.variants["paper"]
    f = InputShapingFilter(gains.omega_n, gains.xi, settings.sample_time)
    f.restore((1.0, 0.0))
    f.update(0.0)
    w = gains.omega_n
    step = expm(np.array([[0.0, 1.0], [-w * w, -2.0 * gains.xi * w]]) * settings.sample_time)
    np.testing.assert_allclose(f.snapshot(), step[:, 0], rtol=1e-12)


def test_unknown_variant_is_rejected(settings):
    with pytest.raises(ParameterError, match="default, paper, full, filtered"):
        closed_loop_poles(settings, "pid", X)


# -- against the nonlinear loop --------------------------------------------------------------------
def simulate(settings, variant: str, samples: int, offset: float = 0.0, step: float = 0.0,
             tolerances: SolverTolerances | None = None) -> np.ndarray:
    """x1 - X [m] at the samples: plant started `offset` away from the controller's rest at X, or a
    reference step of `step` [m] at t = 0."""
    plant = ActuatorPlant(settings.plant, tolerances=tolerances)
    model = plant.model
    current = model.spring.force(X) / model.thrust_per_ampere
    ctrl = TripleStepController(settings, variant)
    ctrl.reset(X, X, current)
    plant.reset(X + offset, 0.0, current)
    out = np.zeros(samples)
    for k in range(samples):
        x1, _, x3 = plant.y
        out[k] = x1 - X
        u = ctrl.sample(X + step, x1, x3, settings.plant.battery_voltage)
        plant.advance(u, 0.0, settings.sample_time)
    return out


@pytest.mark.parametrize(("variant", "offset", "samples", "tolerance"), [
    ("paper", OFFSET, 1000, 1e-3),       # measured 3e-5
    ("filtered", OFFSET, 1000, 1e-3),    # measured 5e-5
    ("default", OFFSET, 1000, 0.08),     # measured 0.052: the substep prediction against its linear model
    ("full", 1e-6, 500, 0.01),           # measured 0.0014; grows 4x in 0.5 s (at 50 um the current swings
])                                       # to 0 A, where the va slope jumps, and a limit cycle takes over
def test_linear_loop_matches_the_simulated_one(linear_settings, variant, offset, samples, tolerance):
    """Initial offset of the plant: max |x1 - x1_linear| relative to the offset."""
    loop = closed_loop_poles(linear_settings, variant, X)
    state = np.zeros(len(loop.states))
    state[0] = offset
    linear = np.zeros(samples)
    for k in range(samples):
        linear[k] = state[0]
        state = loop.matrix @ state
    tight = SolverTolerances(atol_position=1e-12, atol_velocity=1e-9, atol_current=1e-7)
    simulated = simulate(linear_settings, variant, samples, offset=offset, tolerances=tight)
    assert np.max(np.abs(simulated - linear)) < tolerance * offset


def test_paper_step_oscillates_at_the_least_damped_pole(linear_settings):
    """0.05 mm reference step: a damped cosine fitted to the error after 0.3 s (the faster modes have
    decayed by then) has the pole's frequency within 2 % and decay rate within 10 % (measured 0.03 %
    and 0.5 %)."""
    pair = closed_loop_poles(linear_settings, "paper", X).least_damped()
    x = simulate(linear_settings, "paper", 2000, step=OFFSET)
    t = np.arange(x.size) * linear_settings.sample_time
    late = t >= 0.3
    error = OFFSET - x[late]
    assert np.max(np.abs(error)) > 0.2 * OFFSET                 # still oscillating at 0.3 s

    def damped(t, a, decay, w, phase):
        return a * np.exp(-decay * t) * np.cos(w * t + phase)

    (_, decay, w, _), _ = curve_fit(damped, t[late], error, p0=(OFFSET, 3.0, 50.0, 0.0))
    assert w == pytest.approx(pair.s.imag, rel=0.02)
    assert decay == pytest.approx(-pair.s.real, rel=0.10)


# -- command line ---------------------------------------------------------------------------------
def test_cli_prints_a_pole_table(capsys):
    assert main(["analyze", "--variant", "paper", "--position", "8"]) == 0
    out = capsys.readouterr().out
    assert "variant 'paper' at 8 mm" in out and "variant 'default'" not in out
    assert "|s| [rad/s]" in out and "damping" in out
    assert "lightly damped" in out                              # the ~50 rad/s pair
    assert "least damped: 50.6 rad/s" in out
    assert "+32.00" in out and "+248.14j" in out and "UNSTABLE" in out   # nominal, without fDD


def test_cli_defaults_to_all_variants(capsys):
    assert main(["analyze"]) == 0
    out = capsys.readouterr().out
    for variant in VARIANTS:
        assert f"variant '{variant}' at 8 mm" in out


def test_cli_rejects_an_unknown_variant(capsys):
    assert main(["analyze", "--variant", "paper", "bogus"]) == 2
    err = capsys.readouterr().err
    assert "unknown variant(s) bogus" in err and "default, paper, full, filtered" in err
