"""`clutch-fmu sweep SPEC.toml [--scheduler ADDRESS] [--workers N] [--out DIR] [--serial] [--max-runs N]
[--timeout SECONDS] [--in-process]`.

A grid or a Monte Carlo over plant parameters, controllers and scenarios (`sweep_spec.py`), each run
through the FMUs and the cosim master (`experiment.run_scenario`), on Dask: a `LocalCluster` of N
worker processes (one thread each), an existing scheduler (`--scheduler tcp://host:8786`, workers
that see the FMU folder and the package at the same paths and run one task at a time), or, with
`--serial`, from this process without Dask. Each process that runs jobs (a worker, or this one with
`--serial`) keeps one supervised child (`cosim.supervisor`) that runs its jobs one after the other;
the child loads the clutch loop once per controller FMU (`System.load(..., reuse_instances=True)`,
cached by system file and FMUs) and resets the instances between runs (fmi2Reset), which gives the
results of fresh instances bit for bit. `--in-process` runs the jobs in the process itself (for a
debugger; a crashing FMU then takes that process with it).

What survives what:
- a run that fails (the plant refuses its parameters, an FMU call returns fmi2Error): a row with
  status "error" and its message; the same child goes on with the next run;
- a run whose FMU crashes its process (any signal), exits, or hangs past `--timeout` (wall seconds
  per run, default 300): a row with status "error" and the supervisor's one line ("ChildFailed: unit
  'Plant': fmi2DoStep at t = 0.512 s: the process crashed (SIGSEGV)"); the next run gets a fresh
  child; every other row is what the sweep gives without that variant;
- a Dask worker lost at any moment: during the cluster's start-up the LocalCluster is started again
  (`START_ATTEMPTS`), later its nanny restarts it and its task runs again on a worker; only a task
  that took its worker down on every try (`--in-process`: Dask's allowed failures, 3) is an error
  row ("KilledWorker: ... died 4 times ..."). No worker up within `WORKER_WAIT` s: one line, exit 1.

Written to DIR (default out/sweep-<name>/, by `sweep_output.py`): `results.csv` (one row per run,
sorted by run index, SI; `results.parquet` with `--format parquet`, which needs pyarrow),
`results.json` (the columns with units and meaning, the spec, counts) and `summary.png` (worst
settling time and steady error against each swept parameter per controller, with the spec bounds; mm
on the axes). Same spec, same table, byte for byte: with any number of workers, or serially,
supervised or in-process. A sweep of more than `sweep_spec.MAX_RUNS` runs (100 000) is refused
before anything is planned, built or allocated; `--max-runs N` raises the limit.
"""

from __future__ import annotations

import argparse
import logging
import math
import multiprocessing
import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..build import FMUS_HELP
from ..errors import ClutchFmuError
from ..plant.parameters import load_actuator
from .experiment import (
    Mismatch,
    Replacement,
    Run,
    loop_fmus,
    loop_replacements,
    loop_system_path,
    run_scenario,
)
from .metrics import SineMetrics
from .requirements import paper_spec
from .sweep_output import (
    METRIC_COLUMNS,
    summary_figure,
    write_csv,
    write_parquet,
)
from .sweep_spec import MAX_RUNS, PARAMETERS, SweepSpec, check_size, load_spec, mismatch_of, nominal_point

if TYPE_CHECKING:
    from distributed import Client

    from cosim.master.system import System
    from cosim.supervisor import Supervisor

# ------------------------------------------------------------------------------------------------------
# runs
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepJob:
    """One run of a sweep (pickled to the workers): parameter values in SI."""

    index: int
    scenario: str
    controller: str
    mismatch: Mismatch
    values: dict[str, float] = field(hash=False)  # every PARAMETERS entry, nominal where not swept
    fmu_dir: str
    sensor_noise: bool = False
    noise_seed: int | None = None
    # units swapped for other FMUs, as `run_scenario(replace=...)` takes them: ((unit, Replacement), ...)
    replace: tuple[tuple[str, Replacement], ...] = field(default=(), hash=False)
    all_c: bool = False  # through the all-C loop, clutch_loop_c.ssd (`run_scenario(all_c=...)`)
    kernel: str | None = None  # the master's stepping loop, c or python (None: `System.run`'s default)


def noise_seed(seed: int, index: int) -> int:
    """The sensor-noise seed of run `index` of a sweep with `seed`: 31 bits of SeedSequence((seed, index))."""
    return int(np.random.SeedSequence((seed, index)).generate_state(1)[0] & 0x7FFFFFFF)


def plan_jobs(spec: SweepSpec, fmu_dir: Path, replace: Mapping[str, Replacement] | None = None,
              all_c: bool = False, kernel: str | None = None) -> list[SweepJob]:
    """The sweep's runs in run-index order: plant point, then scenario, then controller; `replace`:
    units of the loop swapped for other FMUs in every run (as `run_scenario`); `all_c`: the all-C loop;
    `kernel`: the master's stepping loop of every run."""
    nominal = nominal_point(load_actuator().battery_voltage)
    jobs: list[SweepJob] = []
    for point in spec.points():
        mismatch = mismatch_of(point, spec.battery_measured)
        values = {**nominal, **point}
        for scenario in spec.scenarios:
            for controller in spec.controllers:
                index = len(jobs)
                seed = noise_seed(spec.seed, index) if spec.sensor_noise and spec.seed is not None else None
                jobs.append(SweepJob(index, scenario, controller, mismatch, values,
                                     str(Path(fmu_dir).resolve()), spec.sensor_noise, seed,
                                     tuple(sorted((replace or {}).items(), key=lambda item: item[0])),
                                     all_c, kernel))
    return jobs


# -- in each process (worker or --serial): the loaded systems, reused ------------------------------------
_SYSTEMS: dict[tuple, System] = {}
_LOCK = threading.Lock()  # one run at a time per process: a System's instances are not thread-safe


def cached_loop(controller: str, fmu_dir: Path, replace: Mapping[str, Replacement] | None = None,
                all_c: bool = False) -> System:
    """This process's clutch loop for `controller` (`all_c`: the all-C one) with the FMUs of `fmu_dir`
    (units in `replace` swapped for other FMUs), loaded on first use with instance reuse; keyed by the
    system file, each FMU's path and modification time (a rebuilt FMU is loaded again) and the swaps'
    maps."""
    from cosim.master.system import System

    replacements: dict[str, Replacement] = {**loop_replacements(controller, fmu_dir, all_c),
                                            **(replace or {})}
    files = tuple(sorted((unit, str(Path(r if isinstance(r, str | Path) else r[0]).resolve()))
                         for unit, r in replacements.items()))
    maps = repr([(unit, r[1:]) for unit, r in sorted(replacements.items(), key=lambda item: item[0])
                 if isinstance(r, tuple)])
    stamps = tuple(Path(path).stat().st_mtime_ns for _, path in files)
    key = (str(loop_system_path(all_c)), files, maps, stamps)
    system = _SYSTEMS.get(key)
    if system is None:
        for old in [k for k in _SYSTEMS if k[:3] == key[:3]]:  # an older build of the same files
            _SYSTEMS.pop(old).close()
        system = System.load(loop_system_path(all_c), replace=replacements, reuse_instances=True)
        _SYSTEMS[key] = system
    return system


def close_cached_systems() -> int:
    """Free this process's cached systems (instances and extracted FMUs); returns how many."""
    with _LOCK:
        count = len(_SYSTEMS)
        while _SYSTEMS:
            _SYSTEMS.popitem()[1].close()
    return count


# -- in each process (worker or --serial): one supervised child that runs the jobs, kept -----------------
RUN_TIMEOUT = 300.0  # s: the default wall limit of one supervised run (`--timeout`)
_SUPERVISOR: Supervisor | None = None
_SUPERVISOR_LOCK = threading.Lock()  # not _LOCK: a child forked while _LOCK is held would inherit it held


def _supervisor(timeout: float | None) -> Supervisor:
    """This process's supervisor (its child starts at the first call), made again for another timeout."""
    global _SUPERVISOR
    from cosim.supervisor import Supervisor

    if _SUPERVISOR is not None and _SUPERVISOR.timeout != timeout:
        close_supervisor()
    if _SUPERVISOR is None:
        process = multiprocessing.current_process()
        if process.daemon:  # a Dask worker (daemonic by default): multiprocessing refuses it children
            process._config["daemon"] = False  # noqa: SLF001 - the child dies with it (PR_SET_PDEATHSIG)
        # a forkserver (the child of a process with threads) imports the sweep once, not each child
        multiprocessing.set_forkserver_preload(["clutch_fmu.studies.sweep"])
        _SUPERVISOR = Supervisor(timeout)
    return _SUPERVISOR


def close_supervisor() -> bool:
    """End this process's supervised child (its cached systems end with it) and remove its folder;
    whether there was one."""
    global _SUPERVISOR
    supervisor, _SUPERVISOR = _SUPERVISOR, None
    if supervisor is None:
        return False
    supervisor.close()
    return True


def release() -> None:
    """Free everything this process keeps for sweeps: the supervised child and the cached systems."""
    with _SUPERVISOR_LOCK:
        close_supervisor()
    close_cached_systems()


def _worker_plugin():
    from distributed.diagnostics.plugin import WorkerPlugin

    class SystemCache(WorkerPlugin):
        """Puts a worker's temporary folders (its supervised child's: the extracted FMUs) in the
        worker's own folder, which Dask removes even after the worker was killed (the next worker
        purges it); frees the supervised child and cached systems when the worker closes."""

        name = "clutch-fmu-sweep-systems"

        def setup(self, worker) -> None:
            import multiprocessing.util

            multiprocessing.util.get_temp_dir()  # multiprocessing's own (the forkserver's socket) stays
            tempfile.tempdir = worker.local_directory  # out: it is removed at exit, after Dask's folder

        def teardown(self, worker) -> None:  # noqa: ARG002 - the WorkerPlugin interface
            release()

    return SystemCache()


def execute(job: SweepJob, *, supervised: bool = True, timeout: float | None = RUN_TIMEOUT) -> dict[str, Any]:
    """Run one job: {"status", "error", metrics...} (SI). Supervised (default): in this process's
    supervised child, which keeps the cached systems for the next jobs (`execute_here` there); a
    child that crashes, exits or hangs past `timeout` [s] makes the row an error with the
    supervisor's one line (unit, FMI call, time), and the next job gets a fresh child; Ctrl-C or
    SIGTERM while waiting for it raises its `ChildFailed`. Else here."""
    if not supervised:
        return execute_here(job)
    from cosim.supervisor import INTERRUPT, ChildFailed

    with _SUPERVISOR_LOCK:
        try:
            return _supervisor(timeout).call(execute_here, job)
        except ChildFailed as exc:
            if exc.kind == INTERRUPT:  # Ctrl-C or SIGTERM here: the sweep stops (one line, exit 1)
                raise
            return {"status": "error", "error": one_line(exc)}


def execute_here(job: SweepJob) -> dict[str, Any]:
    """Run one job in this process on its cached system: {"status", "error", metrics...} (SI)."""
    with _LOCK:
        try:
            replace = dict(job.replace) or None
            system = cached_loop(job.controller, Path(job.fmu_dir), replace, job.all_c)
            run = run_scenario(job.scenario, job.controller, job.mismatch, sensor_noise=job.sensor_noise,
                               system=system, noise_seed=job.noise_seed, replace=replace, all_c=job.all_c,
                               kernel=job.kernel)
            metrics = run_metrics(run)
        except Exception as exc:  # noqa: BLE001 - a failed variant is a row, never the end of the sweep
            return {"status": "error", "error": one_line(exc)}
    return {"status": "ok", "error": "", **metrics}


def one_line(exc: BaseException) -> str:
    """`Type: message` on one line."""
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def task_failure(exc: BaseException) -> str:
    """The row's error of a Dask task that did not return: one line; for `KilledWorker` how often the
    run took its worker process down."""
    from distributed.scheduler import KilledWorker

    if isinstance(exc, KilledWorker):
        tries = exc.allowed_failures + 1
        return (f"KilledWorker: the worker process running this run died {tries} times, on each try "
                f"(Dask's distributed.scheduler.allowed-failures = {exc.allowed_failures})")
    return one_line(exc)


def run_metrics(run: Run) -> dict[str, Any]:
    """The row's metrics of a run: worst over the step segments, or the sine errors (SI)."""
    if isinstance(run.metrics, SineMetrics):
        return {"sine_peak_error": run.metrics.peak_error, "sine_rms_error": run.metrics.rms_error}
    segments = run.metrics
    if not segments:
        return {}
    spec = paper_spec()
    settling = [math.inf if m.settling_time is None else m.settling_time for m in segments]
    steady = [m.steady_state_error for m in segments]
    return {
        "settling_time": float(max(settling)),
        "overshoot": float(max(m.overshoot for m in segments)),
        "steady_state_error": float(np.max(steady)),
        "dither": float(max(m.dither for m in segments)),
        "meets_spec": all(spec.met_by(m) for m in segments),
    }


def row_of(job: SweepJob, outcome: dict[str, Any], noise: bool) -> dict[str, Any]:
    """The table row of a job and its outcome."""
    row: dict[str, Any] = {"run": job.index, "scenario": job.scenario, "controller": job.controller}
    row.update({name: job.values[name] for name in PARAMETERS})
    row["battery_measured"] = job.mismatch.battery_measured
    if noise:
        row["noise_seed"] = job.noise_seed
    row["status"], row["error"] = outcome["status"], outcome.get("error", "")
    row.update({name: outcome.get(name) for name in METRIC_COLUMNS})
    return row


# -- executing ----------------------------------------------------------------------------------------
def run_serial(jobs: Sequence[SweepJob], progress: Callable[[], None] | None = None, *,
               supervised: bool = True, timeout: float | None = RUN_TIMEOUT) -> dict[int, dict[str, Any]]:
    """Every job from this process, in order (no Dask; `execute`); outcomes by run index. Ends the
    supervised child and frees the systems after."""
    outcomes = {}
    try:
        for job in jobs:
            outcomes[job.index] = execute(job, supervised=supervised, timeout=timeout)
            if progress:
                progress()
    finally:
        release()
    return outcomes


def run_dask(client: Client, jobs: Sequence[SweepJob], progress: Callable[[], None] | None = None, *,
             supervised: bool = True, timeout: float | None = RUN_TIMEOUT) -> dict[int, dict[str, Any]]:
    """Every job on the client's workers; outcomes by run index as the futures complete. A task whose
    worker died is run again on another (its nanny restarts the dead one); only a task that took its
    worker down more often than Dask's allowed failures (`KilledWorker`) is an error row."""
    from distributed import as_completed

    # supervised, several runs share a task (a Dask task costs 10-20 ms, a run of the C units 5): a crash
    # stays the one run's error row (the worker's supervised child dies, not the worker); in-process, one
    # run a task, so a run that kills its worker is retried, and failed, alone
    size = batch_size(len(jobs), max(1, len(client.nthreads()))) if supervised else 1
    batches = [list(jobs[i:i + size]) for i in range(0, len(jobs), size)]
    futures = client.map(execute_batch, batches, pure=False, supervised=supervised, timeout=timeout)
    batch_of = {future.key: batch for future, batch in zip(futures, batches, strict=True)}
    outcomes: dict[int, dict[str, Any]] = {}
    for future in as_completed(futures):
        batch = batch_of[future.key]
        try:
            results = future.result()
        except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: its runs fail, the sweep goes on
            results = [{"status": "error", "error": task_failure(exc)}] * len(batch)
        for job, outcome in zip(batch, results, strict=True):
            outcomes[job.index] = outcome
            if progress:
                progress()
        future.release()
    return outcomes


BATCH_RUNS = 16  # at most this many runs a Dask task


def batch_size(runs: int, workers: int) -> int:
    """Runs per Dask task: about 2 tasks per worker (runs take about as long as each other, so the load
    stays balanced), at most BATCH_RUNS."""
    return max(1, min(BATCH_RUNS, runs // (2 * workers)))


def execute_batch(jobs: Sequence[SweepJob], *, supervised: bool = True,
                  timeout: float | None = RUN_TIMEOUT) -> list[dict[str, Any]]:
    """`execute` of each job in turn, in one Dask task: their outcomes in the same order."""
    return [execute(job, supervised=supervised, timeout=timeout) for job in jobs]


class ClusterError(ClutchFmuError, RuntimeError):
    """The Dask cluster could not start or reach a worker (exit status 1)."""


START_ATTEMPTS = 3  # a LocalCluster whose worker died while its nanny started it is started again
WORKER_WAIT = 60.0  # s: how long the cluster waits for its workers to come up (a nanny restarts a dead one)
PLUGIN_ATTEMPTS = 3  # registering the plugin fails when a worker dies during the broadcast: retried


class Cluster:
    """A Dask client on a fresh LocalCluster of `workers` processes (1 thread each, no dashboard, quiet
    logs) or on an existing scheduler; `with` closes what it started and frees the workers' systems.

    Start-up survives a worker lost at any moment: a LocalCluster whose worker died while its nanny
    started it is started again (`START_ATTEMPTS`), a worker that dies later is restarted by its nanny,
    the worker plugin is registered on the scheduler (a restarted worker gets it too; the broadcast is
    retried when a worker dies during it), and the cluster waits up to `wait` s for its workers. If
    none comes up: `ClusterError`, one line. `startup_failures` lists what was retried (one line each)."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None, *,
                 wait: float = WORKER_WAIT):
        from distributed import Client

        self.cluster = None
        self.startup_failures: list[str] = []
        wanted = 1 if scheduler else (workers or os.cpu_count() or 1)
        if scheduler:
            try:
                self.client = Client(scheduler, timeout="30s")
            except OSError as exc:
                raise ClusterError(f"cannot reach the Dask scheduler {scheduler}: {one_line(exc)}") from None
        else:
            self.cluster = self._local_cluster(wanted)
            try:
                self.client = Client(self.cluster)
            except BaseException:
                self.cluster.close()
                raise
        try:
            self._register_plugin()
            self._wait_for_workers(wanted, wait, scheduler or "the local cluster")
        except BaseException:
            self.close()
            raise

    def _local_cluster(self, workers: int):
        from distributed import LocalCluster

        for _ in range(START_ATTEMPTS):
            try:
                return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                    dashboard_address=None, silence_logs=logging.CRITICAL)
            except Exception as exc:  # noqa: BLE001 - e.g. "Nanny failed to start.": a worker died starting
                self.startup_failures.append(one_line(_root_cause(exc)))
        raise ClusterError(f"the Dask cluster did not start: no worker came up in {START_ATTEMPTS} attempts "
                           f"(last: {self.startup_failures[-1]})")

    def _register_plugin(self) -> None:
        for attempt in range(PLUGIN_ATTEMPTS):
            try:
                self.client.register_plugin(_worker_plugin())
                return
            except OSError as exc:  # "Stream is closed": a worker died during the broadcast
                # the scheduler kept the plugin before broadcasting it: a restarted worker gets it anyway
                self.startup_failures.append(one_line(exc))
                if attempt == PLUGIN_ATTEMPTS - 1:
                    raise ClusterError(f"the Dask cluster did not start: registering the worker plugin "
                                       f"failed {PLUGIN_ATTEMPTS} times (last: {one_line(exc)})") from None
                time.sleep(0.2)

    def _wait_for_workers(self, workers: int, wait: float, where: str) -> None:
        try:
            self.client.wait_for_workers(workers, timeout=wait)
        except TimeoutError:
            up = self.workers
            if up == 0:
                raise ClusterError(f"the Dask cluster did not start: no worker of {where} came up within "
                                   f"{wait:g} s") from None
            self.startup_failures.append(f"{up} of {workers} workers up after {wait:g} s")

    @property
    def workers(self) -> int:
        return len(self.client.scheduler_info().get("workers", {}))

    def worker_pids(self) -> dict[str, int]:
        """The process id of each worker, by address."""
        return self.client.run(os.getpid)

    def close(self) -> None:
        try:
            self.client.run(release)
        except Exception:  # noqa: BLE001, S110 - workers already gone: nothing left to free
            pass
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def __enter__(self) -> Cluster:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _root_cause(exc: BaseException) -> BaseException:
    """The innermost exception of a chain ("Nanny failed to start." <- "failed to start worker process")."""
    while exc.__cause__ is not None:
        exc = exc.__cause__
    return exc


# ------------------------------------------------------------------------------------------------------
# the command
# ------------------------------------------------------------------------------------------------------
def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of `clutch-fmu sweep`."""
    parser.description = (
        "Run a grid or Monte Carlo sweep of plant parameters x controllers x scenarios (a TOML file, see "
        "models/sweeps/) on Dask and write one table row per run, each run in a supervised child "
        "process. Exit status 0 when the sweep ran, even if some variants failed or crashed, exited "
        "or hung (their rows say status=error); 2 for a bad sweep file; 1 for other errors (FMU "
        "build, scheduler, no Dask worker up).")
    parser.add_argument("spec", help="sweep file (models/sweeps/NAME.toml) or a name in models/sweeps/")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="an existing Dask scheduler (tcp://host:8786); its workers must see the FMU "
                             "folder and this package at the same paths; one thread per worker")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="worker processes of the local cluster (default: the number of CPUs)")
    parser.add_argument("--serial", action="store_true", help="run from this process, without Dask")
    parser.add_argument("--out", metavar="DIR", help="output folder (default: out/sweep-<name>/)")
    parser.add_argument("--fmus", metavar="DIR", help=FMUS_HELP)
    parser.add_argument("--format", choices=("csv", "parquet"), default="csv",
                        help="table format (default csv; parquet needs pyarrow)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--max-runs", type=int, default=MAX_RUNS, metavar="N",
                        help=f"refuse a sweep of more than N runs before planning it (default {MAX_RUNS})")
    from cosim.cli import add_supervision_arguments, add_swap_arguments

    add_supervision_arguments(parser, default=RUN_TIMEOUT)
    add_swap_arguments(parser, "swap a unit of the clutch loop (Plant, Controller) for this FMU in every run "
                               "(start values it has no variable for are not set)")
    parser.add_argument("--all-c", action="store_true",
                        help="every run through the loop of C FMUs only, models/systems/clutch_loop_c.ssd")
    from cosim.cli import add_kernel_argument

    add_kernel_argument(parser)


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: rows sorted by run index, wall seconds of the runs, workers used."""

    rows: list[dict[str, Any]]
    wall_time: float
    workers: int
    startup_time: float = 0.0

    @property
    def failures(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)


def sweep(spec: SweepSpec, fmu_dir: Path, *, serial: bool = False, workers: int | None = None,
          scheduler: str | None = None, progress: bool = True, cluster: Cluster | None = None,
          replace: Mapping[str, Replacement] | None = None, supervised: bool = True,
          timeout: float | None = RUN_TIMEOUT, max_runs: int = MAX_RUNS, all_c: bool = False,
          kernel: str | None = None) -> SweepResult:
    """Run every job of `spec` (serially, on `cluster`, or on a cluster started for it and closed),
    each in a supervised child of the process that runs it unless not `supervised` (`execute`;
    `timeout` [s] per run); `replace`: units of the loop swapped for other FMUs (as `run_scenario`;
    the Python API only); `all_c`: every run through the all-C loop; `kernel`: the master's stepping loop
    of every run (`System.run`'s). A ParameterError before planning if
    it has more than `max_runs` runs (`sweep_spec.check_size`)."""
    from tqdm import tqdm

    check_size(spec, max_runs)
    jobs = plan_jobs(spec, fmu_dir, replace, all_c=all_c, kernel=kernel)
    tqdm.monitor_interval = 0  # no monitor thread: a --serial sweep's supervised child is then forked (fast)
    bar = tqdm(total=len(jobs), desc=f"sweep {spec.name}", unit="run", file=sys.stderr, disable=not progress,
               dynamic_ncols=True)
    startup = 0.0
    try:
        if serial:
            start = time.perf_counter()
            outcomes = run_serial(jobs, bar.update, supervised=supervised, timeout=timeout)
            wall, used = time.perf_counter() - start, 1
        else:
            start = time.perf_counter()
            own = cluster is None
            active = cluster if cluster is not None else Cluster(workers, scheduler)
            try:
                used = active.workers
                startup = time.perf_counter() - start if own else 0.0
                start = time.perf_counter()
                outcomes = run_dask(active.client, jobs, bar.update, supervised=supervised, timeout=timeout)
                wall = time.perf_counter() - start
            finally:
                if own:
                    active.close()
    finally:
        bar.close()
    rows = [row_of(job, outcomes[job.index], spec.sensor_noise) for job in jobs]
    return SweepResult(rows, wall, used, startup)


def run_sweep(args: argparse.Namespace) -> int:
    """`clutch-fmu sweep`: 0 if the sweep ran (failed variants included), 2 for a bad spec, option or FMU
    folder, 1 if it could not run otherwise (the statuses of `cosim.exits`)."""
    from cosim import exits
    from cosim.atomic import output_lock
    from cosim.cli import replacements

    from ..build import ensure_built

    if args.workers is not None and args.workers < 1:
        return exits.error("clutch-fmu", f"--workers must be >= 1, got {args.workers}")
    if args.max_runs < 1:
        return exits.error("clutch-fmu", f"--max-runs must be >= 1, got {args.max_runs}")
    if args.format == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            return exits.error("clutch-fmu", "--format parquet needs pyarrow (pip install pyarrow)")
    try:
        spec = load_spec(args.spec)
        check_size(spec, args.max_runs)  # before the lock, the build and the planning
        out = Path(args.out or f"out/sweep-{spec.name}")
        replace = replacements(getattr(args, "swaps", None) or [])
        with output_lock(out):
            ours = sorted({n for c in spec.controllers for n in loop_fmus(c, replace, args.all_c)})
            fmu_dir = ensure_built(args.fmus, ours)
            result = sweep(spec, fmu_dir, serial=args.serial, workers=args.workers, scheduler=args.scheduler,
                           progress=not args.no_progress, supervised=not args.in_process,
                           timeout=args.timeout, max_runs=args.max_runs, replace=replace or None,
                           all_c=args.all_c, kernel=args.kernel)
            out.mkdir(parents=True, exist_ok=True)
            table = out / f"results.{args.format}"
            if args.format == "parquet":
                write_parquet(result.rows, table, spec)
            else:
                write_csv(result.rows, table, spec)
            summary_figure(spec, result.rows, out / "summary.png")
    except (ClutchFmuError, RuntimeError, OSError) as exc:
        return exits.fail("clutch-fmu", exc)
    runs = len(result.rows)
    rate = runs / result.wall_time if result.wall_time > 0 else math.inf
    where = "serial" if args.serial else f"{result.workers} worker{'s' if result.workers != 1 else ''}"
    startup = f" (+{result.startup_time:.1f} s cluster setup)" if result.startup_time else ""
    print(f"sweep {spec.name}: {runs} runs, {result.failures} failed, {result.wall_time:.1f} s wall"
          f"{startup}, {rate:.2f} runs/s, {where}")
    print(f"wrote {table}, {out / 'results.json'} and {out / 'summary.png'}")
    return 0


# ------------------------------------------------------------------------------------------------------
# scaling
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Scaling:
    """Runs per second of one small sweep on 1 and on 2 workers; efficiency = r2 / (2 r1); each run
    in the worker's supervised child or (not `supervised`) in the worker itself."""

    runs: int
    runs_per_second_1: float
    runs_per_second_2: float
    supervised: bool = True
    units: str = ""  # what ran when not the Python FMUs, e.g. "C units"
    name: str = "sweep"  # what was swept, e.g. "robustness sweep"

    @property
    def efficiency(self) -> float:
        return self.runs_per_second_2 / (2.0 * self.runs_per_second_1)

    def line(self) -> str:
        how = ("supervised" if self.supervised else "in-process") + (f", {self.units}" if self.units else "")
        return (f"{self.name} scaling ({self.runs} runs, {how}): {self.runs_per_second_1:.2f} runs/s on 1 "
                f"worker, {self.runs_per_second_2:.2f} on 2, parallel efficiency {self.efficiency:.2f}")


def measure_scaling(fmu_dir: Path | None = None, runs: int = 16, scenario: str = "step-11-12",
                    controller: str = "default", repeats: int = 3, echo: bool = True,
                    supervised: bool = True) -> Scaling:
    """Runs/s of `runs` runs (mass -20..+20 %) on a LocalCluster of 1, then 2 workers: each worker
    warmed first (its supervised child started, FMUs loaded, one run), then the best of `repeats`
    batches, so the rate is the sweep's steady throughput. `supervised`: as `execute`."""
    scaling = _measure(fmu_dir, runs, scenario, controller, repeats, (supervised,))[supervised]
    if echo:
        print(scaling.line())
    return scaling


def measure_supervised_scaling(fmu_dir: Path | None = None, runs: int = 16, scenario: str = "step-11-12",
                               controller: str = "default", repeats: int = 3) -> tuple[Scaling, Scaling]:
    """`measure_scaling` supervised and in-process on the same clusters, their batches taking turns
    (a slow spell of a shared machine falls on both alike): (supervised, in-process)."""
    both = _measure(fmu_dir, runs, scenario, controller, repeats, (True, False))
    return both[True], both[False]


def measure_spec_scaling(spec: str | Path, fmu_dir: Path | None = None,
                         controllers: Sequence[str] | None = None,
                         replace: Mapping[str, Replacement] | None = None, units: str = "",
                         repeats: int = 3, kernel: str | None = None) -> Scaling:
    """Runs/s of a sweep file's runs (those of `controllers`, default all) on 1, then 2 workers,
    supervised, as `measure_scaling` measures them; `replace`: units swapped for other FMUs in every
    run (as `clutch-fmu sweep --replace`), named `units` in the line; `kernel`: the master's stepping loop
    of every run."""
    from ..build import ensure_built

    loaded = load_spec(spec)
    chosen = list(controllers or loaded.controllers)
    swapped = [Path(r[0] if isinstance(r, tuple) else r).stem for r in (replace or {}).values()]
    ours = sorted({n for c in chosen for n in loop_fmus(c, replace)} | set(swapped))
    fmu_dir = ensure_built(fmu_dir, ours)
    jobs = [job for job in plan_jobs(loaded, fmu_dir, replace, kernel=kernel) if job.controller in chosen]
    rates = _rates(jobs, (True,), repeats)[True]
    return Scaling(len(jobs), rates[0], rates[1], True, units, f"{loaded.name} sweep")


def _measure(fmu_dir: Path | None, runs: int, scenario: str, controller: str, repeats: int,
             modes: tuple[bool, ...]) -> dict[bool, Scaling]:
    from ..build import ensure_built

    fmu_dir = ensure_built(fmu_dir, loop_fmus(controller))
    values = nominal_point(load_actuator().battery_voltage)
    jobs = [SweepJob(i, scenario, controller, Mismatch(mass=float(m)), {**values, "mass": float(m)},
                str(Path(fmu_dir).resolve())) for i, m in enumerate(np.linspace(-0.2, 0.2, runs))]
    rates = _rates(jobs, modes, repeats)
    return {mode: Scaling(runs, rates[mode][0], rates[mode][1], mode) for mode in modes}


def _rates(jobs: list[SweepJob], modes: tuple[bool, ...], repeats: int) -> dict[bool, list[float]]:
    """{supervised: [runs/s on 1 worker, on 2]}: each worker warmed, then the best of `repeats` batches
    of `jobs`, the modes' batches taking turns."""
    rates: dict[bool, list[float]] = {mode: [] for mode in modes}
    for workers in (1, 2):
        with Cluster(workers) as cluster:
            best = dict.fromkeys(modes, math.inf)
            for supervised in modes:  # every worker: its child started, the FMUs loaded, one run
                cluster.client.run(execute, jobs[0], supervised=supervised)
            for _ in range(max(repeats, 1)):
                for supervised in modes:
                    start = time.perf_counter()
                    outcomes = run_dask(cluster.client, jobs, supervised=supervised)
                    best[supervised] = min(best[supervised], time.perf_counter() - start)
                    bad = [o["error"] for o in outcomes.values() if o["status"] != "ok"]
                    if bad:
                        raise ClutchFmuError(f"sweep scaling: a run failed: {bad[0]}")
            for supervised in modes:
                rates[supervised].append(len(jobs) / best[supervised])
    return rates
