"""Where the C kernel's time goes (`clutch-fmu bench`, ways i and j): the clutch loop's runs through the
master with `kernel="c"`, in a child process, each call of the kernel's `cosim_kernel_run` (one block of
base steps, `cosim.master.kernel.KernelLoop`) timed with time.perf_counter_ns around it.

Inside those calls: the FMUs' own work and the kernel's C loop (exchange, factors, finite checks, the
recorded rows); the rest of the run's stepping time is Python: building the kernel's plan, sampling the
inputs of each block, streaming its rows to the recorder, the master's bookkeeping between blocks. The
FMUs' own share comes from another way of the bench: for the all-C loop the C host's time per step (h:
the same FMU calls from C), for the Python FMUs the plain-Python loop's (d: the same model code without
FMI), so that `inside - d` is the FMI path (pythonfmu, the status shim, the GIL) plus the C loop.
A run has one block or a few (1250 steps), so the timing adds nothing measurable.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

LOOPS = {"c": "j", "python": "i"}  # the loop's FMUs -> its way's letter in the bench
REFERENCE = {"c": ("h", "the FMUs' own work (the C host's time per step)", "the kernel's loop"),
             "python": ("d", "the model code (the plain-Python loop's time per step)",
                        "the FMI path (pythonfmu, shim, GIL) and the kernel's loop")}


@dataclass
class KernelSplit:
    """A loop's time per base step [us] with the C kernel: the total (median of the runs), inside the
    kernel's calls, and the reference way's time per step (the FMUs' own work)."""

    loop: str  # "c": the all-C loop; "python": the Python FMUs
    steps: int = 0
    total_us: float = 0.0
    inside_us: float = 0.0
    fastest_us: float = 0.0
    blocks: int = 0  # kernel calls per run
    reference_us: float | None = None
    error: str | None = None

    @property
    def python_us(self) -> float:
        return self.total_us - self.inside_us

    def lines(self) -> list[str]:
        way = LOOPS[self.loop]
        if self.error:
            return [f"where {way}'s time goes: not measured: {self.error}"]
        lines = [f"where {way}'s {self.total_us:.2f} us per 1 ms step go (median of the runs, fastest "
                 f"{self.fastest_us:.2f}; {self.blocks} kernel call(s) a run, timed around each):",
                 f"  in the C kernel {self.inside_us:7.2f} us ({self.inside_us / self.total_us:.0%})"]
        if self.reference_us is not None:
            letter, what, beyond = REFERENCE[self.loop]
            rest = self.inside_us - self.reference_us
            lines[-1] += f": {what} {self.reference_us:.2f} us ({letter}), {beyond} {rest:.2f} us"
        lines.append(f"  in Python      {self.python_us:7.2f} us ({self.python_us / self.total_us:.0%}): the "
                     "kernel's plan, each block's input samples and rows, the master between blocks")
        return lines


def _child(loop: str, fmu_dir: str, repeat: int) -> None:
    """`repeat` runs of the loop with the C kernel after a warm-up, every kernel call timed; one JSON line."""
    from cosim.master import kernel

    from .bench import SCENARIO, _loop
    from .bench_c import load_c_loop
    from .scenarios import load_scenario

    try:
        library = kernel.load()
        inner = library.cosim_kernel_run
        spent = [0, 0]  # ns inside, calls

        def timed(*args):
            t0 = time.perf_counter_ns()
            status = inner(*args)
            spent[0] += time.perf_counter_ns() - t0
            spent[1] += 1
            return status

        library.cosim_kernel_run = timed
        scenario = load_scenario(SCENARIO)
        steps = round(scenario.stop_time / 1e-3)
        totals, insides, blocks = [], [], 0
        loaded = load_c_loop(Path(fmu_dir)) if loop == "c" else _loop(Path(fmu_dir), "python")
        with loaded as system:
            for k in range(repeat + 1):
                spent[:] = [0, 0]
                result = system.run(scenario.stop_time, inputs={"position_ref": scenario.reference},
                                    record=["position"], kernel="c")
                if result.kernel != "c" or not spent[1]:
                    raise RuntimeError(f"the run did not call cosim_kernel_run (kernel {result.kernel})")
                if k:  # the first run warms up
                    totals.append(result.wall_time / steps * 1e6)
                    insides.append(spent[0] / 1e3 / steps)
                    blocks = spent[1]
        record = {"steps": steps, "total_us": statistics.median(totals),
                  "inside_us": statistics.median(insides), "fastest_us": min(totals), "blocks": blocks}
    except Exception as exc:  # noqa: BLE001 - reported by the parent
        record = {"error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
    sys.stdout.write(json.dumps(record) + "\n")
    sys.stdout.flush()
    os._exit(0)  # no interpreter teardown with FMUs loaded


def measure_kernel_split(loop: str, fmu_dir: Path, repeat: int = 10, reference: float | None = None,
                         timeout: float = 600.0) -> KernelSplit:
    """The split of `loop` ("c": the all-C loop, "python": the Python FMUs) in a child process;
    `reference`: the reference way's median [s per simulated s] (h or d), for the FMUs' own share."""
    cmd = [sys.executable, "-m", "clutch_fmu.studies.bench_kernel", loop, str(fmu_dir), str(repeat)]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return KernelSplit(loop, error=f"no end within {timeout:g} s")
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if not lines:
        tail = " | ".join(done.stderr.strip().splitlines()[-3:])
        return KernelSplit(loop, error=f"the child process failed (exit {done.returncode}): {tail}")
    record = json.loads(lines[-1])
    if "error" in record:
        return KernelSplit(loop, error=record["error"])
    return KernelSplit(loop, **record, reference_us=None if reference is None else reference * 1e3)


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] in LOOPS:
        _child(sys.argv[1], sys.argv[2], int(sys.argv[3]))
    sys.exit("usage: python -m clutch_fmu.studies.bench_kernel c|python FMU_DIR REPEAT (run by `bench`)")
