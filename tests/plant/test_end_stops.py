"""End stops (issue 19 item 1): the solver lands on a stop, the impact law, contact and its end, the
stop force, in both friction models; checked against closed forms and an independent scipy run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from clutch_fmu.errors import ClutchFmuError
from clutch_fmu.plant.actuator import DEFAULT_TOLERANCES, FRICTION_MODELS, ActuatorPlant
from clutch_fmu.plant.open_loop import run_open_loop
from clutch_fmu.plant.rodas import Rodas3, RodasState
from clutch_fmu.plant.stops import CONTACT_UPPER

STEP = 1e-3


def plant_for(params, model: str, **kwargs) -> ActuatorPlant:
    return ActuatorPlant(params, model, DEFAULT_TOLERANCES, **kwargs)


def test_rodas3_lands_on_a_bound_of_a_uniformly_accelerated_motion():
    """x'' = a from rest: the bound X is reached at sqrt(2 X / a) with speed a t (closed form). The
    step that crosses it is cut until it ends beyond X by at most atol; x is then set to X."""
    a, bound = 3.0, 0.2
    f = lambda y: (y[1], a)  # noqa: E731
    solve = lambda y, inv: (lambda r: ((r[0] + r[1] / inv) / inv, r[1] / inv))  # noqa: E731  (J = [[0,1],[0,0]])
    atol = (1e-9, 1e-9)
    state = RodasState()
    solver = Rodas3(rtol=1e-9, atol=atol)
    y, t, side = solver.integrate_bounded(f, solve, (0.0, 0.0), 1.0, state, 0, -1.0, bound)
    t_hit = math.sqrt(2.0 * bound / a)
    assert side == 1 and y[0] == bound
    # landing beyond X by <= atol: the time is late by at most atol / speed
    assert 0.0 <= t - t_hit <= atol[0] / (a * t_hit) * (1.0 + 1e-6)
    assert y[1] == pytest.approx(a * t, rel=1e-9)
    # far from the bounds nothing changes: the same numbers as without them
    free, bounded = RodasState(), RodasState()
    y_free = Rodas3(rtol=1e-9, atol=atol).integrate(f, solve, (0.0, 0.0), 0.3, free)
    y_b, t_b, side_b = Rodas3(rtol=1e-9, atol=atol).integrate_bounded(f, solve, (0.0, 0.0), 0.3, bounded, 0,
                                                                     -1.0, bound)
    assert (y_b, t_b, side_b) == (y_free, 0.3, 0) and bounded == free


@pytest.mark.parametrize("model", FRICTION_MODELS)
@pytest.mark.parametrize("u", [0.5, -0.5])
def test_inelastic_impact_rests_exactly_on_the_stop(params, model, u):
    """A held duty from rest (before the end stops this failed near 0.58 s): at every communication
    point the position lies within the stops; the plant lands on the stop, its speed 0, the stop
    force balancing thrust minus spring: F_stop = -((2 pi/h) Kt i - Fs(stop)), i = va^-1(vbat u)."""
    plant = plant_for(params, model)
    ref = run_open_loop(plant, lambda t: u, 1.0, STEP)
    stops, m = plant.stops, plant.model
    stop = stops.upper if u > 0 else stops.lower
    assert ref["position"].max() <= stops.upper and ref["position"].min() >= stops.lower
    rest = int(np.argmax(ref["position"] == stop))
    assert 0 < rest < len(ref) // 2
    assert np.all(ref["position"][rest:] == stop) and np.all(ref["velocity"][rest:] == 0.0)
    assert plant.contact == (1 if u > 0 else -1)
    i_steady = m.va.inverse(m.battery_voltage * u)
    assert plant.y[2] == pytest.approx(i_steady, rel=1e-6)
    net = m.thrust_per_ampere * plant.y[2] - m.spring.force(stop)
    assert plant.stop_force == -net and math.copysign(1.0, net) == math.copysign(1.0, u)
    assert plant.friction_force == 0.0  # in contact the stop takes the force, not the friction


@pytest.mark.parametrize("model", FRICTION_MODELS)
def test_the_stop_force_at_rest_is_the_net_driving_force_with_a_load(params, model):
    """Thrust minus spring minus load, held by the lower stop: F_stop = -(F_motor - Fs - F_load)."""
    plant = plant_for(params, model)
    run_open_loop(plant, lambda t: -0.3, 0.4, STEP, lambda t: 150.0)
    m = plant.model
    assert plant.contact == -1 and plant.y[0] == plant.stops.lower
    expected = -(m.thrust_per_ampere * plant.y[2] - m.spring.force(plant.stops.lower) - 150.0)
    assert plant.stop_force == pytest.approx(expected, rel=1e-15) and expected > 0.0


def free_flight(params):
    """No spring (external, Fs = 0), no friction, the motor decoupled (no back-EMF braking): the
    actuator coasts at constant speed."""
    return params.replace(coulomb_friction=0.0, motor_friction_torque=0.0, viscous_friction=0.0,
                          load_friction_slope=0.0, torque_constant=1e-15, back_emf_constant=1e-15,
                          stop_restitution=1.0)


def triangle(t: float, x0: float, v0: float, lower: float, upper: float) -> float:
    """Position of a point bouncing elastically between lower and upper from x0 with speed v0 > 0."""
    period = 2.0 * (upper - lower)
    s = (x0 - lower + v0 * t) % period
    return lower + (s if s <= upper - lower else period - s)


@pytest.mark.parametrize("model", FRICTION_MODELS)
def test_an_elastic_stop_reflects_the_speed(params, model):
    """e = 1, nothing else acting: v+ = -v- at each stop, the position a triangle wave (closed form)."""
    plant = plant_for(free_flight(params), model, external_spring=True)
    v0 = 0.1
    plant.reset(10e-3, v0, 0.0)
    ref = run_open_loop(plant, lambda t: 0.0, 0.5, STEP)
    lower, upper = plant.stops.lower, plant.stops.upper
    expected = [triangle(t, 10e-3, v0, lower, upper) for t in ref["time"]]
    # each impact is located with the step ending at most atol_position beyond the stop (then set onto
    # it), so each may put the triangle's phase atol_position late: three impacts, 3 atol_position
    assert np.max(np.abs(ref["position"] - expected)) <= 3 * DEFAULT_TOLERANCES.atol_position
    assert np.all(np.abs(np.abs(ref["velocity"]) - v0) < 1e-12)  # speed kept through three impacts
    assert (np.diff(np.sign(ref["velocity"])) != 0).sum() == 3  # 0.07 s, 0.26 s, 0.45 s


@pytest.mark.parametrize("model", FRICTION_MODELS)
def test_bounces_end_in_contact(params, model):
    """e = 0.8 against a held thrust: each impact throws it back at 0.8 v-; below stop_rest_speed the
    impact is inelastic, so the bounces end (no chattering) and the plant rests on the stop."""
    plant = plant_for(params.replace(stop_restitution=0.8), model)
    ref = run_open_loop(plant, lambda t: 1.0, 0.5, 1e-4)
    near = int(np.argmax(ref["position"] > plant.stops.upper - 0.1e-3))
    rest = int(np.argmax(ref["position"] == plant.stops.upper))
    assert near < rest and ref["velocity"][near:rest].min() < -0.05
    assert plant.contact == 1 and np.all(ref["velocity"][rest:] == 0.0)


@pytest.mark.parametrize("model", FRICTION_MODELS)
def test_contact_ends_when_the_current_falls_through_the_release_current(params, model):
    """At rest on the upper stop, the duty reverses: only the current moves, x3' = (vbat u - va(x3))/La,
    until the thrust no longer exceeds the spring, x3 = Fs(stop) / ((2 pi/h) Kt). The instant against
    scipy's Radau with an event on the same equation (an independent integration)."""
    plant = plant_for(params, model)
    run_open_loop(plant, lambda t: 0.5, 0.4, STEP)
    assert plant.mode == CONTACT_UPPER
    m, start = plant.model, plant.y
    u = -0.2
    i_release = m.spring.force(plant.stops.upper) / m.thrust_per_ampere
    event = lambda t, y: y[0] - i_release  # noqa: E731
    event.terminal = True
    sol = solve_ivp(lambda t, y: [(m.battery_voltage * u - m.va(y[0])[0]) / m.inductance], (0.0, 0.1),
                    [start[2]], method="Radau", rtol=1e-11, atol=1e-12, events=event)
    t_leave = float(sol.t_events[0][0])
    assert 1e-4 < t_leave < 0.01
    before, after = t_leave - 5e-6, 10e-6
    plant.advance(u, 0.0, before)
    assert plant.contact == 1 and plant.y[:2] == (plant.stops.upper, 0.0)
    plant.advance(u, 0.0, after)
    assert plant.contact == 0 and plant.stop_force == 0.0
    # the friction holds it where the stop let go (|F| below break-away), in both models (item 2)
    net = m.thrust_per_ampere * plant.y[2] - m.spring.force(plant.y[0])
    assert plant.y[0] == pytest.approx(plant.stops.upper, abs=1e-15)
    assert plant.friction_force == pytest.approx(net, rel=1e-9)


def test_a_snapshot_in_contact_continues_bit_for_bit(params):
    plant = plant_for(params, "regularized")
    run_open_loop(plant, lambda t: 1.0, 0.2, STEP)
    snap = plant.snapshot()
    assert snap["mode"] == CONTACT_UPPER
    first = run_open_loop(plant, lambda t: -0.4, 0.2, STEP)
    plant.restore(snap)
    again = run_open_loop(plant, lambda t: -0.4, 0.2, STEP)
    assert np.array_equal(first, again)


@pytest.mark.parametrize("model", FRICTION_MODELS)
def test_a_start_outside_the_stops_is_refused_and_on_a_stop_is_contact(params, model):
    plant = plant_for(params, model)
    with pytest.raises(ClutchFmuError, match="outside the end stops"):
        plant.reset(17.5e-3, 0.0, 0.0)
    plant.reset(17e-3, 0.0, 30.0)  # 2121 N of thrust against 408 N of spring: pushed into the stop
    assert plant.contact == 1 and plant.stop_force < 0.0
    plant.reset(17e-3, 0.0, 0.0)   # the spring pulls it off
    assert plant.contact == 0 and plant.stop_force == 0.0


def test_the_nominal_stroke_does_not_touch_the_stops(params):
    """The stops lie beyond every nominal scenario's travel (-1.45 ... 14.08 mm, models/actuator.toml):
    the shipped values, and Fs still positive at the upper stop."""
    assert params.stop_lower_position == -2e-3 and params.stop_upper_position == 17e-3
    assert params.stop_restitution == 0.0
    plant = plant_for(params, "regularized")
    assert plant.model.spring.force(plant.stops.upper) > 400.0
