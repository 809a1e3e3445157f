"""What the C kernel does when a run goes wrong is what the Python loop does: an FMU's fmi2Error,
fmi2Discard or fmi2Fatal is the same one line naming the unit, the call and the time (with what the
FMU logged), a NaN output the same NonFiniteOutput, the CSV keeps the same rows and its sidecar says
"incomplete" with that line; an FMU's log messages reach its instance's log; and in a supervised run a
crash, an exit or a hang inside the kernel is the supervisor's ChildFailed naming the unit and the call.

The misbehaving FMUs are the fault corpus' (tests/fault_corpus: from fault_time = 0.3 s on), the Lag
test model whose step fails above `fail_above` (tests/cfmu_lag) and the C controller, which refuses a
NaN input. Each test runs both kernels itself (the conftest's kernel fixture does not run them twice).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest
from cosim_systems import component, connection, connector, system
from fault_corpus.builder import FAULT_TIME
from kernel_runs import (
    KERNELS,
    REFERENCE_CSV,
    all_c_loop,
    assert_same_failure,
    both,
    clutch_loop_file,
    csv_times,
    supervised_run,
    system_file,
)

from clutch_fmu.c_fmus.build import build_c_fmu
from cosim.errors import NonFiniteOutput, SimulationError
from cosim.master.signals import read_csv
from cosim.master.system import System
from cosim.results import sidecar_path
from cosim.supervisor import ChildFailed, supervised

pytestmark = pytest.mark.one_kernel  # each test runs both kernels itself

STEP = 0.001  # s: the clutch loops' base step
CRASHES = {
    "Segfault": "the process crashed (SIGSEGV)",
    "Abort": "the process crashed (SIGABRT)",
    "ExitZero": "the process exited with status 0 without finishing the run",
    "ExitThree": "the process exited with status 3 without finishing the run",
}


@pytest.fixture(scope="module")
def lag_fmu(tmp_path_factory) -> Path:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cfmu_lag"))
    from lag_spec import LAG

    return build_c_fmu(LAG, tmp_path_factory.mktemp("lag"))


def fault_loop(folder: Path, fmu_dir: Path, fault_corpus: dict[str, Path], fault: str,
               controller: str = "TripleStepControllerC") -> Path:
    """The clutch loop (clutch_loop.ssd) with the fault corpus' `fault` as its Plant."""
    return clutch_loop_file(folder, fmu_dir / f"{controller}.fmu", fault_corpus[fault])


# -- fmi2Error, fmi2Discard, fmi2Fatal, NaN -------------------------------------------------------------
@pytest.mark.parametrize("controller", ["TripleStepControllerC", "TripleStepController"])
def test_an_input_the_fmu_refuses_is_the_same_error_and_the_same_rows(tmp_path, fmu_dir, controller):
    """The reference turns NaN at 0.1 s: the controller's fmi2SetReal returns fmi2Error there."""
    reference = read_csv(REFERENCE_CSV)["position_ref"]
    path = clutch_loop_file(tmp_path, fmu_dir / f"{controller}.fmu", fmu_dir / "ClutchActuator.fmu")
    runs = both(path, tmp_path / "runs", stop_time=0.3,
                inputs={"position_ref": lambda t: math.nan if t >= 0.0995 else reference(t)})
    error = assert_same_failure(runs, SimulationError)
    assert (error.unit, error.function, error.status) == ("Controller", "fmi2SetReal", "fmi2Error")
    assert error.time == pytest.approx(0.1, abs=1e-12)
    assert str(error).startswith("unit 'Controller': fmi2SetReal returned fmi2Error at t = 0.1 s (")
    assert "nan" in str(error).lower()  # what the FMU logged
    assert csv_times(runs["c"].csv) == pytest.approx([k * STEP for k in range(100)], abs=1e-12)


def test_after_a_failed_run_reused_instances_run_as_fresh_ones(tmp_path, fmu_dir):
    """reuse_instances: the run that fails at 0.1 s (the controller refuses NaN) frees the controller and
    keeps the plant; the next run (reset plant, new controller) gives a fresh run's values, both ways."""
    path = all_c_loop(tmp_path, fmu_dir)
    reference = read_csv(REFERENCE_CSV)
    broken = {"position_ref": lambda t: math.nan if t >= 0.0995 else reference["position_ref"](t)}
    datas = {}
    for kernel in KERNELS:
        with System.load(path, reuse_instances=True) as loop:
            with pytest.raises(SimulationError, match="unit 'Controller': fmi2SetReal returned fmi2Error"):
                loop.run(0.3, inputs=broken, kernel=kernel)
            assert set(loop._kept) == {"Plant"}
            datas[kernel] = loop.run(0.3, inputs=reference, kernel=kernel).data.tobytes()
    with System.load(path) as loop:
        fresh = loop.run(0.3, inputs=reference, kernel="python").data.tobytes()
    assert datas["c"] == datas["python"] == fresh


def lag_system(folder: Path, lag: Path) -> Path:
    """System input u -> Lag.u (steps of 10 ms); Lag.y the system output y."""
    body = system("LagAlone", [connector("u", "input", "1"), connector("y", "output", "1")],
                  [component("Lag", lag, [connector("u", "input", "1"), connector("y", "output", "1")],
                             step=0.01)],
                  [connection(".u", "Lag.u"), connection("Lag.y", ".y")])
    return system_file(folder, "LagAlone", body)


def test_a_step_that_fails_is_the_same_error_with_what_the_fmu_logged(tmp_path, lag_fmu):
    """u = 100 t passes fail_above = 5 after 0.05 s: the fmi2DoStep from 0.06 s returns fmi2Error, and
    the FMU's two log lines (its reason, then the layer's) are in the message."""
    runs = both(lag_system(tmp_path, lag_fmu), tmp_path / "runs", stop_time=0.2,
                inputs={"u": lambda t: 100.0 * t}, record=["y", "Lag.u"])
    error = assert_same_failure(runs, SimulationError)
    assert (error.unit, error.function, error.status) == ("Lag", "fmi2DoStep", "fmi2Error")
    assert error.time == pytest.approx(0.06, abs=1e-12)
    assert "u = 6 is above fail_above = 5" in str(error) and "the step from t = 0.0599999" in str(error)
    assert csv_times(runs["c"].csv) == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06], abs=1e-12)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_nan_output_is_the_same_non_finite_output(tmp_path, fmu_dir, fault_corpus, algorithm):
    path = fault_loop(tmp_path, fmu_dir, fault_corpus, "NaNOutput")
    runs = both(path, tmp_path / "runs", stop_time=1.0, inputs={"position_ref": 0.005}, algorithm=algorithm,
                record=["position", "Plant.velocity"])  # current, the NaN, is not recorded
    error = assert_same_failure(runs, NonFiniteOutput)
    assert (error.unit, error.variable, error.function) == ("Plant", "current", "fmi2GetReal")
    assert math.isnan(error.value) and error.time == pytest.approx(FAULT_TIME + STEP, abs=1e-12)
    assert csv_times(runs["c"].csv)[-1] == pytest.approx(FAULT_TIME, abs=1e-12)


def test_a_discarded_step_is_the_same_error(tmp_path, fmu_dir, fault_corpus):
    runs = both(fault_loop(tmp_path, fmu_dir, fault_corpus, "Discard"), tmp_path / "runs", stop_time=1.0,
                inputs={"position_ref": 0.005})
    error = assert_same_failure(runs, SimulationError)
    assert (error.unit, error.function, error.status) == ("Plant", "fmi2DoStep", "fmi2Discard")
    assert error.time == pytest.approx(FAULT_TIME, abs=1e-12) and "discarded" in str(error)
    times = csv_times(runs["c"].csv)
    assert len(times) == 301 and times[-1] == pytest.approx(FAULT_TIME, abs=1e-12)


def test_after_fmi2fatal_no_call_follows(tmp_path, fmu_dir, fault_corpus):
    """The Fatal FMU aborts its process at any call after fmi2Fatal: run supervised, a SimulationError
    naming fmi2Fatal (not a crash) says the kernel made none."""
    path = fault_loop(tmp_path, fmu_dir, fault_corpus, "Fatal")
    errors, texts = {}, {}
    for kernel in KERNELS:
        out = tmp_path / f"{kernel}.csv"
        with pytest.raises(SimulationError) as info:
            supervised(supervised_run, str(path), str(out), kernel, 1.0, 0.005, outputs=[out])
        assert not isinstance(info.value, ChildFailed), str(info.value)
        errors[kernel], texts[kernel] = str(info.value), out.read_text(encoding="utf-8")
    assert errors["c"] == errors["python"]
    assert errors["c"].startswith("unit 'Plant': fmi2DoStep returned fmi2Fatal at t = 0.3 s (")
    assert texts["c"] == texts["python"]


def test_an_input_signal_that_raises_is_the_same_error_and_the_same_rows(c_loop_file, tmp_path):
    """A Python exception from the reference at 0.05 s: the run stops there both ways, the rows before
    it kept."""

    def reference(t: float) -> float:
        if t >= 0.0495:
            raise ValueError(f"no reference after 0.05 s (asked for t = {t:.3f} s)")
        return 0.004

    runs = {}
    for kernel in KERNELS:
        out = tmp_path / f"{kernel}.csv"
        with System.load(c_loop_file) as loop, pytest.raises(ValueError) as info:
            loop.run(0.3, inputs={"position_ref": reference}, out=out, kernel=kernel)
        sidecar = json.loads(sidecar_path(out).read_text(encoding="utf-8"))
        sidecar.pop("table")  # the CSV's own name
        runs[kernel] = (str(info.value), out.read_text(encoding="utf-8"), sidecar)
    assert runs["c"] == runs["python"]
    assert runs["c"][0] == "no reference after 0.05 s (asked for t = 0.050 s)"
    assert csv_times(runs["c"][1]) == pytest.approx([k * STEP for k in range(50)], abs=1e-12)
    assert runs["c"][2]["status"] == "incomplete" and runs["c"][2]["error"] == runs["c"][0]


@pytest.fixture
def c_loop_file(tmp_path, fmu_dir) -> Path:
    return all_c_loop(tmp_path, fmu_dir)


# -- log messages ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("controller", ["TripleStepControllerC", "TripleStepController"])
def test_fmu_log_messages_reach_the_instance_log(tmp_path, fmu_dir, controller):
    """The set-point planner's fmi2Warning messages at the two jumps it cannot brake within its margin,
    logged while the kernel steps (a C FMU and a pythonfmu one): the same lines in the instance's log."""
    path = clutch_loop_file(tmp_path, fmu_dir / f"{controller}.fmu", fmu_dir / "ClutchActuator.fmu")
    logs = {}
    for kernel in KERNELS:
        with System.load(path, reuse_instances=True) as loop:
            result = loop.run(0.3, inputs={"position_ref": lambda t: 0.011 if 0.0095 <= t < 0.1495 else 0.0},
                              record=["position"], logging=True, kernel=kernel,
                              start_values={"Controller": {"setpoint_planner": True,
                                                           "setpoint_braking_time": 2e-4}})
            assert result.kernel == kernel
            logs[kernel] = loop._kept["Controller"][0].log_lines()
    assert logs["c"] == logs["python"]
    planner = [line for line in logs["c"] if "set-point planner at t =" in line]
    assert [line.split("t = ")[1].split(" s:")[0] for line in planner] == ["0.01", "0.15"], logs["c"]


# -- supervision ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("fault", sorted(CRASHES))
def test_a_crash_or_exit_inside_the_kernel_is_child_failed_naming_the_unit_and_call(tmp_path, fmu_dir,
                                                                                   fault_corpus, fault):
    path = fault_loop(tmp_path, fmu_dir, fault_corpus, fault)
    expected = f"unit 'Plant': fmi2DoStep at t = 0.3 s: {CRASHES[fault]}"
    for kernel in KERNELS:
        out = tmp_path / f"{kernel}.csv"
        with pytest.raises(ChildFailed) as info:
            supervised(supervised_run, str(path), str(out), kernel, 1.0, 0.005, outputs=[out])
        assert str(info.value) == expected, kernel
        assert (info.value.unit, info.value.function, info.value.time) == ("Plant", "fmi2DoStep", FAULT_TIME)
        times = csv_times(out.read_text(encoding="utf-8"))  # full rows only, from the start
        assert 0 < len(times) <= 301 and times == pytest.approx([k * STEP for k in range(len(times))],
                                                                abs=1e-12), kernel
        side = sidecar_path(out).read_text(encoding="utf-8")
        assert '"status": "incomplete"' in side and expected in side, kernel


@pytest.mark.slow
def test_a_hang_inside_the_kernel_is_child_failed_at_the_timeout(tmp_path, fmu_dir, fault_corpus):
    path = fault_loop(tmp_path, fmu_dir, fault_corpus, "EndlessLoop")
    for kernel in KERNELS:
        out = tmp_path / f"{kernel}.csv"
        with pytest.raises(ChildFailed) as info:
            supervised(supervised_run, str(path), str(out), kernel, 1.0, 0.005, outputs=[out], timeout=3.0)
        assert str(info.value) == "unit 'Plant': fmi2DoStep at t = 0.3 s: no result within the timeout of " \
                                  "3 s (hung)", kernel
        assert info.value.kind == "timeout"


def test_a_healthy_supervised_run_is_the_same(tmp_path, fmu_dir, fault_corpus):
    """The control of the tests above: the corpus' healthy plant, supervised, the same CSV both ways."""
    path = fault_loop(tmp_path, fmu_dir, fault_corpus, "Healthy")
    texts = {}
    for kernel in KERNELS:
        out = tmp_path / f"{kernel}.csv"
        assert supervised(supervised_run, str(path), str(out), kernel, 0.5, 0.005, outputs=[out]) == 501
        texts[kernel] = out.read_text(encoding="utf-8")
    assert texts["c"] == texts["python"]
