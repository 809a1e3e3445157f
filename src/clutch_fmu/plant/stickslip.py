"""Exact stick/slip (Karnopp) integration of the actuator, the accuracy reference for friction.

Three modes: slip forward (+1), slip backward (-1), stick (0). In slip, Ff = +-Fc(x1) + b x2 and
the solver stops at x2 = 0; in stick, x1 and x2 are frozen (x2 = 0) and the solver stops when the
driving force |motor - spring - load| reaches the break-away level Fc(x1). At each stop the mode is
chosen anew. Integration by scipy's solve_ivp (DOP853) with terminal events: a well-kept event
locator, where speed matters less than exactness.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import IntegrationError
from .dynamics import ActuatorDynamics
from .stops import EndStops, contact_side, impact, pushes_into

STICK, FORWARD, BACKWARD = 0, 1, -1
MAX_SWITCHES = 10_000  # per call: more means the mode logic chatters (Zeno), which is a bug


def choose_mode(model: ActuatorDynamics, x1: float, x3: float, load: float) -> int:
    """Mode at zero speed: slip in the direction of the driving force if it exceeds Fc, else stick."""
    net = model.thrust_per_ampere * x3 - model.spring.force(x1) - load
    level = model.friction.level(x1)
    if net > level:
        return FORWARD
    if net < -level:
        return BACKWARD
    return STICK


def holding_force(model: ActuatorDynamics, y, load: float) -> float:
    """Friction force [N] that holds a sticking mechanism: it balances the driving force."""
    return model.thrust_per_ampere * y[2] - model.spring.force(y[0]) - load


def advance_exact(
    model: ActuatorDynamics,
    y: tuple[float, float, float],
    mode: int,
    u: float,
    load: float,
    span: float,
    rtol: float,
    atol: tuple[float, float, float],
    stops: EndStops | None = None,
) -> tuple[tuple[float, float, float], int, int, int]:
    """Integrate over `span` s with held u, load. Returns (y, mode, rhs evaluations, mode switches).

    With `stops` (`stops.py`): slip ends at a stop by the impact law; at rest on a stop the plant is
    in contact (mode +-2) while the driving force pushes into it, and sticks when it pulls away."""
    spring, fr, va = model.spring, model.friction, model.va
    k_f, k_e, m, la, vbat = (model.thrust_per_ampere, model.emf_per_speed, model.equivalent_mass,
                             model.inductance, model.battery_voltage)
    if contact_side(mode) == 0 and (mode == STICK or y[1] == 0.0):
        entered = choose_mode(model, y[0], y[2], load)
        if mode == STICK or entered == STICK:
            mode = entered
            if mode == STICK:
                y = (y[0], 0.0, y[2])

    def slip_rhs(direction):
        def rhs(_t, s):
            x1, x2, x3 = s
            ff = direction * fr.level(x1) + fr.viscous * x2
            return (x2, (k_f * x3 - spring.force(x1) - ff - load) / m,
                    (vbat * u - k_e * x2 - va(x3)[0]) / la)
        return rhs

    def stick_rhs(_t, s):
        return (0.0, 0.0, (vbat * u - va(s[2])[0]) / la)

    def zero_speed(_t, s):
        return s[1]

    def breakaway_forward(_t, s):
        return k_f * s[2] - spring.force(s[0]) - load - fr.level(s[0])

    def breakaway_backward(_t, s):
        return -(k_f * s[2] - spring.force(s[0]) - load) - fr.level(s[0])

    # end stops (issue 19 item 1): slip reaches a stop; contact ends, or sticking on a stop
    # turns into contact, when the driving force changes sign
    inf = float("inf")
    lower, upper = (stops.lower, stops.upper) if stops is not None else (-inf, inf)

    def hit_upper(_t, s):
        return s[0] - upper

    def hit_lower(_t, s):
        return s[0] - lower

    def into_stop(_t, s):  # side * F: rises through 0 when F turns into the stop, falls when it leaves
        return side * (k_f * s[2] - spring.force(s[0]) - load)

    for ev in (zero_speed, breakaway_forward, breakaway_backward, hit_upper, hit_lower, into_stop):
        ev.terminal = True
    breakaway_forward.direction = 1.0
    breakaway_backward.direction = 1.0
    hit_upper.direction = 1.0
    hit_lower.direction = -1.0
    side = 0

    t, nfev, switches = 0.0, 0, 0
    state = np.array(y, dtype=float)
    while t < span:
        side = contact_side(mode)
        if side:
            into_stop.direction = -1.0
            rhs, events = stick_rhs, (into_stop,)
        elif mode == STICK:
            side = 0 if stops is None else stops.side_at(float(state[0]))
            into_stop.direction = 1.0
            rhs, events = stick_rhs, (breakaway_forward, breakaway_backward, *((into_stop,) if side else ()))
        else:
            zero_speed.direction = -1.0 if mode == FORWARD else 1.0
            rhs, events = slip_rhs(mode), (zero_speed, hit_upper if mode == FORWARD else hit_lower)
        sol = solve_ivp(rhs, (t, span), state, method="DOP853", rtol=rtol, atol=atol, events=events)
        nfev += sol.nfev
        if sol.status < 0:
            raise IntegrationError(f"stick/slip integration failed: {sol.message}")
        state = sol.y[:, -1].copy()
        t = float(sol.t[-1])
        if sol.status == 0:
            break
        switches += 1
        if switches > MAX_SWITCHES:
            raise IntegrationError(f"more than {MAX_SWITCHES} stick/slip switches in one step")
        if contact_side(mode):  # the driving force pulls away from the stop: stick there
            state[1] = 0.0
            mode = choose_mode(model, state[0], state[2], load)
        elif mode == STICK and side and len(sol.t_events[2]):  # sticking on a stop, pushed into it
            mode = 2 * side
        elif mode == STICK:
            # break away in the direction of the event that fired
            mode = FORWARD if len(sol.t_events[0]) else BACKWARD
        elif len(sol.t_events[1]):  # reached the stop in the direction of travel: the impact law
            hit = mode
            after, bounced = impact(stops, hit, (float(state[0]), float(state[1]), float(state[2])))
            state = np.array(after, dtype=float)
            mode = -hit if bounced else 2 * hit if pushes_into(model, hit, after[0], after[2], load) else \
                choose_mode(model, after[0], after[2], load)
        else:
            state[1] = 0.0
            mode = choose_mode(model, state[0], state[2], load)
    return (float(state[0]), float(state[1]), float(state[2])), mode, nfev, switches
