"""Every fault-corpus FMU (tests/fault_corpus/README.md) as the clutch loop's Plant, through the tools as
a user runs them: `python -m cosim run`, `clutch-fmu run`, `clutch-fmu verify`, `clutch-fmu sweep`.

Each command runs in a child process (an FMU that exits or crashes in-process must not take pytest
with it) with TMPDIR set to a fresh folder that must be empty afterwards (the extracted FMUs removed,
whatever the end). A failure is exit status 1 with one line `PROG: error: MESSAGE`, the CSV complete up
to its last full row and marked incomplete in its sidecar, for verify the JUnit file with the failure.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest
from child_process import as_from_a_terminal
from fault_corpus.builder import FAULT_TIME, FAULTS, SLOW_SECONDS, SLOW_STEPS

from cosim.atomic import partial_path
from cosim.results import sidecar_path

ROOT = Path(__file__).resolve().parents[2]
LOOP = ROOT / "models" / "systems" / "clutch_loop.ssd"
REFERENCE = ROOT / "models" / "systems" / "clutch_reference.csv"
SCENARIO = "step-1-11"  # 1.25 s: the fault at 0.3 s is in every run
STEP = 1e-3  # s, the loop's step
BIN = Path(sys.executable).parent

# an in-process failure's line (the master's SimulationError), by FMU
IN_PROCESS = {
    "Discard": r"unit 'Plant': fmi2DoStep returned fmi2Discard at t = 0\.3 s \(.*discarded.*\)",
    "Fatal": r"unit 'Plant': fmi2DoStep returned fmi2Fatal at t = 0\.3 s \(.*fatal error.*\)",
    "NaNOutput": r"unit 'Plant': fmi2GetReal at t = 0\.301 s: output 'current' is nan, not a finite number "
                 r"\(FMI 2\.0 section 2\.2\.7: .*\)",
}
# what the supervisor says of a process that ended inside fmi2DoStep at the fault, by FMU
ENDED = {
    "ExitZero": r"the process exited with status 0 without finishing the run",
    "ExitThree": r"the process exited with status 3 without finishing the run",
    "Abort": r"the process crashed \(SIGABRT\)",
    "Segfault": r"the process crashed \(SIGSEGV\)",
}
HANG_TIMEOUT = 3.0  # s: --timeout for the hangs (the child's start-up and 0.3 s simulated fit well within)


def supervised_line(fault: str, timeout: float | None = None) -> str:
    """The expected message (a regex) of a supervised failure of `fault` at the fault time."""
    reason = ENDED.get(fault) or rf"no result within the timeout of {timeout:g} s \(hung\)"
    return rf"unit 'Plant': fmi2DoStep at t = 0\.3 s: {reason}"


def expected_line(fault: str, timeout: float | None = None) -> str:
    return IN_PROCESS[fault] if fault in IN_PROCESS else supervised_line(fault, timeout)


# -- running the tools ---------------------------------------------------------------------------------------
@dataclass
class Done:
    status: int
    stdout: str
    stderr: str
    tmp: Path  # the TMPDIR the command had

    def error(self, prog: str) -> str:
        """The one error line's message (after `PROG: error: `); fails unless there is exactly one."""
        lines = [line for line in self.stderr.splitlines() if line.startswith(f"{prog}: error: ")]
        assert len(lines) == 1 and "Traceback" not in self.stderr, self.stderr
        return lines[0].removeprefix(f"{prog}: error: ")


def tool(tmp_path: Path, argv: list[str], label: str, tmp: Path | None = None) -> Done:
    """Run a command line (argv[0]: cosim or clutch-fmu) in a child with a fresh TMPDIR (`tmp`, default
    a folder in `tmp_path`); cwd the project."""
    if tmp is None:
        tmp = tmp_path / f"tmpdir-{label}"
        tmp.mkdir()
    program = [sys.executable, "-m", "cosim"] if argv[0] == "cosim" else [str(BIN / argv[0])]
    env = {**os.environ, "TMPDIR": str(tmp), "PYTHONDONTWRITEBYTECODE": "1"}
    done = subprocess.run([*program, *argv[1:]], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=300, check=False)
    return Done(done.returncode, done.stdout, done.stderr, tmp)


def assert_clean(done: Done) -> None:
    left = sorted(p.name for p in done.tmp.iterdir())
    assert left == [], f"left in TMPDIR: {left}\n{done.stderr}"


def read_rows(csv: Path) -> tuple[list[str], list[list[float]]]:
    """Header and rows of a time-series CSV; every line must have every column, every cell a number."""
    lines = csv.read_text(encoding="utf-8").split("\n")
    assert lines[-1] == "", f"{csv}: the last line is not complete: {lines[-1]!r}"
    header = lines[0].split(",")
    rows = [[float(v) for v in line.split(",")] for line in lines[1:-1]]
    assert all(len(row) == len(header) for row in rows), f"{csv}: a row without every column"
    return header, rows


def assert_incomplete(csv: Path, message: str, last: float | None = None) -> list[list[float]]:
    """The CSV holds full rows from t = 0 in 1 ms steps, none after the fault (`last`: the last row's
    time, exactly); its sidecar says incomplete with the error line."""
    assert csv.is_file() and not partial_path(csv).exists()
    header, rows = read_rows(csv)
    assert header[0] == "time" and rows, "the rows before the fault exist"
    times = [row[0] for row in rows]
    steps = [b - a for a, b in zip(times, times[1:], strict=False)]
    assert times[0] == 0.0 and all(math.isclose(h, STEP, abs_tol=1e-12) for h in steps)
    assert times[-1] <= FAULT_TIME + 1e-12
    if last is not None:
        assert times[-1] == pytest.approx(last, abs=1e-12)
    side = json.loads(sidecar_path(csv).read_text(encoding="utf-8"))
    assert side["status"] == "incomplete" and side["error"] == message
    return rows


def assert_complete(csv: Path, stop: float) -> None:
    _, rows = read_rows(csv)
    assert rows[-1][0] == pytest.approx(stop) and len(rows) == round(stop / STEP) + 1
    assert all(math.isfinite(v) for row in rows for v in row)
    side = json.loads(sidecar_path(csv).read_text(encoding="utf-8"))
    assert side["status"] == "complete" and "error" not in side


# -- fixtures ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def controller(fmu_dir) -> Path:
    return fmu_dir / "TripleStepController.fmu"


@pytest.fixture(scope="module")
def plant_folders(fault_corpus, fmu_dir, tmp_path_factory) -> dict[str, Path]:
    """Fault -> a --fmus folder holding its FMU as ClutchActuator.fmu and our controllers."""
    root = tmp_path_factory.mktemp("fault_fmus")
    folders = {}
    for name, fmu in fault_corpus.items():
        folder = root / name
        folder.mkdir()
        shutil.copy(fmu, folder / "ClutchActuator.fmu")
        for other in ("TripleStepController.fmu", "PIDController.fmu"):
            os.link(fmu_dir / other, folder / other)
        folders[name] = folder
    return folders


def cosim_run(tmp_path: Path, fault_corpus, controller: Path, fault: str, *extra: str) -> tuple[Done, Path]:
    out = tmp_path / f"{fault}.csv"
    done = tool(tmp_path, ["cosim", "run", str(LOOP), "--replace", f"Controller={controller}",
                           "--replace", f"Plant={fault_corpus[fault]}", "--input", str(REFERENCE),
                           "--out", str(out), *extra], fault)
    return done, out


# -- the corpus itself ---------------------------------------------------------------------------------------
@pytest.mark.one_kernel  # no master run
def test_every_fault_fmu_has_the_plant_interface_and_a_fault_time(fault_corpus):
    from cosim.fmi.description import model_description

    def starts(fmu: Path) -> dict[str, str | None]:
        return {v.name: v.start for v in model_description(fmu).modelVariables}

    assert set(fault_corpus) == set(FAULTS)
    for name, fmu in fault_corpus.items():
        variables = starts(fmu)
        assert {"u", "position", "velocity", "current", "position_start", "current_start"} <= set(variables)
        assert float(variables["fault_time"]) == FAULT_TIME, name
    slow = starts(fault_corpus["SlowStep"])
    assert float(slow["slow_seconds"]) == SLOW_SECONDS and int(slow["slow_steps"]) == SLOW_STEPS


FATAL_THEN_TERMINATE = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

fmu = sys.argv[1]
description = read_model_description(fmu)
slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(fmu),
                  modelIdentifier=description.coSimulation.modelIdentifier, instanceName="Plant")
slave.instantiate()
slave.setupExperiment(startTime=0.0)
slave.enterInitializationMode()
slave.exitInitializationMode()
t = 0.0
while True:
    status = slave.dll.fmi2DoStep(slave.component, t, 0.001, 1)  # no argtypes check: the status as it is
    if status != 0:
        print("status", status, "at", t, flush=True)
        break
    t = round(t + 0.001, 9)
slave.dll.fmi2Terminate(slave.component)  # not allowed after fmi2Fatal: the corpus FMU aborts
print("not reached", flush=True)
"""


@pytest.mark.one_kernel  # no master run
def test_the_fatal_fmu_aborts_on_any_call_after_fmi2fatal(fault_corpus, tmp_path):
    """So a master that calls it again after fmi2Fatal crashes instead of passing (the tools' tests)."""
    import signal

    done = subprocess.run([sys.executable, "-c", FATAL_THEN_TERMINATE, str(fault_corpus["Fatal"])],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path, check=False)
    assert done.returncode == -signal.SIGABRT, done.stderr
    assert "status 4 at 0.3" in done.stdout.splitlines()  # fmi2Fatal = 4 at the fault time
    assert "not reached" not in done.stdout


# -- python -m cosim run -------------------------------------------------------------------------------------
def test_the_healthy_plant_runs_the_loop_to_the_end(tmp_path, fault_corpus, controller):
    done, out = cosim_run(tmp_path, fault_corpus, controller, "Healthy")
    assert done.status == 0, done.stderr
    assert_complete(out, 1.25)
    assert_clean(done)


@pytest.mark.parametrize("fault", sorted(IN_PROCESS))
def test_cosim_run_stops_at_an_in_process_failure(tmp_path, fault_corpus, controller, fault):
    done, out = cosim_run(tmp_path, fault_corpus, controller, fault)
    assert done.status == 1, done.stderr
    message = done.error("cosim")
    assert re.fullmatch(IN_PROCESS[fault], message), message
    assert_incomplete(out, message, last=FAULT_TIME)
    assert_clean(done)


def test_the_slow_step_without_a_timeout_completes(tmp_path, fault_corpus, controller):
    done, out = cosim_run(tmp_path, fault_corpus, controller, "SlowStep", "--stop-time", "0.5")
    assert done.status == 0, done.stderr
    assert_complete(out, 0.5)
    assert_clean(done)


@pytest.mark.parametrize("fault", sorted(ENDED))
def test_cosim_run_survives_an_fmu_that_ends_the_process(tmp_path, fault_corpus, controller, fault):
    done, out = cosim_run(tmp_path, fault_corpus, controller, fault)
    assert done.status == 1, done.stderr
    message = done.error("cosim")
    assert re.fullmatch(supervised_line(fault), message), message
    assert_incomplete(out, message)
    assert_clean(done)


@pytest.mark.slow
@pytest.mark.parametrize(("fault", "extra"), [("EndlessLoop", ()),
                                              ("SlowStep", ("--start", "Plant.slow_seconds=60"))])
def test_cosim_run_ends_a_hang_at_the_timeout(tmp_path, fault_corpus, controller, fault, extra):
    done, out = cosim_run(tmp_path, fault_corpus, controller, fault, "--timeout", f"{HANG_TIMEOUT:g}", *extra)
    assert done.status == 1, done.stderr
    message = done.error("cosim")
    assert re.fullmatch(supervised_line(fault, HANG_TIMEOUT), message), message
    assert_incomplete(out, message)
    assert_clean(done)


def test_the_slow_step_within_its_timeout_completes(tmp_path, fault_corpus, controller):
    # 3 x 0.2 s of sleep: a generous timeout is not a hang
    done, out = cosim_run(tmp_path, fault_corpus, controller, "SlowStep", "--stop-time", "0.5",
                          "--timeout", "120")
    assert done.status == 0, done.stderr
    assert_complete(out, 0.5)
    assert_clean(done)


# -- clutch-fmu verify ---------------------------------------------------------------------------------------
REQUIREMENTS = """description = "fault corpus: one scenario, a bound any loop that runs meets"
controller = "default"
scenarios = ["step-1-11"]

[requirements.steady-error]
metric = "steady_state_error"
bound = 100
unit = "mm"
source = "tests/fault_corpus: the loop ran"
"""
ALL_FAULTS = [f for f in FAULTS if f not in ("Healthy", "SlowStep", "EndlessLoop")]


def verify(tmp_path: Path, fmu_dir: Path, fault_corpus, fault: str, *extra: str) -> tuple[Done, Path]:
    spec = tmp_path / "faults.toml"
    spec.write_text(REQUIREMENTS, encoding="utf-8")
    junit = tmp_path / f"{fault}.xml"
    done = tool(tmp_path, ["clutch-fmu", "verify", str(spec), "--fmus", str(fmu_dir),
                           "--replace", f"Plant={fault_corpus[fault]}", "--junit", str(junit), *extra], fault)
    return done, junit


def junit_failures(junit: Path) -> list[str]:
    """Each <failure>'s message and text, and the cases' count."""
    root = ET.parse(junit).getroot()
    return [(f.get("message") or "") + "\n" + (f.text or "") for f in root.iter("failure")]


def assert_junit_failure(junit: Path, message: str) -> None:
    """The one check fails in the JUnit file with the run's error (unit, call, time) and the scenario."""
    failures = junit_failures(junit)
    error = message.removeprefix(f"scenario {SCENARIO}: ")
    assert len(failures) == 1 and f"the run failed: {error}" in failures[0], failures
    assert f"scenario {SCENARIO}" in failures[0]


def test_verify_passes_with_the_healthy_plant(tmp_path, fmu_dir, fault_corpus):
    done, junit = verify(tmp_path, fmu_dir, fault_corpus, "Healthy")
    assert done.status == 0, done.stderr
    assert junit_failures(junit) == [] and "3 checks: all passed" in done.stdout
    assert_clean(done)


@pytest.mark.parametrize("fault", sorted(ALL_FAULTS))
def test_verify_fails_with_the_line_and_a_junit_failure(tmp_path, fmu_dir, fault_corpus, fault):
    done, junit = verify(tmp_path, fmu_dir, fault_corpus, fault)
    assert done.status == 1, done.stderr
    message = done.error("clutch-fmu")
    assert re.fullmatch(rf"scenario {SCENARIO}: {expected_line(fault)}", message), message
    assert_junit_failure(junit, message)
    assert_clean(done)


@pytest.mark.slow
def test_verify_ends_a_hang_at_the_timeout(tmp_path, fmu_dir, fault_corpus):
    done, junit = verify(tmp_path, fmu_dir, fault_corpus, "EndlessLoop", "--timeout", f"{HANG_TIMEOUT:g}")
    assert done.status == 1, done.stderr
    message = done.error("clutch-fmu")
    expected = supervised_line("EndlessLoop", HANG_TIMEOUT)
    assert re.fullmatch(rf"scenario {SCENARIO}: {expected}", message), message
    assert_junit_failure(junit, message)
    assert_clean(done)


# -- clutch-fmu run ------------------------------------------------------------------------------------------
def clutch_run(tmp_path: Path, plant_folders, fault: str, *extra: str) -> tuple[Done, Path]:
    out = tmp_path / f"run-{fault}"
    done = tool(tmp_path, ["clutch-fmu", "run", SCENARIO, "--fmus", str(plant_folders[fault]),
                           "--out", str(out), *extra], fault)
    return done, out


@pytest.mark.parametrize("fault", ["Healthy", *sorted(ALL_FAULTS)])
def test_clutch_fmu_run_with_the_plant_replaced(tmp_path, fmu_dir, fault_corpus, fault):
    out = tmp_path / "run"
    done = tool(tmp_path, ["clutch-fmu", "run", SCENARIO, "--fmus", str(fmu_dir),
                           "--replace", f"Plant={fault_corpus[fault]}", "--out", str(out)], fault)
    if fault == "Healthy":
        assert done.status == 0, done.stderr
        assert_complete(out / "results.csv", 1.25)
    else:
        assert done.status == 1, done.stderr
        message = done.error("clutch-fmu")
        assert re.fullmatch(expected_line(fault), message), message
        assert_incomplete(out / "results.csv", message)
        assert not (out / "figure.png").exists() and not (out / "metrics.json").exists()
    assert_clean(done)


@pytest.mark.parametrize("fault", ["Healthy", "ExitZero"])
def test_clutch_fmu_run_takes_the_plant_from_its_fmu_folder(tmp_path, plant_folders, fault):
    done, out = clutch_run(tmp_path, plant_folders, fault)
    if fault == "Healthy":
        assert done.status == 0, done.stderr
        assert_complete(out / "results.csv", 1.25)
    else:
        assert done.status == 1, done.stderr
        message = done.error("clutch-fmu")
        assert re.fullmatch(expected_line(fault), message), message
        assert_incomplete(out / "results.csv", message)
    assert_clean(done)


@pytest.mark.slow
def test_clutch_fmu_run_ends_a_hang_at_the_timeout(tmp_path, plant_folders):
    done, out = clutch_run(tmp_path, plant_folders, "EndlessLoop", "--timeout", f"{HANG_TIMEOUT:g}")
    assert done.status == 1, done.stderr
    message = done.error("clutch-fmu")
    assert re.fullmatch(supervised_line("EndlessLoop", HANG_TIMEOUT), message), message
    assert_incomplete(out / "results.csv", message)
    assert_clean(done)


def test_clutch_fmu_run_with_the_slow_plant_completes(tmp_path, plant_folders):
    done, out = clutch_run(tmp_path, plant_folders, "SlowStep", "--timeout", "120")
    assert done.status == 0, done.stderr
    assert_complete(out / "results.csv", 1.25)
    assert_clean(done)


# -- clutch-fmu sweep ----------------------------------------------------------------------------------------
SWEEP = """name = "faults"
description = "fault corpus: the nominal plant point"
kind = "grid"
scenarios = ["step-1-11"]
controllers = CONTROLLERS
battery = "measured"

[parameters.mass]
unit = "%"
values = [0]
"""


def sweep(tmp_path: Path, plant_folders, fault: str, *extra: str, tmp: Path | None = None,
          replace: Path | None = None, controllers: list[str] | None = None) -> tuple[Done, list[dict]]:
    """The sweep's exit and rows: the fault's FMU taken from the --fmus folder as ClutchActuator.fmu, or
    (`replace`: that FMU) swapped in with --replace Plant= over the healthy folder; `controllers`
    instead of default and pid."""
    import csv

    spec = tmp_path / "faults-sweep.toml"
    spec.write_text(SWEEP.replace("CONTROLLERS", json.dumps(controllers or ["default", "pid"])),
                    encoding="utf-8")
    out = tmp_path / f"sweep-{fault}"
    folder = plant_folders[fault] if replace is None else plant_folders["Healthy"]
    swap = [] if replace is None else ["--replace", f"Plant={replace}"]
    done = tool(tmp_path, ["clutch-fmu", "sweep", str(spec), "--fmus", str(folder), *swap,
                           "--out", str(out), "--no-progress", *extra], fault, tmp)
    rows = []
    if (out / "results.csv").exists():
        with open(out / "results.csv", encoding="utf-8", newline="") as handle:
            rows = list(csv.DictReader(handle))
    return done, rows


@pytest.mark.parametrize("fault", ["Healthy", "Fatal", "NaNOutput"])
def test_a_serial_sweep_gives_an_error_row_per_failing_run(tmp_path, plant_folders, fault):
    done, rows = sweep(tmp_path, plant_folders, fault, "--serial")
    assert done.status == 0, done.stderr
    assert [row["controller"] for row in rows] == ["default", "pid"]
    for row in rows:
        if fault == "Healthy":
            assert row["status"] == "ok" and row["error"] == ""
        else:
            assert row["status"] == "error" and re.search(IN_PROCESS[fault], row["error"]), row
    assert_clean(done)


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["ExitZero", "Segfault"])
def test_a_sweep_survives_a_plant_that_ends_its_process(tmp_path, plant_folders, fault_corpus, fault):
    done, rows = sweep(tmp_path, plant_folders, fault, "--serial", replace=fault_corpus[fault])
    assert done.status == 0, done.stderr
    assert [row["controller"] for row in rows] == ["default", "pid"]
    for row in rows:
        assert row["status"] == "error" and re.search(supervised_line(fault), row["error"]), row
    assert_clean(done)


# -- the master's check of non-finite outputs, through the API ---------------------------------------------
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_nan_output_stops_the_run_naming_the_plant(tmp_path, fault_corpus, controller, algorithm):
    from cosim.errors import NonFiniteOutput
    from cosim.master.system import System

    out = tmp_path / "nan.csv"
    with System.load(LOOP, replace={"Controller": controller, "Plant": fault_corpus["NaNOutput"]}) as system:
        with pytest.raises(NonFiniteOutput) as info:
            system.run(1.25, inputs={"position_ref": 0.005}, out=out, algorithm=algorithm,
                       record=["position", "Plant.velocity"])  # current, the NaN, is not recorded
    exc = info.value
    assert (exc.unit, exc.variable, exc.function) == ("Plant", "current", "fmi2GetReal")
    assert math.isnan(exc.value) and exc.time == pytest.approx(FAULT_TIME + STEP)
    assert_incomplete(out, str(exc), last=FAULT_TIME)


def test_a_nan_output_in_initialization_mode_stops_the_run_before_the_first_row(tmp_path, fault_corpus,
                                                                               controller):
    from cosim.errors import NonFiniteOutput
    from cosim.master.system import System

    out = tmp_path / "nan0.csv"
    with System.load(LOOP, replace={"Controller": controller, "Plant": fault_corpus["NaNOutput"]}) as system:
        with pytest.raises(NonFiniteOutput) as info:
            system.run(1.25, inputs={"position_ref": 0.005}, out=out,
                       start_values={"Plant": {"fault_time": 0.0}})
    assert (info.value.unit, info.value.variable, info.value.time) == ("Plant", "current", 0.0)
    assert out.read_text(encoding="utf-8").splitlines() == ["time,position,u"]
    side = json.loads(sidecar_path(out).read_text(encoding="utf-8"))
    assert side["status"] == "incomplete" and side["error"] == str(info.value)


@pytest.mark.one_kernel  # no master run
def test_the_finiteness_check_looks_at_each_value_only_when_the_sum_is_not_finite():
    from ctypes import c_double
    from types import SimpleNamespace

    from cosim.errors import NonFiniteOutput
    from cosim.master.algorithm import check_finite

    def runtime(*values: float) -> SimpleNamespace:
        calls = SimpleNamespace(output_values=(c_double * len(values))(*values))
        return SimpleNamespace(name="U", outputs=[f"y{i}" for i in range(len(values))], calls=calls)

    check_finite(runtime(1e308, 1e308, -0.0), 0.5)  # finite values whose sum overflows: no error
    for bad in (math.inf, -math.inf, math.nan):
        with pytest.raises(NonFiniteOutput) as info:
            check_finite(runtime(1.0, bad, math.nan), 0.5)
        assert info.value.variable == "y1" and str(info.value).startswith(
            f"unit 'U': fmi2GetReal at t = 0.5 s: output 'y1' is {bad!r}, not a finite number")


# -- Ctrl-C and SIGTERM while the plant hangs ----------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize(("signal_name", "reason"), [("SIGINT", r"interrupted \(Ctrl-C\)"),
                                                     ("SIGTERM", r"terminated \(SIGTERM\)")])
def test_ctrl_c_or_sigterm_ends_a_hanging_cosim_run(tmp_path, fault_corpus, controller, signal_name, reason):
    """The signal goes to the command's process group, as a terminal's Ctrl-C does, once the progress
    record of the supervised child says it is inside the Plant's fmi2DoStep at the fault."""
    import signal
    import time

    from cosim.master.progress import Progress, Where

    tmp = tmp_path / "tmpdir"
    tmp.mkdir()
    out = tmp_path / "hang.csv"
    argv = [sys.executable, "-m", "cosim", "run", str(LOOP), "--replace", f"Controller={controller}",
            "--replace", f"Plant={fault_corpus['EndlessLoop']}", "--input", str(REFERENCE), "--out", str(out)]
    process = subprocess.Popen(argv, cwd=ROOT, env={**os.environ, "TMPDIR": str(tmp)}, text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                               preexec_fn=as_from_a_terminal)
    try:
        deadline = time.monotonic() + 120
        hanging = Where("Plant", "fmi2DoStep", FAULT_TIME)
        while not any(Progress.read(p) == hanging for p in tmp.glob("*/progress")):
            assert process.poll() is None and time.monotonic() < deadline, "never reached the hang"
            time.sleep(0.05)
        os.killpg(process.pid, getattr(signal, signal_name))
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    done = Done(process.returncode, "", stderr, tmp)
    assert done.status == 1, stderr
    message = done.error("cosim")
    assert re.fullmatch(rf"unit 'Plant': fmi2DoStep at t = 0\.3 s: {reason}", message), message
    assert_incomplete(out, message)
    assert_clean(done)


@pytest.mark.slow
def test_a_sweep_gives_error_rows_for_a_plant_that_hangs(tmp_path, plant_folders):
    done, rows = sweep(tmp_path, plant_folders, "EndlessLoop", "--serial", "--timeout", f"{HANG_TIMEOUT:g}",
                       controllers=["pid"])
    assert done.status == 0, done.stderr
    assert [row["controller"] for row in rows] == ["pid"]
    for row in rows:
        assert row["status"] == "error", row
        assert re.search(supervised_line("EndlessLoop", HANG_TIMEOUT), row["error"]), row
    assert_clean(done)


@pytest.fixture
def short_tmpdir():
    """A fresh TMPDIR of a short path (/tmp/fc-XXXXXXXX): a Dask worker's folders, and the sockets in
    them, live under it (AF_UNIX paths are limited to 108 bytes)."""
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="fc-", dir="/tmp"))
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["Segfault"])
def test_a_dask_sweep_gives_error_rows_for_a_failing_plant(tmp_path, plant_folders, fault, short_tmpdir):
    done, rows = sweep(tmp_path, plant_folders, fault, "--workers", "1", tmp=short_tmpdir)
    assert done.status == 0, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    assert [row["controller"] for row in rows] == ["default", "pid"]
    for row in rows:
        assert row["status"] == "error" and re.search(expected_line(fault), row["error"]), row
    # Dask's shared scratch folder (its lock files) may stay; no worker's folder, nothing else
    left = sorted(str(p.relative_to(short_tmpdir)) for p in short_tmpdir.rglob("*"))
    assert set(left) <= {"dask-scratch-space", "dask-scratch-space/global.lock",
                         "dask-scratch-space/purge.lock"}, left


@pytest.mark.slow
def test_a_dask_sweep_under_a_long_tmpdir(tmp_path, plant_folders):
    """The same under a TMPDIR of 100 characters (a CI workspace's): the supervised children of a worker
    still start (spawned: the forkserver's AF_UNIX socket path would be too long)."""
    tmp = tmp_path / ("t" * max(1, 100 - len(str(tmp_path)) - 1))
    tmp.mkdir()
    done, rows = sweep(tmp_path, plant_folders, "Segfault", "--workers", "1", tmp=tmp)
    assert done.status == 0, done.stderr
    for row in rows:
        assert row["status"] == "error" and re.search(expected_line("Segfault"), row["error"]), row
