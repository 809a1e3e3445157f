"""Friction that holds (issue 19 item 2): both friction models keep the actuator at rest under any net
force below break-away, break away at Fc(x1), and the exact model switches modes without chatter at
every communication step. References: the break-away level Fc(x1) by hand (eq. 36-37, 6b) and the
exact stick/slip model against the regularized default."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_fmu.plant.actuator import EXACT, REGULARIZED, ActuatorPlant
from clutch_fmu.plant.stickslip import STICK, advance_exact
from clutch_fmu.python_fmus.actuator_slave import DEFAULT_TOLERANCES
from clutch_fmu.studies.closed_loop import run_closed_loop
from clutch_fmu.studies.metrics import scenario_metrics
from clutch_fmu.studies.scenarios import load_scenario

X0 = 1.9563e-3  # m, the spring's contact point (docs: Fs = 0 below 1.956 mm)


def hand_level(x1: float) -> float:
    """Fc(x1) [N] by hand: 16 N + (2 pi / 4 mm) 0.015 N.m + 7.5e3 N/m beyond x0 (eq. 36-37, 6b)."""
    return 16.0 + 2 * math.pi / 0.004 * 0.015 + 7.5e3 * max(x1 - X0, 0.0)


def at_rest_with_net_force(params, model: str, x1: float, net: float) -> tuple[ActuatorPlant, float]:
    """A plant at rest at x1 [m] with the current (and the duty that holds it) whose thrust exceeds
    the spring by `net` [N]."""
    plant = ActuatorPlant(params, model, DEFAULT_TOLERANCES)
    m = plant.model
    current = (m.spring.force(x1) + net) / m.thrust_per_ampere
    plant.reset(x1, 0.0, current)
    return plant, m.va(current)[0] / m.battery_voltage


def release(params, model: str, step: float, stop_time: float) -> np.ndarray:
    """Positions [m] at each communication point of a release from rest at 8 mm at u = 0."""
    plant = ActuatorPlant(params, model, DEFAULT_TOLERANCES)
    plant.reset(8e-3, 0.0, 0.0)
    out = []
    for _ in range(int(round(stop_time / step))):
        plant.advance(0.0, 0.0, step)
        out.append(plant.y[0])
    return np.array(out)


def test_the_default_holds_after_a_release(params):
    """Released from 8 mm at u = 0 the spring drives the nut back until it falls below the friction
    level; from there it stays: less than 1 um (measured: 0) from 1 s to 10 s, where the former tanh
    law crept at 0.087 mm/s after 3 s. It stops where the exact model stops (3.11807 mm)."""
    x = release(params, REGULARIZED, 1e-3, 10.0)
    assert abs(x[-1] - x[999]) < 1e-6
    exact = release(params, EXACT, 1e-3, 1.0)
    assert x[999] == pytest.approx(exact[-1], abs=0.1e-6)
    model = ActuatorPlant(params).model
    assert model.spring.force(x[-1]) < hand_level(x[-1]) < model.spring.force(x[-1]) + 1.0  # just held


@pytest.mark.parametrize("model", [REGULARIZED, EXACT])
@pytest.mark.parametrize("x1", [1.0e-3, 3e-3, 8e-3, 13e-3])
def test_at_rest_below_break_away_it_stays(params, model, x1):
    """At rest with a net force of +-0.5 and +-0.9 of break-away: less than 1 um in 10 s (measured: 0;
    the tanh law crept 49 and 109 um/s at 8 mm)."""
    for fraction in (0.5, -0.5, 0.9, -0.9):
        plant, u = at_rest_with_net_force(params, model, x1, fraction * hand_level(x1))
        for _ in range(1000 if model == REGULARIZED else 10):
            plant.advance(u, 0.0, 1e-2 if model == REGULARIZED else 1.0)
        assert abs(plant.y[0] - x1) < 1e-6, (fraction, plant.y)


def test_the_default_holds_after_coming_to_rest_under_a_load(params):
    """Moving under a duty pulse, then at a duty and external load whose net force is 0.9 Fc at the
    point where it stops: once at rest it travels less than 1 um in 10 s."""
    plant, u_hold = at_rest_with_net_force(params, REGULARIZED, 8e-3, 0.0)
    for k in range(100):
        plant.advance(u_hold + (0.05 if k < 20 else 0.0), 0.0, 1e-3)
    stopped = plant.y[0]
    assert stopped > 8.05e-3 and abs(plant.y[1]) < 1e-9  # it moved, and it is at rest
    m = plant.model
    load = m.thrust_per_ampere * plant.y[2] - m.spring.force(stopped) - 0.9 * hand_level(stopped)
    for _ in range(10_000):
        plant.advance(u_hold, load, 1e-3)
    assert abs(plant.y[0] - stopped) < 1e-6


@pytest.mark.parametrize("model", [REGULARIZED, EXACT])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_break_away_at_the_friction_level(params, model, direction):
    """An external load stepped up by 0.1 N every 0.1 ms from a plant at rest at 8 mm on its holding
    current: the speed leaves 0 (both models keep it exactly 0 while sticking) in the step whose net
    force first exceeds Fc(8 mm) = 84.9 N, in the direction of the force."""
    plant, u = at_rest_with_net_force(params, model, 8e-3, 0.0)
    rate, step = 1e3, 1e-4
    k = 0
    while plant.y[1] == 0.0:
        k += 1
        plant.advance(u, -direction * rate * k * step, step)
        assert k < 2000, "no break-away"
    net_at_start = rate * k * step  # the load is the net force (the thrust balances the spring)
    assert hand_level(8e-3) < net_at_start < hand_level(8e-3) + rate * step + 1e-9
    assert abs(plant.y[0] - 8e-3) < 1e-9  # the step of the break-away has only begun to move it
    assert math.copysign(1.0, plant.y[1]) == direction


@pytest.mark.parametrize("step", [1e-4, 1e-3, 2e-3, 5e-3, 1e-2])
def test_exact_release_at_every_step_size(params, step):
    """The release from 8 mm at u = 0 (2 s) through the exact model: no error at any communication
    step (before issue 19: 'more than 10000 stick/slip switches' 0.56-0.63 s in, at 1 to 10 ms), at
    most 2 mode switches per step and 3 in all (measured 1-2: the stop, sometimes a break-away that
    turns back), the same rest position to 10 nm (3.118072 mm)."""
    plant = ActuatorPlant(params, EXACT, DEFAULT_TOLERANCES)
    plant.reset(8e-3, 0.0, 0.0)
    y, mode, total, worst = plant.y, plant.mode, 0, 0
    tol = DEFAULT_TOLERANCES
    for _ in range(int(round(2.0 / step))):
        y, mode, _, switches = advance_exact(plant.model, y, mode, 0.0, 0.0, step, tol.rtol, tol.atol)
        total, worst = total + switches, max(worst, switches)
    assert mode == STICK and y[1] == 0.0
    assert worst <= 2 and total <= 3
    assert y[0] == pytest.approx(3.118072e-3, abs=10e-9)


@pytest.mark.parametrize("name", ["step-0-10-11-0", "step-11-12"])
def test_the_default_follows_the_exact_model_in_the_closed_loop(name):
    """The default controller on a paper step scenario with each friction model: both stick where the
    loop comes to rest, so they differ by where they stick. Positions within 0.08 mm (measured 0.039
    and 0.064 mm; the tanh law: 0.023 and 0.100 mm), settling times within 2 ms (1 ms), overshoot and
    steady error within 0.07 mm (0.054 mm, step-11-12's last step)."""
    sc = load_scenario(name)
    runs = [run_closed_loop(sc, "default", friction_model=model) for model in (REGULARIZED, EXACT)]
    assert np.abs(runs[0]["position"] - runs[1]["position"]).max() < 0.08e-3
    metrics = [scenario_metrics(sc, r["time"], r["reference"], r["position"], r["u"]) for r in runs]
    for a, b in zip(*metrics, strict=True):
        assert abs(a.settling_time - b.settling_time) <= 2e-3 + 1e-9
        assert abs(a.overshoot - b.overshoot) < 0.07e-3
        assert abs(a.steady_state_error - b.steady_state_error) < 0.07e-3
