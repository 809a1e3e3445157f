"""PIDControllerC (hand-written C, mm and percent) against the Python PID baseline: the law sample by
sample (saturation, anti-windup, ADC), the sampling rule, the closed loop through the cosim master
in place of the PIDController FMU, and `clutch-fmu check`."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from lxml import etree

from clutch_fmu.control.adc import Quantizer
from clutch_fmu.control.pid import PidController
from clutch_fmu.control.settings import load_controller
from clutch_fmu.datafile import models_dir
from clutch_fmu.fmi_export.units import UNIT_FACTORS
from clutch_fmu.studies.scenarios import load_scenario
from cosim.master.system import System

from fmi_host import Host

MM, PERCENT = UNIT_FACTORS["mm"], UNIT_FACTORS["%"]
TS = load_controller().sample_time
SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
NAMES = {"ref_mm": "position_ref", "pos_mm": "position", "duty_percent": "u"}  # C name -> loop name


@pytest.fixture(scope="module")
def fmu(fmu_dir):
    return fmu_dir / "PIDControllerC.fmu"  # built once, by clutch-fmu build's registry (conftest)


# -- the C parameters <-> the Python settings ------------------------------------------------------------
C_TO_PID = {"kp": "kp", "ki": "ki", "kd": "kd", "t_filter": "derivative_filter_time",
            "t_tracking": "anti_windup_time", "literal_gains": "literal_gains"}


def c_adc_range(fmu) -> tuple[float, float]:
    """The position ADC range [m] the C FMU quantizes over: its start values in mm times the mm factor,
    as the C code converts them (18 mm * 0.001 is one ulp above the 0.018 m of controller.toml)."""
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    return float(variables["adc_min_mm"].start) * MM, float(variables["adc_max_mm"].start) * MM


def python_pid(fmu, c_parameters: dict) -> PidController:
    """The plain Python PID (no sensor noise) with the C FMU's parameter values (SI) applied."""
    import dataclasses

    settings = load_controller()
    changed = {C_TO_PID[k]: v for k, v in c_parameters.items() if k in C_TO_PID}
    pid = dataclasses.replace(settings.pid, **changed)
    low, high = c_adc_range(fmu)
    adc = dataclasses.replace(settings.adc, enabled=c_parameters.get("adc_enabled", settings.adc.enabled),
                              position_min=low, position_max=high)
    return PidController(dataclasses.replace(settings, pid=pid, adc=adc))


def open_host(fmu, ref_mm: float, pos_mm: float, **parameters) -> Host:
    host = Host(fmu, "pidc")
    host.slave.setupExperiment(startTime=0.0)
    host.set(**parameters, ref_mm=ref_mm, pos_mm=pos_mm)
    host.slave.enterInitializationMode()
    host.slave.exitInitializationMode()
    return host


def signals(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Reference and position [mm] per sample: steps 1 -> 11 -> 1 -> 16 mm (long saturation both
    ways), a position lagging them with a ripple, and excursions beyond the ADC range (-2..18 mm)."""
    t = np.arange(n) * TS
    ref = np.select([t < 0.02, t < 0.25, t < 0.45], [1.0, 11.0, 1.0], 16.0)
    pos = np.empty(n)
    x = 1.0
    for k in range(n):
        x += (ref[k] - x) * 0.02  # a slow plant: the error stays large, the duty saturates
        pos[k] = x + 0.05 * math.sin(0.37 * k)
    pos[300:310] = -3.0   # below the ADC range (clamped to its low end)
    pos[500:510] = 19.5   # above it
    return ref, pos


def run_both(fmu, parameters: dict, n: int = 700):
    """Duty [1] per sample of the C FMU (duty_percent scaled) and of the Python PID; the unsaturated u."""
    ref, pos = signals(n)
    host = open_host(fmu, ref[0], pos[0], **parameters)
    pid = python_pid(fmu, parameters)
    pid.reset(ref[0] * MM, pos[0] * MM)
    got, want, raw = [], [], []
    try:
        for k in range(n):
            host.set(ref_mm=ref[k], pos_mm=pos[k])
            got.append(host.get("duty_percent")[0] * PERCENT)
            want.append(pid.sample(ref[k] * MM, pos[k] * MM))
            raw.append(pid.unsaturated)
            host.slave.doStep(k * TS, TS)
    finally:
        host.close()
    return np.array(got), np.array(want), np.array(raw)


@pytest.mark.parametrize("parameters,linear", [
    ({}, 50),                                                # controller.toml: kp 700, Tt 2.5 s
    ({"ki": 20000.0, "t_tracking": 0.004, "kd": 5.0}, 50),   # strong integral, fast anti-windup
    ({"literal_gains": True}, 10),                           # the paper's numbers read as duty: bang-bang
])
def test_each_sample_equals_the_python_pid(fmu, parameters, linear):
    got, want, raw = run_both(fmu, parameters)
    assert np.max(np.abs(got - want)) <= 1e-12
    assert np.sum(np.abs(want) == 1.0) > 50 and np.any(want == 1.0) and np.any(want == -1.0)  # saturated
    assert np.sum(np.abs(raw) > 1.0) > 50  # ... with anti-windup acting on the integral
    assert np.sum(np.abs(want) < 1.0) > linear  # and linear phases
    if not parameters:  # the ADC is in the law: without it the Python duties differ
        _, unquantized, _ = run_both(fmu, {"adc_enabled": False})
        assert np.max(np.abs(unquantized - want)) > 1e-6


def test_anti_windup_changes_the_integral(fmu):
    """The back-calculation term is exercised: a tracking time 1000x longer gives other duties."""
    _, fast, _ = run_both(fmu, {"ki": 20000.0, "t_tracking": 0.004})
    got, slow, _ = run_both(fmu, {"ki": 20000.0, "t_tracking": 4.0})
    assert np.max(np.abs(got - slow)) <= 1e-12
    assert np.max(np.abs(fast - slow)) > 0.1


def test_adc_quantizes_like_the_python_quantizer(fmu):
    """Proportional only, no filter memory: duty = kp (ref - q(pos)) exposes q itself, incl. clamping,
    rounding ties (half to even) and the points just either side of them."""
    q = Quantizer(*c_adc_range(fmu), load_controller().adc.position_bits)
    kp = 1.0  # duty per metre: no saturation for |e| < 1 m
    host = open_host(fmu, 0.0, 0.0, kp=kp, ki=0.0, kd=0.0)
    try:
        ties = [(q.low + q.lsb * (count + 0.5 + side)) / MM for count in (0, 1, 2, 409, 410, 2047, 4094)
                for side in (-1e-9, 0.0, 1e-9)]
        positions = np.concatenate([np.linspace(-3.0, 19.0, 200), ties])
        for k, x in enumerate(positions):
            host.set(ref_mm=0.0, pos_mm=x)
            (duty,) = host.get("duty_percent")
            assert abs(-duty * PERCENT / kp - q(x * MM)) <= 1e-15, x
            host.slave.doStep(k * TS, TS)
    finally:
        host.close()


# -- the sampling rule ---------------------------------------------------------------------------------
def test_sub_sample_steps_hold_the_duty_between_samples(fmu):
    n = 120  # half samples
    ref, pos = signals(n)
    host = open_host(fmu, ref[0], pos[0])
    pid = python_pid(fmu, {})
    pid.reset(ref[0] * MM, pos[0] * MM)
    held = None
    try:
        for k in range(n):  # t = k * Ts/2; new inputs at every point, only even k are sample instants
            host.set(ref_mm=ref[k], pos_mm=pos[k])
            (duty,) = host.get("duty_percent")
            if k % 2 == 0:
                held = pid.sample(ref[k] * MM, pos[k] * MM)
            assert abs(duty * PERCENT - held) <= 1e-12, k
            host.slave.doStep(k * TS / 2, TS / 2)
    finally:
        host.close()


def test_a_step_over_a_sample_instant_is_an_error_naming_it(fmu, capsys):
    host = open_host(fmu, 1.0, 1.0)
    host.slave.doStep(0.0, 0.7 * TS)  # ends before the instant Ts: fine
    capsys.readouterr()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.slave.doStep(0.7 * TS, 0.7 * TS)  # 0.7 -> 1.4 ms spans 1 ms
    out = capsys.readouterr().out
    assert f"spans the sample instant t = {TS:.9g} s" in out and f"t_sample = {TS:g} s" in out
    host.slave.freeInstance()
    host = open_host(fmu, 1.0, 1.0)
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.slave.doStep(0.0, 2 * TS)
    assert f"spans the sample instant t = {TS:.9g} s" in capsys.readouterr().out
    host.slave.freeInstance()


@pytest.mark.parametrize("save_at", [3, 4])  # half samples: between instants, on one (sample pending)
def test_fmu_state_replays_the_same_duties(fmu, save_at):
    ref, pos = signals(40)
    host = open_host(fmu, ref[0], pos[0])

    def run(first: int, last: int) -> list[float]:
        out = []
        for k in range(first, last):
            host.set(ref_mm=ref[k], pos_mm=pos[k])
            out.append(host.get("duty_percent")[0])
            host.slave.doStep(k * TS / 2, TS / 2)
        return out

    try:
        run(0, save_at)
        state = host.slave.getFMUstate()
        first = run(save_at, 40)
        host.slave.setFMUstate(state)
        assert run(save_at, 40) == first
        host.slave.freeFMUstate(state)
        assert len(set(first)) > 5
    finally:
        host.close()


@pytest.mark.parametrize("name,value,message", [
    ("t_filter", 0.0, "t_filter must be > 0 s, got 0"),
    ("t_sample", 0.0, "t_sample must be > 0 s, got 0"),
    ("adc_max_mm", -5.0, "ADC range must have adc_max_mm > adc_min_mm, got [-2, -5] mm"),
])
def test_bad_parameters_are_refused_with_one_line(fmu, capsys, name, value, message):
    host = Host(fmu, "pidc")
    host.slave.setupExperiment(startTime=0.0)
    host.set(**{name: value})
    host.slave.enterInitializationMode()
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        host.slave.exitInitializationMode()
    assert message in capsys.readouterr().out
    host.slave.freeInstance()


def test_description_declares_units_and_dependencies(fmu):
    md = read_model_description(str(fmu))
    variables = {v.name: v for v in md.modelVariables}
    assert {n: variables[n].unit for n in ("ref_mm", "pos_mm", "duty_percent")} == {
        "ref_mm": "mm", "pos_mm": "mm", "duty_percent": "%"}
    assert variables["duty_percent"].variability == "discrete"
    outputs = {o.variable.name: sorted(d.name for d in o.dependencies) for o in md.outputs}
    assert outputs == {"duty_percent": ["pos_mm", "ref_mm"]}
    settings = load_controller()
    assert float(variables["kp"].start) == settings.pid.kp
    assert float(variables["adc_max_mm"].start) * MM == pytest.approx(settings.adc.position_max, rel=1e-15)


# -- closed loop through the master ---------------------------------------------------------------------
def loop_without_current(fmu_dir, tmp_path):
    """models/systems/clutch_loop.ssd with the test FMUs and without the controller's `current`
    connector (the PID does not use it; the C PID has no such input)."""
    root = etree.fromstring((models_dir() / "systems" / "clutch_loop.ssd").read_bytes())
    ns = {"ssd": SSD}
    for comp in root.iterfind(".//ssd:Component", ns):
        comp.set("source", str(fmu_dir / comp.get("source").rsplit("/", 1)[-1]))
    for conn in root.iterfind(".//ssd:Connection", ns):
        if conn.get("endElement") == "Controller" and conn.get("endConnector") == "current":
            conn.getparent().remove(conn)
    for conn in root.iterfind(".//ssd:Component[@name='Controller']/ssd:Connectors/ssd:Connector", ns):
        if conn.get("name") == "current":
            conn.getparent().remove(conn)
    path = tmp_path / "clutch_loop.ssd"
    path.write_bytes(etree.tostring(root, xml_declaration=True, encoding="UTF-8"))
    return path


def test_closed_loop_equals_the_python_pid_fmu(fmu_dir, fmu, tmp_path):
    sc = load_scenario("step-1-11")
    stop = sc.stop_time
    path = loop_without_current(fmu_dir, tmp_path)
    plant = {"position_start": sc.initial_position}
    runs = {}
    for name, replacement in (("python", fmu_dir / "PIDController.fmu"), ("c", (fmu, NAMES))):
        starts = {"Plant": plant} | ({"Controller": {"sensor_noise": False}} if name == "python" else {})
        with System.load(path, replace={"Controller": replacement}) as s:
            runs[name] = s.run(stop, inputs={"position_ref": sc.reference}, record=["position", "u"],
                               start_values=starts).data
    python, c = runs["python"], runs["c"]
    assert len(c) == len(python) == round(stop / TS) + 1
    assert np.max(np.abs(c["u"] - python["u"])) <= 1e-12
    assert np.max(np.abs(c["position"] - python["position"])) <= 1e-9
    assert abs(python["position"][round(0.4 / TS)] - 0.011) < 0.3e-3  # it did track the 11 mm step
    assert np.any(np.abs(python["u"]) == 1.0)  # through saturation


# -- conformance -----------------------------------------------------------------------------------------
def test_clutch_fmu_check_passes(fmu):
    """Every rule passes but step-sizes, info: the controller refuses (fmi2Error, as FMI 2.0 4.2.2
    allows) a communication step that spans a sample instant (10 and 100 times its 1 ms default step)."""
    from cosim.conformance.check import check_fmu, failures

    failed = failures(check_fmu(fmu))
    assert [(f.rule, f.counts_as()) for f in failed] == [("step-sizes", "info")] * 2
    assert all("spans the sample instant" in f.message and "refused, as 4.2.2 allows" in f.message
               for f in failed)


def test_the_c_and_the_python_pid_describe_each_gain_alike():
    from clutch_fmu.c_fmus.pid_c import pid_c_variables
    from clutch_fmu.python_fmus.controller_slave import pid_variables

    python = {v.name: v.description for v in pid_variables()}
    c = {v.name: v.description for v in pid_c_variables()}
    assert all(c[name] == python[name] for name in ("kp", "ki", "kd"))
    assert c["t_filter"] == python["derivative_filter_time"] + " (> 0)"
    assert c["t_tracking"] == python["anti_windup_time"] + " (> 0)"
