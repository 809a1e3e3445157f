"""`clutch-fmu bench`: wall seconds per simulated second of the step-0-10-11-0 clutch loop, ten ways,
in one run on one machine.

    a  master     our cosim master, the Python plant and triple-step controller FMUs (models/systems/
                  clutch_loop.ssd), Gauss-Seidel at 1 ms, its Python loop (`kernel="python"`): the
                  stepping, not the instantiation
    b  libcosim   the same FMUs and connections in libcosimpy (fixed-step, Jacobi): initialization
                  and stepping, not the loading
    c  fmpy       a hand-written loop of fmpy FMU2Slave getReal/setReal/doStep on the same FMUs
    d  plain      the monolithic plain-Python closed loop of the same model code, no FMI
    e  c-plant    the master with the C plant ClutchActuatorC swapped in (--replace/--map), its Python loop
    f  c-master   the all-C loop (models/systems/clutch_loop_c.ssd: TripleStepControllerC + ClutchActuatorC)
                  through our master, its Python loop
    g  c-libcosim the same two C FMUs in libcosimpy, the unit factors as libcosim linear transformations
    h  c-host     the same two C FMUs in the plain C host tests/chost/fmu_host.c (no Python), gcc-built
                  into a temporary folder, timing its own stepping (f, g, h: `clutch_fmu.studies.bench_c`)
    i  master-kc  a through the master's C stepping kernel (`kernel="c"`, cosim/master/kernel.c)
    j  c-master-kc  f through the C kernel (f and j: each repetition the median of 10 runs, h's of 50)

Each way runs in its own child process (a crash or a leak cannot touch the others, and its peak
resident memory is its own); the children set up first (and run one warm-up repetition), then take
their `repeat` repetitions in turn, a b c ... j a b c ..., so a slow spell of this shared machine falls
on every way alike instead of on one. The table shows the median, min and max, the ratios
a/b, a/c, a/d, a/e against the aims and a/f, the plant's solver work per simulated second and each
child's peak memory; then f/g and f/h, and where f's time per step goes (`bench_c.measure_split`: the
FMUs' calls and the master's own work, in us, in a child of its own after the ways); then the two
kernels side by side (a/i, f/j) and issue 20's aims: i at least 25x faster than real time with i/d at
most 1.3, j at least 300x with j/h at most 2, PASS or MISSED; and where i's and j's time goes (in the C
kernel, the FMUs' own share, Python between blocks: `bench_kernel.measure_kernel_split`, a child each).
`--scaling` adds the sweep's runs per second on 1 and 2 Dask workers, with each run in the worker's
supervised child (as `clutch-fmu sweep` runs them) and in-process (`--in-process`), the share of the
in-process rate supervision keeps (aim: at least 80 %), and the runs/s of models/sweeps/robustness.toml's 27
runs of the default controller, supervised, with the Python FMUs and with the C units swapped in (as
`clutch-fmu sweep --replace`; its pid half would need PIDControllerC), the C units with each kernel (aim:
at least 200 runs/s on 2 workers with the C kernel). `--recording [S]` adds the peak memory of one long
recorded run (S simulated seconds, default 500, of the clutch loop with the C plant and the C PID at 1
ms, six values a row streamed to CSV), each in its own child: with `keep_data=False`, kept in memory (8
bytes a value), and with every row a tuple as the recorder held them before issue 17. Nothing is
asserted: the numbers are printed, and returned by `run_bench`.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from . import bench_c
from .bench_c import C_PLANT_MAP
from .bench_kernel import measure_kernel_split

SCENARIO = "step-0-10-11-0"
PYTHON_WAYS = ("master", "libcosim", "fmpy", "plain", "c-plant")  # a..e: a/x against the aims
C_WAYS = ("c-master", "c-libcosim", "c-host")  # f..h: the all-C loop, f/x
KERNEL_WAYS = ("master-kc", "c-master-kc")  # i, j: a and f through the C kernel
WAYS = PYTHON_WAYS + C_WAYS + KERNEL_WAYS
BENCH_FMUS = ("ClutchActuator", "TripleStepController", "ClutchActuatorC", "TripleStepControllerC")
LETTER = dict(zip(WAYS, "abcdefghij", strict=True))
AIMS = {"libcosim": 1.0, "fmpy": 1.1, "plain": 1.5}  # a/x at most
SUPERVISED_SWEEP_AIM = 0.8  # a sweep's runs/s with each run supervised, over in-process: at least
REAL_TIME_FACTOR_AIM = 20.0  # the closed loop through the master at least this much faster than real time
# issue 20's aims for the C kernel: (way, over, at most) ratios, (way, at least) times faster than real time
KERNEL_RATIO_AIMS = (("master-kc", "plain", 1.3), ("c-master-kc", "c-host", 2.0))
KERNEL_REAL_TIME_AIMS = (("master-kc", 25.0), ("c-master-kc", 300.0))
KERNEL_SPLITS = (("c", "c-master-kc"), ("python", "master-kc"))  # bench_kernel's loop, its way
ROBUSTNESS_C_AIM = 200.0  # the robustness sweep's runs/s on 2 workers, C units, C kernel: at least


def verdict(met: bool) -> str:
    """An aim's word in the table."""
    return "PASS" if met else "MISSED"


@dataclass
class Way:
    """One way's measurement: wall seconds per simulated second of each repetition, or why not."""

    name: str
    walls: list[float] = field(default_factory=list)
    peak_mib: float | None = None
    error: str | None = None
    extra: dict = field(default_factory=dict)

    @property
    def median(self) -> float | None:
        return statistics.median(self.walls) if self.walls else None


@dataclass
class BenchResult:
    scenario: str
    stop_time: float
    repeat: int
    ways: dict[str, Way]
    split: object = None  # bench_c.Split: where f's time goes (None: f not asked for)
    kernel_splits: dict = field(default_factory=dict)  # "c"/"python": bench_kernel.KernelSplit of j / i

    def ratio(self, way: str, over: str = "master") -> float | None:
        """a/x (or `over`/x): the master's median over way x's median."""
        a, x = self.ways[over].median, self.ways[way].median
        return a / x if a is not None and x else None

    def real_time(self, way: str = "master") -> float | None:
        """How many times faster than real time way `way` runs (median)."""
        a = self.ways[way].median
        return 1.0 / a if a else None

    @property
    def real_time_factor(self) -> float | None:
        return self.real_time("master")

    def fastest_ratio(self, way: str, over: str = "master") -> float | None:
        """a/x (or `over`/x) of the fastest repetitions (timeit's estimate: noise only ever adds time)."""
        a, x = self.ways[over].walls, self.ways[way].walls
        return min(a) / min(x) if a and x else None


# -- the five ways (each runs in a child: `python -m clutch_fmu.studies.bench --child WAY ...`) -------
def _loop(fmu_dir: Path, plant: str):
    from .experiment import load_loop

    replace = {"Plant": (fmu_dir / "ClutchActuatorC.fmu", C_PLANT_MAP)} if plant == "c" else None
    return load_loop("default", fmu_dir, replace=replace)


def _reference_points(scenario) -> list[tuple[float, float]]:
    return list(zip(scenario.times, scenario.values, strict=True))


# Each way is a generator: it sets up (loads, instantiates), then yields (wall seconds per simulated
# second, extra) once per repetition, as long as it is asked.
Repetitions = Iterator[tuple[float, dict]]


def way_master(fmu_dir: Path, plant: str = "python", kernel: str = "python") -> Repetitions:
    from .scenarios import load_scenario

    scenario = load_scenario(SCENARIO)
    with _loop(fmu_dir, plant) as system:
        while True:
            result = system.run(scenario.stop_time, inputs={"position_ref": scenario.input_signal},
                                record=["position"], kernel=kernel)
            final = float(result.data["position"][-1])
            yield result.wall_time / scenario.stop_time, {"final_position": final}


def way_libcosim(fmu_dir: Path) -> Repetitions:
    from cosim.libcosim_timing import available, time_plan

    from .scenarios import load_scenario

    reason = available()
    if reason:
        raise RuntimeError(reason)
    scenario = load_scenario(SCENARIO)
    with _loop(fmu_dir, "python") as system:
        while True:
            wall = time_plan(system.plan, {"position_ref": _reference_points(scenario)}, scenario.stop_time)
            yield wall / scenario.stop_time, {}


def way_fmpy(fmu_dir: Path) -> Repetitions:
    """Gauss-Seidel by hand with fmpy's FMU2Slave convenience calls (what a user would write); the
    instances are made once and fmi2Reset between repetitions (pythonfmu finalizes its interpreter
    when the last instance of a process is freed)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from .experiment import loop_replacements
    from .scenarios import load_scenario

    scenario = load_scenario(SCENARIO)
    step = 1e-3
    n = round(scenario.stop_time / step)
    slaves, vr = {}, {}
    for unit, fmu in loop_replacements("default", fmu_dir).items():  # Plant, Controller
        path = str(fmu)
        md = read_model_description(path)
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=fmu.stem)
        slave.instantiate()
        slaves[unit], vr[unit] = slave, {v.name: v.valueReference for v in md.modelVariables}
    plant, ctrl = slaves["Plant"], slaves["Controller"]
    pv, cv = vr["Plant"], vr["Controller"]
    p_out, c_in = [pv["position"], pv["current"]], [cv["position_ref"], cv["position"], cv["current"]]
    u_ref, p_u = [cv["u"]], [pv["u"]]
    for k in itertools.count():
        for slave in slaves.values():
            if k:
                slave.reset()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
        ctrl.setReal([cv["position_ref"]], [scenario.reference(0.0)])
        plant.exitInitializationMode()
        ctrl.exitInitializationMode()
        begin = time.perf_counter()
        for i in range(n):
            t = i * step
            position, current = plant.getReal(p_out)
            ctrl.setReal(c_in, [scenario.reference(t), position, current])
            plant.setReal(p_u, ctrl.getReal(u_ref))
            plant.doStep(t, step)
            ctrl.doStep(t, step)
        wall = (time.perf_counter() - begin) / scenario.stop_time
        yield wall, {"final_position": float(plant.getReal([pv["position"]])[0])}


def way_plain(_fmu_dir: Path) -> Repetitions:
    from .closed_loop import timed_repetitions

    return timed_repetitions(SCENARIO)


# -- the memory of a long recorded run (`--recording`: python -m clutch_fmu.studies.bench --record ...) -----
RECORDING_MODES = ("streamed", "kept", "tuples")
RECORDED = ["position", "u", "Plant.current", "Plant.speed_mm_s", "Plant.load_force_N"]
C_PID_MAP = {"ref_mm": "position_ref", "pos_mm": "position", "duty_percent": "u"}


@dataclass
class Recording:
    """One recorded run's memory: its child's peak resident memory after the set-up and at the end."""

    mode: str
    rows: int = 0
    values: int = 0  # per row, time included
    wall: float = 0.0
    setup_kib: float = 0.0
    peak_kib: float = 0.0
    error: str | None = None

    @property
    def growth_mib(self) -> float:
        return (self.peak_kib - self.setup_kib) / 1024.0

    @property
    def bytes_per_row(self) -> float:
        return (self.peak_kib - self.setup_kib) * 1024.0 / self.rows if self.rows else 0.0


def _record_child(mode: str, fmu_dir: str, stop_time: float) -> None:
    """One recorded run in this process (the C clutch loop, a square-wave reference between 1 and 6 mm),
    after a 1 s warm-up run that sets the baseline; prints one JSON line."""
    import numpy as np

    import cosim.master.system as system_module
    from cosim.master.recorder import Recorder

    from .experiment import loop_system_path

    class TupleRecorder(Recorder):
        """The recorder before issue 17: every row kept as a tuple, one array built at the end."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **{**kwargs, "keep": False})
            self.tuples: list[tuple] = []

        def write(self, time: float, values: list[float]) -> None:
            self.tuples.append((time, *values))
            super().write(time, values)

        def write_rows(self, rows: np.ndarray) -> None:  # the C kernel's blocks
            self.tuples.extend(map(tuple, rows.tolist()))
            super().write_rows(rows)

        def close(self, error: str | None = None) -> np.ndarray:
            super().close(error)
            return np.array(self.tuples, dtype=self.dtype)

    try:
        folder = Path(fmu_dir)
        replace = {"Plant": (folder / "ClutchActuatorC.fmu", C_PLANT_MAP),
                   "Controller": (folder / "PIDControllerC.fmu", C_PID_MAP, ["current"])}
        if mode == "tuples":
            system_module.Recorder = TupleRecorder
        with tempfile.TemporaryDirectory(prefix="bench_recording_") as tmp, \
                system_module.System.load(loop_system_path(), replace=replace) as system:
            def run(stop: float):
                square = {"position_ref": lambda t: 0.006 if t % 2.0 >= 1.0 else 0.001}
                return system.run(stop, inputs=square, record=RECORDED, out=Path(tmp) / "recorded.csv",
                                  keep_data=mode != "streamed")
            run(1.0)
            setup = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            start = time.perf_counter()
            result = run(stop_time)
            wall = time.perf_counter() - start
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        record = {"rows": result.rows, "values": 1 + len(RECORDED), "wall": wall, "setup_kib": setup,
                  "peak_kib": peak}
    except Exception as exc:  # noqa: BLE001 - reported by the parent
        record = {"error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
    sys.stdout.write(json.dumps(record) + "\n")
    sys.stdout.flush()
    os._exit(0)  # no interpreter teardown with FMUs loaded


def measure_recording(fmu_dir: Path | None = None, stop_time: float = 500.0,
                      timeout: float = 1200.0) -> dict[str, Recording]:
    """The peak memory of a `stop_time` s recorded run, each mode in its own child process."""
    from ..build import ensure_built

    fmu_dir = ensure_built(fmu_dir, ["ClutchActuatorC", "PIDControllerC"]).resolve()
    out = {}
    for mode in RECORDING_MODES:
        cmd = [sys.executable, "-m", "clutch_fmu.studies.bench", "--record", mode, str(fmu_dir),
               repr(float(stop_time))]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            out[mode] = Recording(mode, error=f"no end within {timeout:g} s")
            continue
        lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
        if not lines:
            tail = " | ".join(done.stderr.strip().splitlines()[-3:])
            out[mode] = Recording(mode, error=f"the child process failed (exit {done.returncode}): {tail}")
            continue
        out[mode] = Recording(mode, **json.loads(lines[-1]))
    return out


def recording_lines(recordings: dict[str, Recording], stop_time: float) -> list[str]:
    """The printed lines: one per mode, its peak and its growth over the set-up."""
    first = next((r for r in recordings.values() if r.error is None), None)
    shape = f"{first.rows} rows x {first.values} values" if first else "not measured"
    lines = [f"recording {stop_time:g} s of the C clutch loop at 1 ms ({shape}) streamed to CSV, peak memory"]
    what = {"streamed": "keep_data=False", "kept": "kept, float64", "tuples": "row tuples (before)"}
    for mode in RECORDING_MODES:
        r = recordings[mode]
        if r.error:
            lines.append(f"  {what[mode]:20} not measured: {r.error}")
            continue
        lines.append(f"  {what[mode]:20} {r.peak_kib / 1024:7.1f} MiB, {r.growth_mib:+7.1f} MiB over the "
                     f"set-up, {r.bytes_per_row:5.0f} B/row ({r.wall:.1f} s)")
    return lines


RUNNERS = {"master": way_master, "libcosim": way_libcosim, "fmpy": way_fmpy, "plain": way_plain,
           "c-plant": lambda d: way_master(d, plant="c"), "c-master": bench_c.way_c_master,
           "c-libcosim": bench_c.way_c_libcosim, "c-host": bench_c.way_c_host,
           "master-kc": lambda d: way_master(d, kernel="c"),
           "c-master-kc": lambda d: bench_c.way_c_master(d, kernel="c")}


def _child(way: str, fmu_dir: str) -> None:
    """One way in this process: set up, say `ready`, then one repetition per `go` line on stdin, each
    answered by one JSON line; at end of input the peak memory. Every failure is one JSON line."""
    def say(record: dict) -> None:
        sys.stdout.write(json.dumps(record) + "\n")
        sys.stdout.flush()

    try:
        repetitions = RUNNERS[way](Path(fmu_dir))
        first = next(repetitions)  # the setup and a warm-up repetition, not counted
        say({"ready": True, "extra": first[1]})
        for _ in sys.stdin:
            wall, extra = next(repetitions)
            say({"wall": wall, "extra": extra})
    except Exception as exc:  # noqa: BLE001 - reported by the parent, the other ways still run
        say({"error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"})
    say({"peak_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss})
    os._exit(0)  # no interpreter teardown with FMUs and libcosim loaded: its crash is not a result


class _Child:
    """A way's child process, driven one repetition at a time."""

    def __init__(self, way: str, fmu_dir: Path):
        self.way = Way(way)
        cmd = [sys.executable, "-m", "clutch_fmu.studies.bench", "--child", way, str(fmu_dir)]
        self.stderr = tempfile.TemporaryFile(mode="w+")  # a file, not a pipe: it cannot fill up and block
        self.process = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        stderr=self.stderr, text=True)

    def _answer(self) -> dict | None:
        line = self.process.stdout.readline()
        while line and not line.startswith("{"):  # something the way itself printed
            line = self.process.stdout.readline()
        if not line:
            self.process.wait()
            self.stderr.seek(0)
            tail = " | ".join(self.stderr.read().strip().splitlines()[-3:])
            self.way.error = f"the child process failed (exit {self.process.returncode}): {tail}"
            return None
        record = json.loads(line)
        if "error" in record:
            self.way.error = record["error"]
            return None
        return record

    def ready(self) -> None:
        record = self._answer()
        if record is not None:
            self.way.extra = record["extra"]

    def repetition(self) -> None:
        if self.way.error is not None:
            return
        self.process.stdin.write("go\n")
        self.process.stdin.flush()
        record = self._answer()
        if record is not None:
            self.way.walls.append(record["wall"])
            self.way.extra = record["extra"]

    def finish(self, timeout: float) -> Way:
        """End of input: the child reports its peak memory and exits."""
        self.process.stdin.close()
        out = self.process.stdout.read()  # through the reader's buffer, which may hold the last line
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            self.way.error = self.way.error or f"no end within {timeout:g} s"
        self.stderr.close()
        for line in out.splitlines():
            if line.startswith('{"peak_kib"'):
                self.way.peak_mib = json.loads(line)["peak_kib"] / 1024.0
        return self.way


def measure_ways(ways: tuple[str, ...], fmu_dir: Path, repeat: int, timeout: float = 600.0) -> dict[str, Way]:
    """The ways in their own child processes, all set up first, then their repetitions interleaved
    (a, b, c, d, e, a, b, c, ... in the order of WAYS; `--ways` leaves some out) so that a slow spell of
    the machine falls on every way alike."""
    children = [_Child(way, fmu_dir) for way in ways]
    for child in children:
        child.ready()
    for _ in range(repeat):
        for child in children:
            child.repetition()
    return {child.way.name: child.finish(timeout) for child in children}


def run_bench(fmu_dir: Path | None = None, repeat: int = 5, ways: tuple[str, ...] = WAYS) -> BenchResult:
    """Every way, measured in its own child process (the FMUs built first if stale)."""
    from ..build import ensure_built
    from .scenarios import load_scenario

    fmu_dir = ensure_built(fmu_dir, BENCH_FMUS).resolve()
    results = measure_ways(tuple(w for w in WAYS if w in ways), fmu_dir, repeat)
    for way in WAYS:
        results.setdefault(way, Way(way, error="not asked for (--ways)"))
    split = None
    if "c-master" in ways:
        split = bench_c.measure_split(fmu_dir, max(repeat, 10), results["c-host"].median)
    kernel_splits = {loop: measure_kernel_split(loop, fmu_dir, max(repeat, 10))
                     for loop, way in KERNEL_SPLITS if way in ways}
    return BenchResult(SCENARIO, load_scenario(SCENARIO).stop_time, repeat, results, split, kernel_splits)


def bench_table(result: BenchResult) -> str:
    lines = [f"clutch loop {result.scenario} ({result.stop_time:g} s simulated, 1 ms), {result.repeat} "
             f"repetitions per way; wall seconds per simulated second",
             f"  {'way':14} {'median':>8} {'min':>8} {'max':>8} {'peak MiB':>9}"]
    for way in WAYS:
        w = result.ways[way]
        label = f"{LETTER[way]} {way}"
        if w.error:
            lines.append(f"  {label:14} not measured: {w.error}")
            continue
        peak = f"{w.peak_mib:9.0f}" if w.peak_mib is not None else " " * 9
        lines.append(f"  {label:14} {w.median:8.4f} {min(w.walls):8.4f} {max(w.walls):8.4f} {peak}")
    lines.append("  ratios (a/x: below 1 the master is faster)")
    for way in PYTHON_WAYS[1:] + ("c-master",):
        r = result.ratio(way)
        aim = AIMS.get(way)
        shown = "" if r is None or aim is None else f"  aim <= {aim:g}: {verdict(r <= aim)}"
        lines.append(f"    a/{LETTER[way]} {way:9} " + ("-" if r is None else f"{r:.3f}") + shown)
    fastest = [(way, result.fastest_ratio(way)) for way in PYTHON_WAYS[1:]]
    if any(r is not None for _, r in fastest):
        walls = result.ways["master"].walls
        lines.append("  of the fastest repetitions: " + ", ".join(
            f"a/{LETTER[way]} {r:.3f}" for way, r in fastest if r is not None)
            + (f"; {1.0 / min(walls):.1f}x real time" if walls else ""))
    rtf = result.real_time_factor
    if rtf is not None:
        lines.append(f"  the master's closed loop runs {rtf:.1f}x faster than real time (aim >= "
                     f"{REAL_TIME_FACTOR_AIM:g}: {verdict(rtf >= REAL_TIME_FACTOR_AIM)})")
    lines += c_lines(result)
    lines += kernel_lines(result)
    work = result.ways["plain"].extra
    if "solver_steps_per_s" in work:
        lines.append(f"  plant solver per simulated second: {work['solver_steps_per_s']:.0f} accepted and "
                     f"{work['rejected_steps_per_s']:.0f} rejected Rodas3 steps, "
                     f"{work['rhs_evaluations_per_s']:.0f} RHS and "
                     f"{work['jacobian_evaluations_per_s']:.0f} Jacobian evaluations")
    return "\n".join(lines)


def c_lines(result: BenchResult) -> list[str]:
    """The all-C loop's lines: f/g and f/h, how much faster than real time f, g and h run, and where f's
    time goes."""
    lines = ["  the all-C loop (f/x: above 1 way x is faster than our master)"]
    for way in C_WAYS[1:]:
        r = result.ratio(way, over="c-master")
        lines.append(f"    f/{LETTER[way]} {way:10} " + ("-" if r is None else f"{r:.3f}"))
    fastest = [(way, result.fastest_ratio(way, over="c-master")) for way in C_WAYS[1:]]
    if any(r is not None for _, r in fastest):
        lines.append("  of the fastest repetitions: " + ", ".join(
            f"f/{LETTER[way]} {r:.3f}" for way, r in fastest if r is not None)
            + f"; f {1.0 / min(result.ways['c-master'].walls):.0f}x real time")
    for way in C_WAYS:
        w, rtf = result.ways[way], result.real_time(way)
        if rtf is not None:
            lines.append(f"  {LETTER[way]}: {rtf:.0f}x faster than real time, {w.median * 1e3:.2f} us per "
                         f"1 ms step ({way})")
    if result.split is not None:
        lines += ["  " + line for line in result.split.lines()]
    return lines


def _per_step(result: BenchResult, way: str) -> str:
    """`i 38.10 / 37.20 us 26x`: us per 1 ms step (median / fastest), times faster than real time."""
    w = result.ways[way]
    if w.error:
        return f"{LETTER[way]} -"
    return f"{LETTER[way]} {w.median * 1e3:.2f} / {min(w.walls) * 1e3:.2f} us {result.real_time(way):.0f}x"


def kernel_lines(result: BenchResult) -> list[str]:
    """The two kernels side by side (a and i, f and j: us per 1 ms step, median / fastest, and times faster
    than real time), a/i and f/j, and issue 20's aims on the medians (of the fastest repetitions in
    brackets)."""
    lines = ["  the master's two stepping loops, us per 1 ms step (median / fastest), times faster than real "
             "time (median)"]
    pairs = (("Python FMUs", "master", "master-kc"), ("all-C loop", "c-master", "c-master-kc"))
    for loop, python, c in pairs:
        cells = [_per_step(result, way) for way in (python, c)]
        r = result.ratio(c, over=python)
        lines.append(f"    {loop:11}  kernel python {cells[0]:30} kernel c {cells[1]:30} "
                     f"{LETTER[python]}/{LETTER[c]} " + ("-" if r is None else f"{r:.2f}"))
    lines.append("  issue 20's aims for the C kernel (medians; the fastest repetitions in brackets)")
    for way, aim in KERNEL_REAL_TIME_AIMS:
        rtf, walls = result.real_time(way), result.ways[way].walls
        lines.append(f"    {LETTER[way]} {way:12} >= {aim:g}x real time: " + (
            "not measured" if rtf is None else f"{rtf:.1f}x ({1.0 / min(walls):.1f}x) {verdict(rtf >= aim)}"))
    for way, over, aim in KERNEL_RATIO_AIMS:  # way / over
        r, fastest = result.ratio(over, over=way), result.fastest_ratio(over, over=way)
        lines.append(f"    {LETTER[way]}/{LETTER[over]} {way + '/' + over:19} <= {aim:g}: " + (
            "not measured" if r is None else f"{r:.3f} ({fastest:.3f}) {verdict(r <= aim)}"))
    for split in result.kernel_splits.values():
        lines += ["  " + line for line in split.lines()]
    return lines


ROBUSTNESS_SPEC = "models/sweeps/robustness.toml"


def measure_robustness(fmu_dir: Path | None = None, repeats: int = 3):
    """The robustness sweep's runs of the default controller (27: mass x friction x battery) on 1 and 2
    workers, supervised, the best of `repeats` batches: (with the Python FMUs and the master's default
    loop, with the C units swapped in as `sweep --replace` does and the C kernel, the C units with the
    Python loop)."""
    from ..build import ensure_built
    from ..datafile import models_dir
    from .sweep import measure_spec_scaling

    spec = models_dir() / "sweeps" / "robustness.toml"
    folder = ensure_built(fmu_dir, BENCH_FMUS).resolve()
    python = measure_spec_scaling(spec, folder, ["default"], repeats=repeats)
    replace = bench_c.c_loop_replace(folder)
    c_units = measure_spec_scaling(spec, folder, ["default"], replace, "C units, C kernel", repeats, "c")
    c_python = measure_spec_scaling(spec, folder, ["default"], replace, "C units, Python loop", repeats,
                                    "python")
    return python, c_units, c_python


def scaling_json(scaling) -> dict | None:
    """A `sweep.Scaling` for the JSON file."""
    return None if scaling is None else {
        "runs": scaling.runs, "runs_per_second_1": scaling.runs_per_second_1,
        "runs_per_second_2": scaling.runs_per_second_2, "efficiency": scaling.efficiency}


def scaling_share(supervised, in_process) -> str:
    """`93 % on 1 worker, 95 % on 2`: supervised runs/s over in-process runs/s."""
    one = supervised.runs_per_second_1 / in_process.runs_per_second_1
    two = supervised.runs_per_second_2 / in_process.runs_per_second_2
    return f"{one:.0%} on 1 worker, {two:.0%} on 2"


def add_bench_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeat", type=int, default=5, help="repetitions per way (default 5)")
    from ..build import FMUS_HELP

    parser.add_argument("--fmus", default=None, metavar="DIR", help=FMUS_HELP)
    parser.add_argument("--ways", nargs="+", choices=WAYS, default=list(WAYS), help="the ways to measure")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the measurements as JSON")
    parser.add_argument("--scaling", action="store_true",
                        help="also the sweep's runs per second on a Dask LocalCluster of 1 and 2 workers, "
                             "and the parallel efficiency, with each run supervised and in-process "
                             "(about 30 s)")
    parser.add_argument("--scaling-repeats", type=int, default=3, metavar="N",
                        help="batches per scaling measurement, the best counts (default 3)")
    parser.add_argument("--supervision", action="store_true",
                        help="also `clutch-fmu run` end to end supervised and --in-process, the overhead of "
                             "the supervising child (about 2 x (repeat + 1) runs of 2 s)")
    parser.add_argument("--recording", type=float, nargs="?", const=500.0, default=None, metavar="SECONDS",
                        help="also the peak memory of a long recorded run (default 500 simulated s) streamed "
                             "to CSV: rows not kept, kept, and as the old row tuples (about a minute)")


def run_bench_command(args: argparse.Namespace) -> int:
    """`clutch-fmu bench`: the table on stdout; 0 when measured (ways that could not be measured are
    rows saying why), 2 for a bad option or FMU folder (the statuses of `cosim.exits`)."""
    from cosim import exits

    from ..errors import ClutchFmuError

    if args.repeat < 1:
        return exits.error("clutch-fmu", f"--repeat must be >= 1, got {args.repeat}")
    if args.scaling_repeats < 1:
        return exits.error("clutch-fmu", f"--scaling-repeats must be >= 1, got {args.scaling_repeats}")
    if args.recording is not None and not 1.0 < args.recording < 1e6:
        return exits.error("clutch-fmu", f"--recording must be > 1 and < 1e6 s, got {args.recording:g}")
    fmu_dir = Path(args.fmus) if args.fmus else None
    try:
        result = run_bench(fmu_dir, args.repeat, tuple(args.ways))
    except (ClutchFmuError, RuntimeError, OSError) as exc:
        return exits.fail("clutch-fmu", exc)
    print(bench_table(result))
    scaling = in_process = robustness = robustness_c = robustness_c_python = None
    if args.scaling:
        from .sweep import measure_supervised_scaling

        scaling, in_process = measure_supervised_scaling(fmu_dir, repeats=args.scaling_repeats)
        print(f"  {scaling.line()}")
        print(f"  {in_process.line()}")
        print(f"  supervision keeps {scaling_share(scaling, in_process)} of the in-process runs/s "
              f"(aim: at least {SUPERVISED_SWEEP_AIM:.0%})")
        robustness, robustness_c, robustness_c_python = measure_robustness(fmu_dir, args.scaling_repeats)
        print(f"  {ROBUSTNESS_SPEC}, the default controller's runs, with the Python FMUs and with the C "
              "units (as `sweep --replace Controller=TripleStepControllerC.fmu --replace "
              "Plant=ClutchActuatorC.fmu --map ...`):")
        print(f"  {robustness.line()}")
        print(f"  {robustness_c.line()}")
        print(f"  {robustness_c_python.line()}")
        print(f"  the C units run it {robustness_c.runs_per_second_1 / robustness.runs_per_second_1:.2f}x as "
              f"fast on 1 worker, {robustness_c.runs_per_second_2 / robustness.runs_per_second_2:.2f}x on 2; "
              f"the C kernel {robustness_c.runs_per_second_1 / robustness_c_python.runs_per_second_1:.2f}x "
              f"as fast as the Python loop on 1, "
              f"{robustness_c.runs_per_second_2 / robustness_c_python.runs_per_second_2:.2f}x on 2")
        rate = robustness_c.runs_per_second_2
        print(f"  issue 20's aim: the C units with the C kernel >= {ROBUSTNESS_C_AIM:g} runs/s on 2 workers: "
              f"{rate:.1f} {verdict(rate >= ROBUSTNESS_C_AIM)}")
    supervision = None
    if args.supervision:
        from ..build import ensure_built
        from .bench_supervision import measure_supervision

        supervision = measure_supervision(ensure_built(fmu_dir, BENCH_FMUS[:2]), args.repeat)
        print(f"  {supervision.line()}")
    recordings = None
    if args.recording is not None:
        recordings = measure_recording(fmu_dir, args.recording)
        print("\n".join("  " + line for line in recording_lines(recordings, args.recording)))
    if args.json:
        args.json.write_text(json.dumps({
            "scenario": result.scenario, "stop_time": result.stop_time, "repeat": result.repeat,
            "ways": {w.name: {"walls": w.walls, "median": w.median, "peak_mib": w.peak_mib, "error": w.error,
                              **w.extra} for w in result.ways.values()},
            "ratios": {**{f"a/{LETTER[w]}": result.ratio(w) for w in WAYS[1:]},
                       **{f"f/{LETTER[w]}": result.ratio(w, over="c-master")
                          for w in (*C_WAYS[1:], "c-master-kc")},
                       **{f"{LETTER[w]}/{LETTER[o]}": result.ratio(o, over=w)
                          for w, o, _ in KERNEL_RATIO_AIMS}},
            "ratios_fastest": {**{f"a/{LETTER[w]}": result.fastest_ratio(w) for w in PYTHON_WAYS[1:]},
                               **{f"f/{LETTER[w]}": result.fastest_ratio(w, over="c-master")
                                  for w in C_WAYS[1:]},
                               **{f"{LETTER[w]}/{LETTER[o]}": result.fastest_ratio(o, over=w)
                                  for w, o, _ in KERNEL_RATIO_AIMS}},
            "real_time_factor": result.real_time_factor,
            "real_time": {w: result.real_time(w) for w in WAYS},
            "split": None if result.split is None else dataclasses.asdict(result.split),
            "kernel_splits": {loop: dataclasses.asdict(s) for loop, s in result.kernel_splits.items()},
            "scaling": scaling_json(scaling), "scaling_in_process": scaling_json(in_process),
            "robustness": scaling_json(robustness), "robustness_c": scaling_json(robustness_c),
            "robustness_c_python": scaling_json(robustness_c_python),
            "supervision": None if supervision is None else {
                "supervised": supervision.supervised, "in_process": supervision.in_process,
                "overhead": supervision.overhead},
            "recording": None if recordings is None else {
                "stop_time": args.recording,
                **{r.mode: {"rows": r.rows, "values": r.values, "wall": r.wall, "setup_kib": r.setup_kib,
                            "peak_kib": r.peak_kib, "bytes_per_row": r.bytes_per_row, "error": r.error}
                   for r in recordings.values()}}},
            indent=2) + "\n")
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--child":
        _child(sys.argv[2], sys.argv[3])
    if len(sys.argv) == 5 and sys.argv[1] == "--record":
        _record_child(sys.argv[2], sys.argv[3], float(sys.argv[4]))
    sys.exit("usage: python -m clutch_fmu.studies.bench --child WAY FMU_DIR (run by clutch-fmu bench)")
