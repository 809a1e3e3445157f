"""The C stepping kernel against the Python loop (the reference): on the repository's systems both give
the same recorded values bit for bit, the same CSV text and the same FMI call sequence; which kernel
runs (`kernel=`, COSIM_KERNEL, the default) and what the C kernel refuses.

Each test picks its kernels itself (the conftest's kernel fixture does not run them twice). Systems: the
all-C clutch loop (clutch_loop_c.ssd), the clutch loop of the pythonfmu FMUs (units that take the GIL
inside the kernel), multi-rate schedules, the Signals chain of Integer, Boolean and Real connections
(tests/cosim_master/cfmu_signals), and its traced build whose every FMI call lands in a file.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from kernel_runs import (
    KERNELS,
    REFERENCE_CSV,
    TRACE_VARIABLE,
    all_c_loop,
    assert_same,
    both,
    build_traced_signals,
    clutch_loop_file,
    typed_chain,
)
from typed_systems import SIGNALS

from clutch_fmu.c_fmus.build import build_c_fmu
from clutch_fmu.studies.scenarios import load_scenario
from cosim.errors import CosimError
from cosim.master.manipulators import Manipulator
from cosim.master.observers import Observer
from cosim.master.signals import Signal, read_csv
from cosim.master.system import System

pytestmark = pytest.mark.one_kernel  # each test runs both kernels itself

ALGORITHMS = ("gauss-seidel", "jacobi")
ALL_C_RECORD = ["position", "u", "velocity", "current", "Plant.duty_percent", "Controller.position"]
TYPED_INPUTS = {"b": lambda t: 1.0 if 0.015 < t < 0.063 else 0.0, "k": lambda t: round(100 * t),
                "x": lambda t: 0.5 * t}
TYPED_RECORD = ["A.b_not", "A.k_in", "A.x_out", "B.b_not", "B.count", "B.k_twice", "B.ticks", "C.k_twice",
                "C.x_out", "C.count", "k_out"]
TYPED_STARTS = {"A": {"gain": 2.0, "k_offset": 1}, "B": {"k_offset": 10}, "C": {"gain": 3.0}}


@pytest.fixture(scope="module")
def signals_fmu(tmp_path_factory):
    return build_c_fmu(SIGNALS, tmp_path_factory.mktemp("signals"))


@pytest.fixture(scope="module")
def traced_fmu(tmp_path_factory):
    return build_traced_signals(tmp_path_factory.mktemp("traced"))


@pytest.fixture
def c_loop(tmp_path, fmu_dir):
    return all_c_loop(tmp_path, fmu_dir)


# -- the same numbers, the same CSV ---------------------------------------------------------------------
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_the_all_c_clutch_loop_is_the_same_bit_for_bit(c_loop, tmp_path, algorithm):
    runs = both(c_loop, tmp_path / "runs", inputs=read_csv(REFERENCE_CSV), record=ALL_C_RECORD,
                algorithm=algorithm)
    result = assert_same(runs)
    assert result.rows == 1251 and result.steps == 1250
    assert abs(result.data["position"][-1]) < 0.5e-3 and result.data["position"].max() > 0.010  # it moved


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_the_loop_of_python_fmus_is_the_same_bit_for_bit(tmp_path, fmu_dir, algorithm):
    """pythonfmu units called from inside the C kernel (it releases the GIL they take)."""
    path = clutch_loop_file(tmp_path, fmu_dir / "TripleStepController.fmu", fmu_dir / "ClutchActuator.fmu")
    step = load_scenario("step-1-11")
    result = assert_same(both(path, tmp_path / "runs", inputs={"position_ref": step.reference},
                              record=["position", "Controller.u", "Plant.current"], algorithm=algorithm,
                              stop_time=0.15, start_values={"Plant": {"position_start": 1e-3}}))
    assert result.rows == 151 and result.data["position"][-1] > 2e-3


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_multi_rate_clutch_loop_is_the_same(tmp_path, fmu_dir, algorithm):
    """The plant at 5 ms, the controller at 1 ms: values cross at their common points only."""
    path = all_c_loop(tmp_path, fmu_dir, plant_step=0.005)
    result = assert_same(both(path, tmp_path / "runs", inputs=read_csv(REFERENCE_CSV), stop_time=0.3,
                              record=ALL_C_RECORD, algorithm=algorithm))
    held = result.data["position"][1:5]
    assert np.all(held == result.data["position"][0])  # held between the plant's points


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("steps", [(0.01, 0.01, 0.01), (0.01, 0.02, 0.04), (0.03, 0.02, 0.05)],
                         ids=["one-rate", "2-4", "3-2-5"])
def test_integer_boolean_and_real_exchange_is_the_same(tmp_path, signals_fmu, algorithm, steps):
    """Signals units A -> B -> C (Boolean, Integer, Real connections, an Integer fed back), each at its
    step; stop time 0.11 s a multiple of none of the longer steps (a shorter last step)."""
    path = typed_chain(tmp_path, signals_fmu, steps)
    result = assert_same(both(path, tmp_path / "runs", stop_time=0.11, inputs=TYPED_INPUTS,
                              record=TYPED_RECORD, algorithm=algorithm, start_values=TYPED_STARTS))
    assert result.rows == 12
    if steps[0] == steps[1] == 0.01:
        assert result.data["B.count"].max() >= 2 and result.data["k_out"].max() > 0  # values moved


@pytest.mark.parametrize("interpolation", ["hold", "linear"])
def test_input_signals_hold_and_linear_are_sampled_the_same(c_loop, tmp_path, interpolation):
    """The reference file's signals, and a step to 5 mm at 0.05 s (a ramp there when linear)."""
    assert_same(both(c_loop, tmp_path / "runs", inputs=read_csv(REFERENCE_CSV, interpolation),
                     record=ALL_C_RECORD, stop_time=0.1))
    step = Signal([0.0, 0.05], [0.0, 0.005], interpolation)
    result = assert_same(both(c_loop, tmp_path / "step", inputs={"position_ref": step}, record=["u"],
                              stop_time=0.1))
    assert result.data["u"].max() > 0.0  # the controller saw the reference


def test_linear_and_hold_differ_so_the_signal_is_sampled_at_each_step(c_loop, tmp_path):
    """The control: a kernel that sampled the reference once per block or at the wrong time would pass
    the equality tests above only if both interpolations gave the same run."""
    ramp = {k: Signal([0.0, 0.05, 0.1], [0.0, 0.004, 0.004], k) for k in ("hold", "linear")}
    data = {}
    for interpolation, signal in ramp.items():
        with System.load(c_loop) as system:
            data[interpolation] = system.run(0.1, inputs={"position_ref": signal}, record=["u"],
                                             kernel="c").data
    assert data["hold"]["u"].tobytes() != data["linear"]["u"].tobytes()


@pytest.mark.parametrize(("interval", "rows"), [(0.005, 61), (0.007, 44)])
def test_a_record_interval_longer_than_the_base_step_is_the_same(c_loop, tmp_path, interval, rows):
    """Every 5 ms (the stop a multiple) and every 7 ms (it is not: rows to 0.294 s, then one at the
    stop)."""
    result = assert_same(both(c_loop, tmp_path / "runs", inputs=read_csv(REFERENCE_CSV), stop_time=0.3,
                              record=ALL_C_RECORD, record_interval=interval))
    assert result.rows == rows and result.steps == 300
    assert result.data["time"][1] == interval and result.data["time"][-1] == 0.3


def test_a_start_time_after_zero_is_the_same(c_loop, tmp_path):
    result = assert_same(both(c_loop, tmp_path / "runs", inputs=read_csv(REFERENCE_CSV), stop_time=0.3,
                              start_time=0.05, record=ALL_C_RECORD, record_interval=0.002))
    assert result.data["time"][0] == 0.05 and result.data["time"][-1] == 0.3 and result.rows == 126


def test_times_past_2_to_the_53_nanoseconds_run_the_python_loop(tmp_path, signals_fmu, monkeypatch):
    """From 2e7 s (231 days: t_ns > 2**53, not every nanosecond a double) in steps of 1001 ns, the C
    kernel's (double)t_ns / 1e9 would round twice where Python's t_ns / 10**9 rounds once (55 of 201
    recorded times differed): the default runs the Python loop there, an explicit kernel c is refused
    naming why, and a run that ends before 2**53 ns still takes the kernel."""
    monkeypatch.delenv("COSIM_KERNEL", raising=False)
    path = typed_chain(tmp_path, signals_fmu, (1.001e-6,) * 3)
    run = {"inputs": {"b": 0.0, "k": 1, "x": lambda t: t - 2e7}, "record": ["C.x_out"]}
    with System.load(path) as system:
        late = system.run(start_time=2e7, stop_time=2e7 + 2e-4, **run)
        with pytest.raises(CosimError) as info:
            system.run(start_time=2e7, stop_time=2e7 + 2e-4, kernel="c", **run)
        early = system.run(start_time=0.0, stop_time=2e-4, **run)
    assert (late.kernel, late.rows, early.kernel) == ("python", 201, "c")
    assert "2**53" in str(info.value) and "kernel 'python'" in str(info.value), str(info.value)


@pytest.mark.parametrize("stop", [0.0005, 0.1234])
def test_a_stop_time_off_the_base_grid_is_the_same(tmp_path, fmu_dir, stop):
    """The last step shorter than the base step (the only one, at 0.5 ms); the plant at 5 ms."""
    path = all_c_loop(tmp_path, fmu_dir, plant_step=0.005)
    result = assert_same(both(path, tmp_path / "runs", inputs=read_csv(REFERENCE_CSV, "linear"),
                              stop_time=stop, record=ALL_C_RECORD))
    assert result.data["time"][-1] == stop and result.steps == math.ceil(round(stop / 0.001, 6))


@pytest.mark.parametrize(("out", "interval"), [(False, None), (False, 0.003), (True, 0.007)],
                         ids=["kept", "kept-every-3-ms", "streamed-every-7-ms"])
def test_a_run_of_many_blocks_is_the_same(c_loop, tmp_path, out, interval):
    """10 000 steps: several of the kernel's blocks (rows kept: 4096 steps a block; streamed: as many
    as fill 50 rows), the record interval across their ends."""
    runs = {}
    for kernel in KERNELS:
        csv = tmp_path / f"{kernel}.csv" if out else None
        with System.load(c_loop) as system:
            result = system.run(10.0, inputs=read_csv(REFERENCE_CSV, "linear"), record=ALL_C_RECORD,
                                record_interval=interval, out=csv, kernel=kernel)
        runs[kernel] = (result.data.tobytes(), result.rows, result.steps,
                        csv.read_text(encoding="utf-8") if out else None)
    assert runs["c"] == runs["python"]
    assert runs["c"][2] == 10_000 and runs["c"][1] == (10_001 if interval is None else
                                                      1 + math.ceil(10.0 / interval - 1e-9))


def test_rows_only_in_the_csv_are_the_same(c_loop, tmp_path):
    """keep_data=False: nothing kept, the CSV the same."""
    runs = both(c_loop, tmp_path / "runs", inputs=read_csv(REFERENCE_CSV), stop_time=0.2, keep_data=False,
                record={"x": "position", "duty": "Plant.duty_percent"})
    result = assert_same(runs)
    assert len(result.data) == 0 and result.rows == 201 and result.last_time == 0.2
    assert runs["c"].csv.splitlines()[0] == "time,x,duty"


def test_reused_instances_give_the_same_runs_in_either_order(c_loop, tmp_path):
    """With reuse_instances the second run resets the instances the first left (terminated)."""
    datas = []
    for order in (KERNELS, KERNELS[::-1]):
        with System.load(c_loop, reuse_instances=True) as system:
            for kernel in order:
                result = system.run(0.1, inputs=read_csv(REFERENCE_CSV), record=ALL_C_RECORD, kernel=kernel)
                assert result.kernel == kernel
                datas.append(result.data.tobytes())
    assert len(set(datas)) == 1


# -- the same FMI calls ---------------------------------------------------------------------------------
@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("steps", [(0.01, 0.01, 0.01), (0.01, 0.02, 0.04)], ids=["one-rate", "2-4"])
def test_the_fmus_get_the_same_calls_with_the_same_values(tmp_path, traced_fmu, monkeypatch, algorithm,
                                                          steps):
    """Every FMI call of every unit, in order, with its arguments (a set's values, a step's t and h, to
    the last bit) from instantiation to fmi2FreeInstance: the same under both kernels."""
    path = typed_chain(tmp_path, traced_fmu, steps)
    traces = {}
    for kernel in KERNELS:
        trace = tmp_path / f"{kernel}.trace"
        monkeypatch.setenv(TRACE_VARIABLE, str(trace))
        with System.load(path) as system:
            system.run(0.11, inputs=TYPED_INPUTS, record=TYPED_RECORD, algorithm=algorithm,
                       start_values=TYPED_STARTS, kernel=kernel)
        traces[kernel] = trace.read_text(encoding="utf-8").splitlines()
    assert traces["c"] == traces["python"]
    calls = traces["c"]
    assert sum(line.startswith("A fmi2DoStep ") for line in calls) == 11
    assert calls[-1].endswith("fmi2FreeInstance") and any("fmi2SetBoolean 0=1" in line for line in calls)


# -- which kernel runs ----------------------------------------------------------------------------------
class Watcher(Observer):
    """A custom observer: it sees the master's time after each step."""

    def __init__(self):
        self.times: list[int] = []

    def observed(self):
        return {}

    def simulation_initialized(self, master):
        self.times.append(master.time_ns)

    def step_complete(self, time_ns):
        self.times.append(time_ns)


class Nudge(Manipulator):
    """A custom manipulator that changes nothing."""

    def simulation_initializing(self, master):
        pass

    def step_commencing(self, time_ns):
        pass


def run_kernel(path, **run) -> str:
    with System.load(path) as system:
        return system.run(0.01, inputs={"position_ref": 0.002}, record=["u"], **run).kernel


def test_result_kernel_says_which_loop_ran(c_loop, monkeypatch):
    monkeypatch.delenv("COSIM_KERNEL", raising=False)
    assert run_kernel(c_loop, kernel="c") == "c"
    assert run_kernel(c_loop, kernel="python") == "python"
    assert run_kernel(c_loop) == "c"  # the default where the kernel loads
    watcher = Watcher()
    assert run_kernel(c_loop, observers=[watcher]) == "python"  # custom observers: the Python loop
    assert watcher.times == [k * 1_000_000 for k in range(11)]
    assert run_kernel(c_loop, manipulators=[Nudge()]) == "python"


@pytest.mark.parametrize("kernel", KERNELS)
def test_cosim_kernel_in_the_environment_is_the_default(c_loop, monkeypatch, kernel):
    monkeypatch.setenv("COSIM_KERNEL", kernel)
    assert run_kernel(c_loop) == kernel
    other = "python" if kernel == "c" else "c"
    assert run_kernel(c_loop, kernel=other) == other  # an explicit kernel= wins


@pytest.mark.parametrize("extra", ["observers", "manipulators"])
def test_the_c_kernel_with_custom_observers_or_manipulators_is_refused(c_loop, extra):
    custom = {"observers": [Watcher()], "manipulators": [Nudge()]}[extra]
    with System.load(c_loop) as system, pytest.raises(CosimError) as info:
        system.run(0.01, inputs={"position_ref": 0.0}, kernel="c", **{extra: custom})
    assert "\n" not in str(info.value) and extra[:-1] in str(info.value), str(info.value)


def test_an_unknown_kernel_is_refused_naming_the_choices(c_loop, monkeypatch):
    monkeypatch.delenv("COSIM_KERNEL", raising=False)
    with System.load(c_loop) as system, pytest.raises(CosimError) as info:
        system.run(0.01, inputs={"position_ref": 0.0}, kernel="fast")
    assert "'fast'" in str(info.value) and "c" in str(info.value) and "python" in str(info.value)


def test_an_unknown_cosim_kernel_variable_is_refused_naming_it(c_loop, monkeypatch):
    monkeypatch.setenv("COSIM_KERNEL", "fortran")
    with System.load(c_loop) as system, pytest.raises(CosimError) as info:
        system.run(0.01, inputs={"position_ref": 0.0})
    assert "COSIM_KERNEL" in str(info.value) and "'fortran'" in str(info.value), str(info.value)


NO_COMPILER = """
import sys, warnings
from cosim.errors import CosimError
from cosim.master import kernel
from cosim.master.system import System

print(kernel.available())
with System.load(sys.argv[1]) as system, warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    print(system.run(0.01, inputs={"position_ref": 0.001}).kernel, *[str(w.message) for w in caught])
    for how in ("argument", "environment"):
        try:
            if how == "argument":
                system.run(0.01, inputs={"position_ref": 0.001}, kernel="c")
            else:
                import os
                os.environ["COSIM_KERNEL"] = "c"
                system.run(0.01, inputs={"position_ref": 0.001})
        except CosimError as exc:
            print(how, type(exc).__name__, exc)
"""


def test_without_a_compiler_the_default_warns_and_runs_python_and_c_is_refused(c_loop, tmp_path):
    """A process with no gcc or cc on PATH and an empty kernel cache: available() says why; the default
    runs the Python loop with a warning saying so; kernel="c" and COSIM_KERNEL=c are refused with it."""
    env = {k: v for k, v in os.environ.items() if k != "COSIM_KERNEL"}
    env.update(PATH=str(tmp_path / "empty"), COSIM_CACHE=str(tmp_path / "cache"))
    done = subprocess.run([sys.executable, "-c", NO_COMPILER, str(c_loop)], capture_output=True, text=True,
                          env=env, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    reason, default, *refusals = done.stdout.splitlines()
    assert "no C compiler" in reason and "gcc" in reason, reason
    assert default == f"python the C stepping kernel is not available, the Python loop runs: {reason}"
    assert refusals == [f"argument KernelUnavailable {reason}", f"environment KernelUnavailable {reason}"]
    assert not (tmp_path / "cache").exists() or not list((tmp_path / "cache").glob("*.so"))
