"""The joint estimate of battery voltage and armature resistance (control/supply.py, issue 19 item 5):
off it changes nothing; s_R against central differences of the observer's prediction; the 2x2 update
against numpy's Kalman algebra; convergence to the plant's (vbat, R) on a transient; the step
requirements at resistance +-35 % x battery 9/16 V unmeasured, and the envelope's corner 85, where vbat
alone overshoots 0.49 mm (the old code's failure)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from clutch_fmu.control.model import WindingEstimate
from clutch_fmu.control.settings import load_controller
from clutch_fmu.control.supply import SupplyEstimator
from clutch_fmu.control.triple_step import TripleStepController
from clutch_fmu.datafile import models_dir
from clutch_fmu.errors import ParameterError
from clutch_fmu.studies.closed_loop import run_closed_loop
from clutch_fmu.studies.metrics import segment_metrics
from clutch_fmu.studies.mismatch import Mismatch
from clutch_fmu.studies.scenarios import load_scenario

SETTINGS = load_controller()
STEP_SCENARIOS = ("step-0-10-11-0", "step-1-11", "step-11-12", "full-stroke")
CORNER_85 = Mismatch(mass=0.2, friction=-0.5, battery_voltage=16.0, battery_measured=False, spring_scale=0.9,
                     inductance=0.3, resistance=-0.35, inertia=0.1)  # models/requirements/robustness.toml


def estimating(on: bool = True, measured: bool = False, **battery):
    b = dataclasses.replace(SETTINGS.battery, measured=measured, resistance_estimated=on, **battery)
    return dataclasses.replace(SETTINGS, battery=b)


def worst(mismatch: Mismatch, settings, measured: bool = False) -> tuple[float, float, float]:
    """(worst settling [s], overshoot [m], steady error [m]) over the four step scenarios."""
    out = []
    for name in STEP_SCENARIOS:
        sc = load_scenario(name)
        rec = run_closed_loop(sc, "default", plant_params=mismatch.apply(SETTINGS.plant), settings=settings,
                              measured_battery=measured)
        out += segment_metrics(rec["time"], rec["reference"], rec["position"], rec["u"], sc.segments())
    return (max(np.inf if m.settling_time is None else m.settling_time for m in out),
            max(m.overshoot for m in out), max(m.steady_state_error for m in out))


# -- off: nothing changes --------------------------------------------------------------------------
def test_off_the_estimator_is_not_there_and_its_parameters_are_not_read():
    plain = TripleStepController(estimating(False))
    assert plain.supply is None and plain.battery is not None
    assert not isinstance(plain.model.va, WindingEstimate)
    other = estimating(False, resistance_drift=1.0, resistance_prior_deviation=0.0, emf_error=9.0,
                       correction_error=0.0, resistance_minimum=0.1, resistance_maximum=0.11)
    plant = Mismatch(resistance=-0.35, battery_voltage=16.0).apply(SETTINGS.plant)
    runs = [run_closed_loop(load_scenario("step-1-11"), "default", plant_params=plant, settings=s,
                            measured_battery=False, stop_time=0.3)
            for s in (estimating(False), other, estimating())]
    assert np.array_equal(runs[0]["u"], runs[1]["u"])
    assert not np.array_equal(runs[0]["u"], runs[2]["u"])  # on, it does differ


# -- the pieces ------------------------------------------------------------------------------------
@pytest.mark.parametrize("position,current,drive,tolerance",
                         [(11e-3, 8.0, 0.02, 1e-7), (0.0, 0.3, 0.002, 2e-3)])
def test_the_resistance_sensitivity_is_the_derivative_of_the_prediction(position, current, drive, tolerance):
    """s_R (S2) against central differences in R of x3_prior, at rest with the friction holding (x2 stays
    0: (S1)-(S2) leave out the back-EMF of the speed the current makes, 2 % of s_R at 10 mm/s, measured):
    exact where va is linear (8 A, holding the spring at 11 mm), to va'' dropped near the brush drop
    (0.3 A, before the spring's contact); and s_V still the derivative in vbat u with the map shifted."""
    ctrl = TripleStepController(estimating())
    observer, winding = ctrl.observer, ctrl.winding
    duty, h = ctrl.model.va(current)[0] / 12.0 + drive, 1e-5

    def predicted(shift: float, vbat: float = 12.0) -> float:
        winding.shift = shift
        observer.reset(position, current)
        observer.predict(duty, vbat)
        assert observer.state[1] == 0.0  # it sticks
        return observer.state[2]

    up, down = predicted(-0.02 + h), predicted(-0.02 - h)
    predicted(-0.02)
    assert observer.resistance_sensitivity < 0.0
    assert observer.resistance_sensitivity == pytest.approx((up - down) / (2 * h), rel=tolerance)
    s_v = observer.sensitivity
    difference = (predicted(-0.02, 12.0 + 1e-4) - predicted(-0.02, 12.0 - 1e-4)) / 2e-4
    assert duty * s_v == pytest.approx(difference, rel=max(tolerance, 1e-7))


def test_the_update_is_numpys_two_by_two_kalman_filter():
    b = SETTINGS.battery
    est = SupplyEstimator(b, 12.0, 0.15, 0.0025, emf_per_speed=70.0)
    p = np.diag([b.prior_deviation ** 2, b.resistance_prior_deviation ** 2])
    assert est.correct(1.0) == 0.0 and est.state[:2] == (12.0, 0.15)  # phi = 0: nothing learnt
    s_v, s_r, duty, change, speed, lag = 0.004, -0.03, 0.7, 2.0, 0.05, -0.001
    est.predict(duty, s_v, s_r, change, speed, lag)
    noise = (0.0025 + b.innovation_noise ** 2 + (b.winding_error * s_v) ** 2
             + (b.emf_error * 70.0 * speed * s_v) ** 2 + (b.correction_error * 70.0 * lag * s_v) ** 2
             + (b.inductance_error * change) ** 2)
    assert est.state[7] == pytest.approx(noise, rel=1e-14)
    phi = np.array([duty * s_v, s_r])
    for nu in (0.8, -0.3):
        theta = np.array(est.state[:2])
        p = np.array([[est.state[2], est.state[3]], [est.state[3], est.state[4]]])
        gain = p @ phi / (phi @ p @ phi + est.state[7])
        shift = est.correct(nu)
        np.testing.assert_allclose(est.state[:2], theta + gain * nu, rtol=1e-14)
        p_new = (np.eye(2) - np.outer(gain, phi)) @ p
        np.testing.assert_allclose([est.state[2], est.state[3], est.state[3], est.state[4]], p_new.ravel(),
                                   rtol=1e-9, atol=1e-18)
        assert shift == pytest.approx(phi @ (gain * nu), rel=1e-12)
        est.predict(duty, s_v, s_r, change, speed, lag)
    # the drift, capped at the prior with the correlation kept
    before = est.state
    est.predict(duty, s_v, s_r, change, speed, lag)
    assert before[4] < b.resistance_prior_deviation ** 2 - b.resistance_drift ** 2  # learnt: below the cap
    assert est.state[4] == pytest.approx(before[4] + b.resistance_drift ** 2, rel=1e-14)
    grown_v = before[2] + b.drift ** 2  # above its cap: capped, the off-diagonal scaled with it
    assert est.state[2] == min(grown_v, 9.0)
    assert est.state[3] == pytest.approx(before[3] * np.sqrt(min(1.0, 9.0 / grown_v)), rel=1e-14)
    est.state = (12.0, 0.15, 9.0, 0.1, 0.0025, 0.0, 0.0, 0.01)  # at both caps: grown, capped, rho kept
    est.predict(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert est.state[2] == 9.0 and est.state[4] == b.resistance_prior_deviation ** 2
    grown = (9.0 + b.drift ** 2) * (b.resistance_prior_deviation ** 2 + b.resistance_drift ** 2)
    rho = est.state[3] / np.sqrt(9.0 * b.resistance_prior_deviation ** 2)
    assert rho == pytest.approx(0.1 / np.sqrt(grown))


def test_a_measured_battery_is_read_and_only_r_is_learnt():
    est = SupplyEstimator(SETTINGS.battery, 12.0, 0.15, 0.0025, emf_per_speed=70.0, voltage_measured=True)
    est.predict(0.5, 0.004, -0.03, 0.0, 0.0, 0.0)
    est.correct(0.5, voltage=13.5)
    assert est.state[0] == 13.5 and est.state[1] < 0.15 and est.state[2] == est.state[3] == 0.0


@pytest.mark.parametrize("vbat,resistance", [(9.0, 0.35), (16.0, -0.35), (12.0, 0.2)])
def test_the_estimates_converge_to_the_plant_on_a_transient(vbat, resistance):
    """The plant is the model but for (vbat, R): after the 10 mm step both are within 3 % of the
    plant's, and vbat alone (battery.py) is not (it soaks up the resistance)."""
    plant = Mismatch(resistance=resistance, battery_voltage=vbat).apply(SETTINGS.plant)
    rec = run_closed_loop(load_scenario("step-1-11"), "default", plant_params=plant, settings=estimating(),
                          measured_battery=False, stop_time=0.4)
    ctrl = TripleStepController(estimating())
    ctrl.reset(rec["reference"][0], rec["position"][0], rec["current"][0])
    for r, x1, x3 in zip(rec["reference"], rec["position"], rec["current"], strict=True):
        ctrl.sample(r, x1, x3, 0.0)
    assert ctrl.vbat == pytest.approx(vbat, rel=0.03)
    assert ctrl.resistance == pytest.approx(plant.armature_resistance, rel=0.03)
    assert ctrl.model.va(10.0)[0] == pytest.approx(plant.voltage_map(10.0)[0], rel=0.03)  # the law's va


def test_a_clamp_that_lets_va_fall_or_is_inverted_is_refused(tmp_path):
    from clutch_fmu.control.settings import check_resistance_range

    with pytest.raises(ParameterError, match="resistance_maximum must be > resistance_minimum"):
        check_resistance_range(dataclasses.replace(SETTINGS.battery, resistance_minimum=0.3), SETTINGS.plant,
                               "x")
    text = (models_dir() / "controller.toml").read_text()
    bad = text.replace('resistance_maximum = { value = 0.3,', 'resistance_maximum = { value = 0.05,')
    (tmp_path / "controller.toml").write_text(bad)
    for name in ("actuator.toml", "va_map.csv"):
        (tmp_path / name).write_text((models_dir() / name).read_text())
    with pytest.raises(ParameterError, match=r"controller.toml: \[battery\]: resistance_maximum"):
        load_controller(tmp_path / "controller.toml")


# -- the loop --------------------------------------------------------------------------------------
def test_corner_85_overshoots_with_vbat_alone_and_not_with_r_estimated():
    """The envelope's corner 85 (resistance -35 %, 16 V unmeasured, mass +20 %, ...): vbat alone runs
    into its 20 V clamp and overshoots 0.49 mm; estimated together the step requirements hold."""
    settling, overshoot, steady = worst(CORNER_85, estimating(False))
    assert overshoot > 0.4e-3
    settling, overshoot, steady = worst(CORNER_85, estimating())
    assert settling < 0.15 and overshoot < 0.2e-3 and steady < 0.1e-3


@pytest.mark.slow
@pytest.mark.parametrize("resistance", [-0.35, 0.35])
@pytest.mark.parametrize("vbat", [9.0, 16.0])
def test_the_step_requirements_hold_at_the_resistance_corners(resistance, vbat):
    """Unmeasured and estimated: overshoot < 0.2 mm, steady error < 0.1 mm, settling < 0.15 s or, where
    the controller that knows (vbat, R) exactly (measured, its model at the plant's R) is slower (9 V
    and +35 %: 0.159 s, T_min 0.132 s on the full stroke), within 2 % of it."""
    mismatch = Mismatch(resistance=resistance, battery_voltage=vbat)
    settling, overshoot, steady = worst(mismatch, estimating())
    assert overshoot < 0.2e-3 and steady < 0.1e-3
    knowing = SETTINGS.with_plant(SETTINGS.plant.replace(armature_resistance=mismatch.apply(SETTINGS.plant)
                                                         .armature_resistance))
    ideal = worst(mismatch, knowing, measured=True)[0]
    assert settling < max(0.15, 1.02 * ideal)


def test_the_envelope_switches_it_on_for_every_case(tmp_path):
    """robustness.toml's `[envelope] resistance = "unknown"`: every case (and so the FMUs' start values,
    studies/experiment.py) has the resistance estimated; a value other than model/unknown is refused."""
    from clutch_fmu.studies.requirements import load_requirements

    envelope = load_requirements("robustness").envelope
    assert envelope.resistance_estimated
    assert all(c.mismatch.resistance_estimated for c in envelope.cases())
    text = (models_dir() / "requirements" / "robustness.toml").read_text()
    assert text.count('resistance = "unknown"') == 1
    path = tmp_path / "envelope.toml"
    path.write_text(text.replace('resistance = "unknown"', 'resistance = "guessed"'))
    with pytest.raises(ParameterError, match=r"envelope.toml: \[envelope\] resistance: must be 'model' or"):
        load_requirements(path)
    path.write_text(text.replace('resistance = "unknown"', ""))
    assert not load_requirements(path).envelope.resistance_estimated


def test_at_corner_85_r_is_within_10_percent_after_the_first_large_step():
    """The brief's target, on each scenario with a step of 5 mm or more (studies/supply_study.py)."""
    from clutch_fmu.studies.supply_study import measure

    errors = [measure(name, CORNER_85, True, False).first_resistance_error
              for name in ("step-0-10-11-0", "step-1-11", "full-stroke")]
    assert max(errors) < 0.1, errors
