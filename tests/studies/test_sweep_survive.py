"""Sweeps that survive (issue 17 item 4): a Dask worker lost at any moment, start-up included, is
replaced and its tasks run again; the table is the serial table; a cluster whose workers never come up
is one line, exit status 1."""

from __future__ import annotations

import argparse
import os
import signal
import threading
import time
from pathlib import Path

import psutil
import pytest

from clutch_fmu.studies.sweep import (
    Cluster,
    add_sweep_arguments,
    plan_jobs,
    row_of,
    run_dask,
    run_serial,
    run_sweep,
    sweep,
)
from clutch_fmu.studies.sweep_spec import load_spec

GRID = """\
kind = "grid"
scenarios = ["step-11-12"]
controllers = ["pid"]

[parameters.mass]
unit = "%"
values = [-10, 0, 10, 20]
"""


def worker_processes() -> list[psutil.Process]:
    """This process's Dask worker processes (LocalCluster: nannies here, workers spawned children)."""
    found = []
    for child in psutil.Process().children():
        try:
            if any("spawn_main" in part for part in child.cmdline()):
                found.append(child)
        except psutil.Error:
            continue
    return found


class Killer(threading.Thread):
    """SIGKILLs this process's Dask worker processes as they appear: the first one only, or (`every`)
    each one until stopped. `killed` holds (pid, monotonic time)."""

    def __init__(self, every: bool = False):
        super().__init__(daemon=True)
        self.every = every
        self.killed: list[tuple[int, float]] = []
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            for process in worker_processes():
                try:
                    os.kill(process.pid, signal.SIGKILL)
                except ProcessLookupError:
                    continue
                self.killed.append((process.pid, time.monotonic()))
                if not self.every:
                    return
            time.sleep(0.005)

    def stop(self) -> None:
        self.done.set()
        self.join(timeout=10)


@pytest.fixture(scope="module")
def grid(tmp_path_factory, fmu_dir):
    """The spec, its jobs and the serial rows (the reference every surviving sweep must give)."""
    path = tmp_path_factory.mktemp("survive") / "grid.toml"
    path.write_text(GRID)
    spec = load_spec(path)
    jobs = plan_jobs(spec, fmu_dir)
    serial = run_serial(jobs)
    rows = [row_of(job, serial[job.index], False) for job in jobs]
    assert all(r["status"] == "ok" for r in rows)
    return spec, jobs, rows


@pytest.mark.slow
def test_a_worker_killed_during_start_up_is_replaced(grid, fmu_dir):
    spec, _, serial_rows = grid
    killer = Killer()
    killer.start()
    started = time.monotonic()
    try:
        cluster = Cluster(2)
    finally:
        killer.stop()
    up = time.monotonic()
    with cluster:
        assert len(killer.killed) == 1 and started < killer.killed[0][1] < up  # killed while starting
        assert cluster.startup_failures  # the worker died before its nanny had it up: started again
        assert cluster.workers == 2
        assert killer.killed[0][0] not in cluster.worker_pids().values()
        result = sweep(spec, fmu_dir, cluster=cluster, progress=False)
        has_plugin = cluster.client.run(lambda dask_worker: "clutch-fmu-sweep-systems" in dask_worker.plugins)
        assert list(has_plugin.values()) == [True, True]  # the restarted worker too
    assert result.rows == serial_rows  # every row there and ok, bit for bit


@pytest.mark.slow
def test_a_worker_killed_mid_run_has_its_task_run_again(grid, fmu_dir):
    _, jobs, serial_rows = grid
    with Cluster(2) as cluster:
        pids = cluster.worker_pids()
        cluster.client.run(run_serial, jobs[:1])  # both workers warm: their next tasks are runs
        killed: list[int] = []

        def kill_one() -> None:
            if not killed:  # after the first result both workers are running a task
                killed.append(next(iter(pids.values())))
                os.kill(killed[0], signal.SIGKILL)

        outcomes = run_dask(cluster.client, jobs, kill_one)
        cluster.client.wait_for_workers(2, timeout=60)  # the nanny restarted it
        assert killed[0] not in cluster.worker_pids().values()
    assert [row_of(job, outcomes[job.index], False) for job in jobs] == serial_rows


@pytest.mark.slow
def test_no_worker_ever_up_is_one_line_and_status_1(grid, fmu_dir, tmp_path, capsys):
    spec_path = tmp_path / "grid.toml"
    spec_path.write_text(GRID)
    parser = argparse.ArgumentParser()
    add_sweep_arguments(parser)
    args = parser.parse_args([str(spec_path), "--fmus", str(fmu_dir), "--out", str(tmp_path / "out"),
                              "--workers", "2", "--no-progress"])
    killer = Killer(every=True)
    killer.start()
    try:
        status = run_sweep(args)
    finally:
        killer.stop()
    err = capsys.readouterr().err.strip()
    assert status == 1
    assert len(err.splitlines()) == 1 and "did not start" in err and "Traceback" not in err, err
    assert not list(Path(tmp_path / "out").glob("results.*"))
    assert not worker_processes()  # nothing left running
