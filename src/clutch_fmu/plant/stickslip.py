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
) -> tuple[tuple[float, float, float], int, int, int]:
    """Integrate over `span` s with held u, load. Returns (y, mode, rhs evaluations, mode switches)."""
    spring, fr, va = model.spring, model.friction, model.va
    k_f, k_e, m, la, vbat = (model.thrust_per_ampere, model.emf_per_speed, model.equivalent_mass,
                             model.inductance, model.battery_voltage)
    if mode == STICK or y[1] == 0.0:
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

    for ev in (zero_speed, breakaway_forward, breakaway_backward):
        ev.terminal = True
    breakaway_forward.direction = 1.0
    breakaway_backward.direction = 1.0

    t, nfev, switches = 0.0, 0, 0
    state = np.array(y, dtype=float)
    while t < span:
        if mode == STICK:
            rhs, events = stick_rhs, (breakaway_forward, breakaway_backward)
        else:
            zero_speed.direction = -1.0 if mode == FORWARD else 1.0
            rhs, events = slip_rhs(mode), (zero_speed,)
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
        if mode == STICK:
            # break away in the direction of the event that fired
            mode = FORWARD if len(sol.t_events[0]) else BACKWARD
        else:
            state[1] = 0.0
            mode = choose_mode(model, state[0], state[2], load)
    return (float(state[0]), float(state[1]), float(state[2])), mode, nfev, switches
