"""T_min, the fastest saturated settling time (`studies/fastest.py`): against the closed form of a
double integrator, against a linear DC motor solved by the matrix exponential, and against the plant:
the default controller never settles faster on the nominal steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from clutch_fmu.plant.parameters import from_values
from clutch_fmu.plant.voltage_map import VoltageMap
from clutch_fmu.studies.fastest import fastest_step
from clutch_fmu.studies.metrics import SETTLING_TOLERANCE
from clutch_fmu.studies.scenarios import load_scenario

R = 0.15  # Ohm: the linear winding of these tests
STEPS = ("step-0-10-11-0", "step-1-11", "step-11-12", "full-stroke")


def linear_plant(params, inductance: float, back_emf: float):
    """The plant without friction or spring (contact point at 19 mm, beyond the steps here) and with
    va = R i: a linear DC motor driving a mass."""
    values = {**params.values(), "coulomb_friction": 0.0, "motor_friction_torque": 0.0,
              "viscous_friction": 0.0, "load_friction_slope": 0.0, "spring_c0": -0.019, "spring_c1": 1.0,
              "spring_c2": 0.0, "spring_c3": 0.0, "inductance": inductance, "back_emf_constant": back_emf,
              "armature_resistance": R}
    return from_values(values, VoltageMap.from_points([-1e3, 1e3], [-R * 1e3, R * 1e3]), "test")


def constants(p):
    lead = 2.0 * math.pi / p.screw_lead
    return lead * p.torque_constant, lead * p.back_emf_constant, p.mass + lead**2 * p.rotor_inertia


@pytest.mark.parametrize("previous, target", [(0.0, 0.010), (0.011, 0.012), (0.013, 0.001)])
def test_a_double_integrator_meets_its_closed_form(params, previous, target):
    # La -> 0 and Kv -> 0: the current is vbat u / R at once, the acceleration +-a with a = kt vbat/(R m):
    # switch at sqrt(d/a), rest at 2 sqrt(d/a), within delta of the target sqrt(2 delta/a) before that
    p = linear_plant(params, inductance=1e-8, back_emf=1e-9)
    kt, _, m = constants(p)
    a = kt * p.battery_voltage / R / m
    d = abs(target - previous)
    fast = fastest_step(p, previous, target)
    assert fast.switch_time == pytest.approx(math.sqrt(d / a), rel=1e-4)
    assert fast.rest_time == pytest.approx(2.0 * math.sqrt(d / a), rel=1e-4)
    assert fast.settling_time == pytest.approx(2.0 * math.sqrt(d / a) - math.sqrt(2 * SETTLING_TOLERANCE / a),
                                               rel=1e-4)


def test_a_linear_dc_motor_meets_its_matrix_exponential(params):
    # the shipped La and Kv: a third-order linear plant; x(t) = expm of the augmented matrix, the switch
    # and the crossings by brentq, independently of the solver and the shooting of fastest.py
    p = linear_plant(params, inductance=params.inductance, back_emf=params.back_emf_constant)
    kt, kv, m = constants(p)
    la, vbat = p.inductance, p.battery_voltage
    big = np.zeros((4, 4))
    big[:3, :3] = [[0, 1, 0], [0, 0, kt / m], [0, -kv / la, -R / la]]

    def flow(x, u, t):
        big[2, 3] = vbat * u / la
        return (expm(big * t) @ np.append(x, 1.0))[:3]

    previous, target = 0.002, 0.010
    x0 = np.zeros(3) + [previous, 0.0, 0.0]

    def rest(ts):
        xs = flow(x0, 1.0, ts)
        tr = brentq(lambda t: flow(xs, -1.0, t)[1], 1e-6, 0.05, xtol=1e-14)
        return xs, tr

    ts = brentq(lambda ts: flow(rest(ts)[0], -1.0, rest(ts)[1])[0] - target, 0.01, 0.1, xtol=1e-12)
    xs, tr = rest(ts)
    entry = ts + brentq(lambda t: flow(xs, -1.0, t)[0] - (target - SETTLING_TOLERANCE), 0.0, tr, xtol=1e-14)
    fast = fastest_step(p, previous, target)
    assert fast.switch_time == pytest.approx(ts, abs=1e-6)
    assert fast.rest_time == pytest.approx(ts + tr, abs=1e-6)
    assert fast.settling_time == pytest.approx(entry, abs=1e-6)


def test_t_min_grows_with_the_mass_and_falls_with_the_battery_voltage(params):
    nominal = fastest_step(params, 0.0, 0.010).settling_time
    heavy = fastest_step(params.replace("test", mass=1.2, rotor_inertia=6e-5), 0.0, 0.010).settling_time
    strong = fastest_step(params.replace("test", battery_voltage=16.0), 0.0, 0.010).settling_time
    assert strong < nominal < heavy
    assert 0.05 < nominal < 0.09  # s: 0.069 s measured (the controller settles in 0.108 s)


def test_an_unreachable_target_has_an_infinite_t_min(params):
    # 0.5 V of battery cannot hold the spring at 12 mm (0.5 V / 0.15 Ohm, below the 10 A it needs)
    fast = fastest_step(params.replace("test", battery_voltage=0.5), 0.011, 0.012)
    assert not fast.reachable and math.isinf(fast.settling_time)
    assert fastest_step(params, 0.011, 0.011 + SETTLING_TOLERANCE / 2).settling_time == 0.0


def test_no_controller_beats_it_the_default_settles_no_faster_on_the_nominal_steps(params):
    # the plain-Python closed loop of the default controller on the nominal plant, every step
    from clutch_fmu.studies.closed_loop import run_closed_loop
    from clutch_fmu.studies.metrics import scenario_metrics

    ratios = []
    for name in STEPS:
        scenario = load_scenario(name)
        out = run_closed_loop(scenario, "default", params)
        metrics = scenario_metrics(scenario, out["time"], out["reference"], out["position"], out["u"])
        for seg, m in zip(scenario.segments(), metrics, strict=True):
            t_min = fastest_step(params, seg.previous, seg.target).settling_time
            assert m.settling_time is not None and m.settling_time >= t_min, (name, seg)
            ratios.append(m.settling_time / t_min)
    assert min(ratios) > 1.0
