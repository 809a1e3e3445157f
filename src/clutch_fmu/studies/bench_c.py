"""The all-C clutch loop in `clutch-fmu bench`: TripleStepControllerC + ClutchActuatorC, the
step-0-10-11-0 loop at 1 ms, three ways, and where our master's time goes.

    f  c-master   our master (Gauss-Seidel, its default: the plant, then the controller, whose u feeds
                  through from its inputs), its Python loop, the stepping timed as in (a), the median of
                  10 runs a repetition (`MASTER_RUNS`; j, the C kernel, alike)
    g  c-libcosim libcosimpy on the same FMUs and links (libcosim's fixed-step algorithm, Jacobi: its only
                  fixed-step ordering), initialization and stepping timed as in (b); the unit factors
                  (0.001 m/mm on the position, 100 %/1 on the duty) are `ssc:LinearTransformation`s of
                  the connections, applied by libcosim itself (`cosim.libcosim_timing`)
    h  c-host     tests/chost/fmu_host.c (plain C, dlopen) compiled with gcc into a temporary folder:
                  the master's Gauss-Seidel exchange, its factors and the reference as piecewise-constant
                  steps given on its command line; it times its stepping with clock_gettime, 50 runs
                  per repetition, the median taken (one run lasts about a millisecond)

g is Jacobi: the plant gets the u of the previous exchange, a different loop from f's, so it is
compared with our master's `algorithm="jacobi"` (tests/studies/test_bench_c.py); h and f call the same
functions in the same order with the same values, so their trajectories are equal bit for bit.

`measure_split` breaks f's time per step into the FMUs' own calls and the master's own work, in a child
process: the same run with each unit's fmi2SetReal/fmi2GetReal/fmi2DoStep ctypes call wrapped in
time.perf_counter_ns (the timer's own cost, measured, taken off): that is the time inside the calls,
FMU and ctypes crossing; the C host's time per step is the FMUs' own work alone (the same calls from C);
the rest of f's uninstrumented time per step is the master's Python. The wrapping slows the
instrumented run (its total is not used), not the calls it times.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SCENARIO = "step-0-10-11-0"
C_LOOP_FMUS = ("TripleStepControllerC", "ClutchActuatorC")
HOST_SOURCE = Path(__file__).resolve().parents[3] / "tests" / "chost" / "fmu_host.c"
HOST_RUNS = 50  # runs of the C host per repetition (the median is the repetition's time)
MASTER_RUNS = 10  # runs of f and j per repetition, the median (a run lasts 2 to 15 ms: one hiccup of a
# busy machine would be the repetition)
RECORD = [("Plant", "pos_mm"), ("Controller", "u")]  # what the trajectory tests compare
C_PLANT_MAP = {"duty_percent": "u", "pos_mm": "position", "current_A": "current"}  # ClutchActuatorC's names


def c_loop_replace(fmu_dir: Path) -> dict[str, tuple]:
    """clutch_loop.ssd's units swapped for the C FMUs in `fmu_dir` (the plant's names and units mapped), as
    `clutch-fmu sweep --replace` swaps them."""
    fmu_dir = Path(fmu_dir)
    return {"Controller": (fmu_dir / "TripleStepControllerC.fmu", {}),
            "Plant": (fmu_dir / "ClutchActuatorC.fmu", C_PLANT_MAP)}


def load_c_loop(fmu_dir: Path):
    """The all-C clutch loop, models/systems/clutch_loop_c.ssd with the FMUs of `fmu_dir` (close it after
    use)."""
    from .experiment import load_loop

    return load_loop("default", Path(fmu_dir), all_c=True)


def run_master(system, record: Sequence[tuple[str, str]] = RECORD, algorithm: str = "gauss-seidel",
               kernel: str | None = None):
    """One run of step-0-10-11-0 through our master (`kernel`: its stepping loop, `System.run`'s): (wall
    seconds of the stepping, {name: array})."""
    from .scenarios import load_scenario

    scenario = load_scenario(SCENARIO)
    result = system.run(scenario.stop_time, inputs={"position_ref": scenario.input_signal},
                        record=[f"{c}.{v}" for c, v in record], algorithm=algorithm, kernel=kernel)
    return result.wall_time, {name: np.asarray(result.data[name]) for name in result.data.dtype.names}


# -- h: the C host ---------------------------------------------------------------------------------
def compile_host(folder: Path) -> Path:
    """gcc tests/chost/fmu_host.c into `folder`; RuntimeError with gcc's message if it fails."""
    from ..fmi_export.toolchain import FMI2_HEADERS

    if not HOST_SOURCE.is_file():
        raise RuntimeError(f"{HOST_SOURCE}: the C host's source is not there (a source checkout has it)")
    exe = Path(folder) / "fmu_host"
    cmd = ["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{FMI2_HEADERS}", "-o", str(exe),
           str(HOST_SOURCE), "-ldl"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode:
        raise RuntimeError(f"gcc {HOST_SOURCE.name}: {' '.join(done.stderr.split())[:500]}")
    return exe


def host_arguments(plan, scenario, record: Sequence[tuple[str, str]], runs: int = 1) -> list[str]:
    """`fmu_host --loop` arguments of `plan` (its extracted FMUs, in the master's Gauss-Seidel order, its
    unit-to-unit Real links with their scale and offset, the system input position_ref as the
    scenario's steps through its link) recording `record` (unit, FMU variable)."""
    from cosim.master.algorithm import feedthrough_order

    order = feedthrough_order(plan)
    number = {name: i for i, name in enumerate(order)}

    def ref(component: str, variable: str) -> str:
        return f"{number[component]}.{plan.components[component].model.variable(variable).value_reference}"

    step = plan.base_ns / 1e9
    n = round(scenario.stop_time / step)
    args = ["--loop", repr(step), str(n), "--repeat", str(runs)]
    for name in order:
        component = plan.components[name]
        model = component.model
        args += ["--unit", str(model.directory), model.identifier, model.description.guid]
        starts = {k: v for k, v in component.start_values.items() if model.variable(k).type == "Real"}
        if len(starts) != len(component.start_values):
            raise RuntimeError(f"{name}: the C host sets Real start values only")
        args += [f"{model.variable(k).value_reference}={float(v)!r}" for k, v in starts.items()]
    for link in plan.links:
        if link.parameter or link.target.component is None:
            continue
        if link.type != "Real":
            raise RuntimeError(f"the C host exchanges Real values only: {link.description}")
        target = ref(link.target.component, link.target.variable)
        if link.source.component is None:  # the reference, held between the scenario's switch times
            steps = ",".join(f"{t!r}:{(v if link.identity else link.scale * v + link.offset)!r}"
                             for t, v in zip(scenario.times, scenario.values, strict=True))
            args += ["--input", target, steps]
        else:
            args += ["--link", ref(link.source.component, link.source.variable), target,
                     repr(link.scale), repr(link.offset)]
    return args + ["--out", ",".join(ref(c, v) for c, v in record)]


def run_host(exe: Path, plan, scenario, record: Sequence[tuple[str, str]] = RECORD,
             runs: int = 1) -> tuple[list[float], dict[str, np.ndarray]]:
    """The C host on `plan`: (stepping wall seconds of each run, {"time": ..., "unit.variable": ...})."""
    cmd = [str(exe), *host_arguments(plan, scenario, record, runs)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    if done.returncode:
        raise RuntimeError(f"fmu_host exit {done.returncode}: {' '.join(done.stderr.split())[-500:]}")
    lines = done.stdout.splitlines()
    walls = [float(line.split(",")[1]) for line in lines if line.startswith("# stepping_s,")]
    rows = np.array([[float(x) for x in line.split(",")] for line in lines if line and line[0] != "#"])
    data = {"time": rows[:, 0], **{f"{c}.{v}": rows[:, 1 + i] for i, (c, v) in enumerate(record)}}
    return walls, data


# -- the ways (generators, as in clutch_fmu.studies.bench) ---------------------------------------------
Repetitions = Iterator[tuple[float, dict]]


def way_c_master(fmu_dir: Path, kernel: str = "python") -> Repetitions:
    from .scenarios import load_scenario

    stop = load_scenario(SCENARIO).stop_time
    with load_c_loop(fmu_dir) as system:
        while True:
            walls = []
            for _ in range(MASTER_RUNS):
                wall, data = run_master(system, record=[("Plant", "pos_mm")], kernel=kernel)
                walls.append(wall)
            yield statistics.median(walls) / stop, {"final_position": float(data["Plant.pos_mm"][-1]) * 1e-3,
                                                    "runs": MASTER_RUNS, "min": min(walls) / stop}


def run_libcosim(system, record: Sequence[tuple[str, str]] = ()):
    """One libcosim run of step-0-10-11-0 on a loaded system's plan (`cosim.libcosim_timing.time_plan`):
    the wall seconds, and with `record` also {"time": ..., "unit.variable": ...} of every base step."""
    from cosim.libcosim_timing import available, time_plan

    from .scenarios import load_scenario

    reason = available()
    if reason:
        raise RuntimeError(reason)
    scenario = load_scenario(SCENARIO)
    points = list(zip(scenario.times, scenario.values, strict=True))
    return time_plan(system.plan, {"position_ref": points}, scenario.stop_time, record=record)


def libcosim_trajectory(fmu_dir: Path) -> dict[str, np.ndarray]:
    """g's trajectory of `RECORD` (run it in a child process: libcosim may crash at interpreter exit)."""
    with load_c_loop(fmu_dir) as system:
        _, data = run_libcosim(system, RECORD)
    return {name: np.asarray(values) for name, values in data.items()}


def way_c_libcosim(fmu_dir: Path) -> Repetitions:
    from .scenarios import load_scenario

    stop = load_scenario(SCENARIO).stop_time
    with load_c_loop(fmu_dir) as system:
        while True:
            yield run_libcosim(system) / stop, {}


def way_c_host(fmu_dir: Path) -> Repetitions:
    from .scenarios import load_scenario

    scenario = load_scenario(SCENARIO)
    with tempfile.TemporaryDirectory(prefix="bench_chost_") as folder, load_c_loop(fmu_dir) as system:
        exe = compile_host(Path(folder))
        while True:
            walls, data = run_host(exe, system.plan, scenario, runs=HOST_RUNS)
            yield statistics.median(walls) / scenario.stop_time, {
                "final_position": float(data["Plant.pos_mm"][-1]) * 1e-3, "runs": len(walls),
                "min": min(walls) / scenario.stop_time}


# -- where f's time goes ---------------------------------------------------------------------------
@dataclass
class Split:
    """f's time per base step [us]: the total (uninstrumented, median), inside each unit's FMI calls
    (ctypes crossing + FMU), the FMUs' own work (the C host's time per step), the master's own work."""

    steps: int = 0
    total_us: float = 0.0
    inside_us: dict | None = None  # {"Plant.fmi2DoStep": us per step, ...}
    fastest_us: float | None = None  # the fastest uninstrumented run (noise only ever adds time)
    host_us: float | None = None
    error: str | None = None

    @property
    def calls_us(self) -> float:
        return sum((self.inside_us or {}).values())

    @property
    def master_us(self) -> float:
        return self.total_us - self.calls_us

    def lines(self) -> list[str]:
        if self.error:
            return [f"where f's time goes: not measured: {self.error}"]
        lines = [f"where f's {self.total_us:.2f} us per 1 ms step go (median of the uninstrumented runs; "
                 "the calls timed with perf_counter_ns around each ctypes call, timer cost taken off):"]
        for unit in sorted({k.split(".")[0] for k in self.inside_us}):
            calls = {k.split(".", 1)[1]: v for k, v in self.inside_us.items() if k.startswith(unit + ".")}
            lines.append(f"  {unit:10} {sum(calls.values()):6.2f} us in its calls (" + ", ".join(
                f"{name} {us:.2f}" for name, us in sorted(calls.items())) + ")")
        lines.append(f"  FMI calls  {self.calls_us:6.2f} us ({self.calls_us / self.total_us:.0%})"
                     + ("" if self.host_us is None else
                        f", of which the FMUs' own work {self.host_us:.2f} us (the C host's time per step) "
                        f"and the ctypes crossing {self.calls_us - self.host_us:.2f} us"))
        lines.append(f"  master     {self.master_us:6.2f} us ({self.master_us / self.total_us:.0%}): its "
                     "Python exchange, recording, inputs and loop")
        if self.fastest_us is not None:
            rest = self.fastest_us - self.calls_us
            lines.append(f"  of the fastest run, {self.fastest_us:.2f} us: the master {rest:.2f} us "
                         f"({rest / self.fastest_us:.0%})")
        return lines


def _timer_cost_ns() -> float:
    """The median of t1 - t0 for two back-to-back perf_counter_ns calls: what a timed call's
    interval holds besides the call."""
    now = time.perf_counter_ns
    samples = []
    for _ in range(2000):
        t0 = now()
        t1 = now()
        samples.append(t1 - t0)
    return float(statistics.median(samples))


def _split_child(fmu_dir: str, repeat: int) -> None:
    """In this process: `repeat` pairs of runs of f, one uninstrumented, one with every per-step FMI call
    timed, taking turns (a slow spell falls on both); one JSON line of the medians."""
    import cosim.master.step_calls as step_calls

    from .scenarios import load_scenario

    try:
        now = time.perf_counter_ns
        inside: dict[str, int] = {}
        counts: dict[str, int] = {}
        instrument = [False]  # whether the StepCalls built next are timed
        original = step_calls.StepCalls.__init__

        def timed(key: str, call):
            def wrapper():
                t0 = now()
                status = call()
                inside[key] = inside.get(key, 0) + now() - t0
                counts[key] = counts.get(key, 0) + 1
                return status
            return wrapper

        def instrumented(self, slave, inputs, outputs):
            original(self, slave, inputs, outputs)
            if instrument[0]:
                unit = self.instance
                self.set_call = timed(f"{unit}.fmi2SetReal", self.set_call)
                self.get_call = timed(f"{unit}.fmi2GetReal", self.get_call)
                self.step_call = timed(f"{unit}.fmi2DoStep", self.step_call)

        step_calls.StepCalls.__init__ = instrumented
        cost = _timer_cost_ns()
        steps = round(load_scenario(SCENARIO).stop_time / 1e-3)
        totals: list[float] = []
        runs: list[dict[str, float]] = []  # us per step in each call of each instrumented run
        with load_c_loop(Path(fmu_dir)) as system:
            run_master(system, kernel="python")  # warm-up
            for _ in range(repeat):
                instrument[0] = False
                totals.append(run_master(system, record=[("Plant", "pos_mm")], kernel="python")[0])
                instrument[0] = True
                inside.clear()
                counts.clear()
                run_master(system, record=[("Plant", "pos_mm")], kernel="python")
                runs.append({k: (ns - cost * counts[k]) / 1e3 / steps for k, ns in inside.items()})
        per_step = {k: statistics.median(run[k] for run in runs) for k in runs[0]}
        record = {"steps": steps, "total_us": statistics.median(totals) / steps * 1e6, "inside_us": per_step,
                  "fastest_us": min(totals) / steps * 1e6, "timer_cost_ns": cost}
    except Exception as exc:  # noqa: BLE001 - reported by the parent
        record = {"error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
    sys.stdout.write(json.dumps(record) + "\n")
    sys.stdout.flush()
    os._exit(0)


def measure_split(fmu_dir: Path, repeat: int = 10, host_seconds_per_second: float | None = None,
                  timeout: float = 600.0) -> Split:
    """f's time per step split (module docstring), `repeat` pairs of runs in a child process;
    `host_seconds_per_second`: the C host's median (h), for the FMUs' own share."""
    cmd = [sys.executable, "-m", "clutch_fmu.studies.bench_c", "--split", str(fmu_dir), str(repeat)]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return Split(error=f"no end within {timeout:g} s")
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if not lines:
        tail = " | ".join(done.stderr.strip().splitlines()[-3:])
        return Split(error=f"the child process failed (exit {done.returncode}): {tail}")
    record = json.loads(lines[-1])
    if "error" in record:
        return Split(error=record["error"])
    host = None if host_seconds_per_second is None else host_seconds_per_second * 1e-3 * 1e6
    return Split(record["steps"], record["total_us"], record["inside_us"], record["fastest_us"], host)


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--split":
        _split_child(sys.argv[2], int(sys.argv[3]))
    sys.exit("usage: python -m clutch_fmu.studies.bench_c --split FMU_DIR REPEAT (run by clutch-fmu bench)")
