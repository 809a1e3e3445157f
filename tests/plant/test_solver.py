"""The variable-step solver: its order, its stability, step-size independence of the plant, and the
regularized friction against the exact stick/slip reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from clutch_fmu.plant.actuator import EXACT, ActuatorPlant, SolverTolerances
from clutch_fmu.plant.open_loop import run_open_loop
from clutch_fmu.plant.rodas import Rodas3, RodasState
from clutch_fmu.plant.stickslip import STICK
from clutch_fmu.python_fmus.actuator_slave import DEFAULT_TOLERANCES


def _pendulum_solver(y, a):
    """(I a - J)^-1 for y'' = -sin y - 0.1 y', by Cramer's rule."""
    m11, m12, m21, m22 = a, -1.0, math.cos(y[0]), a + 0.1
    det = m11 * m22 - m12 * m21
    return lambda r: ((m22 * r[0] - m12 * r[1]) / det, (-m21 * r[0] + m11 * r[1]) / det)


def test_rodas3_is_third_order_and_l_stable():
    f = lambda y: (y[1], -math.sin(y[0]) - 0.1 * y[1])  # noqa: E731
    ref = solve_ivp(lambda t, y: f(y), (0, 2), [1.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    errors = []
    for n in (20, 40, 80):  # fixed steps: tolerance never binds, growth capped
        solver = Rodas3(rtol=1e9, atol=(1e9, 1e9), max_step=2.0 / n, max_factor=1.0)
        state = RodasState(next_step=2.0 / n)
        y = solver.integrate(f, _pendulum_solver, (1.0, 0.0), 2.0, state)
        assert state.stats.steps == n
        errors.append(abs(y[0] - ref[0]))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert orders == pytest.approx([3.0, 3.0], abs=0.15)
    z = -1e6  # y' = z y over one step of 1 s: an L-stable method damps it to ~0
    one = Rodas3(rtol=1e9, atol=(1e9,), max_step=1.0).integrate(
        lambda y: (z * y[0],), lambda y, a: (lambda r: (r[0] / (a - z),)), (1.0,), 1.0, RodasState(1.0))
    assert abs(one[0]) < 1e-5


DUTIES = (1.0, 0.6, -0.2, 0.25, 0.1, 0.18, 0.12, 0.0, -0.5, 0.14)
SPLITS = {"10 x 1 ms": [1e-3] * 10, "1 x 10 ms": [1e-2], "irregular": [0.3e-3, 2.2e-3, 0.5e-3, 4e-3, 3e-3]}


def _windows(params, tolerances, split):
    """30 windows of 10 ms, duty constant per window, each window integrated in `split` pieces."""
    plant = ActuatorPlant(params, tolerances=tolerances)
    out = []
    for k in range(30):
        for h in split:
            plant.advance(DUTIES[k % 10], 0.0, h)
        out.append(plant.y)
    return np.array(out)


def _scipy_reference(params):
    """Same right-hand side, scipy's Radau at tolerances 10^4 tighter: an independent integrator."""
    model = ActuatorPlant(params).model
    y, out = np.zeros(3), []
    for k in range(30):
        u = DUTIES[k % 10]
        y = solve_ivp(lambda t, s, u=u: model.derivatives(tuple(s), u, 0.0), (0, 0.01), y, method="Radau",
                      rtol=1e-11, atol=[1e-13, 1e-10, 1e-8]).y[:, -1]
        out.append(y)
    return np.array(out)


@pytest.mark.parametrize("tolerances,bound", [
    # default tolerances: global error bound (m, m/s, A), far below the 0.1 mm the spec resolves
    (DEFAULT_TOLERANCES, (1e-6, 1e-4, 0.05)),
    # 100 x tighter: the differences shrink by about 100^(3/3), as a converging method must (position:
    # measured 2.1e-9 m, 1.0e-9 until the friction's stick/slip kink of issue 19; 3.8e-7 at the default)
    (SolverTolerances(1e-7, 1e-10, 1e-7, 1e-5), (3e-9, 2e-7, 1e-4)),
])
@pytest.mark.slow
def test_step_size_independence(params, tolerances, bound):
    ref = _scipy_reference(params)
    results = {name: _windows(params, tolerances, split) for name, split in SPLITS.items()}
    for name, y in results.items():
        assert np.all(np.abs(y - ref).max(axis=0) < bound), name
        assert np.all(np.abs(y - results["10 x 1 ms"]).max(axis=0) < bound), name


def test_regularized_friction_agrees_with_exact_stick_slip(params):
    """A duty profile that creeps, sticks, breaks away backwards and forwards. Positions agree to
    1.5 um (measured 0.70 um; docs/paper-findings.md#regularized-friction): the regularized model
    sticks as the exact one does (the tanh law before issue 19 crept at F/(Fc/v_eps): 5.1 um)."""
    duty = lambda t: 0.15 if t < 1.5 else 0.13 if t < 1.8 else 0.02 if t < 2.1 else 0.3  # noqa: E731
    regularized = run_open_loop(ActuatorPlant(params, tolerances=DEFAULT_TOLERANCES), duty, 2.4, 1e-3)
    exact_plant = ActuatorPlant(params, EXACT)
    modes = []
    rows = []
    for k in range(2400):
        exact_plant.advance(duty(k * 1e-3), 0.0, 1e-3)
        modes.append(exact_plant.mode)
        rows.append(exact_plant.y[0])
    stuck = np.array(modes) == STICK
    assert stuck[1550:1800].all() and not stuck[1850:].any()  # sticks at 0.13, then slips
    assert np.abs(regularized["velocity"][1551:1801]).max() < 1e-12  # and so does the default
    difference = np.abs(regularized["position"][1:] - np.array(rows))
    assert difference.max() < 1.5e-6
