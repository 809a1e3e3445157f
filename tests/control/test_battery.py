"""The battery voltage when nobody measures it (control/battery.py, issue 19 item 4): the estimator's
sensitivity against its closed form, its Kalman update written out, its convergence to the true
voltage on the plant, and the default controller's step requirements with the battery unmeasured from
9 to 16 V (the in-process loop, ideal sensors and the paper's noise)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from clutch_fmu.control.battery import BatteryEstimator
from clutch_fmu.control.settings import ControllerSettings, load_controller
from clutch_fmu.control.triple_step import TripleStepController
from clutch_fmu.plant.actuator import DEFAULT_TOLERANCES, REGULARIZED, ActuatorPlant
from clutch_fmu.studies.closed_loop import PAPER_NOISE, holding_current, run_closed_loop
from clutch_fmu.studies.metrics import scenario_metrics
from clutch_fmu.studies.scenarios import load_scenario

STEP_SCENARIOS = ("step-0-10-11-0", "step-1-11", "step-11-12", "full-stroke")  # paper-spec.toml's
SETTINGS = load_controller()


def unmeasured(settings: ControllerSettings = SETTINGS, **battery) -> ControllerSettings:
    battery_settings = dataclasses.replace(settings.battery, measured=False, **battery)
    return dataclasses.replace(settings, battery=battery_settings)


def estimating_controller(settings: ControllerSettings = SETTINGS, **battery) -> TripleStepController:
    ctrl = TripleStepController(unmeasured(settings, **battery))
    assert ctrl.battery is not None
    return ctrl


# -- the pieces ------------------------------------------------------------------------------------
def test_the_sensitivity_is_the_closed_form_of_the_linear_winding():
    """At 8 A the va map is linear (slope R = 0.15 Ohm + a vanishing tanh share) and at rest x2 = 0: the
    substeps s <- s + dt (1 - R s)/(La + dt R) from 0 sum to (1/R) (1 - (La/(La + dt R))^N), the
    sensitivity of the current to the drive voltage vbat u; phi = u s is the one to vbat."""
    ctrl = estimating_controller()
    observer, model = ctrl.observer, ctrl.model
    slope = model.va(8.0)[1]
    assert slope == pytest.approx(0.15, rel=1e-9)
    duty = model.va(8.0)[0] / 12.0  # holds 8 A at 12 V: x3 and so va' stay put
    observer.reset(11e-3, 8.0)
    observer.predict(duty, 12.0)
    la, n = model.inductance, observer.substeps
    dt = observer.sample_time / n
    closed = 1.0 / slope * (1.0 - (la / (la + dt * slope)) ** n)
    assert observer.sensitivity == pytest.approx(closed, rel=1e-9)
    # and duty times it is the derivative of the predicted current in vbat: central differences
    currents = []
    for vbat in (12.0 - 1e-3, 12.0 + 1e-3):
        observer.reset(11e-3, 8.0)
        observer.predict(duty, vbat)
        currents.append(observer.state[2])
    assert (currents[1] - currents[0]) / 2e-3 == pytest.approx(duty * closed, rel=1e-6)


def test_the_update_is_the_scalar_kalman_filter_written_out():
    b = SETTINGS.battery
    est = BatteryEstimator(b, 12.0, 0.0025)
    r0 = 0.0025 + b.innovation_noise**2
    assert est.state == (12.0, b.prior_deviation**2, 0.0, r0)
    assert est.correct(5.0) == 0.0 and est.estimate == 12.0  # phi = 0 (u = 0): nothing learnt
    p0, duty, s, nu, change = b.prior_deviation**2, 0.5, 5.0, 3.0, 4.0
    est.predict(duty, s, change)
    phi = duty * s
    # the winding's voltage error moves the current by s e_V; a 4 A transient is trusted less
    r = r0 + (b.winding_error * s) ** 2 + (b.inductance_error * change) ** 2
    assert est.state[1] == p0 and est.state[2] == phi  # P + q capped at P0
    assert est.state[3] == pytest.approx(r, rel=1e-15)
    shift = est.correct(nu)
    gain = p0 * phi / (phi * phi * p0 + r)
    assert est.estimate == pytest.approx(12.0 + gain * nu, rel=1e-15)
    assert est.state[1] == pytest.approx((1.0 - gain * phi) * p0, rel=1e-15)
    assert shift == pytest.approx(phi * gain * nu, rel=1e-14)
    est.predict(-duty, s, 0.0)
    assert est.state[1] == pytest.approx((1.0 - gain * phi) * p0 + b.drift**2, rel=1e-15)
    assert est.state[2] == -phi and est.state[3] == pytest.approx(r0 + (b.winding_error * s) ** 2, rel=1e-15)
    est.correct(-1e6)  # clamped (u < 0: a current below the predicted one means a higher voltage)
    assert est.estimate == b.maximum
    est.predict(duty, s, 0.0)
    est.correct(-1e9)
    assert est.estimate == b.minimum


def test_a_frozen_estimator_keeps_the_nominal_voltage():
    est = BatteryEstimator(dataclasses.replace(SETTINGS.battery, prior_deviation=0.0, drift=0.0), 12.0, 0.01)
    for duty, nu in ((1.0, 7.0), (-0.5, 1.0), (0.2, -4.0)):
        est.predict(duty, 3.0, nu)
        assert est.correct(nu) == 0.0 and est.estimate == 12.0


# -- on the plant ----------------------------------------------------------------------------------
def open_loop_estimates(vbat: float, duty, stop: float) -> np.ndarray:
    """The plant at `vbat` driven by `duty(t)` held per sample; the controller's observer and battery
    estimator fed its ADC samples as the default controller feeds them. Returns the estimate per sample."""
    ctrl = estimating_controller()
    plant = ActuatorPlant(SETTINGS.plant.replace(battery_voltage=vbat), REGULARIZED, DEFAULT_TOLERANCES)
    x0, ts = 11e-3, SETTINGS.sample_time
    plant.reset(x0, 0.0, holding_current(plant.model, x0))
    observer, battery = ctrl.observer, ctrl.battery
    observer.reset(*ctrl.sensors.quantize(x0, plant.y[2]))
    out = []
    for k in range(int(round(stop / ts))):
        z_pos, z_cur = ctrl.sensors.measure(plant.y[0], plant.y[2])
        observer.shift_current(battery.correct(z_cur - observer.state[2]))
        observer.correct(z_pos, z_cur)
        u, x3 = duty(k * ts), observer.state[2]
        observer.predict(u, battery.estimate)
        battery.predict(u, observer.sensitivity, observer.state[2] - x3)
        out.append(battery.estimate)
        plant.time = k * ts
        plant.advance(u, 0.0, ts)
    return np.array(out)


@pytest.mark.parametrize("vbat", [9.0, 14.0, 16.0])
def test_the_estimate_converges_to_the_plants_voltage_on_an_open_loop_drive(vbat):
    """A known trajectory: the plant from rest at 11 mm under u = 0.2 + 0.1 sin(2 pi 5 t) (it moves
    through the spring's stroke and back), the estimate from the nominal 12 V."""
    est = open_loop_estimates(vbat, lambda t: 0.2 + 0.1 * np.sin(2 * np.pi * 5 * t), 0.3)
    assert abs(est[0] - 12.0) < 0.5 * abs(vbat - 12.0)  # one sample: on its way
    # measured: within 0.02 V after 20 ms (the ADC's 39 mA current steps are the noise)
    assert np.max(np.abs(est[20:] - vbat)) < 0.1
    assert abs(np.mean(est[100:]) - vbat) < 0.02


@pytest.mark.parametrize("vbat", [9.0, 16.0])
def test_the_estimate_converges_in_the_closed_loop_within_the_first_step(vbat):
    sc = load_scenario("full-stroke")
    ctrl = estimating_controller()
    plant = ActuatorPlant(SETTINGS.plant.replace(battery_voltage=vbat), REGULARIZED, DEFAULT_TOLERANCES)
    plant.reset(0.0, 0.0, 0.0)
    ctrl.reset(sc.reference(0.0), 0.0, 0.0)
    ts, est = SETTINGS.sample_time, []
    for k in range(int(round(sc.stop_time / ts))):
        u = ctrl.sample(sc.reference(k * ts), plant.y[0], plant.y[2], 99.0)  # the input is not read
        est.append(ctrl.vbat)
        plant.time = k * ts
        plant.advance(u, 0.0, ts)
    est = np.array(est)
    # at rest on 0 mm the small duty teaches a little (never the wrong way); the step at 50 ms saturates
    # u: learnt within samples (measured: within 0.26 V from then on, 2 %, median 0.02 V off)
    assert np.all(np.abs(est[:50] - vbat) <= abs(12.0 - vbat) + 1e-3)
    assert np.max(np.abs(est[60:] - vbat)) < 0.3
    assert abs(np.median(est[60:]) - vbat) < 0.05


# -- the requirements, unmeasured --------------------------------------------------------------------
def worst(vbat: float, measured: bool, noise=None) -> tuple[float, float, float]:
    """(settling [s], overshoot [m], steady error [m]), the worst over the four step scenarios' steps;
    settling inf if a step never settles."""
    return worst_of(SETTINGS.plant.replace(battery_voltage=vbat), measured, noise)


@pytest.mark.parametrize("noise", [None, PAPER_NOISE], ids=["ideal", "paper-noise"])
@pytest.mark.parametrize("vbat", [10.0, 12.0, 14.0, 16.0])
def test_the_default_meets_the_step_requirements_with_the_battery_unmeasured(vbat, noise):
    """Issue 19 item 4: settling < 0.15 s, steady error < 0.1 mm, overshoot < 0.2 mm on every step,
    10 to 16 V unknown to the controller (measured worst, ideal: 0.141 s, 0.029 mm, 0.017 mm)."""
    settling, overshoot, steady = worst(vbat, False, noise)
    assert settling < 0.15 and overshoot < 0.2e-3 and steady < 0.1e-3, (settling, overshoot, steady)
    # and as good as measured: the settling within 5 %, the others within 0.05 mm
    m_settling, m_overshoot, m_steady = worst(vbat, True, noise)
    assert settling <= 1.05 * m_settling
    assert overshoot < m_overshoot + 0.05e-3 and steady < m_steady + 0.05e-3


def test_at_9_volt_unmeasured_is_within_5_percent_of_measured():
    """Measured 9 V: settling 0.153 s, overshoot 0.017 mm, steady 0.020 mm; unmeasured: 0.154 s,
    0.013 mm, 0.011 mm."""
    measured, estimated = worst(9.0, True), worst(9.0, False)
    assert estimated[0] <= 1.05 * measured[0]
    assert estimated[1] <= 1.05 * measured[1] and estimated[2] <= 1.05 * measured[2], (estimated, measured)


def worst_of(plant, measured: bool, noise=None) -> tuple[float, float, float]:
    """`worst` for any plant."""
    out = [0.0, 0.0, 0.0]
    for name in STEP_SCENARIOS:
        sc = load_scenario(name)
        rec = run_closed_loop(sc, "default", plant_params=plant, measured_battery=measured, noise=noise)
        for m in scenario_metrics(sc, rec["time"], rec["reference"], rec["position"], rec["u"]):
            out = [max(out[0], np.inf if m.settling_time is None else m.settling_time),
                   max(out[1], m.overshoot), max(out[2], m.steady_state_error)]
    return out[0], out[1], out[2]


@pytest.mark.parametrize("inductance", [0.7, 1.3])
@pytest.mark.parametrize("vbat", [9.0, 16.0])
def test_the_estimate_holds_with_a_heavy_low_friction_plant_and_a_wrong_inductance(vbat, inductance):
    """The estimator's hardest corners (mass +20 %, friction -50 %: a stick-slip limit cycle at rest;
    La +-30 %: the current's transients off), unmeasured against measured; measured settling ratios
    1.013, 1.013 (9 V), 1.067, 1.060 (16 V). Without the winding-error term in R (control/battery.py)
    the 9 V, La +30 % corner took 0.334 s."""
    p = SETTINGS.plant
    friction = ("coulomb_friction", "motor_friction_torque", "viscous_friction", "load_friction_slope")
    plant = p.replace(battery_voltage=vbat, inductance=inductance * p.inductance, mass=1.2 * p.mass,
                      rotor_inertia=1.2 * p.rotor_inertia, **{k: 0.5 * getattr(p, k) for k in friction})
    settling, overshoot, steady = worst_of(plant, False)
    m_settling, _, _ = worst_of(plant, True)
    assert settling <= 1.1 * m_settling, (settling, m_settling)
    assert overshoot < 0.2e-3 and steady < 0.1e-3, (overshoot, steady)


# -- measured: the estimator is not there ------------------------------------------------------------
def test_a_measured_battery_ignores_the_estimator_and_reads_the_input():
    sc = load_scenario("step-1-11")
    odd = dataclasses.replace(SETTINGS, battery=dataclasses.replace(
        SETTINGS.battery, prior_deviation=0.1, drift=1.0, innovation_noise=3.0, minimum=1.0, maximum=50.0))
    assert TripleStepController(SETTINGS).battery is None
    plant = SETTINGS.plant.replace(battery_voltage=14.0)
    a = run_closed_loop(sc, "default", plant_params=plant)
    b = run_closed_loop(sc, "default", plant_params=plant, settings=odd)
    assert np.array_equal(a["u"], b["u"])  # bit for bit
    c = run_closed_loop(sc, "default", plant_params=plant, measured_battery=False)
    assert np.max(np.abs(a["u"] - c["u"])) > 1e-3  # the two ways differ (the first samples)


def test_the_unmeasured_controller_repeats_bit_for_bit_from_a_snapshot():
    """The estimate (v, P, phi) is part of the snapshot: a restored controller fed the same inputs gives
    the same duties and estimates, bit for bit."""
    sc = load_scenario("full-stroke")
    ctrl = estimating_controller()
    plant = ActuatorPlant(SETTINGS.plant.replace(battery_voltage=15.0), REGULARIZED, DEFAULT_TOLERANCES)
    plant.reset(0.0, 0.0, 0.0)
    ctrl.reset(0.0, 0.0, 0.0)
    ts, snap, inputs, tail = SETTINGS.sample_time, None, [], []
    for k in range(200):
        if k == 80:
            snap = ctrl.snapshot()
        inputs.append((sc.reference(k * ts), plant.y[0], plant.y[2]))
        u = ctrl.sample(*inputs[-1], 12.0)
        tail.append((u, ctrl.vbat))
        plant.time = k * ts
        plant.advance(u, 0.0, ts)
    assert snap is not None and "battery" in snap
    again = estimating_controller()
    again.restore(snap)
    repeat = [(again.sample(*inputs[k], 12.0), again.vbat) for k in range(80, 200)]
    assert repeat == tail[80:]
    assert abs(tail[-1][1] - 15.0) < 0.2 and len({v for _u, v in tail[80:]}) > 10  # it did estimate
