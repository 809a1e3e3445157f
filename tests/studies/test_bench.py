"""`clutch-fmu bench`: every way runs and is printed; the ratios are the measured medians' ratios; the
ways compute the same closed loop. No timing is asserted."""

from __future__ import annotations

import json

import pytest

from clutch_fmu import cli
from clutch_fmu.studies.bench import LETTER, WAYS, bench_table, run_bench


@pytest.fixture(scope="module")
def bench(fmu_dir):
    return run_bench(fmu_dir, repeat=2)


def test_every_way_is_measured_and_printed(bench):
    table = bench_table(bench)
    for way in WAYS:
        w = bench.ways[way]
        assert w.error is None, (way, w.error)
        assert len(w.walls) == 2 and all(x > 0 for x in w.walls) and w.peak_mib > 10
        assert f"{LETTER[way]} {way}" in table and f"{w.median:8.4f}" in table
    for way in WAYS[1:]:
        assert f"a/{LETTER[way]} {way}" in table
    assert "faster than real time" in table and "Rodas3 steps" in table


def test_the_ratios_are_the_medians_ratios(bench):
    a = bench.ways["master"].median
    for way in WAYS[1:]:
        assert bench.ratio(way) == a / bench.ways[way].median
    assert bench.real_time_factor == 1.0 / a
    fastest = min(bench.ways["master"].walls)
    for way in WAYS[1:]:
        assert bench.fastest_ratio(way) == fastest / min(bench.ways[way].walls)
        assert f"a/{LETTER[way]} {bench.fastest_ratio(way):.3f}" in bench_table(bench)


def test_the_ways_compute_the_same_closed_loop(bench):
    """The master, the hand-written fmpy loop, the C plant and the plain loop end on one position
    (the FMU loop is the plain loop bit for bit; the C plant agrees to rounding)."""
    plain = bench.ways["plain"].extra["final_position"]
    assert abs(plain) < 0.1e-3  # back at 0 mm at the end of step-0-10-11-0
    for way in ("master", "fmpy", "c-plant"):
        assert abs(bench.ways[way].extra["final_position"] - plain) < 1e-9, way
    work = bench.ways["plain"].extra
    assert work["solver_steps_per_s"] > 1000
    assert work["rhs_evaluations_per_s"] > 3 * work["solver_steps_per_s"]


def test_the_command_writes_json_and_refuses_a_bad_repeat(fmu_dir, tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--fmus", str(fmu_dir), "--repeat", "1", "--ways", "master", "plain",
                     "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "not asked for (--ways)" in printed and "a/d plain" in printed
    record = json.loads(out.read_text())
    ways = record["ways"]
    assert record["ratios"]["a/d"] == ways["master"]["median"] / ways["plain"]["median"]
    assert record["ratios_fastest"]["a/d"] == min(ways["master"]["walls"]) / min(ways["plain"]["walls"])
    assert record["ratios"]["a/b"] is None and ways["libcosim"]["error"] == "not asked for (--ways)"
    assert cli.main(["bench", "--repeat", "0"]) == 2
    assert "--repeat must be >= 1" in capsys.readouterr().err


def test_scaling_prints_the_runs_per_second_and_the_efficiency(fmu_dir, tmp_path, capsys):
    """`bench --scaling`: the sweep's runs/s on a LocalCluster of 1 and 2 workers, and the parallel
    efficiency computed from them (r2 / 2 r1)."""
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--fmus", str(fmu_dir), "--repeat", "1", "--ways", "plain", "--scaling",
                     "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    s = json.loads(out.read_text())["scaling"]
    assert s["runs"] == 16 and s["runs_per_second_1"] > 0 and s["runs_per_second_2"] > 0
    assert s["efficiency"] == s["runs_per_second_2"] / (2 * s["runs_per_second_1"])
    assert f"{s['runs_per_second_1']:.2f} runs/s on 1 worker" in printed
    assert f"parallel efficiency {s['efficiency']:.2f}" in printed


def test_libcosim_refuses_a_plan_that_needs_unit_conversion(fmu_dir):
    """libcosim converts no units: a link with a scale (the C plant's mm and percent) is refused with
    the link named, before anything runs."""
    from clutch_fmu.datafile import models_dir
    from clutch_fmu.studies.bench import C_PLANT_MAP
    from cosim.libcosim_timing import time_plan
    from cosim.master.system import System

    replace = {"Controller": fmu_dir / "TripleStepController.fmu",
               "Plant": (fmu_dir / "ClutchActuatorC.fmu", C_PLANT_MAP)}
    with System.load(models_dir() / "systems" / "clutch_loop.ssd", replace=replace) as system:
        with pytest.raises(ValueError, match="libcosim converts no units: .* has scale"):
            time_plan(system.plan, {"position_ref": [(0.0, 0.0)]}, 0.01)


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
