"""The C kernel in `clutch-fmu bench` (ways i and j, `bench_kernel.py`): the aims' lines are computed from
the measured times (PASS and MISSED on either side of an aim); where the kernel's time goes is measured
in a child that really runs the kernel and the reference way. No timing is asserted."""

from __future__ import annotations

import pytest

from clutch_fmu.studies import bench_kernel
from clutch_fmu.studies.bench import WAYS, BenchResult, Way, kernel_lines
from cosim.master import kernel

NO_KERNEL = pytest.mark.skipif(kernel.available() is not None, reason=f"C kernel: {kernel.available()}")


def bench_of(us_per_step: dict[str, list[float]]) -> BenchResult:
    """A BenchResult of the given repetitions (us per 1 ms step); the other ways not measured."""
    ways = {w: Way(w, [us * 1e-3 for us in us_per_step[w]]) if w in us_per_step else Way(w, error="not asked")
            for w in WAYS}
    return BenchResult("step-0-10-11-0", 1.25, 3, ways)


def test_the_aims_lines_are_the_ratios_of_the_medians_with_their_verdicts():
    # i: median 40 us (25x real time), d 32 us: i/d 1.25 <= 1.3; j 4 us (250x), h 1 us: j/h 4 > 2
    lines = "\n".join(kernel_lines(bench_of({
        "master": [50.0, 48.0, 60.0], "master-kc": [40.0, 39.0, 45.0], "plain": [32.0, 30.0, 33.0],
        "c-master": [8.0, 7.0, 9.0], "c-master-kc": [4.0, 3.0, 5.0], "c-host": [1.0, 0.9, 1.1]})))
    assert "i master-kc    >= 25x real time: 25.0x (25.6x) PASS" in lines
    assert "j c-master-kc  >= 300x real time: 250.0x (333.3x) MISSED" in lines
    assert f"i/d master-kc/plain     <= 1.3: 1.250 ({39 / 30:.3f}) PASS" in lines
    assert f"j/h c-master-kc/c-host  <= 2: 4.000 ({3 / 0.9:.3f}) MISSED" in lines
    assert "kernel python a 50.00 / 48.00 us 20x" in lines and "kernel c i 40.00 / 39.00 us 25x" in lines
    assert "a/i 1.25" in lines and "f/j 2.00" in lines


def test_an_aim_of_a_way_not_measured_says_so():
    lines = "\n".join(kernel_lines(bench_of({"plain": [30.0]})))
    assert "i master-kc    >= 25x real time: not measured" in lines
    assert "i/d master-kc/plain     <= 1.3: not measured" in lines
    assert "kernel c i -" in lines and "a/i -" in lines


@NO_KERNEL
@pytest.mark.slow
def test_the_split_of_the_c_loop_times_each_part_of_a_kernel_run(fmu_dir):
    split = bench_kernel.measure_kernel_split("c", fmu_dir, repeat=2)
    assert split.error is None and split.steps == 1250 and split.blocks >= 1
    assert set(split.parts_us) == {*bench_kernel.PARTS, "rest"}
    assert all(split.parts_us[part] > 0 for part in bench_kernel.PARTS)
    assert split.reference_us > 0 and split.total_us >= split.fastest_us > 0
    printed = "\n".join(split.lines())
    assert f"where j's {split.total_us:.2f} us per 1 ms step go" in printed
    assert (f"in the C kernel {split.parts_us['kernel']:7.2f} us" in printed
            and f"{split.reference_us:.2f} us (h, measured beside it)" in printed)
    assert f"Python inputs   {split.parts_us['inputs']:7.2f} us" in printed


def test_a_split_that_cannot_run_reports_why(tmp_path):
    split = bench_kernel.measure_kernel_split("c", tmp_path, repeat=1)
    assert "FMU not found" in split.error
    assert split.lines() == [f"where j's time goes: not measured: {split.error}"]
