"""`clutch-fmu bench`: every way runs and is printed; the printed ratios are those of the measured times
the command writes to its JSON; a way that fails is reported and the others still run; the ways compute
the same closed loop. No timing is asserted."""

from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys

import pytest

from clutch_fmu import cli
from clutch_fmu.studies.bench import C_WAYS, LETTER, PYTHON_WAYS, WAYS, bench_table, run_bench


@pytest.fixture(scope="module")
def bench(fmu_dir):
    return run_bench(fmu_dir, repeat=2)


@pytest.mark.slow
@pytest.mark.hosts("libcosim")
def test_every_way_is_measured_and_printed(bench):
    table = bench_table(bench)
    for way in WAYS:
        w = bench.ways[way]
        assert w.error is None, (way, w.error)
        assert len(w.walls) == 2 and all(x > 0 for x in w.walls) and w.peak_mib > 10
        assert f"{LETTER[way]} {way}" in table and f"{w.median:8.4f}" in table
    for way in (*PYTHON_WAYS[1:], "c-master"):
        assert f"a/{LETTER[way]} {way}" in table
    for way in C_WAYS[1:]:
        assert f"f/{LETTER[way]} {way}" in table
    assert "faster than real time" in table and "Rodas3 steps" in table
    assert bench.split.error is None and "where f's" in table
    for loop, way in (("c", "j"), ("python", "i")):  # the C kernel's ways: their aims and their split
        assert bench.kernel_splits[loop].error is None and f"where {way}'s" in table
    assert "i master-kc    >= 25x real time: " in table and "j/h c-master-kc/c-host  <= 2: " in table


@pytest.mark.slow
@pytest.mark.hosts("libcosim")
def test_the_ways_compute_the_same_closed_loop(bench):
    """The master, the hand-written fmpy loop, the C plant, the all-C loop through the master and in the
    C host, and the plain loop end on one position (the FMU loop is the plain loop bit for bit; the C
    units agree to rounding; g, Jacobi, is another loop: tests/studies/test_bench_c.py)."""
    plain = bench.ways["plain"].extra["final_position"]
    assert abs(plain) < 0.1e-3  # back at 0 mm at the end of step-0-10-11-0
    for way in ("master", "fmpy", "c-plant", "c-master", "c-host"):
        assert abs(bench.ways[way].extra["final_position"] - plain) < 1e-9, way
    assert bench.ways["c-host"].extra["final_position"] == bench.ways["c-master"].extra["final_position"]
    for python, c in (("master", "master-kc"), ("c-master", "c-master-kc")):  # the two kernels: bit for bit
        assert bench.ways[c].extra["final_position"] == bench.ways[python].extra["final_position"]
    work = bench.ways["plain"].extra
    assert work["solver_steps_per_s"] > 1000
    assert work["rhs_evaluations_per_s"] > 3 * work["solver_steps_per_s"]


def printed_row(printed: str, label: str) -> list[str]:
    """The fields after `label` on the line of the printed table that starts with it."""
    [line] = [line for line in printed.splitlines() if line.strip().startswith(label + " ")]
    return line.strip()[len(label):].split()


@pytest.mark.slow
def test_the_command_prints_the_ratios_of_the_times_it_writes_and_reports_a_failing_way(
        fmu_dir, tmp_path, capsys):
    """`bench --ways master plain c-plant --repeat 3 --json`, with the C plant's FMU broken in the
    folder: the table's median/min/max and the ratios it prints are those of the walls in the JSON
    (recomputed here from the walls, not from the bench's own arithmetic); c-plant is reported as not
    measured, with its error in the table and the JSON, and its ratio is '-'."""
    fmus = tmp_path / "fmus"
    shutil.copytree(fmu_dir, fmus)
    (fmus / "ClutchActuatorC.fmu").write_bytes(b"not a zip archive")  # newer than the sources: not rebuilt
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--fmus", str(fmus), "--repeat", "3", "--ways", "master", "plain", "c-plant",
                     "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    record = json.loads(out.read_text())
    ways = record["ways"]
    walls = {way: ways[way]["walls"] for way in ("master", "plain")}
    for way, letter in (("master", "a"), ("plain", "d")):
        assert len(walls[way]) == 3 and all(w > 0 for w in walls[way]) and ways[way]["error"] is None
        expected = [f"{x:.4f}" for x in (statistics.median(walls[way]), min(walls[way]), max(walls[way]))]
        assert printed_row(printed, f"{letter} {way}")[:3] == expected
    ratio = statistics.median(walls["master"]) / statistics.median(walls["plain"])
    assert record["ratios"]["a/d"] == pytest.approx(ratio, rel=1e-12)
    assert printed_row(printed, "a/d plain")[0] == f"{ratio:.3f}"
    fastest = min(walls["master"]) / min(walls["plain"])
    assert record["ratios_fastest"]["a/d"] == pytest.approx(fastest, rel=1e-12)
    assert f"of the fastest repetitions: a/d {fastest:.3f};" in printed
    assert f"{1.0 / min(walls['master']):.1f}x real time" in printed
    real_time = 1.0 / statistics.median(walls["master"])
    assert record["real_time_factor"] == pytest.approx(real_time, rel=1e-12)
    assert f"runs {real_time:.1f}x faster than real time" in printed
    # the failing way: its error, once, in the table and the JSON; the others ran (above)
    error = ways["c-plant"]["error"]
    assert error and "ClutchActuatorC.fmu" in error and ways["c-plant"]["walls"] == []
    assert f"e c-plant      not measured: {error}" in printed
    assert record["ratios"]["a/e"] is None and printed_row(printed, "a/e c-plant") == ["-"]
    assert record["ratios"]["a/b"] is None and ways["libcosim"]["error"] == "not asked for (--ways)"
    assert "b libcosim     not measured: not asked for (--ways)" in printed
    assert record["ratios"]["f/h"] is None and printed_row(printed, "f/h c-host") == ["-"]
    assert record["split"] is None and "where f's" not in printed  # f not asked for
    assert cli.main(["bench", "--repeat", "0"]) == 2
    assert "--repeat must be >= 1" in capsys.readouterr().err


@pytest.mark.slow
def test_a_ways_child_answers_each_go_with_one_measurement_and_reports_its_failure(fmu_dir, tmp_path):
    """The child protocol itself (python -m clutch_fmu.studies.bench --child WAY DIR): `ready` after the
    setup and a warm-up, one JSON line per `go`, the peak memory at end of input; a way that cannot set
    up answers one error line (naming the missing FMU) and still its peak memory, exit 0."""
    def child(way: str, folder, lines: str) -> list[dict]:
        done = subprocess.run([sys.executable, "-m", "clutch_fmu.studies.bench", "--child", way, str(folder)],
                              input=lines, capture_output=True, text=True, timeout=300, check=False)
        assert done.returncode == 0, done.stderr[-2000:]
        return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]

    ready, first, second, peak = child("master", fmu_dir, "go\ngo\n")
    assert ready["ready"] is True and abs(ready["extra"]["final_position"]) < 0.1e-3
    for answer in (first, second):
        assert answer["wall"] > 0 and answer["extra"]["final_position"] == ready["extra"]["final_position"]
    assert peak["peak_kib"] > 10 * 1024
    error, peak = child("master", tmp_path, "go\n")
    assert "TripleStepController.fmu: FMU not found" in error["error"] and peak["peak_kib"] > 0


@pytest.mark.slow
def test_scaling_prints_the_runs_per_second_and_the_efficiency(fmu_dir, tmp_path, capsys):
    """`bench --scaling`: the sweep's runs/s on a LocalCluster of 1 and 2 workers, and the parallel
    efficiency computed from them (r2 / 2 r1), supervised and in-process; and the robustness sweep's
    default-controller runs with the Python FMUs and with the C units."""
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--fmus", str(fmu_dir), "--repeat", "1", "--ways", "plain", "--scaling",
                     "--scaling-repeats", "1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    s = json.loads(out.read_text())["scaling"]
    assert s["runs"] == 16 and s["runs_per_second_1"] > 0 and s["runs_per_second_2"] > 0
    assert s["efficiency"] == s["runs_per_second_2"] / (2 * s["runs_per_second_1"])
    assert f"{s['runs_per_second_1']:.2f} runs/s on 1 worker" in printed
    assert f"parallel efficiency {s['efficiency']:.2f}" in printed
    # the same runs in-process (no supervised child), and the share of that rate supervision keeps
    here = json.loads(out.read_text())["scaling_in_process"]
    assert here["runs"] == 16 and here["runs_per_second_1"] > 0 and here["runs_per_second_2"] > 0
    assert f"(16 runs, supervised): {s['runs_per_second_1']:.2f} runs/s on 1 worker" in printed
    assert f"(16 runs, in-process): {here['runs_per_second_1']:.2f} runs/s on 1 worker" in printed
    share = s["runs_per_second_2"] / here["runs_per_second_2"]
    assert "of the in-process runs/s" in printed and f"{share:.0%} on 2" in printed
    # the robustness sweep's 27 runs of the default controller, Python FMUs and C units (`sweep --replace`)
    record = json.loads(out.read_text())
    py, c, c_python = record["robustness"], record["robustness_c"], record["robustness_c_python"]
    for r in (py, c, c_python):
        assert r["runs"] == 27 and r["runs_per_second_1"] > 0 and r["runs_per_second_2"] > 0
    assert (f"robustness sweep scaling (27 runs, supervised): {py['runs_per_second_1']:.2f} runs/s on 1 "
            f"worker, {py['runs_per_second_2']:.2f} on 2") in printed
    assert (f"robustness sweep scaling (27 runs, supervised, C units, C kernel): "
            f"{c['runs_per_second_1']:.2f} runs/s on 1 worker, {c['runs_per_second_2']:.2f} on 2") in printed
    assert (f"robustness sweep scaling (27 runs, supervised, C units, Python loop): "
            f"{c_python['runs_per_second_1']:.2f} runs/s on 1 worker") in printed
    assert (f"the C units run it {c['runs_per_second_1'] / py['runs_per_second_1']:.2f}x as fast on 1 "
            f"worker, {c['runs_per_second_2'] / py['runs_per_second_2']:.2f}x on 2") in printed
    verdict = "PASS" if c["runs_per_second_2"] >= 200 else "MISSED"
    assert (f"the C units with the C kernel >= 200 runs/s on 2 workers: {c['runs_per_second_2']:.1f} "
            f"{verdict}") in printed


@pytest.mark.slow
def test_supervision_prints_both_end_to_end_times_and_the_overhead(fmu_dir, tmp_path, capsys):
    """`bench --supervision`: `clutch-fmu run` end to end, supervised and --in-process, each run a
    fresh process; the overhead is the ratio of the medians."""
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--fmus", str(fmu_dir), "--repeat", "1", "--ways", "plain", "--supervision",
                     "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    s = json.loads(out.read_text())["supervision"]
    assert len(s["supervised"]) == len(s["in_process"]) == 1
    assert min(s["supervised"] + s["in_process"]) > 0.1  # a whole command: imports, FMUs, figure
    assert s["overhead"] == pytest.approx(s["supervised"][0] / s["in_process"][0] - 1, rel=1e-12)
    assert (f"{s['supervised'][0]:.3f} s supervised, {s['in_process'][0]:.3f} s in-process (median of 1): "
            f"overhead {s['overhead']:+.1%}") in printed


@pytest.mark.slow
def test_a_way_that_fails_is_reported_and_the_others_still_run(tmp_path):
    """The children take their repetitions in turn; one that cannot set up (no FMUs in this folder)
    reports its error once and the rest go on."""
    from clutch_fmu.studies.bench import measure_ways

    ways = measure_ways(("master", "plain"), tmp_path, 3)
    assert ways["master"].walls == [] and "TripleStepController.fmu: FMU not found" in ways["master"].error
    assert ways["plain"].error is None and len(ways["plain"].walls) == 3
    assert ways["plain"].peak_mib > 10 and ways["master"].peak_mib > 10


def test_the_plain_way_times_the_stepping_alone():
    """(d) is timed like (a): the sample loop, not the controller's construction (its Kalman gain)."""
    import time

    from clutch_fmu.studies.closed_loop import run_closed_loop
    from clutch_fmu.studies.scenarios import load_scenario

    timing: dict = {}
    begin = time.perf_counter()
    data = run_closed_loop(load_scenario("step-0-10-11-0"), stop_time=0.05, timing=timing)
    total = time.perf_counter() - begin
    assert len(data) == 51 and 0.0 < timing["stepping"] < total


def test_recording_memory_is_measured_in_three_children(fmu_dir):
    """`--recording`: the same run recorded three ways, each in its own child, all rows counted; the
    printed lines carry each child's peak and growth (no threshold asserted: the bench prints numbers)."""
    from clutch_fmu.studies.bench import RECORDED, RECORDING_MODES, measure_recording, recording_lines

    recordings = measure_recording(fmu_dir, 3.0)
    assert list(recordings) == list(RECORDING_MODES)
    for r in recordings.values():
        assert r.error is None, (r.mode, r.error)
        assert r.rows == 3001 and r.values == 1 + len(RECORDED) and r.peak_kib >= r.setup_kib > 10 * 1024
    lines = recording_lines(recordings, 3.0)
    assert lines[0] == ("recording 3 s of the C clutch loop at 1 ms (3001 rows x 6 values) streamed to CSV, "
                        "peak memory")
    for line, r in zip(lines[1:], recordings.values(), strict=True):
        assert f"{r.peak_kib / 1024:7.1f} MiB, {r.growth_mib:+7.1f} MiB over the set-up" in line
    assert [line.split()[0] for line in lines[1:]] == ["keep_data=False", "kept,", "row"]


@pytest.mark.slow
def test_the_command_prints_and_writes_the_recording_memory(fmu_dir, tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--fmus", str(fmu_dir), "--repeat", "1", "--ways", "plain", "--recording", "2",
                     "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    recording = json.loads(out.read_text())["recording"]
    assert recording["stop_time"] == 2.0
    assert "  recording 2 s of the C clutch loop at 1 ms (2001 rows x 6 values)" in printed
    for mode, label in (("streamed", "keep_data=False"), ("kept", "kept, float64"), ("tuples", "row tuples")):
        assert recording[mode]["rows"] == 2001 and recording[mode]["error"] is None
        assert f"{recording[mode]['peak_kib'] / 1024:7.1f} MiB" in printed.split(label, 1)[1].splitlines()[0]
    assert cli.main(["bench", "--recording", "0.5"]) == 2
    assert "--recording must be > 1 and < 1e6 s, got 0.5" in capsys.readouterr().err
