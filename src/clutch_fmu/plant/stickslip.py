"""Exact stick/slip (Karnopp) integration of the actuator, the accuracy reference for friction.

Three modes: slip forward (+1), slip backward (-1), stick (0); with end stops (`stops.py`) also
resting on the upper (+2) or lower (-2) stop. In slip, Ff = +-Fc(x1) + b x2 and
the solver stops at x2 = 0; in stick, x1 and x2 are frozen (x2 = 0) and the solver stops when the
driving force |F_net| = |motor - spring - load| reaches the break-away level Fc(x1). At each stop
`choose_mode` picks the mode on the forces there: stick while |F_net| <= Fc, else slip towards F_net;
on the boundary |F_net| = Fc itself (where a located break-away leaves it, either side by rounding) by
the direction F_net moves. The events sit a little past their points (`BOUNDARY`, `SPEED_OFFSET`), so a
mode cannot switch again at the instant it was entered: issue 19's chatter (10000 switches at one
instant, 0.56 s into a release, at 1 to 10 ms steps) came from a slip begun at zero speed whose own
zero-speed event fired at its first point. Integration by scipy's solve_ivp (DOP853) with terminal
events: a well-kept event locator, where speed matters less than exactness.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import IntegrationError
from .dynamics import ActuatorDynamics
from .stops import EndStops, contact_side, impact, pushes_into

STICK, FORWARD, BACKWARD = 0, 1, -1
MAX_SWITCHES = 10_000  # per call: more means the mode logic chatters (Zeno), which is a bug


BOUNDARY = 1e-9  # relative offset of the break-away events beyond Fc, far above rounding (1e-16)
SPEED_OFFSET = 1e-12  # m/s: the end-of-slip events fire this far past zero speed
STICK_FORCE_TOL = 1e-3  # N: absolute tolerance on the motor force while sticking (via the current)


def choose_mode(model: ActuatorDynamics, x1: float, x3: float, load: float, u: float = 0.0) -> int:
    """Mode at zero speed: slip in the direction of the driving force if it exceeds Fc, else stick.

    On the boundary (|F_net| within 2 BOUNDARY * Fc of Fc, where the break-away events put it) slip
    only if F_net moves outwards:
    dF_net/dt = (2 pi/h) Kt x3' at x2 = 0, x3' from (5c) with duty u.
    """
    net = model.thrust_per_ampere * x3 - model.spring.force(x1) - load
    level = model.friction.level(x1)
    margin = 2.0 * BOUNDARY * level
    if abs(abs(net) - level) <= margin:
        rate = model.thrust_per_ampere * (model.battery_voltage * u - model.va(x3)[0]) / model.inductance
        if net > 0.0 and rate > 0.0:
            return FORWARD
        if net < 0.0 and rate < 0.0:
            return BACKWARD
        return STICK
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
        entered = choose_mode(model, y[0], y[2], load, u)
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

    # Events sit just beyond the points they detect (SPEED_OFFSET past zero speed, BOUNDARY * Fc past
    # the break-away level), so a mode entered exactly at its own switching point cannot find a root
    # at its first instant: the solver has to move before the next switch.
    def stop_forward(_t, s):
        return s[1] + SPEED_OFFSET

    def stop_backward(_t, s):
        return s[1] - SPEED_OFFSET

    def breakaway_forward(_t, s):
        level = fr.level(s[0])
        return k_f * s[2] - spring.force(s[0]) - load - level * (1.0 + BOUNDARY)

    def breakaway_backward(_t, s):
        level = fr.level(s[0])
        return -(k_f * s[2] - spring.force(s[0]) - load) - level * (1.0 + BOUNDARY)

    # end stops (issue 19 item 1): slip reaches a stop; contact ends, or sticking on a stop turns
    # into contact, when the driving force changes sign
    inf = float("inf")
    lower, upper = (stops.lower, stops.upper) if stops is not None else (-inf, inf)

    def hit_upper(_t, s):
        return s[0] - upper

    def hit_lower(_t, s):
        return s[0] - lower

    def into_stop(_t, s):  # side * F: rises through 0 when F turns into the stop, falls when it leaves
        return side * (k_f * s[2] - spring.force(s[0]) - load)

    for ev in (stop_forward, stop_backward, breakaway_forward, breakaway_backward, hit_upper, hit_lower,
               into_stop):
        ev.terminal = True
    stop_forward.direction = -1.0
    stop_backward.direction = 1.0
    breakaway_forward.direction = 1.0
    breakaway_backward.direction = 1.0
    hit_upper.direction = 1.0
    hit_lower.direction = -1.0
    side = 0

    # while sticking, the current decides the break-away through F_net = (2 pi/h) Kt x3 - ...: hold it
    # to STICK_FORCE_TOL in force, or the solver's own ripple (about atol) breaks away at random
    stick_atol = (atol[0], atol[1], min(atol[2], STICK_FORCE_TOL / k_f))
    t, nfev, switches = 0.0, 0, 0
    state = np.array(y, dtype=float)
    while t < span:
        side = contact_side(mode)
        held = mode == STICK or side != 0  # x1, x2 frozen: sticking, or resting on a stop
        if held:
            if abs(stick_rhs(t, state)[2]) * (span - t) * k_f <= 1e-9 * STICK_FORCE_TOL:
                # the current at its fixed point (within 1e-12 N of thrust over the rest of the
                # step): nothing moves until span. Integrating on, scipy's error norm underflows to
                # 0/0 (x3 ~ 1e-160 A after a release at u = 0)
                break
        if side:  # resting on a stop: the event is F pulling away
            into_stop.direction = -1.0
            rhs, events = stick_rhs, (into_stop,)
        elif mode == STICK:  # on a stop, F turning into it starts contact
            side = 0 if stops is None else stops.side_at(float(state[0]))
            into_stop.direction = 1.0
            rhs, events = stick_rhs, (breakaway_forward, breakaway_backward, *((into_stop,) if side else ()))
        else:
            rhs, events = slip_rhs(mode), ((stop_forward, hit_upper) if mode == FORWARD else
                                           (stop_backward, hit_lower))
        sol = solve_ivp(rhs, (t, span), state, method="DOP853", rtol=rtol,
                        atol=stick_atol if held else atol, events=events)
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
        if contact_side(mode):  # F pulls away from the stop: stick there, or slip away
            mode = choose_mode(model, state[0], state[2], load, u)
            continue
        if mode == STICK and side and len(sol.t_events[2]):  # sticking on a stop, F turned into it
            mode = 2 * side
            continue
        if mode != STICK and len(sol.t_events[1]):  # reached the stop ahead: the impact law
            hit = mode
            after, bounced = impact(stops, hit, (float(state[0]), float(state[1]), float(state[2])))
            state = np.array(after, dtype=float)
            mode = -hit if bounced else 2 * hit if pushes_into(model, hit, after[0], after[2], load) else \
                choose_mode(model, after[0], after[2], load, u)
            continue
        if mode != STICK:
            state[1] = 0.0
        # at the break-away point: slip in the event's direction unless F_net turns back at once;
        # at the end of a slip: stick unless F_net is beyond the level
        mode = choose_mode(model, state[0], state[2], load, u)
    return (float(state[0]), float(state[1]), float(state[2])), mode, nfev, switches
