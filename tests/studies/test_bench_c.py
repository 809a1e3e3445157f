"""The all-C clutch loop of `clutch-fmu bench` (ways f, g, h): the three simulate the same loop. h, the
plain C host tests/chost/fmu_host.c in --loop mode, is our master's Gauss-Seidel run (f) bit for bit;
g, libcosim, is Jacobi and equals our master's jacobi order on the same FMUs, the unit factors applied
by libcosim's linear transformations. The bench table prints the rows and ratios of the times it
writes, and where f's time goes. No timing is asserted."""

from __future__ import annotations

import json
import statistics
import subprocess

import numpy as np
import pytest

from clutch_fmu import cli
from clutch_fmu.studies import bench_c
from clutch_fmu.studies.scenarios import load_scenario


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return bench_c.compile_host(tmp_path_factory.mktemp("bench_chost"))


@pytest.fixture(scope="module")
def f_run(fmu_dir):
    """(f's trajectory through our master, Gauss-Seidel; the same in jacobi order)."""
    with bench_c.load_c_loop(fmu_dir) as system:
        return bench_c.run_master(system)[1], bench_c.run_master(system, algorithm="jacobi")[1]


def test_the_c_loop_tracks_step_0_10_11_0(f_run):
    """The comparisons below compare a loop that moves: to 10 mm, 11 mm, back to 0 mm."""
    f, _ = f_run
    t, position = f["time"], f["Plant.pos_mm"]
    assert len(t) == 1251 and t[-1] == pytest.approx(1.25, abs=1e-12)
    for time, reference in ((0.44, 10.0), (0.84, 11.0), (1.25, 0.0)):
        assert abs(position[np.searchsorted(t, time - 1e-9)] - reference) < 0.1, time
    assert np.ptp(f["Controller.u"]) > 1.0


def test_the_c_host_runs_the_masters_loop_bit_for_bit(fmu_dir, host, f_run):
    """h calls fmi2SetReal/GetReal/DoStep in the master's Gauss-Seidel order with the master's values (its
    factors 0.001 and 100 applied as scale * v + offset): position and u equal f's bit for bit, every
    one of the 1251 samples; and its timing lines, one per run."""
    f, _ = f_run
    with bench_c.load_c_loop(fmu_dir) as system:
        walls, h = bench_c.run_host(host, system.plan, load_scenario(bench_c.SCENARIO), runs=3)
    assert len(walls) == 3 and all(w > 0 for w in walls)
    for name in ("time", "Plant.pos_mm", "Controller.u"):
        np.testing.assert_array_equal(h[name], f[name], err_msg=name)


def test_the_c_host_runs_another_loop_as_the_master_does(fmu_dir, host):
    """Not only the bench's loop: the C PID (its current input dropped, mm references) with the C plant,
    through the same arguments, equals the master's run bit for bit, and reaches 11 mm."""
    from clutch_fmu.studies.bench import C_PID_MAP
    from clutch_fmu.studies.experiment import loop_system_path
    from cosim.master.system import System

    replace = {"Plant": (fmu_dir / "ClutchActuatorC.fmu", bench_c.C_PLANT_MAP),
               "Controller": (fmu_dir / "PIDControllerC.fmu", C_PID_MAP, ["current"])}
    record = [("Plant", "pos_mm"), ("Controller", "duty_percent")]
    with System.load(loop_system_path(), replace=replace) as system:
        _, h = bench_c.run_host(host, system.plan, load_scenario(bench_c.SCENARIO), record)
        _, f = bench_c.run_master(system, record)
    for name in ("time", "Plant.pos_mm", "Controller.duty_percent"):
        np.testing.assert_array_equal(h[name], f[name], err_msg=name)
    assert abs(f["Plant.pos_mm"][840] - 11.0) < 0.2


def test_the_c_host_is_given_the_masters_order_factors_and_reference(fmu_dir):
    """The command line the bench builds: the plant first (the controller's u feeds through from its
    inputs), the links' scales, and position_ref as the scenario's four steps."""
    with bench_c.load_c_loop(fmu_dir) as system:
        args = bench_c.host_arguments(system.plan, load_scenario(bench_c.SCENARIO), bench_c.RECORD)
    units = [args[i + 2] for i, a in enumerate(args) if a == "--unit"]
    assert units == ["ClutchActuatorC", "TripleStepControllerC"]
    links = sorted(tuple(args[i + 1:i + 5]) for i, a in enumerate(args) if a == "--link")
    # plant 0: duty_percent vr 0, pos_mm vr 2, current_A vr 4; controller 1: position vr 1, current 2, u 4
    assert links == [("0.2", "1.1", "0.001", "0.0"), ("0.4", "1.2", "1.0", "0.0"),
                     ("1.4", "0.0", "100.0", "0.0")]
    at = args.index("--input")
    assert args[at + 1:at + 3] == ["1.0", "0.0:0.0,0.05:0.01,0.45:0.011,0.85:0.0"]


def test_the_c_host_refuses_bad_loop_usage(fmu_dir, host, tmp_path):
    """A link from a unit not given, and a reference whose times do not increase: usage, exit 2."""
    with bench_c.load_c_loop(fmu_dir) as system:  # open: its extracted FMUs are what the host loads
        args = bench_c.host_arguments(system.plan, load_scenario(bench_c.SCENARIO), bench_c.RECORD)
        done = subprocess.run([str(host), *args], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        for bad in (["--link", "5.2", "1.1", "1", "0"], ["--input", "1.0", "0.1:1,0.1:2"]):
            done = subprocess.run([str(host), *args, *bad], capture_output=True, text=True, timeout=60)
            assert done.returncode == 2 and "usage: fmu_host" in done.stderr, bad


def test_libcosim_gets_the_unit_factors_as_linear_transformations(fmu_dir):
    """g's flat SSD: the mm and percent links carry their factor; the current link, an identity, none."""
    from cosim.libcosim_timing import flat_ssd

    with bench_c.load_c_loop(fmu_dir) as system:
        text = flat_ssd(system.plan)
    assert text.count("<ssc:LinearTransformation") == 2
    assert 'startConnector="pos_mm" endElement="Controller" endConnector="position">' \
           '<ssc:LinearTransformation factor="0.001" offset="0.0"/>' in text
    assert 'endConnector="duty_percent"><ssc:LinearTransformation factor="100.0" offset="0.0"/>' in text
    assert 'endConnector="current"></ssd:Connection>' in text


@pytest.mark.hosts("libcosim")
def test_libcosim_runs_the_same_loop_in_jacobi_order(fmu_dir, f_run):
    """g equals our master's jacobi order on the same FMUs: position to 1e-12 mm (measured: 2e-14 mm,
    not bit for bit), u to 1e-12 from the first step on (at t = 0 libcosim's last-value observer reports
    u = 0, our master the u of its exchange at t = 0, -3.0e-4; from t = 1 ms on they agree, so the loop
    does); and differs visibly from f's
    Gauss-Seidel run (the plant gets u one step later), so the agreement is about the ordering."""
    from libcosim_host import run_c_loop_libcosim

    f, jacobi = f_run
    g = run_c_loop_libcosim(fmu_dir)
    np.testing.assert_allclose(g["time"], jacobi["time"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(g["Plant.pos_mm"], jacobi["Plant.pos_mm"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(g["Controller.u"][1:], jacobi["Controller.u"][1:], rtol=0, atol=1e-12)
    assert np.max(np.abs(g["Plant.pos_mm"] - f["Plant.pos_mm"])) > 1e-3


def printed_row(printed: str, label: str) -> list[str]:
    [line] = [line for line in printed.splitlines() if line.strip().startswith(label + " ")]
    return line.strip()[len(label):].split()


@pytest.mark.slow
@pytest.mark.hosts("libcosim")
def test_the_bench_prints_f_g_h_their_ratios_and_fs_split(fmu_dir, tmp_path, capsys):
    """`bench --ways c-master c-libcosim c-host --json`: the rows' medians, f/g and f/h, the real-time
    factors and the split of f's time per step are those of the JSON (recomputed here)."""
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--fmus", str(fmu_dir), "--repeat", "2", "--ways", "c-master", "c-libcosim",
                     "c-host", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    record = json.loads(out.read_text())
    ways = record["ways"]
    medians = {}
    for way, letter in (("c-master", "f"), ("c-libcosim", "g"), ("c-host", "h")):
        walls = ways[way]["walls"]
        assert ways[way]["error"] is None and len(walls) == 2 and all(w > 0 for w in walls)
        medians[way] = statistics.median(walls)
        assert printed_row(printed, f"{letter} {way}")[:3] == [
            f"{x:.4f}" for x in (medians[way], min(walls), max(walls))]
        assert f"{letter}: {1 / medians[way]:.0f}x faster than real time, " \
               f"{medians[way] * 1e3:.2f} us per 1 ms step ({way})" in printed
    assert ways["c-host"]["runs"] == bench_c.HOST_RUNS
    for way, letter in (("c-libcosim", "g"), ("c-host", "h")):
        ratio = medians["c-master"] / medians[way]
        assert record["ratios"][f"f/{letter}"] == pytest.approx(ratio, rel=1e-12)
        assert printed_row(printed, f"f/{letter} {way}") == [f"{ratio:.3f}"]
    fastest = {way: min(ways[way]["walls"]) for way in medians}
    g, h = (fastest["c-master"] / fastest[way] for way in ("c-libcosim", "c-host"))
    assert record["ratios_fastest"]["f/g"] == pytest.approx(g, rel=1e-12)
    assert record["ratios_fastest"]["f/h"] == pytest.approx(h, rel=1e-12)
    assert (f"  of the fastest repetitions: f/g {g:.3f}, f/h {h:.3f}; f {1 / fastest['c-master']:.0f}x real "
            "time\n") in printed
    assert printed_row(printed, "a/f c-master") == ["-"]  # a not asked for
    split = record["split"]
    assert split["error"] is None and split["host_us"] == pytest.approx(medians["c-host"] * 1e3, rel=1e-12)
    calls = sum(split["inside_us"].values())
    assert set(split["inside_us"]) == {f"{u}.fmi2{c}" for u in ("Plant", "Controller")
                                       for c in ("SetReal", "GetReal", "DoStep")}
    assert all(us > 0 for us in split["inside_us"].values())
    assert f"where f's {split['total_us']:.2f} us per 1 ms step go" in printed
    assert f"FMI calls  {calls:6.2f} us" in printed
    assert f"master     {split['total_us'] - calls:6.2f} us" in printed
    assert split["fastest_us"] <= split["total_us"]
    assert (f"of the fastest run, {split['fastest_us']:.2f} us: the master "
            f"{split['fastest_us'] - calls:.2f} us") in printed
