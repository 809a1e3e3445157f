"""The plant equations checked against hand computations from the parameters (not the code's own
helpers): spring contact point and peak, friction signs, the steady state under constant duty."""

from __future__ import annotations

import math

import pytest
from scipy.optimize import brentq

from clutch_fmu.plant.actuator import EXACT, ActuatorPlant
from clutch_fmu.plant.dynamics import ActuatorDynamics
from clutch_fmu.plant.open_loop import run_open_loop
from clutch_fmu.plant.stickslip import STICK


def spring_mm(x_mm: float) -> float:
    """Fig. 4 polynomial as printed: x in mm, N."""
    return -0.86 * x_mm**3 + 17.97 * x_mm**2 - 33.08 * x_mm + 2.38


def va_formula(i: float) -> float:
    """docs/specification.md#stand-in-parameters: va(i) = 0.15 Ohm i + 0.6 V tanh(i / 0.5 A), which the
    shipped table samples."""
    return 0.15 * i + 0.6 * math.tanh(i / 0.5)


def test_spring_contact_point_continuity_and_peak(params):
    spring = ActuatorDynamics(params).spring
    x0_mm = brentq(spring_mm, 1.0, 3.0)
    assert spring.x0 == pytest.approx(x0_mm * 1e-3, abs=1e-12)
    assert x0_mm == pytest.approx(1.956, abs=1e-3)
    assert spring.force(spring.x0 - 1e-9) == 0.0
    assert abs(spring.force(spring.x0 + 1e-9)) < 1e-3  # continuous at x0: no jump
    assert spring.force(0.5e-3) == 0.0                  # polynomial negative there: clamped
    peak_mm = brentq(lambda x: -2.58 * x**2 + 35.94 * x - 33.08, 5, 17)  # eq. (35) = 0
    assert peak_mm == pytest.approx(12.94, abs=0.01)
    assert spring.force(peak_mm * 1e-3) == pytest.approx(spring_mm(peak_mm), rel=1e-12)
    assert spring.force(peak_mm * 1e-3) == pytest.approx(720.0, abs=1.0)
    assert spring.stiffness(8e-3) == pytest.approx((-2.58 * 64 + 35.94 * 8 - 33.08) * 1e3, rel=1e-9)


def test_friction_sign_and_level(params):
    model = ActuatorDynamics(params)
    fr = model.friction
    coulomb = 16.0 + 2 * math.pi / 0.004 * 0.015  # nut + motor share (6b): 39.56 N
    assert fr.level(1e-3) == pytest.approx(coulomb, rel=1e-12)
    assert fr.level(10e-3) == pytest.approx(coulomb + 7.5e3 * (10e-3 - model.spring.x0), rel=1e-12)
    for x1 in (1e-3, 10e-3):
        for v in (0.01, 0.1):
            expected = fr.level(x1) + 190.0 * v
            assert fr.exact(x1, v) == pytest.approx(expected, rel=1e-12)
            assert fr.exact(x1, -v) == pytest.approx(-expected, rel=1e-12)
            for net in (-300.0, 0.0, 300.0):  # slipping (|x2| >= 100 v_eps): the Coulomb law exactly
                assert fr.regularized(x1, v, net) == pytest.approx(expected, rel=1e-12)
                assert fr.regularized(x1, -v, net) == pytest.approx(-expected, rel=1e-12)
    level = fr.level(5e-3)
    for net in (-0.99 * level, 0.0, 0.5 * level):  # at rest within break-away: it holds F_net
        assert fr.regularized(5e-3, 0.0, net) == net
    assert fr.regularized(5e-3, 0.0, 1.01 * level) == level  # beyond: Fc
    assert fr.regularized(5e-3, 0.0, -1.01 * level) == -level


@pytest.mark.parametrize("y,load", [
    ((8e-3, 2e-4, 6.0), 0.0),        # slipping forward
    ((8e-3, -3e-3, 6.0), 0.0),       # slipping backward
    ((8e-3, 1e-6, 6.5), 0.0),        # sticking: |F_net + (Fc/v_eps) x2| < Fc
    ((8e-3, 0.0, 2.0), -300.0),      # at rest, sticking with an external load
])
def test_jacobian_matches_finite_differences(params, y, load):
    model = ActuatorDynamics(params)
    j21, j22, j23, j32, j33 = model.jacobian(y, load)
    eps = (1e-9, 1e-9, 1e-7)

    def column(k):
        lo, hi = list(y), list(y)
        lo[k] -= eps[k]
        hi[k] += eps[k]
        f_lo, f_hi = model.derivatives(tuple(lo), 0.2, load), model.derivatives(tuple(hi), 0.2, load)
        return [(a - b) / (2 * eps[k]) for a, b in zip(f_hi, f_lo, strict=True)]

    c1, c2, c3 = column(0), column(1), column(2)
    assert (c1[0], c2[0], c3[0], c1[2]) == pytest.approx((0.0, 1.0, 0.0, 0.0), abs=1e-6)  # tridiagonal
    assert c1[1] == pytest.approx(j21, rel=1e-5, abs=1e-6)
    assert c2[1] == pytest.approx(j22, rel=1e-5)
    assert c3[1] == pytest.approx(j23, rel=1e-6, abs=1e-9)
    assert c2[2] == pytest.approx(j32, rel=1e-6)
    assert c3[2] == pytest.approx(j33, rel=1e-5)


def hand_steady_state(u: float) -> tuple[float, float]:
    """Current from the current law va(i) = vbat u (x2 = 0), position from Fs(x1) = (2 pi/h) Kt i."""
    current = brentq(lambda i: va_formula(i) - 12.0 * u, 0.0, 100.0)
    thrust = 2 * math.pi / 0.004 * 0.045 * current
    x_mm = brentq(lambda x: spring_mm(x) - thrust, 1.956, 12.94)
    return current, x_mm * 1e-3


def test_steady_state_without_friction_is_the_force_balance(params):
    frictionless = params.replace(coulomb_friction=0.0, motor_friction_torque=0.0, load_friction_slope=0.0)
    plant = ActuatorPlant(frictionless)
    rows = run_open_loop(plant, lambda t: 0.15, stop_time=8.0, step=0.01)
    current, position = hand_steady_state(0.15)
    assert current == pytest.approx(8.0, abs=0.01)  # 0.15*8 + 0.6 = 1.8 V
    assert rows["current"][-1] == pytest.approx(current, abs=2e-3)
    assert rows["position"][-1] == pytest.approx(position, abs=2e-6)
    assert abs(rows["velocity"][-1]) < 1e-6


def test_exact_friction_creeps_to_the_band_edge_then_sticks(params):
    """Under constant duty the drive decays smoothly to the break-away level (an overdamped creep
    towards the band edge); lowering the duty puts it inside the band and the mechanism sticks."""
    plant = ActuatorPlant(params, EXACT)
    rows = run_open_loop(plant, lambda t: 0.15 if t < 1.5 else 0.13, stop_time=2.0, step=0.01)
    before = rows[150]  # t = 1.5 s, still at duty 0.15
    current, frictionless_position = hand_steady_state(0.15)
    net = 2 * math.pi / 0.004 * 0.045 * before["current"] - spring_mm(before["position"] * 1e3)
    level = 39.56 + 7.5e3 * (before["position"] - 1.9563e-3)
    assert 0.0 < before["velocity"] < 5e-4
    assert net == pytest.approx(level, abs=0.5)            # at the edge of the stick band
    assert before["position"] < frictionless_position - 1e-3  # friction holds it well short

    x1, x2, x3 = plant.y
    assert plant.mode == STICK and x2 == 0.0
    assert x3 == pytest.approx(hand_steady_state(0.13)[0], abs=2e-3)
    net = 2 * math.pi / 0.004 * 0.045 * x3 - spring_mm(x1 * 1e3)
    assert abs(net) < 39.56 + 7.5e3 * (x1 - 1.9563e-3)
    assert plant.friction_force == pytest.approx(net, abs=0.05)  # the holding force balances the drive


def test_an_external_spring_arrives_through_the_load(params):
    """external_spring leaves Fs(x1) out of (5b): at rest at 8 mm on the holding current, the plant
    with its own spring stays; with the spring external and no load it runs away towards release;
    with the spring's force given as load_force (a driveline's release force, held per 0.1 ms step)
    it follows the internal-spring plant to within a few micrometres over a duty pulse."""
    x = 8e-3
    own = ActuatorDynamics(params)
    hold = own.spring.force(x) / own.thrust_per_ampere
    u_hold = (params.voltage_map(hold)[0]) / params.battery_voltage
    internal = ActuatorPlant(params)
    alone = ActuatorPlant(params, external_spring=True)
    fed = ActuatorPlant(params, external_spring=True)
    for plant in (internal, alone, fed):
        plant.reset(x, 0.0, hold)
    assert alone.model.spring.force(x) == 0.0 and alone.model.spring.x0 == own.spring.x0
    step = 1e-4
    worst = 0.0
    for k in range(3000):  # 0.3 s: hold, a 0.1 s release pulse, hold again
        u = u_hold + (0.1 if 1000 <= k < 2000 else 0.0)
        internal.advance(u, 0.0, step)
        alone.advance(u, 0.0, step)
        fed.advance(u, own.spring.force(fed.y[0]), step)
        worst = max(worst, abs(fed.y[0] - internal.y[0]))
        if k == 999:
            assert abs(internal.y[0] - x) < 2e-6  # held by its own spring
            assert alone.y[0] > x + 1e-3  # nothing holds it back
    print(f"external spring fed as load: worst position difference {worst * 1e6:.3f} um")
    assert worst < 5e-6, worst
    assert internal.spring_force > 0.0 and fed.spring_force == 0.0
