"""Sweeps that survive (issue 17 item 4): a Dask worker lost at any moment, start-up included, is
replaced and its tasks run again; the table is the serial table; a cluster whose workers never come up
is one line, exit status 1. Every run in a supervised child: a variant whose FMU crashes, exits or
hangs is an error row with the supervisor's one line, every other row is what a sweep without it
gives, bit for bit (serially and on 2 workers); in-process on Dask it is a KilledWorker row."""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import tempfile
import threading
import time
from pathlib import Path

import psutil
import pytest

from clutch_fmu.c_fmus import c_fmus
from clutch_fmu.c_fmus.build import CFMU_DIR
from clutch_fmu.studies.bench import C_PLANT_MAP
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

        folders = cluster.client.run(lambda dask_worker: dask_worker.local_directory)
        assert cluster.client.run(tempfile.gettempdir) == folders  # the supervised children's folders
        outcomes = run_dask(cluster.client, jobs, kill_one)
        cluster.client.wait_for_workers(2, timeout=60)  # the nanny restarted it
        assert killed[0] not in cluster.worker_pids().values()
        gone = next(address for address, pid in pids.items() if pid == killed[0])
        assert not Path(folders[gone]).exists()  # the killed worker's (its child's FMUs) removed
        # the restarted worker has the plugin (set up: its temporary folder inside its own)
        folders = cluster.client.run(lambda dask_worker: dask_worker.local_directory)
        assert cluster.client.run(tempfile.gettempdir) == folders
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


# -- variants that take their process down ---------------------------------------------------------------
FAULTS = {"crash": "raise(SIGSEGV);", "exit": "exit(0);", "hang": "for (;;) { }"}
FAULTY_MASS = 1.15  # kg: the plant FMU fails in each fmi2DoStep of a run with a heavier mass (nominal 1 kg)
MASSES = [-10, 20, 0, 30, 10]  # %: runs 1 and 3 fail, one after the other run's in the same child
GOOD_MASSES = [-10, 0, 10]


def faulty_plant(out_dir: Path, fault: str) -> Path:
    """ClutchActuatorC (the C plant on the cfmu layer) with `FAULTS[fault]` at the start of each step
    when its mass exceeds FAULTY_MASS."""
    code = (CFMU_DIR / "ClutchActuatorC" / "actuator_c.c").read_text(encoding="utf-8")
    head = "int cfmu_model_step(CfmuInstance *c, double t, double h)\n{\n"
    assert code.count(head) == 1 and code.count("#include <math.h>\n") == 1
    code = code.replace("#include <math.h>\n", "#include <math.h>\n#include <signal.h>\n"
                                                "#include <stdlib.h>\n")
    code = code.replace(head, f"{head}    if (c->v[VR_mass] > {FAULTY_MASS!r}) {{ {FAULTS[fault]} }}\n")
    source = out_dir / f"{fault}-src"
    source.mkdir(parents=True)
    (source / "actuator_c.c").write_text(code, encoding="utf-8")
    return dataclasses.replace(c_fmus()["ClutchActuatorC"], source_dir=source).build(out_dir / fault)


def mass_grid(tmp: Path, masses: list[int]) -> Path:
    path = tmp / f"mass{len(masses)}.toml"
    path.write_text(GRID.replace("[-10, 0, 10, 20]", repr(masses)))
    return path


def without_run(rows: list[dict]) -> dict[float, dict]:
    return {row["mass"]: {k: v for k, v in row.items() if k != "run"} for row in rows}


@pytest.fixture(scope="module")
def crashing(tmp_path_factory):
    """A folder and the plant that crashes for the heavy variants."""
    tmp = tmp_path_factory.mktemp("faulty")
    plant = faulty_plant(tmp, "crash")
    return tmp, plant


def _good_rows(tmp: Path, plant: Path, fmu_dir: Path) -> dict[float, dict]:
    spec = load_spec(mass_grid(tmp, GOOD_MASSES))
    result = sweep(spec, fmu_dir, serial=True, progress=False, replace={"Plant": (plant, C_PLANT_MAP)})
    assert all(r["status"] == "ok" for r in result.rows)
    return without_run(result.rows)


def assert_survived(rows: list[dict], good: dict[float, dict], line: str) -> None:
    """Runs 1 and 3 are error rows with the supervisor's line, the others the good sweep's rows."""
    assert [r["run"] for r in rows] == list(range(len(MASSES)))
    failed = [r for r in rows if r["status"] == "error"]
    assert [r["run"] for r in failed] == [1, 3], [r["error"] for r in rows]
    for row in failed:
        assert "\n" not in row["error"], row["error"]
        assert row["error"].startswith("ChildFailed: unit 'Plant': fmi2DoStep"), row["error"]
        assert line in row["error"], row["error"]
        assert row["settling_time"] is None
    assert without_run([r for r in rows if r["status"] == "ok"]) == good  # bit for bit


@pytest.mark.slow
@pytest.mark.parametrize("where", ["serial", "2 workers"])
def test_a_variant_that_crashes_its_process_is_an_error_row(crashing, fmu_dir, where, tmp_path, monkeypatch):
    tmp, plant = crashing
    spec = load_spec(mass_grid(tmp, MASSES))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where the children keep their FMUs
    result = sweep(spec, fmu_dir, serial=where == "serial", workers=2, progress=False,
                   replace={"Plant": (plant, C_PLANT_MAP)})
    left = list(tmp_path.glob("**/cosim-run-*")) + list(tmp_path.glob("**/*.so"))
    assert not left  # each child's folder (its extracted FMUs) removed, the crashed ones' too
    assert_survived(result.rows, _good_rows(tmp, plant, fmu_dir),
                    "at t = 0 s: the process crashed (SIGSEGV)")


@pytest.mark.slow
@pytest.mark.parametrize("fault, line", [("exit", "the process exited with status 0 without finishing"),
                                         ("hang", "no result within the timeout of 2 s (hung)")])
def test_a_variant_that_exits_or_hangs_is_an_error_row(tmp_path, fmu_dir, fault, line, monkeypatch):
    plant = faulty_plant(tmp_path, fault)
    spec = load_spec(mass_grid(tmp_path, MASSES))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    result = sweep(spec, fmu_dir, serial=True, progress=False, timeout=2.0,
                   replace={"Plant": (plant, C_PLANT_MAP)})
    left = list((tmp_path / "tmp").glob("**/cosim-run-*")) + list((tmp_path / "tmp").glob("**/*.so"))
    assert not left  # each child's folder (its extracted FMUs) removed, the killed ones' too
    assert_survived(result.rows, _good_rows(tmp_path, plant, fmu_dir), line)


@pytest.mark.slow
def test_in_process_on_dask_a_crashing_variant_is_a_killed_worker_row(crashing, fmu_dir):
    """--in-process: the crash takes the worker down each time; Dask runs the task again on a restarted
    worker until its allowed failures are spent; only then the row is an error, saying so."""
    tmp, plant = crashing
    spec = load_spec(mass_grid(tmp, [-10, 20, 0]))
    result = sweep(spec, fmu_dir, workers=2, progress=False, supervised=False,
                   replace={"Plant": (plant, C_PLANT_MAP)})
    assert [r["status"] for r in result.rows] == ["ok", "error", "ok"]
    assert result.rows[1]["error"] == ("KilledWorker: the worker process running this run died 4 times, on "
                                       "each try (Dask's distributed.scheduler.allowed-failures = 3)")
    good = _good_rows(tmp, plant, fmu_dir)
    assert without_run([result.rows[0], result.rows[2]]) == {m: good[m] for m in (-0.1, 0.0)}


def test_the_supervision_flags(grid, fmu_dir, tmp_path, capsys):
    """`--in-process` gives the supervised table byte for byte; a bad `--timeout` is one line, status 2."""
    spec_path = tmp_path / "grid.toml"
    spec_path.write_text(GRID)
    parser = argparse.ArgumentParser(exit_on_error=False)
    add_sweep_arguments(parser)

    def cli(out: str, *extra: str) -> int:
        return run_sweep(parser.parse_args([str(spec_path), "--fmus", str(fmu_dir), "--out",
                                            str(tmp_path / out), "--serial", "--no-progress", *extra]))

    assert cli("supervised", "--timeout", "60") == 0
    assert cli("here", "--in-process") == 0
    table = (tmp_path / "supervised" / "results.csv").read_bytes()
    assert table == (tmp_path / "here" / "results.csv").read_bytes()
    assert table.count(b",true,ok,,") == 4  # every run ok (battery_measured, status, no error)
    with pytest.raises(argparse.ArgumentError, match="--timeout: '0' "):
        parser.parse_args([str(spec_path), "--timeout", "0"])


@pytest.mark.slow
def test_a_dask_sweep_prints_no_traceback(grid, fmu_dir, tmp_path, capfd):
    """The workers' supervised children and their folders end with the workers, quietly (what the
    worker processes write reaches this process's stderr: captured by file descriptor)."""
    _, _, serial_rows = grid
    spec_path = tmp_path / "grid.toml"
    spec_path.write_text(GRID)
    parser = argparse.ArgumentParser()
    add_sweep_arguments(parser)
    assert run_sweep(parser.parse_args([str(spec_path), "--fmus", str(fmu_dir), "--out",
                                        str(tmp_path / "out"), "--workers", "2", "--no-progress"])) == 0
    captured = capfd.readouterr()
    assert "Traceback" not in captured.err and "Error" not in captured.err, captured.err
    assert "4 runs, 0 failed" in captured.out


def test_the_command_line_swaps_the_plant_and_keeps_every_other_row(crashing, fmu_dir, tmp_path, capsys):
    """`clutch-fmu sweep SPEC --replace Plant=F --map ...`: the crashing variants are error rows in the
    table, the others ok, exit 0."""
    import csv

    from clutch_fmu import cli

    tmp, plant = crashing
    maps = [a for inner, outer in C_PLANT_MAP.items() for a in ("--map", f"{inner}={outer}")]
    out = tmp_path / "out"
    status = cli.main(["sweep", str(mass_grid(tmp, MASSES)), "--serial", "--no-progress", "--fmus",
                       str(fmu_dir), "--out", str(out), "--replace", f"Plant={plant}", *maps])
    assert status == 0, capsys.readouterr().err
    with open(out / "results.csv", encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == ["ok", "error", "ok", "error", "ok"]
    assert all("the process crashed (SIGSEGV)" in r["error"] for r in rows if r["status"] == "error")
    assert "5 runs, 2 failed" in capsys.readouterr().out
