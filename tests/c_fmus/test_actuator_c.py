"""ClutchActuatorC: the Python actuator plant's equations and solver in C (cfmu layer), other names
and units. Checked against the plain-Python plant (same equations, two implementations), its va map
against scipy's PchipInterpolator, its interface against models/actuator.toml, and FMI conformance."""

from __future__ import annotations

import ctypes
import dataclasses
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from scipy.interpolate import PchipInterpolator

from clutch_fmu.c_fmus import c_fmus
from clutch_fmu.c_fmus.actuator_c import actuator_c_constants
from clutch_fmu.c_fmus.build import build_c_fmu
from clutch_fmu.errors import ParameterError
from clutch_fmu.plant.actuator import DEFAULT_TOLERANCES, ActuatorPlant, SolverTolerances
from clutch_fmu.plant.open_loop import run_open_loop
from clutch_fmu.plant.parameters import PLANT_KEYS, load_actuator
from cosim.conformance.check import check_fmu, failures
from cosim.master.fmilog import release, routed_callbacks

STEP = 1e-3
OUTPUTS = ("pos_mm", "speed_mm_s", "current_A", "spring_force_N", "friction_force_N", "stop_force_N")
TOLERANCE_KEYS = ("rtol", "atol_position", "atol_velocity", "atol_current")


@pytest.fixture(scope="module")
def fmu(fmu_dir) -> Path:
    return fmu_dir / "ClutchActuatorC.fmu"  # built once, by clutch-fmu build's registry (conftest)


@pytest.fixture(scope="module")
def unzipped(fmu, tmp_path_factory) -> str:
    return extract(str(fmu), unzipdir=str(tmp_path_factory.mktemp("actc_unzipped")))


class CPlant:
    """One ClutchActuatorC instance under fmpy's FMU2Slave, variables by name, its log kept."""

    def __init__(self, unzipped: str, name: str = "plant"):
        self.md = read_model_description(unzipped)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple] = []
        self.callbacks, self.key = routed_callbacks(lambda *m: self.messages.append(m))
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipped,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate(callbacks=self.callbacks)
        self.slave.setupExperiment(startTime=0.0)

    def set(self, **values: float) -> None:
        for name, value in values.items():
            if isinstance(value, bool):
                self.slave.setBoolean([self.vr[name]], [value])
            else:
                self.slave.setReal([self.vr[name]], [float(value)])

    def get(self, *names: str) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def counters(self) -> dict[str, int]:
        names = ("solver_steps", "solver_rejected", "rhs_evaluations")
        return dict(zip(names, self.slave.getInteger([self.vr[n] for n in names]), strict=True))

    def initialize(self, **parameters: float) -> None:
        self.slave.enterInitializationMode()
        self.set(**parameters)
        self.slave.exitInitializationMode()

    def errors(self) -> list[str]:
        return [msg.decode() if isinstance(msg, bytes) else msg for status, _, msg in self.messages
                if status == 3]

    def close(self) -> None:
        self.slave.freeInstance()
        release(self.key)


@pytest.fixture
def c_plant(unzipped):
    plant = CPlant(unzipped)
    yield plant
    plant.close()


# -- a duty profile through the whole stroke and back (open loop: the spring's hump past ~10 mm
#    makes a held duty run away, so the travel is driven and braked, then ramps and steps) -----------
def duty(t: float) -> float:
    if t < 0.12:
        return 1.0                          # full duty: travel towards release
    if t < 0.15:
        return -1.0                         # brake near the end of the stroke (~17 mm)
    if t < 0.30:
        return 0.16 - 0.3 * (t - 0.14)      # ramp down while the spring holds it
    if t < 0.40:
        return 0.1                          # step
    if t < 0.45:
        return -0.5                         # drive back
    if t < 0.60:
        return 0.02 + 0.8 * (t - 0.45)      # ramp up again
    if t < 0.80:
        return 0.12 + 0.03 * math.sin(60.0 * t)
    return -0.3 if t < 0.9 else 0.0         # back towards the engaged end, then free


def load(t: float) -> float:
    return 0.0 if t < 0.2 else 120.0 if t < 0.6 else -50.0


def run_c(plant: CPlant, stop_time: float, duty=duty, load=load) -> np.ndarray:
    """Step the C plant as reference.run_open_loop steps the Python one; rows of OUTPUTS in SI."""
    n = int(round(stop_time / STEP))
    rows = [plant.get(*OUTPUTS)]
    for k in range(n):
        t = k * STEP
        plant.set(duty_percent=100.0 * duty(t), load_force_N=load(t))
        plant.slave.doStep(t, STEP)
        rows.append(plant.get(*OUTPUTS))
    out = np.array(rows)
    out[:, :2] *= 1e-3  # mm, mm/s -> m, m/s
    return out


def python_plant(params=None, tolerances: SolverTolerances = DEFAULT_TOLERANCES) -> ActuatorPlant:
    return ActuatorPlant(params or load_actuator(), tolerances=tolerances)


def compare(c: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """Largest differences C - Python over the run, SI."""
    names = ("position", "velocity", "current", "spring_force", "friction_force", "stop_force")
    return {n: float(np.max(np.abs(c[:, j] - ref[n]))) for j, n in enumerate(names)}


# Bound on the position difference. Both run the same Rodas3 with the same step control, so they agree
# to rounding until a step-size decision (err <= 1 near 1) flips; from then on each is a solution of
# the same equations whose local error per solver step is held below atol + rtol |x1|
# (1e-8 m + 1e-5 * 17 mm = 1.8e-7 m with DEFAULT_TOLERANCES): 1 um leaves a factor of five for the
# accumulation over a few flipped steps. The current's bound: 1e-3 of its range over the run.
POSITION_BOUND = 1e-6  # m
CURRENT_BOUND = 1e-3   # of the current's range


def test_matches_the_python_plant_through_the_stroke_and_back(c_plant):
    plant = python_plant()
    ref = run_open_loop(plant, duty, 1.0, STEP, load)
    c_plant.initialize()
    c = run_c(c_plant, 1.0)
    # the profile does what it is meant to: the whole stroke and back, current both ways
    assert ref["position"].max() > 16.5e-3 and ref["position"][-1] < 2e-3
    assert ref["current"].min() < -20.0 and ref["current"].max() > 20.0
    diff = compare(c, ref)
    assert diff["position"] <= POSITION_BOUND
    assert diff["current"] <= CURRENT_BOUND * np.ptp(ref["current"])
    assert diff["velocity"] <= 1e-3 * np.ptp(ref["velocity"])
    assert diff["spring_force"] <= 1e-3 * np.ptp(ref["spring_force"])
    assert diff["friction_force"] <= 1e-3 * np.ptp(ref["friction_force"])
    # the same solver with the same control does the same work (within 10 %)
    work = c_plant.counters()
    assert abs(work["solver_steps"] - plant.stats.steps) <= 0.1 * plant.stats.steps
    assert abs(work["rhs_evaluations"] - plant.stats.rhs_evaluations) <= 0.1 * plant.stats.rhs_evaluations
    assert work["solver_steps"] > 1000  # more than one step per communication step: error-controlled


def test_matches_with_other_parameters_tolerances_and_start(c_plant):
    """A host's values, not the start values: another spring (the C model finds its contact point x0
    itself), mass, supply voltage, tighter tolerances, a start position."""
    changes = {"spring_c0": -20.0, "mass": 1.5, "battery_voltage": 13.0}
    tol = SolverTolerances(rtol=1e-7, atol_position=1e-10, atol_velocity=1e-7, atol_current=1e-5)
    plant = python_plant(load_actuator().replace(**changes), tol)
    plant.reset(3e-3, 0.0, 0.0)
    ref = run_open_loop(plant, duty, 0.5, STEP, load)
    c_plant.initialize(**changes, pos_start_mm=3.0, **dataclasses.asdict(tol))
    c = run_c(c_plant, 0.5)
    diff = compare(c, ref)
    assert diff["position"] <= 1e-8  # 100x tighter tolerances than the defaults: 100x tighter bound
    assert diff["current"] <= 1e-5 * np.ptp(ref["current"])
    assert diff["spring_force"] <= 1e-5 * np.ptp(ref["spring_force"])
    default_steps = python_plant()
    run_open_loop(default_steps, duty, 0.5, STEP, load)
    assert c_plant.counters()["solver_steps"] > 2 * default_steps.stats.steps  # the tolerances arrived


# issue 19 item 3: the parameters that were not parameters, and the motor's, changed by the host
ITEM3_CHANGES = ({"armature_resistance": 0.2025}, {"armature_resistance": 0.0975}, {"screw_lead": 0.0044},
                 {"spring_scale": 1.1}, {"spring_scale": 0.9, "spring_c0": -20.0},
                 {"torque_constant": 0.0495, "back_emf_constant": 0.0405, "rotor_inertia": 5.5e-5})


@pytest.mark.parametrize("changes", ITEM3_CHANGES, ids=lambda c: ",".join(f"{k}={v:g}" for k, v in c.items()))
def test_matches_with_changed_resistance_lead_spring_scale_and_motor(c_plant, changes):
    plant = python_plant(load_actuator().replace(**changes))
    ref = run_open_loop(plant, duty, 0.6, STEP, load)
    nominal = run_open_loop(python_plant(), duty, 0.6, STEP, load)
    c_plant.initialize(**changes)
    c = run_c(c_plant, 0.6)
    diff = compare(c, ref)
    assert diff["position"] <= POSITION_BOUND
    assert diff["current"] <= CURRENT_BOUND * np.ptp(ref["current"])
    assert diff["spring_force"] <= 1e-3 * np.ptp(ref["spring_force"])
    # the change arrived in both: far beyond the bound from the nominal run
    assert np.max(np.abs(ref["position"] - nominal["position"])) > 100 * POSITION_BOUND


def test_external_spring_and_start_current_match_the_python_plant(c_plant):
    """The launch's plant (launch_c.ssd): the spring's force left out (it arrives as load_force_N,
    here a driveline-like release force), at rest on 9 mm with a start current; the Python plant with
    external_spring and the same start state gives the same run."""
    params = load_actuator()
    release = lambda t: 300.0 + 4e4 * max(0.0, 0.2 - t) * 0.01  # N: pushes back like the spring  # noqa: E731
    drive = lambda t: 0.12 if t < 0.1 else 0.05  # noqa: E731
    plant = ActuatorPlant(params, tolerances=DEFAULT_TOLERANCES, external_spring=True)
    plant.reset(9e-3, 0.0, 6.5)
    ref = run_open_loop(plant, drive, 0.3, STEP, release)
    c_plant.initialize(pos_start_mm=9.0, current_start_A=6.5, external_spring=True)
    assert c_plant.get("current_A", "spring_force_N") == [6.5, 0.0]
    c = run_c(c_plant, 0.3, drive, release)
    diff = compare(c, ref)
    assert np.all(c[:, 3] == 0.0)  # no spring force of its own
    assert np.ptp(ref["position"]) > 1e-3  # it moved: the release force and the drive both act
    assert diff["position"] <= POSITION_BOUND
    assert diff["current"] <= CURRENT_BOUND * np.ptp(ref["current"])


def test_initial_outputs_follow_the_start_position(c_plant):
    c_plant.slave.enterInitializationMode()
    c_plant.set(pos_start_mm=12.5)
    pos, speed, current, fs, ff, f_stop = c_plant.get(*OUTPUTS)  # in initialization mode
    model = python_plant().model
    assert (pos, speed, current, f_stop) == (12.5, 0.0, 0.0, 0.0)
    assert fs == pytest.approx(model.spring.force(12.5e-3), rel=1e-14)
    # at rest the spring (719 N) beats the break-away level: Ff = -Fc(12.5 mm) (issue 19 friction)
    assert ff == pytest.approx(-model.friction.level(12.5e-3), rel=1e-14)
    c_plant.slave.exitInitializationMode()
    assert c_plant.get("pos_mm") == [12.5]


def test_the_friction_holds_the_load_set_between_steps(c_plant):
    """At rest at 8 mm on the holding current, friction_force_N follows a load set in step mode before
    the next step (direct feedthrough), as the Python plant's does: it balances the load while the
    load is within the break-away level, and is the level beyond it."""
    plant = python_plant()
    m = plant.model
    hold = m.spring.force(8e-3) / m.thrust_per_ampere
    c_plant.initialize(pos_start_mm=8.0, current_start_A=hold,
                       duty_percent=100.0 * m.va(hold)[0] / m.battery_voltage)
    plant.reset(8e-3, 0.0, hold)
    c_plant.slave.doStep(0.0, 1e-3)
    plant.advance(m.va(hold)[0] / m.battery_voltage, 0.0, 1e-3)
    level = m.friction.level(8e-3)
    for load_force in (30.0, -60.0, 2.0 * level):
        c_plant.set(load_force_N=load_force)
        plant.load = load_force
        (ff,) = c_plant.get("friction_force_N")
        assert ff == pytest.approx(plant.friction_force, rel=1e-12, abs=1e-9)
        assert ff == pytest.approx(max(-load_force, -level), rel=1e-6)


@pytest.mark.parametrize("c0", [-20.0, 10.0])
def test_the_contact_point_of_other_spring_coefficients(unzipped, c0):
    """x0 found by the C model (bisection) where numpy's roots put it: no spring force just below,
    a positive one just above."""
    x0 = python_plant(load_actuator().replace(spring_c0=c0)).model.spring.x0
    for factor, positive in ((1.0 - 1e-12, False), (1.0 + 1e-12, True)):
        plant = CPlant(unzipped)
        try:
            plant.initialize(spring_c0=c0, pos_start_mm=x0 * 1e3 * factor)
            (fs,) = plant.get("spring_force_N")
        finally:
            plant.close()
        assert (fs > 0.0) if positive else (fs == 0.0)


# -- va(x3): the C PCHIP against scipy's ------------------------------------------------------------
def c_va(binary: Path):
    lib = ctypes.CDLL(str(binary))
    fn = lib.clutch_actuator_c_va
    fn.restype = ctypes.c_double
    fn.argtypes = [ctypes.c_double, ctypes.POINTER(ctypes.c_double)]

    def va(i: float) -> tuple[float, float]:
        slope = ctypes.c_double()
        return fn(i, ctypes.byref(slope)), slope.value
    return va


def extract_binary(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        name = next(n for n in z.namelist() if n.startswith("binaries/linux64/"))
        path = dest / Path(name).name
        path.write_bytes(z.read(name))
    return path


def expected_va(x: np.ndarray, y: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """scipy's PchipInterpolator inside the table; outside, the line through the end point with the
    end slope (voltage_map.py's extrapolation, not scipy's cubic one)."""
    pchip = PchipInterpolator(x, y)
    slope = pchip.derivative()
    value, deriv = pchip(points), slope(points)
    end_slope = slope(np.array([x[0], x[-1]]))
    below, above = points < x[0], points > x[-1]
    value[below] = y[0] + end_slope[0] * (points[below] - x[0])
    deriv[below] = end_slope[0]
    value[above] = y[-1] + end_slope[1] * (points[above] - x[-1])
    deriv[above] = end_slope[1]
    return value, deriv


def assert_va_matches(va, x, y) -> None:
    x, y = np.asarray(x, float), np.asarray(y, float)
    span = x[-1] - x[0]
    points = np.concatenate([np.linspace(x[0] - 0.5 * span, x[-1] + 0.5 * span, 4001), x,
                             np.nextafter(x, np.inf), np.nextafter(x, -np.inf)])
    value, deriv = expected_va(x, y, points)
    got = np.array([va(p) for p in points])
    scale = max(1.0, float(np.max(np.abs(y))))
    assert np.max(np.abs(got[:, 0] - value)) <= 1e-12 * scale
    slope_scale = max(1.0, float(np.max(np.abs(np.diff(y) / np.diff(x)))))
    assert np.max(np.abs(got[:, 1] - deriv)) <= 1e-12 * slope_scale


def test_va_map_is_scipys_pchip_in_and_outside_the_table(fmu, tmp_path):
    va = c_va(extract_binary(fmu, tmp_path))
    table = load_actuator().voltage_map
    assert_va_matches(va, table.current, table.voltage)
    # and the Python plant's VoltageMap, bit for bit (the same slopes, the same formula)
    for i in np.linspace(-150.0, 150.0, 3001):
        assert va(float(i)) == table(float(i))


@pytest.mark.parametrize("x, y", [
    # sign changes, flat pieces, zero slopes at the ends, uneven spacing: every branch of scipy's
    # _find_derivatives and _edge_case
    ([-3.0, -1.0, -0.5, 0.0, 0.2, 1.0, 2.5, 3.0, 4.5, 5.0],
     [2.0, -1.0, -1.0, 0.5, 3.0, 2.9, -4.0, 1.0, 1.0, 0.0]),
    ([0.0, 1.0, 1.1, 5.0], [0.0, 10.0, 10.5, 0.0]),   # the end rule's 3 m0 clamp
    ([0.0, 1.0, 3.0], [1.0, 0.0, 5.0]),               # three points
    ([-2.0, 4.0], [1.0, -2.0]),                       # two points: a line
])
def test_pchip_replicates_scipy_on_awkward_tables(x, y, tmp_path):
    spec = c_fmus()["ClutchActuatorC"]
    constants = {**actuator_c_constants(), "VA_CURRENT": x, "VA_VOLTAGE": y}
    variant = dataclasses.replace(spec, constants=lambda: constants)
    binary = extract_binary(build_c_fmu(variant, tmp_path), tmp_path)
    assert_va_matches(c_va(binary), x, y)


# -- interface and conformance ----------------------------------------------------------------------
def test_interface_names_units_and_start_values_from_the_data(fmu):
    md = read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    units = {"duty_percent": "%", "load_force_N": "N", "pos_mm": "mm", "speed_mm_s": "mm/s",
             "current_A": "A", "spring_force_N": "N", "friction_force_N": "N", "pos_start_mm": "mm",
             "stop_force_N": "N", "stop_lower_position": "m", "stop_upper_position": "m",
             "stop_restitution": "1"}
    assert {n: by_name[n].unit for n in units} == units
    assert [o.variable.name for o in md.outputs] == list(OUTPUTS)
    depends = {o.variable.name: [d.name for d in o.dependencies] for o in md.outputs}
    # direct feedthrough only of the load: into the friction that holds it while sticking (issue 19),
    # and into the stop force that balances it while resting on a stop
    assert depends == {**{n: [] for n in OUTPUTS}, "friction_force_N": ["load_force_N"],
                       "stop_force_N": ["load_force_N"]}
    assert (float(by_name["duty_percent"].min), float(by_name["duty_percent"].max)) == (-100.0, 100.0)
    params = load_actuator()
    for key in PLANT_KEYS:
        assert by_name[key].causality == "parameter"
        assert float(by_name[key].start) == getattr(params, key), key
    for key in TOLERANCE_KEYS:
        assert float(by_name[key].start) == getattr(DEFAULT_TOLERANCES, key)
    initial = {u.variable.name: None if u.dependencies is None else sorted(d.name for d in u.dependencies)
               for u in md.initialUnknowns}
    assert initial["friction_force_N"] is None  # at rest Ff balances the start state's net force: all
    assert initial["stop_force_N"] is None  # the start state, the load and most parameters
    assert initial["pos_mm"] == ["pos_start_mm"]
    assert initial["spring_force_N"] == sorted(["pos_start_mm", "spring_c0", "spring_c1", "spring_c2",
                                                "spring_c3", "external_spring"])
    assert initial["current_A"] == ["current_start_A"]
    assert (by_name["external_spring"].type, by_name["external_spring"].start) == ("Boolean", "false")
    header = actuator_c_constants()
    assert header["VA_CURRENT"] == list(params.voltage_map.current)
    assert header["SPRING_X0"] == python_plant().model.spring.x0


def test_conformance_check_passes(fmu):
    assert failures(check_fmu(fmu)) == []


# -- bad input -------------------------------------------------------------------------------------
def test_a_duty_above_100_percent_is_refused(c_plant):
    c_plant.initialize()
    with pytest.raises(FMICallException):
        c_plant.set(duty_percent=100.5)
    assert any("duty_percent" in m and "outside" in m for m in c_plant.errors())
    c_plant.set(duty_percent=100.0)  # the bound itself is fine, and the instance still steps
    c_plant.slave.doStep(0.0, STEP)
    assert c_plant.get("pos_mm")[0] > 0.0


@pytest.mark.parametrize("name, value", [("mass", 0.0), ("inductance", 0.0), ("screw_lead", 0.0),
                                         ("rtol", 0.0), ("atol_current", 0.0), ("armature_resistance", 0.0),
                                         ("spring_scale", 0.0)])
def test_a_non_positive_parameter_is_a_clear_error_at_initialization(c_plant, name, value):
    c_plant.slave.enterInitializationMode()
    c_plant.set(**{name: value})  # within min = 0: accepted by the set, refused by the model
    with pytest.raises(FMICallException):
        c_plant.slave.exitInitializationMode()
    assert f"parameter {name} must be > 0, got 0" in c_plant.errors()[0]


def test_a_negative_parameter_is_refused_when_set(c_plant):
    c_plant.slave.enterInitializationMode()
    with pytest.raises(FMICallException):
        c_plant.set(viscous_friction=-1.0)
    assert any("viscous_friction" in m for m in c_plant.errors())


def test_a_spring_without_contact_point_is_an_error(c_plant):
    c_plant.slave.enterInitializationMode()
    c_plant.set(spring_c0=1.0e4)  # positive over the whole stroke: never touches
    with pytest.raises(FMICallException):
        c_plant.slave.exitInitializationMode()
    assert "no contact point" in c_plant.errors()[0]


def test_a_resistance_that_makes_va_decrease_is_an_error_as_in_python(c_plant):
    """1 uOhm: the shipped table's smallest slope (0.149991 V/A) minus its 0.15 Ohm is below 0."""
    with pytest.raises(ParameterError) as python:
        load_actuator().replace("plant", armature_resistance=1e-6)
    c_plant.slave.enterInitializationMode()
    c_plant.set(armature_resistance=1e-6)
    with pytest.raises(FMICallException):
        c_plant.slave.exitInitializationMode()
    message = "[armature_resistance] 1e-06 Ohm makes va(x3) decrease (the table's own resistance is 0.15 Ohm"
    assert message in c_plant.errors()[0] and message in str(python.value)


@pytest.mark.parametrize("u", [0.5, -0.5, 1.0])
def test_a_held_duty_rests_on_the_end_stop_like_the_python_plant(c_plant, u):
    """A constant duty from rest, no load, for 1 s (before the end stops both failed near 0.58 s at
    +-0.5, with "step size below the minimum"): both run into the stop, land on it and rest there;
    the steady current is va^-1(vbat u) and the stop force balances thrust minus spring (stops.py)."""
    plant = python_plant()
    ref = run_open_loop(plant, lambda t: u, 1.0, STEP)
    c_plant.initialize()
    c = run_c(c_plant, 1.0, lambda t: u, lambda t: 0.0)
    diff = compare(c, ref)
    assert diff["position"] <= POSITION_BOUND
    assert diff["current"] <= CURRENT_BOUND * np.ptp(ref["current"])
    assert diff["stop_force"] <= 1e-3 * np.ptp(ref["stop_force"])
    model, stops = plant.model, plant.stops
    stop = stops.upper if u > 0 else stops.lower
    assert ref["position"][-1] == stop and c[-1, 0] == pytest.approx(stop, abs=1e-18)  # mm -> m
    assert ref["velocity"][-1] == 0.0 and c[-1, 1] == 0.0
    assert ref["position"].max() <= stops.upper and ref["position"].min() >= stops.lower
    i_steady = model.va.inverse(model.battery_voltage * u)
    assert c[-1, 2] == pytest.approx(i_steady, rel=1e-6)
    expected = -(model.thrust_per_ampere * i_steady - model.spring.force(stop))
    assert c[-1, 5] == pytest.approx(expected, rel=1e-6)
    assert ref["stop_force"][-1] == pytest.approx(expected, rel=1e-6)
    assert np.sign(expected) == -np.sign(u)  # the stop pushes back


def test_the_stop_force_follows_the_load_at_once(c_plant):
    """At rest on the upper stop the stop force is -(thrust - spring - load): a direct feedthrough of
    load_force_N (no step between), 0 once the load pulls the actuator off the stop."""
    c_plant.initialize()
    c = run_c(c_plant, 0.4, lambda t: 0.5, lambda t: 0.0)
    model = python_plant().model
    thrust, spring = model.thrust_per_ampere * c[-1, 2], model.spring.force(c[-1, 0])
    for load in (300.0, thrust - spring + 1.0):
        c_plant.set(load_force_N=load)
        expected = -(thrust - spring - load) if thrust - spring - load > 0.0 else 0.0
        assert c_plant.get("stop_force_N")[0] == pytest.approx(expected, rel=1e-12, abs=0.0)


def test_bounces_and_leaving_the_stop_match_the_python_plant(c_plant):
    """Restitution 0.5: the bounces end (below stop_rest_speed the impact is inelastic); then the duty
    reverses, the contact ends as the current falls through the release current, and the actuator
    travels back to the lower stop: the C plant as the Python one."""
    changes = {"stop_restitution": 0.5}
    plant = python_plant(load_actuator().replace(**changes))
    profile = lambda t: 1.0 if t < 0.3 else -0.6  # noqa: E731
    ref = run_open_loop(plant, profile, 0.6, STEP)
    c_plant.initialize(**changes)
    c = run_c(c_plant, 0.6, profile, lambda t: 0.0)
    diff = compare(c, ref)
    assert diff["position"] <= POSITION_BOUND
    assert diff["current"] <= CURRENT_BOUND * np.ptp(ref["current"])
    near = int(np.argmax(ref["position"] > plant.stops.upper - 0.1e-3))
    rest = int(np.argmax(ref["position"] == plant.stops.upper))
    assert near < rest < int(0.3 / STEP)  # bounced for a while, then at rest on the stop
    assert ref["velocity"][near:rest].min() < -0.02  # thrown back: v+ = -e v- (v- = 0.14 m/s)
    assert ref["velocity"][rest] == 0.0 and ref["stop_force"][rest] < 0.0
    assert ref["position"][-1] == plant.stops.lower  # left the upper stop, travelled to the lower
    assert c[rest, 0] == pytest.approx(plant.stops.upper, abs=1e-18)
    assert c[-1, 0] == pytest.approx(plant.stops.lower, abs=1e-18)


@pytest.mark.parametrize("name, value, message", [
    ("stop_upper_position", 0.0195, "spring load Fs turns negative within the stroke"),
    ("stop_lower_position", 0.02, "must be below [stop_upper_position]"),
    ("stop_restitution", 1.5, "[stop_restitution] must be <= 1"),
    ("stop_lower_position", 0.001, "outside the end stops"),  # pos_start_mm = 0 is below it
])
def test_bad_end_stops_are_a_clear_error_at_initialization(c_plant, name, value, message):
    c_plant.slave.enterInitializationMode()
    c_plant.set(**{name: value})
    with pytest.raises(FMICallException):
        c_plant.slave.exitInitializationMode()
    assert message in c_plant.errors()[0]


def test_the_c_and_the_python_plant_describe_each_quantity_alike():
    """One source of the descriptions (fmi_export/descriptions.py): the same quantity under the C FMU's
    name says what the Python FMU's says (external_spring names each one's load input)."""
    from clutch_fmu.c_fmus.actuator_c import actuator_c_variables
    from clutch_fmu.python_fmus.actuator_slave import actuator_variables

    python = {v.name: v.description for v in actuator_variables(load_actuator())}
    c = {v.name: v.description for v in actuator_c_variables()}
    pairs = {"load_force": "load_force_N", "position": "pos_mm", "velocity": "speed_mm_s",
             "current": "current_A", "spring_force": "spring_force_N", "current_start": "current_start_A",
             **{key: key for key in PLANT_KEYS}}
    for ours, theirs in pairs.items():
        assert c[theirs] == python[ours], ours
    assert python["external_spring"] == c["external_spring"].replace("load_force_N", "load_force")
