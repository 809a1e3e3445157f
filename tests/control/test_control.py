"""The controllers (FMI-free): the law against hand-computed terms, settings errors, the observer in open
loop on the plant, the closed-loop specification per variant, determinism and snapshot/restore.

Measured values behind the bounds (PAPER_NOISE, seed 1) are quoted where the bounds are set.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from clutch_fmu.control.adc import Quantizer
from clutch_fmu.control.law import TripleStepLaw, coefficients
from clutch_fmu.control.model import ControllerModel
from clutch_fmu.control.observer import StateObserver
from clutch_fmu.control.pid import PidController
from clutch_fmu.control.settings import ControllerSettings, load_controller
from clutch_fmu.control.triple_step import TripleStepController
from clutch_fmu.errors import ParameterError
from clutch_fmu.plant.actuator import DEFAULT_TOLERANCES, EXACT, ActuatorPlant
from clutch_fmu.plant.parameters import ActuatorParameters
from clutch_fmu.studies.closed_loop import PAPER_NOISE, holding_current, make_controller, run_closed_loop
from clutch_fmu.studies.metrics import SegmentMetrics, scenario_metrics
from clutch_fmu.studies.scenarios import Scenario, load_scenario

from conftest import ROOT

MODELS = ROOT / "models"
STEP_SCENARIOS = ("step-0-10-11-0", "step-1-11", "step-11-12", "full-stroke")
SETTLING_SPEC = 0.15     # s, docs/specification.md#specification
STEADY_SPEC = 1e-4       # m
OVERSHOOT_SPEC = 2e-4    # m, the brief's bound for `default`


# ------------------------------------------------------------------------------------------------------
# shared data and runs
# ------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def settings() -> ControllerSettings:
    return load_controller()


@pytest.fixture(scope="module")
def actuator_toml() -> dict:
    with (MODELS / "actuator.toml").open("rb") as f:
        return tomllib.load(f)


@pytest.fixture(scope="module")
def controller_toml() -> dict:
    with (MODELS / "controller.toml").open("rb") as f:
        return tomllib.load(f)


@pytest.fixture(scope="module")
def scenarios() -> dict[str, Scenario]:
    return {name: load_scenario(name) for name in (*STEP_SCENARIOS, "sine-4rad")}


@pytest.fixture(scope="module")
def run(scenarios) -> Callable[..., np.ndarray]:
    """Closed-loop runs with PAPER_NOISE, memoized per (scenario, controller, options) for the module."""
    cache: dict[tuple, np.ndarray] = {}

    def get(name: str, controller: str, tag: str = "", **options) -> np.ndarray:
        key = (name, controller, tag)
        if key not in cache:
            cache[key] = run_closed_loop(scenarios[name], controller, noise=PAPER_NOISE, **options)
        return cache[key]

    return get


def segments(scenario: Scenario, out: np.ndarray) -> list[SegmentMetrics]:
    result = scenario_metrics(scenario, out["time"], out["reference"], out["position"], out["u"])
    assert isinstance(result, list)
    return result


def settling(m: SegmentMetrics) -> float:
    return math.inf if m.settling_time is None else m.settling_time


def assert_spec(scenario: Scenario, out: np.ndarray, settle: float = SETTLING_SPEC,
                steady: float = STEADY_SPEC, overshoot: float | None = None) -> None:
    for i, m in enumerate(segments(scenario, out)):
        where = f"{scenario.name} segment {i} (to {m.target * 1e3:g} mm)"
        assert settling(m) < settle, f"{where}: settling {m.settling_time}"
        assert m.steady_state_error < steady, f"{where}: steady error {m.steady_state_error * 1e3:.4f} mm"
        if overshoot is not None:
            assert m.overshoot < overshoot, f"{where}: overshoot {m.overshoot * 1e3:.4f} mm"


def va_formula(i: float) -> float:
    """The map the CSV was generated from (docs/specification.md#stand-in-parameters):
    va(i) = 0.15 i + 0.6 tanh(i / 0.5) [V]."""
    return 0.15 * i + 0.6 * math.tanh(i / 0.5)


# ------------------------------------------------------------------------------------------------------
# 1. the law (39)/(32) against hand-computed terms; the gains' characteristic polynomials
# ------------------------------------------------------------------------------------------------------
def test_voltage_map_csv_agrees_with_its_formula(settings):
    va = settings.plant.voltage_map
    knots = np.array(va.current)
    assert np.max(np.abs(np.array(va.voltage) - [va_formula(i) for i in knots])) < 1e-8  # 9 digits printed
    grid = np.linspace(-100.0, 100.0, 4001)
    worst = max(abs(va(float(i))[0] - va_formula(float(i))) for i in grid)
    assert worst < 1e-3  # PCHIP between knots: measured 0.36 mV near +-1.1 A
    assert va(12.0)[0] == pytest.approx(2.4, abs=1e-12)  # linear part: exact


STATES = [
    ((8e-3, 0.05, 12.0), "spring engaged, moving out"),
    ((8e-3, -0.05, 12.0), "spring engaged, moving back: friction slope changes sign"),
    ((1e-3, 0.02, 0.3), "below the contact point x0: no spring, no load friction, nonlinear va"),
]


@pytest.mark.parametrize("state", [s for s, _ in STATES], ids=[d for _, d in STATES])
@pytest.mark.parametrize("variant", ["paper", "default"])
def test_law_terms_match_hand_computed_values(settings, actuator_toml, controller_toml, state, variant):
    p = {key: entry["value"] for key, entry in actuator_toml.items() if isinstance(entry, dict)}
    g = {key: entry["value"] for key, entry in controller_toml["variants"][variant].items()}
    x1, x2, x3 = state
    vbat = 12.0
    reference = (8.2e-3, 0.06, 1.5, 40.0)          # y*, y*', y*'', y*'''
    errors = (2e-4, 0.01, -0.5)                    # e1, e1', e1''
    chi = 1e-5

    lead = 2.0 * math.pi / p["screw_lead"]
    m_bar = p["mass"] + lead**2 * p["rotor_inertia"]                        # (6a)
    b2 = lead * p["torque_constant"] / m_bar
    a3 = -lead * p["back_emf_constant"] / p["inductance"]
    b3 = vbat / p["inductance"]
    big_b = b2 * b3
    assert big_b == pytest.approx(3.41e4, rel=1e-3)   # docs/specification.md#stand-in-parameters
    # spring contact point: the rising root of the polynomial (in mm: 1.956 mm)
    roots_mm = np.roots([p["spring_c3"] * 1e-9, p["spring_c2"] * 1e-6, p["spring_c1"] * 1e-3, p["spring_c0"]])
    x0 = min(r.real for r in roots_mm if abs(r.imag) < 1e-9 and 1.0 < r.real < 3.0) * 1e-3
    assert x0 == pytest.approx(1.956e-3, abs=1e-6)
    if x1 > x0:
        dfs = 3.0 * p["spring_c3"] * x1**2 + 2.0 * p["spring_c2"] * x1 + p["spring_c1"]      # (35), N/m
        x_mm = x1 * 1e3
        assert dfs == pytest.approx((-2.58 * x_mm**2 + 35.94 * x_mm - 33.08) * 1e3, rel=1e-12)  # N/mm form
        dff1 = p["load_friction_slope"] * (1.0 if x2 > 0 else -1.0)          # (37), sign of x2
    else:
        dfs = dff1 = 0.0
    a1 = -(dfs + dff1) / m_bar
    a2 = -p["viscous_friction"] / m_bar                                       # (38)
    fs = -a3 * x2 / b3 + va_formula(x3) / (p["inductance"] * b3)              # (10)
    k0, k1, k2, k3 = g["k0"], g["k1"], g["k2"], g["k3"]
    f_p = -(k0 + k1 * k3) / big_b                                             # (33)
    f_i = -k0 * k3 / big_b
    f_d = -(k1 - a1 + k2 * k3) / big_b
    f_dd = -(k2 - a2 - k3) / big_b
    _, r1, r2, r3 = reference
    e1, de1, dde1 = errors
    ff_printed = -a1 * r1 / big_b - a2 * r2 / big_b                           # (39)
    ff_full = r3 / big_b + ff_printed                                         # (14)

    model = ControllerModel(settings.plant)
    assert model.a1(x1, x2) == pytest.approx(a1, rel=1e-12)
    assert model.a2() == pytest.approx(a2, rel=1e-12)
    assert model.gain(vbat) == pytest.approx(big_b, rel=1e-12)
    assert coefficients(settings.variants[variant], a1, a2, big_b) == pytest.approx((f_p, f_i, f_d, f_dd),
                                                                                  rel=1e-12)
    tol = {"rel": 1e-10, "abs": 1e-12}
    for full in (False, True):
        law = TripleStepLaw(settings.variants[variant], model, full=full)
        terms = law.terms(state, reference, errors, chi, vbat)
        # the map is interpolated: 5e-9 V at the knots (12 A and 0.3 A are knots) -> 4e-10 in duty
        assert terms.steady == pytest.approx(fs, rel=1e-9, abs=1e-9)
        assert terms.feedforward == pytest.approx(ff_full if full else ff_printed, **tol)
        assert terms.proportional == pytest.approx(f_p * e1, **tol)
        assert terms.integral == pytest.approx(f_i * chi, **tol)
        assert terms.derivative == pytest.approx(f_d * de1, **tol)
        if full:
            assert terms.second_derivative == pytest.approx(f_dd * dde1, **tol)
            assert terms.second_derivative != 0.0
        else:
            assert terms.second_derivative == 0.0                             # (39): no fDD e1''
        parts = (terms.steady, terms.feedforward, terms.proportional, terms.integral, terms.derivative,
                 terms.second_derivative)
        assert terms.total == pytest.approx(sum(parts), rel=1e-14)
        assert law.integral_gain(vbat) == pytest.approx(f_i, rel=1e-12)
    # the two forms differ by exactly y*'''/B in ff
    full_ff, printed_ff = (TripleStepLaw(settings.variants[variant], model, full).terms(
        state, reference, errors, chi, vbat).feedforward for full in (True, False))
    assert full_ff - printed_ff == pytest.approx(r3 / big_b, rel=1e-9)


def error_dynamics_polynomial(f: tuple[float, float, float, float], a1: float, a2: float, b: float,
                              with_fdd: bool = True) -> np.ndarray:
    """Characteristic polynomial of e1''' = A1 e1' + A2 e1'' - B u2 (docs/paper-findings.md#error-dynamics),
    chi' = e1, u2 = fP e1 + fI chi + fD e1' + fDD e1'' (fDD dropped if not with_fdd), times s."""
    f_p, f_i, f_d, f_dd = f
    return np.array([1.0, -a2 + (b * f_dd if with_fdd else 0.0), -a1 + b * f_d, b * f_p, b * f_i])


@pytest.mark.parametrize("variant, pole", [("paper", 100.0), ("full", 100.0), ("filtered", 130.0),
                                           ("default", 110.0)])
def test_gains_place_the_error_dynamics_at_a_fourfold_pole(settings, variant, pole):
    model = ControllerModel(settings.plant)
    for x1, x2 in ((8e-3, 0.05), (12e-3, -0.02), (1e-3, 0.0)):
        a1, a2, b = model.a1(x1, x2), model.a2(), model.gain(12.0)
        f = coefficients(settings.variants[variant], a1, a2, b)
        poly = error_dynamics_polynomial(f, a1, a2, b)
        np.testing.assert_allclose(poly, np.poly([-pole] * 4), rtol=1e-9)


def test_printed_law_without_fdd_is_unstable_nominally(settings):
    """docs/paper-findings.md#dropping-fdd: s^4 - A2 s^3 + 6e4 s^2 + 4e6 s + 1e8, poles near +32 +- 248j."""
    model = ControllerModel(settings.plant)
    a1, a2, b = model.a1(8e-3, 0.05), model.a2(), model.gain(12.0)
    poly = error_dynamics_polynomial(coefficients(settings.variants["paper"], a1, a2, b), a1, a2, b, False)
    np.testing.assert_allclose(poly, [1.0, -a2, 6e4, 4e6, 1e8], rtol=1e-9)
    assert -a2 == pytest.approx(1.53, abs=0.01)
    roots = np.roots(poly)
    unstable = roots[roots.real > 0]
    assert len(unstable) == 2
    assert unstable.real == pytest.approx([32.0, 32.0], abs=1.0)
    assert sorted(abs(unstable.imag)) == pytest.approx([248.1, 248.1], abs=1.0)


# ------------------------------------------------------------------------------------------------------
# 2. settings errors and the observer's gain
# ------------------------------------------------------------------------------------------------------
def set_field(text: str, table: str, key: str, field: str, literal: str) -> str:
    """`text` with `field` of the entry `key` in `[table]` replaced by the TOML `literal`."""
    lines = text.splitlines(keepends=True)
    start = lines.index(f"[{table}]\n")
    for n in range(start + 1, len(lines)):
        if lines[n].startswith("["):
            break
        if re.match(rf"{re.escape(key)}\s*=", lines[n]):
            new, count = re.subn(rf"\b{field}\s*=\s*(\"[^\"]*\"|[^,}}]+)", f"{field} = {literal}", lines[n],
                                 count=1)
            assert count == 1, lines[n]
            lines[n] = new
            return "".join(lines)
    raise AssertionError(f"no {key} in [{table}]")


def drop_table(text: str, table: str) -> str:
    lines = text.splitlines(keepends=True)
    start = lines.index(f"[{table}]\n")
    end = next((n for n in range(start + 1, len(lines)) if lines[n].startswith("[")), len(lines))
    return "".join(lines[:start] + lines[end:])


def write_controller(tmp_path: Path, edit: Callable[[str], str]) -> Path:
    """A controller.toml edited by `edit`, with copies of actuator.toml and va_map.csv beside it."""
    for name in ("actuator.toml", "va_map.csv"):
        shutil.copy(MODELS / name, tmp_path / name)
    path = tmp_path / "controller.toml"
    path.write_text(edit((MODELS / "controller.toml").read_text(encoding="utf-8")), encoding="utf-8")
    return path


def test_unedited_copy_loads_like_the_shipped_file(tmp_path, settings):
    loaded = load_controller(write_controller(tmp_path, lambda text: text))
    assert loaded.variants == settings.variants
    assert loaded.sample_time == settings.sample_time == 1e-3
    assert loaded.observer == settings.observer and loaded.pid == settings.pid


SETTINGS_ERRORS = [
    ("k0 >= 0", lambda t: set_field(t, "variants.paper", "k0", "value", "0.0"), ("[variants.paper]", "k0")),
    ("k2 >= 0", lambda t: set_field(t, "variants.default", "k2", "value", "30.0"),
     ("[variants.default]", "k2")),
    ("Routh k0 + k1 k2 <= 0", lambda t: set_field(t, "variants.full", "k1", "value", "-3000.0"),
     ("[variants.full]", "k0 + k1*k2")),
    ("k3 <= 0.5", lambda t: set_field(t, "variants.filtered", "k3", "value", "0.5"),
     ("[variants.filtered]", "k3")),
    ("sample_time <= 0", lambda t: set_field(t, "sampling", "sample_time", "value", "0.0"),
     ("[sampling]", "sample_time")),
    ("sample_time < 0", lambda t: set_field(t, "sampling", "sample_time", "value", "-1e-3"),
     ("[sampling]", "sample_time")),
    ("wrong unit", lambda t: set_field(t, "sampling", "sample_time", "unit", '"ms"'),
     ("[sampling]", "sample_time", "'s'", "'ms'")),
    ("wrong gain unit", lambda t: set_field(t, "variants.paper", "omega_n", "unit", '"Hz"'),
     ("[variants.paper]", "omega_n", "rad/s")),
    ("missing table", lambda t: drop_table(t, "setpoint"), ("[setpoint]",)),
    ("missing variant", lambda t: drop_table(t, "variants.full"), ("[variants.full]",)),
    ("missing observer", lambda t: drop_table(t, "observer"), ("[observer]",)),
]


@pytest.mark.parametrize("edit, names", [(e, n) for _, e, n in SETTINGS_ERRORS],
                         ids=[i for i, _, _ in SETTINGS_ERRORS])
def test_bad_controller_file_fails_with_one_line_naming_file_and_key(tmp_path, edit, names):
    path = write_controller(tmp_path, edit)
    with pytest.raises(ParameterError) as info:
        load_controller(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    for name in names:
        assert name in message, message


def noise_free_measurements(text: str, position: str = "0.0", current: str = "0.0") -> str:
    text = set_field(text, "adc", "enabled", "value", "false")
    text = set_field(text, "sensor_noise", "position", "value", position)
    return set_field(text, "sensor_noise", "current", "value", current)


@pytest.mark.parametrize("position, current", [("0.0", "0.0"), ("0.0", "0.05"), ("2e-6", "0.0")])
def test_observer_refuses_zero_measurement_noise(tmp_path, position, current):
    path = write_controller(tmp_path, lambda t: noise_free_measurements(t, position, current))
    settings = load_controller(path)
    assert not settings.adc.enabled
    with pytest.raises(ParameterError, match="measurement noise"):
        TripleStepController(settings, "default")
    TripleStepController(settings, "paper")  # no observer: fine


def test_adc_quantization_alone_is_enough_measurement_noise(tmp_path):
    """Zero sensor noise with the ADC on: the quantization's lsb^2/12 keeps R > 0."""
    def edit(text: str) -> str:
        text = set_field(text, "sensor_noise", "position", "value", "0.0")
        return set_field(text, "sensor_noise", "current", "value", "0.0")

    path = write_controller(tmp_path, edit)
    ctrl = TripleStepController(load_controller(path), "default")
    assert np.all(np.abs(ctrl.observer.error_eigenvalues) < 1.0)


def adcs(settings: ControllerSettings) -> tuple[Quantizer, Quantizer]:
    a = settings.adc
    return (Quantizer(a.position_min, a.position_max, a.position_bits, a.enabled),
            Quantizer(a.current_min, a.current_max, a.current_bits, a.enabled))


def make_observer(settings: ControllerSettings) -> StateObserver:
    qp, qc = adcs(settings)
    return StateObserver(ControllerModel(settings.plant), settings.observer, settings.sample_time,
                         (qp.noise_variance, qc.noise_variance))


def test_observer_error_eigenvalues_lie_inside_the_unit_circle(settings):
    eig = make_observer(settings).error_eigenvalues
    assert eig.shape == (4,)
    assert np.max(np.abs(eig)) < 0.9  # measured 0.838 (a pair), 0.812, 0.0013
    qp, qc = adcs(settings)
    assert qp.lsb == pytest.approx(0.02 / 4096) and qc.lsb == pytest.approx(160.0 / 4096)

def reference_prediction(observer: StateObserver, state, duty: float, vbat: float):
    """The observer's time update restated from its docstring with the model's own methods
    (va(x3), Fs, Fc): linearly implicit current, sticking speed, trapezoidal position."""
    model = observer.model
    x1, x2, x3, d = state
    dt = observer.sample_time / observer.substeps
    for _ in range(observer.substeps):
        v, dv = model.va(x3)
        x3_next = x3 + dt * (vbat * duty - model.plant.emf_per_speed * x2 - v) / (model.inductance + dt * dv)
        force = model.plant.thrust_per_ampere * x3 - model.spring.force(x1) - d
        level = model.friction.level(x1)
        if x2 == 0.0:
            x2_next = 0.0 if abs(force) <= level else dt * (force - math.copysign(level, force)) / model.mass
        else:
            direction = 1.0 if x2 > 0.0 else -1.0
            x2_next = x2 + dt * (force - direction * level - model.friction.viscous * x2) / model.mass
            x2_next = 0.0 if x2_next * direction < 0.0 else x2_next
        x1 += 0.5 * dt * (x2 + x2_next)
        x2, x3 = x2_next, x3_next
    return (x1, x2, x3, d)


def test_observer_prediction_is_its_documented_update(settings):
    """The prediction evaluates va inline for speed: it must give, to the bit, what the plain
    restatement gives, inside the va table, beyond both ends of it, sticking and sliding."""
    observer = make_observer(settings)
    knots = observer.model.va.current
    rng = np.random.default_rng(5)
    states = [(0.0, 0.0, 0.0, 0.0), (0.004, 0.0, 1.0, 3.0), (0.012, -0.05, knots[0] - 5.0, 0.0),
              (0.009, 0.08, knots[-1] + 5.0, -20.0)]
    states += [(rng.uniform(-0.001, 0.018), rng.choice([0.0, rng.normal(0, 0.1)]),
                rng.uniform(knots[0] - 2.0, knots[-1] + 2.0), rng.normal(0, 10.0)) for _ in range(200)]
    for state in states:
        for duty in (-1.0, -0.1, 0.0, 0.35, 1.0):
            observer.state = state
            observer.predict(duty, 12.0)
            assert observer.state == reference_prediction(observer, state, duty, 12.0)



# ------------------------------------------------------------------------------------------------------
# 3. the observer in open loop on the plant
# ------------------------------------------------------------------------------------------------------
# duty profile [(until t [s], duty)], then a slow sine: out to ~10 mm, back to ~3.4 mm, out to ~15 mm
DUTY_PROFILE = ((0.04, 0.5), (0.07, 0.2), (0.12, 0.45), (0.16, 0.3), (0.22, 0.4), (0.30, -0.1), (0.36, 0.05),
                (0.42, -0.3), (0.5, 0.1))
OPEN_LOOP_SAMPLES = 1000
LOAD_FROM = 0.5   # s
LOAD = 150.0      # N


def open_loop_duty(t: float) -> float:
    for end, duty in DUTY_PROFILE:
        if t < end:
            return duty
    return 0.25 + 0.2 * math.sin(2.0 * math.pi * 3.0 * (t - 0.5))


def observe_open_loop(settings: ControllerSettings, load: float, seed: int = 3) -> dict[str, np.ndarray]:
    """Plant driven by the duty profile at 1 ms; the observer fed quantized, noisy measurements."""
    ts, vbat = settings.sample_time, settings.plant.battery_voltage
    qp, qc = adcs(settings)
    plant = ActuatorPlant(settings.plant)
    plant.reset(0.0, 0.0, 0.0)
    observer = make_observer(settings)
    observer.reset(qp(0.0), qc(0.0))
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(OPEN_LOOP_SAMPLES):
        t = k * ts
        x1, x2, x3 = plant.y
        estimate = observer.correct(qp(x1 + 2e-6 * rng.normal()), qc(x3 + 0.05 * rng.normal()))
        duty = open_loop_duty(t)
        rows.append((t, x1, x2, x3, *estimate))
        observer.predict(duty, vbat)
        plant.time = t
        plant.advance(duty, load if t >= LOAD_FROM else 0.0, ts)
    a = np.array(rows)
    return {"t": a[:, 0], "x": a[:, 1:4], "estimate": a[:, 4:7], "force": a[:, 7]}


@pytest.fixture(scope="module")
def open_loop(settings) -> dict[str, np.ndarray]:
    return observe_open_loop(settings, 0.0)


@pytest.fixture(scope="module")
def open_loop_loaded(settings) -> dict[str, np.ndarray]:
    return observe_open_loop(settings, LOAD)


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def test_open_loop_profile_crosses_the_stroke_and_back(open_loop):
    x1, t = open_loop["x"][:, 0], open_loop["t"]
    assert np.max(x1[t < 0.25]) > 10e-3          # out to 10.3 mm
    assert np.min(x1[(t > 0.3) & (t < 0.5)]) < 4e-3   # back to 3.4 mm
    assert np.max(x1) > 14e-3                    # out again to 15 mm
    speed = open_loop["x"][:, 1]
    assert np.max(speed) > 0.07 and np.min(speed) < -0.06


def test_observer_tracks_the_speed_in_open_loop(open_loop, open_loop_loaded):
    for run, rms_bound, max_bound in ((open_loop, 0.6e-3, 2.5e-3), (open_loop_loaded, 0.8e-3, 6e-3)):
        after = run["t"] >= 0.02
        error = run["estimate"][after] - run["x"][after]
        # measured without load: speed rms 0.30 mm/s, max 1.05 mm/s; with the 150 N load step: 0.41, 3.5
        assert rms(error[:, 1]) < rms_bound
        assert np.max(np.abs(error[:, 1])) < max_bound
        # position (measured rms 1.4 um, max 5 um) and current (0.05 A rms, the sensor noise, max 0.18 A)
        assert np.max(np.abs(error[:, 0])) < 10e-6
        assert rms(error[:, 2]) < 0.1


def test_observer_force_estimate_converges_to_an_axial_load(open_loop, open_loop_loaded):
    t = open_loop["t"]
    # without load the force estimate only wanders: measured max 18.7 N
    assert np.max(np.abs(open_loop["force"][t >= 0.02])) < 30.0
    force = open_loop_loaded["force"]
    assert np.max(np.abs(force[t < LOAD_FROM])) < 30.0
    converged = t >= LOAD_FROM + 0.05
    # measured: mean 149.6 N, within 127.6 ... 163.0 N per sample
    assert np.mean(force[converged]) == pytest.approx(LOAD, abs=3.0)
    assert np.max(np.abs(force[converged] - LOAD)) < 35.0
    assert np.all(force[(t >= LOAD_FROM + 0.02) & (t < LOAD_FROM + 0.05)] > 0.7 * LOAD)  # within ~20 ms


# ------------------------------------------------------------------------------------------------------
# 4. closed loop: the specification per variant and plant
# ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", STEP_SCENARIOS)
def test_default_meets_the_specification_on_every_step(run, scenarios, name):
    # measured worst: settling 0.125 s (full-stroke 0 -> 13), overshoot 0.025 mm, steady error 0.021 mm
    out = run(name, "default")
    assert_spec(scenarios[name], out, overshoot=OVERSHOOT_SPEC)
    assert_spec(scenarios[name], out, settle=0.13, steady=0.05e-3, overshoot=0.05e-3)  # regression


def test_default_sine_peak_error_below_half_the_pids(run, scenarios):
    sc = scenarios["sine-4rad"]
    peaks = {}
    for controller in ("default", "pid"):
        out = run(sc.name, controller)
        peaks[controller] = scenario_metrics(sc, out["time"], out["reference"], out["position"], out["u"])
    # measured: default peak 0.035 mm, rms 0.0065 mm; PID peak 0.33 mm, rms 0.18 mm
    assert peaks["default"].peak_error < 0.5 * peaks["pid"].peak_error
    assert peaks["default"].peak_error < 0.06e-3
    assert peaks["default"].rms_error < 0.02e-3


@pytest.fixture(scope="module")
def heavy_low_friction_plant(settings) -> ActuatorParameters:
    p = settings.plant
    heavier = {key: 1.2 * getattr(p, key) for key in ("mass", "rotor_inertia")}
    friction = ("coulomb_friction", "motor_friction_torque", "viscous_friction", "load_friction_slope")
    lighter = {key: 0.5 * getattr(p, key) for key in friction}
    return p.replace(**heavier, **lighter)


@pytest.mark.parametrize("name", STEP_SCENARIOS)
def test_default_keeps_the_spec_with_mass_plus_20_and_friction_minus_50_percent(
        run, scenarios, heavy_low_friction_plant, name):
    out = run(name, "default", "mismatch", plant_params=heavy_low_friction_plant)
    # measured worst: settling 0.129 s, overshoot 0.030 mm, steady error 0.017 mm
    assert_spec(scenarios[name], out, overshoot=0.1e-3)
    assert not np.array_equal(out["position"], run(name, "default")["position"])  # the plant did change


@pytest.mark.parametrize("vbat", [10.0, 14.0])
@pytest.mark.parametrize("name", STEP_SCENARIOS)
def test_default_keeps_the_spec_at_10_and_14_volt_with_measured_battery(run, scenarios, settings, name, vbat):
    out = run(name, "default", f"vbat{vbat}", plant_params=settings.plant.replace(battery_voltage=vbat),
              measured_battery=True)
    # measured worst: settling 0.141 s (10 V, full-stroke 0 -> 13), overshoot 0.028 mm, steady 0.025 mm
    assert_spec(scenarios[name], out, overshoot=0.1e-3)


def test_measured_battery_voltage_makes_the_unsaturated_loop_voltage_invariant(run, settings):
    """step-11-12 never saturates: u ~ 1/vbat in B and fs, so vbat*u and the motion do not change."""
    nominal = run("step-11-12", "default")
    assert np.max(np.abs(nominal["u"])) < 1.0
    for vbat in (10.0, 14.0):
        plant = settings.plant.replace(battery_voltage=vbat)
        out = run("step-11-12", "default", f"vbat{vbat}", plant_params=plant, measured_battery=True)
        assert np.max(np.abs(out["u"])) < 1.0
        np.testing.assert_allclose(out["u"] * vbat, nominal["u"] * 12.0, rtol=0, atol=1e-6)
        np.testing.assert_allclose(out["position"], nominal["position"], rtol=0, atol=1e-9)


def test_unknown_low_battery_voltage_breaks_the_overshoot_without_the_estimator(run, scenarios, settings):
    """docs/paper-findings.md#battery-voltage: 10 V unknown to the controller and not estimated (the
    estimator's prior deviation and drift 0: it keeps the nominal 12 V) gives ~0.54 mm overshoot
    (measured 0.37, 0.54 mm); the estimator holds the spec there (tests/control/test_battery.py)."""
    sc = scenarios["full-stroke"]
    frozen = dataclasses.replace(settings.battery, measured=False, prior_deviation=0.0, drift=0.0)
    out = run(sc.name, "default", "vbat10-assumed", plant_params=settings.plant.replace(battery_voltage=10.0),
              settings=dataclasses.replace(settings, battery=frozen), measured_battery=False)
    assert min(m.overshoot for m in segments(sc, out)) > OVERSHOOT_SPEC


@pytest.mark.parametrize("name", STEP_SCENARIOS)
def test_filtered_meets_the_specification_on_every_step(run, scenarios, name):
    """models/controller.toml [variants.filtered]: (s + 130)^4, 4 ms tracking. Measured worst: overshoot
    0.028 mm (full-stroke 13 -> 0), settling 0.132 s (0 -> 13), steady error 0.018 mm; at (s + 100)^4 with
    20 ms the overshoot was 0.28-0.49 mm on every step (issue 19)."""
    out = run(name, "filtered")
    assert_spec(scenarios[name], out, overshoot=OVERSHOOT_SPEC)
    assert_spec(scenarios[name], out, settle=0.14, steady=0.05e-3, overshoot=0.05e-3)  # regression


@pytest.mark.parametrize("name", ["step-0-10-11-0", "full-stroke"])
def test_pid_is_worse_than_default_on_each_large_step(run, scenarios, name):
    sc = scenarios[name]
    pid, default = segments(sc, run(name, "pid")), segments(sc, run(name, "default"))
    assert len(pid) == len(default) == len(sc.segments())
    for i, (a, b) in enumerate(zip(pid, default, strict=True)):
        # measured: PID never settles or takes 0.38 s, steady error 0.09-0.20 mm; default <= 0.125 s, 0.008 mm
        assert settling(a) > settling(b) or a.steady_state_error > b.steady_state_error, f"segment {i}"
    assert max(m.steady_state_error for m in pid) > STEADY_SPEC


def dominant_frequency(t: np.ndarray, e: np.ndarray) -> float:
    """Angular frequency [rad/s] from the zero crossings (linearly interpolated) of the detrended e."""
    e = e - np.polyval(np.polyfit(t, e, 1), t)
    idx = np.flatnonzero(np.signbit(e[1:]) != np.signbit(e[:-1]))
    crossings = t[idx] - e[idx] * (t[idx + 1] - t[idx]) / (e[idx + 1] - e[idx])
    assert len(crossings) >= 3
    return math.pi * (len(crossings) - 1) / (crossings[-1] - crossings[0])


def test_paper_law_misses_the_spec_with_a_52_rad_per_s_oscillation(run, scenarios):
    """docs/paper-findings.md#the-printed-law-oscillates. Measured (zero crossings, last 300 ms): 50.6,
    48.9, 51.0 rad/s on step-0-10-11-0 (FFT peaks 49.7-49.9 rad/s), half peak-to-peak 1.39, 0.87,
    1.57 mm; 48.4-51.5 rad/s on all four."""
    sc = scenarios["step-0-10-11-0"]
    out = run(sc.name, "paper")
    t, e = out["time"], out["reference"] - out["position"]
    for m in segments(sc, out):
        assert settling(m) > SETTLING_SPEC or m.steady_state_error > STEADY_SPEC
        window = (t >= m.end - 0.3) & (t < m.end - 1e-9)
        assert 44.0 < dominant_frequency(t[window], e[window]) < 58.0
        assert 0.5 * np.ptp(e[window]) > 0.3e-3
        # sustained, not decaying away: the last 150 ms swing at least half as much as the 150 ms before
        first, last = window & (t < m.end - 0.15), window & (t >= m.end - 0.15)
        assert np.ptp(e[last]) > 0.5 * np.ptp(e[first])  # measured ratios 0.70-0.73


def test_same_run_twice_is_bit_identical(run, scenarios):
    again = run_closed_loop(scenarios["step-0-10-11-0"], "default", noise=PAPER_NOISE)
    first = run("step-0-10-11-0", "default")
    assert again.dtype == first.dtype
    assert again.tobytes() == first.tobytes()


def test_default_meets_the_spec_on_the_exact_stick_slip_plant(scenarios, run):
    sc = scenarios["step-0-10-11-0"]
    out = run(sc.name, "default", "exact", friction_model=EXACT)
    # measured: settling 0.108, 0.049, 0.110 s; overshoot <= 0.021 mm; steady error <= 0.016 mm
    assert_spec(sc, out, overshoot=OVERSHOOT_SPEC)
    assert not np.array_equal(out["position"], run(sc.name, "default")["position"])


# ------------------------------------------------------------------------------------------------------
# 5. sampled-data state: snapshot/restore mid-run continues bit-identically
# ------------------------------------------------------------------------------------------------------
def loop_samples(ctrl, plant: ActuatorPlant, scenario: Scenario, vbat: float, ts: float, first: int,
                 last: int, n: int) -> list[tuple[float, ...]]:
    """Samples first..last of `run_closed_loop`'s loop of n + 1 samples: (u, x1, x2, x3) at each."""
    rows = []
    for k in range(first, last + 1):
        t = k * ts
        x1, x2, x3 = plant.y
        u = ctrl.sample(scenario.reference(t), x1, x3, vbat)  # the controller's sensors add the noise
        rows.append((u, x1, x2, x3))
        if k < n:
            plant.time = t
            plant.advance(u, 0.0, ts)
    return rows


@pytest.mark.parametrize("controller", ["default", "paper", "pid"])
def test_snapshot_restore_mid_run_continues_bit_identically(run, scenarios, settings, controller):
    sc = scenarios["step-0-10-11-0"]
    ts, vbat = settings.sample_time, settings.plant.battery_voltage
    n = int(round(sc.stop_time / ts))
    split = 470  # 20 ms into the 10 -> 11 mm step: set-point shaping, integral and observer all moving

    def fresh():
        ctrl = make_controller(settings, controller, PAPER_NOISE)  # as run_closed_loop
        assert isinstance(ctrl, PidController if controller == "pid" else TripleStepController)
        plant = ActuatorPlant(settings.plant, tolerances=DEFAULT_TOLERANCES)  # as run_closed_loop
        x0 = sc.initial_position
        plant.reset(x0, 0.0, holding_current(plant.model, x0))
        ctrl.reset(sc.reference(0.0), plant.y[0], plant.y[2])
        return ctrl, plant

    ctrl, plant = fresh()
    head = loop_samples(ctrl, plant, sc, vbat, ts, 0, split - 1, n)
    snap = json.loads(json.dumps({"controller": ctrl.snapshot(), "plant": plant.snapshot()}))
    tail = loop_samples(ctrl, plant, sc, vbat, ts, split, n, n)
    # this loop is run_closed_loop's own
    reference = run(sc.name, controller)
    assert [r[0] for r in head + tail] == reference["u"].tolist()
    assert [r[1] for r in head + tail] == reference["position"].tolist()
    assert len({r[0] for r in tail}) > 100  # the duty moves after the split

    ctrl2, plant2 = fresh()  # a new instance restored from the JSON round trip
    ctrl2.restore(snap["controller"])
    plant2.restore(snap["plant"])
    assert loop_samples(ctrl2, plant2, sc, vbat, ts, split, n, n) == tail

    ctrl.restore(snap["controller"])  # the used instance, rewound
    plant.restore(snap["plant"])
    assert loop_samples(ctrl, plant, sc, vbat, ts, split, n, n) == tail


def test_pid_gains_read_literally_give_a_bang_bang_limit_cycle(run, scenarios, settings):
    """docs/paper-findings.md#pid-gain-units: the paper's Kp = 70000 read as duty per metre saturates
    almost always, with ~+-100 A currents and ~0.25 mm steady error that happens to mimic the paper's
    numbers."""
    literal = dataclasses.replace(settings, pid=dataclasses.replace(settings.pid, literal_gains=True))
    sc = scenarios["step-0-10-11-0"]
    out = run(sc.name, "pid", "literal", settings=literal)
    hold = out[(out["time"] > 0.3) & (out["time"] < 0.45)]
    assert np.mean(np.abs(hold["u"]) == 1.0) > 0.9          # measured 0.97
    assert np.count_nonzero(np.diff(np.sign(hold["u"]))) > 10  # measured 19 reversals in 150 ms
    assert np.max(np.abs(hold["current"])) > 80.0             # measured 102 A
    for m in segments(sc, out):
        assert 0.1e-3 < m.steady_state_error < 0.4e-3          # measured 0.19-0.24 mm
        assert m.dither > 100.0                                # measured 260-300 /s


@pytest.mark.parametrize("variant", ["filtered", "default"])
def test_without_anti_windup_the_integral_winds_up(scenarios, settings, variant):
    """docs/paper-findings.md#anti-windup: with back-calculation effectively off (tracking time 1e9 s)
    the k0 = -1e6 integral winds up during the saturated travel: millimetres of overshoot instead of
    < 0.5 mm."""
    sc = scenarios["step-0-10-11-0"]
    off = dataclasses.replace(settings.variants[variant], anti_windup_time=1e9)
    windup = dataclasses.replace(settings, variants={**settings.variants, variant: off})
    with_aw = segments(sc, run_closed_loop(sc, variant, settings=settings, noise=PAPER_NOISE))
    without = segments(sc, run_closed_loop(sc, variant, settings=windup, noise=PAPER_NOISE))
    assert max(m.overshoot for m in with_aw) < 0.5e-3
    assert max(m.overshoot for m in without) > 2e-3  # measured: filtered 23.1 mm, default 2.6 mm
