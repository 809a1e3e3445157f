"""The hand-written C co-simulation FMU ActuatorMM (tests/cfmu/): a clutch actuator "from another tool".

It is not built by pythonfmu and has other variable names and units than our ClutchActuator FMU
(duty_cycle in percent, stroke in mm, stroke_velocity in mm/s), so a co-simulation master can be tested
swapping it in. It is compiled here with gcc against fmpy's FMI 2.0 headers.
"""

from __future__ import annotations

import ctypes
import math
import re

import numpy as np
import pytest
from cfmu_build import DEFAULT_SOURCE, build_c_fmu, fmi2_include_dir
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
)
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from cosim.master.fmilog import release, routed_callbacks

# the model's constants (SI), as in tests/cfmu/actuator_mm.c
KF, KE, M, K_SPRING, X0, C, R, L, VBAT = 70.7, 70.7, 124.4, 50000.0, 0.002, 300.0, 0.5, 2e-4, 12.0

VR = {"duty_cycle": 0, "stroke": 1, "motor_current": 2, "stroke_velocity": 3, "stroke_start": 4,
      "supply_voltage": 5}
OUTPUTS = ("stroke", "motor_current", "stroke_velocity")


@pytest.fixture(scope="module")
def cfmu(actuator_mm_fmu):
    return actuator_mm_fmu


@pytest.fixture(scope="module")
def unzipped(cfmu, tmp_path_factory):
    return extract(str(cfmu), unzipdir=str(tmp_path_factory.mktemp("cfmu_unzipped")))


class LogCapture:
    """fmi2 callbacks whose logger records (status, category, message), through cosim.master.fmilog (fmpy's
    C logger proxy keeps one process-wide Python callback: a per-test one would dangle)."""

    def __init__(self):
        self.messages: list[tuple[int, str, str]] = []
        self.callbacks, self.key = routed_callbacks(lambda *m: self.messages.append(m))

    def __del__(self):
        release(self.key)


def slave(unzipped, name="actuator", callbacks=None, logging=False, **parameters) -> FMU2Slave:
    md = read_model_description(unzipped)
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate(callbacks=callbacks, loggingOn=logging)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    for key, value in parameters.items():
        s.setReal([VR[key]], [value])
    s.exitInitializationMode()
    return s


def outputs(s: FMU2Slave) -> np.ndarray:
    return np.array(s.getReal([VR[n] for n in OUTPUTS]))


def steady_state_stroke_mm(duty: float, vbat: float = VBAT) -> float:
    current = vbat * duty / R  # v = 0: no back-EMF
    return (X0 + KF * current / K_SPRING) * 1e3  # the spring balances the motor force


def test_the_fmi2_headers_are_the_ones_fmpy_ships():
    include = fmi2_include_dir()
    assert include.name == "c-code"
    assert 'fmi2Version "2.0"' in (include / "fmi2Functions.h").read_text()


def test_the_fmu_validates_and_has_the_other_tools_interface(cfmu):
    assert validate_fmu(str(cfmu)) == []

    md = read_model_description(str(cfmu), validate=True)
    assert md.coSimulation.modelIdentifier == "ActuatorMM"
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert not md.coSimulation.canGetAndSetFMUstate
    assert md.modelExchange is None
    variables = {v.name: v for v in md.modelVariables}
    assert {n: v.valueReference for n, v in variables.items()} == VR
    assert {n: (v.causality, v.unit) for n, v in variables.items()} == {
        "duty_cycle": ("input", "percent"),
        "stroke": ("output", "mm"),
        "motor_current": ("output", "A"),
        "stroke_velocity": ("output", "mm/s"),
        "stroke_start": ("parameter", "mm"),
        "supply_voltage": ("parameter", "V"),
    }
    assert float(variables["stroke_start"].start) == 0.0
    assert float(variables["supply_voltage"].start) == 12.0

    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert units["percent"].factor == 0.01
    assert all(getattr(units["percent"], e) == 0 for e in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"))
    assert (units["mm"].m, units["mm"].s, units["mm"].factor) == (1, 0, 0.001)
    assert (units["mm/s"].m, units["mm/s"].s, units["mm/s"].factor) == (1, -1, 0.001)
    assert units["A"].A == 1

    # no direct feed-through: no output depends on the input duty_cycle
    assert [u.variable.name for u in md.outputs] == list(OUTPUTS)
    assert all(u.dependencies == [] for u in md.outputs)
    assert {u.variable.name for u in md.initialUnknowns} == set(OUTPUTS)


def test_the_library_exports_every_function_the_fmi2_header_declares(unzipped):
    header = (fmi2_include_dir() / "fmi2Functions.h").read_text()
    declared = re.findall(r"FMI2_Export\s+\w+TYPE\s+(fmi2\w+)\s*;", header)
    assert len(declared) == 44
    library = ctypes.CDLL(f"{unzipped}/binaries/linux64/ActuatorMM.so")
    assert [name for name in declared if not hasattr(library, name)] == []


def test_unsupported_functions_return_error_and_log(unzipped):
    log = LogCapture()
    s = slave(unzipped, callbacks=log.callbacks)
    with pytest.raises(FMICallException) as error:
        s.getFMUstate()
    assert error.value.status == 3
    assert any(status == 3 and "fmi2GetFMUstate" in msg for status, _, msg in log.messages)
    s.doStep(0.0, 1e-3)  # an unsupported call does not break the instance
    s.terminate()
    s.freeInstance()


def test_outputs_are_valid_after_initialization(unzipped):
    s = slave(unzipped, stroke_start=1.5, supply_voltage=24.0)
    assert outputs(s).tolist() == [1.5, 0.0, 0.0]
    assert s.getReal([VR["supply_voltage"]]) == [24.0]
    s.setReal([VR["duty_cycle"]], [20.0])
    s.doStep(0.0, 0.01)
    stroke, current, velocity = outputs(s)
    assert stroke > 1.5 and current > 0 and velocity > 0
    s.terminate()
    s.freeInstance()


def reference_solution(t_end: float, duty: float) -> np.ndarray:
    """An independent solution of the model with scipy: [x (mm), i (A), v (mm/s)] at t_end."""

    def rhs(_t, y):
        x, v, i = y
        return [v, (KF * i - K_SPRING * max(x - X0, 0.0) - C * v) / M, (VBAT * duty - KE * v - R * i) / L]

    sol = solve_ivp(rhs, (0.0, t_end), [0.0, 0.0, 0.0], method="Radau", rtol=1e-11, atol=1e-13)
    x, v, i = sol.y[:, -1]
    return np.array([x * 1e3, i, v * 1e3])


def test_simulate_fmu_a_20_percent_duty_rises_to_the_analytic_steady_state(cfmu):
    duty_input = np.array([(0.0, 20.0)], dtype=[("time", np.float64), ("duty_cycle", np.float64)])
    result = simulate_fmu(str(cfmu), stop_time=1.5, step_size=1e-3, output_interval=1e-3, input=duty_input,
                          output=list(OUTPUTS))
    t, stroke = result["time"], result["stroke"]
    x_ss = steady_state_stroke_mm(0.2)
    assert x_ss == pytest.approx(8.7872)

    # the first 0.5 s: the FMU integrates the model it claims (checked against scipy), the stroke rises
    k = int(np.argmin(abs(t - 0.5)))
    assert t[k] == pytest.approx(0.5)
    got = np.array([result[n][k] for n in OUTPUTS])
    assert got == pytest.approx(reference_solution(0.5, 0.2), rel=1e-6)
    assert np.all(np.diff(stroke[: k + 1]) >= 0) and stroke[k] > 0.9 * x_ss
    # ... but not to 1 %: the back-EMF damping Kf*Ke/R ~ 1e4 N.s/m against k_spring gives a time constant of
    # ~0.19 s, so the stroke is still ~8 % short at 0.5 s
    assert stroke[k] < 0.95 * x_ss

    # settled: the analytic steady state within 1 %
    assert stroke[-1] == pytest.approx(x_ss, rel=0.01)
    assert result["motor_current"][-1] == pytest.approx(VBAT * 0.2 / R, rel=0.01)
    assert abs(result["stroke_velocity"][-1]) < 0.01 * x_ss  # mm/s: practically at rest


def test_repeated_instantiate_and_free(unzipped):
    md = read_model_description(unzipped)
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="ActuatorMM", instanceName="again")
    results = []
    try:
        for _ in range(50):
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            s.setReal([VR["duty_cycle"]], [50.0])
            s.doStep(0.0, 0.01)
            results.append(outputs(s))
            s.terminate()
            s.fmi2FreeInstance(s.component)  # keep the library loaded: many instances, one library
    finally:
        s.freeLibrary()
    assert all(np.array_equal(r, results[0]) for r in results)

    # and fresh library loads, two instances alive at a time, independent of each other
    for _ in range(3):
        a, b = slave(unzipped, name="a"), slave(unzipped, name="b")
        a.setReal([VR["duty_cycle"]], [50.0])
        b.setReal([VR["duty_cycle"]], [-50.0])
        a.doStep(0.0, 0.01)
        b.doStep(0.0, 0.01)
        assert outputs(a) == pytest.approx(-outputs(b), rel=1e-12)
        assert outputs(a).tolist() == results[0].tolist()
        for s in (a, b):
            s.terminate()
            s.freeInstance()


def test_a_nan_duty_cycle_is_an_error_with_a_logged_message(unzipped):
    log = LogCapture()
    s = slave(unzipped, callbacks=log.callbacks, logging=False)
    with pytest.raises(FMICallException) as error:
        s.setReal([VR["duty_cycle"]], [math.nan])
    assert error.value.status == 3  # fmi2Error
    errors = [(cat, msg) for status, cat, msg in log.messages if status == 3]
    assert len(errors) == 1 and "duty_cycle" in errors[0][1] and "nan" in errors[0][1].lower()
    assert errors[0][0] == "logStatusError"
    with pytest.raises(FMICallException):  # the instance is in the error state
        s.doStep(0.0, 1e-3)
    s.reset()  # ... which fmi2Reset leaves
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, 1e-3)
    s.terminate()
    s.freeInstance()


def test_informational_messages_only_when_logging_is_on(unzipped):
    quiet, loud = LogCapture(), LogCapture()
    for log, on in ((quiet, False), (loud, True)):
        s = slave(unzipped, callbacks=log.callbacks, logging=on)
        s.doStep(0.0, 1e-3)
        s.terminate()
        s.freeInstance()
    assert quiet.messages == []
    assert loud.messages and all(status == 0 and cat == "logAll" for status, cat, _ in loud.messages)


def test_one_step_and_ten_tenth_steps_agree(unzipped):
    # Substeps are h/n with n = ceil(m) * 10^(e + 4) for h = m * 10^e: h = 1.3 ms gives 20 substeps of 65 us
    # and h = 0.13 ms gives 2 substeps of 65 us, so both paths perform the same RK4 arithmetic and agree
    # to rounding. (With n = ceil(h / 0.1 ms) they would be 13 x 100 us against 20 x 65 us and, during the
    # electrical transient (L/R = 0.4 ms), differ by the RK4 error: ~2e-5 A in the current, ~5e-6 mm/s.)
    a, b = slave(unzipped, name="one"), slave(unzipped, name="ten")
    t = 0.0
    for duty in (20.0, -30.0):  # from rest, then a reversal: both compared while the current is changing
        for s in (a, b):
            s.setReal([VR["duty_cycle"]], [duty])
        before = outputs(a)
        a.doStep(t, 0.0013)
        tb = t
        for _ in range(10):
            b.doStep(tb, 0.00013)
            tb += 0.00013
        t += 0.0013
        ya, yb = outputs(a), outputs(b)
        assert np.all(np.abs(ya - before) > 1e-3)  # a real step, not a state at rest
        assert np.max(np.abs(ya - yb)) < 1e-9
    for s in (a, b):
        s.terminate()
        s.freeInstance()


def test_a_compile_error_names_the_file_and_quotes_gcc(tmp_path):
    broken = tmp_path / "src" / "broken.c"
    broken.parent.mkdir()
    (broken.parent / "modelDescription.xml").write_text(
        (DEFAULT_SOURCE.parent / "modelDescription.xml").read_text())
    guid = re.search(r'#define\s+MODEL_GUID\s+"[^"]*"', DEFAULT_SOURCE.read_text()).group(0)
    broken.write_text(f"{guid}\nint f(void) {{ int unused; return 0; }}\n")
    with pytest.raises(RuntimeError, match=r"broken\.c[\s\S]*unused"):
        build_c_fmu(tmp_path / "out", source=broken)
