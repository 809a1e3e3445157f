"""Where the C kernel's time goes (`clutch-fmu bench`, ways i and j): the clutch loop's runs through the
master with `kernel="c"`, in a child process, with the parts of a run timed by time.perf_counter_ns
around them (each happens once or a few times a run, so the timing adds nothing measurable):

    plan      building the kernel's plan (`cosim.master.kernel.KernelLoop`)
    inputs    sampling the system inputs of each block (`KernelLoop._sample`: the scenario's reference,
              a held Signal, `Signal.values_at` for the block's times)
    kernel    the C loop (`cosim_kernel_run`, a block of base steps each call): the FMUs' own work and
              the kernel's exchange, factors, finite checks and recorded rows
    rows      each block's rows to the recorder (`Recorder.write_rows`)
    rest      the rest of the run's stepping time: the first exchange and the master between blocks

The FMUs' own share of `kernel` comes from a reference run in the same child, taking turns with the
kernel's runs (a slow spell of the machine falls on both): for the all-C loop the C host (h: the same
FMU calls from C, `bench_c.way_c_host`), for the Python FMUs the plain-Python loop (d: the same model code
without FMI), so that `kernel - d` is the FMI path (pythonfmu, the status shim, the GIL) and the C loop.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

LOOPS = {"c": "j", "python": "i"}  # the loop's FMUs -> its way's letter in the bench
REFERENCE = {"c": ("h", "the FMUs' own work (the C host's time per step)", "the kernel's loop"),
             "python": ("d", "the model code (the plain-Python loop's time per step)",
                        "the FMI path (pythonfmu, shim, GIL) and the kernel's loop")}
PARTS = ("plan", "inputs", "kernel", "rows")  # and "rest", each run's total less these
WHAT = {"plan": "building the kernel's plan", "inputs": "sampling the inputs (the held reference)",
        "rows": "the blocks' rows to the recorder", "rest": "the first exchange, the master between blocks"}


@dataclass
class KernelSplit:
    """A loop's time per base step [us] with the C kernel: the total and its parts (medians of the runs:
    their sum is not the total's median), and the reference way's time per step measured beside it (the
    FMUs' own work)."""

    loop: str  # "c": the all-C loop; "python": the Python FMUs
    steps: int = 0
    total_us: float = 0.0
    parts_us: dict = field(default_factory=dict)  # PARTS and "rest" -> us per step (medians of the runs)
    fastest_us: float = 0.0
    blocks: int = 0  # kernel calls per run
    reference_us: float | None = None
    error: str | None = None

    def lines(self) -> list[str]:
        way = LOOPS[self.loop]
        if self.error:
            return [f"where {way}'s time goes: not measured: {self.error}"]
        total = self.total_us
        kernel = self.parts_us["kernel"]
        letter, what, beyond = REFERENCE[self.loop]
        lines = [f"where {way}'s {total:.2f} us per 1 ms step go (median of the runs, fastest "
                 f"{self.fastest_us:.2f}; {self.blocks} kernel call(s) a run, each part timed around it):",
                 f"  in the C kernel {kernel:7.2f} us ({kernel / total:.0%}): {what} "
                 f"{self.reference_us:.2f} us ({letter}, measured beside it), {beyond} "
                 f"{kernel - self.reference_us:.2f} us"]
        for part in ("plan", "inputs", "rows", "rest"):
            us = self.parts_us[part]
            lines.append(f"  Python {part:8} {us:7.2f} us ({us / total:.0%}): {WHAT[part]}")
        return lines


def _timers() -> dict[str, int]:
    """Wrap the parts of a kernel run (module docstring) with timers: {part: ns} they add to."""
    from cosim.master import kernel
    from cosim.master.recorder import Recorder

    spent = dict.fromkeys(PARTS, 0)
    spent["calls"] = 0
    now = time.perf_counter_ns

    def timed(inner, part: str):
        def wrapper(*args, **kwargs):
            t0 = now()
            try:
                return inner(*args, **kwargs)
            finally:
                spent[part] += now() - t0
                spent["calls"] += part == "kernel"
        return wrapper

    library = kernel.load()
    library.cosim_kernel_run = timed(library.cosim_kernel_run, "kernel")
    kernel.KernelLoop.__init__ = timed(kernel.KernelLoop.__init__, "plan")
    kernel.KernelLoop._sample = timed(kernel.KernelLoop._sample, "inputs")
    Recorder.write_rows = timed(Recorder.write_rows, "rows")
    return spent


def _child(loop: str, fmu_dir: str, repeat: int) -> None:
    """`repeat` runs of the loop with the C kernel after a warm-up, each part timed, taking turns with
    the reference way's repetitions; one JSON line."""
    from . import bench_c
    from .closed_loop import timed_repetitions
    from .experiment import load_loop
    from .scenarios import load_scenario

    try:
        spent = _timers()
        scenario = load_scenario(bench_c.SCENARIO)
        steps = round(scenario.stop_time / 1e-3)
        folder = Path(fmu_dir)
        reference = bench_c.way_c_host(folder) if loop == "c" else timed_repetitions(bench_c.SCENARIO)
        totals, parts, references = [], {part: [] for part in (*PARTS, "rest")}, []
        loaded = bench_c.load_c_loop(folder) if loop == "c" else load_loop("default", folder)
        with loaded as system:
            for k in range(repeat + 1):
                spent.update(dict.fromkeys(spent, 0))
                result = system.run(scenario.stop_time, inputs={"position_ref": scenario.input_signal},
                                    record=["position"], kernel="c")
                if result.kernel != "c" or not spent["calls"]:
                    raise RuntimeError(f"the run did not call cosim_kernel_run (kernel {result.kernel})")
                wall = next(reference)[0]  # s per simulated s
                if k:  # the first of each warms up
                    totals.append(result.wall_time / steps * 1e6)
                    for part in PARTS:
                        parts[part].append(spent[part] / 1e3 / steps)
                    parts["rest"].append(totals[-1] - sum(parts[part][-1] for part in PARTS))
                    references.append(wall * 1e3)
        record = {"steps": steps, "total_us": statistics.median(totals),
                  "parts_us": {part: statistics.median(v) for part, v in parts.items()},
                  "fastest_us": min(totals), "blocks": spent["calls"],
                  "reference_us": statistics.median(references)}
    except Exception as exc:  # noqa: BLE001 - reported by the parent
        record = {"error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
    sys.stdout.write(json.dumps(record) + "\n")
    sys.stdout.flush()
    os._exit(0)  # no interpreter teardown with FMUs loaded


def measure_kernel_split(loop: str, fmu_dir: Path, repeat: int = 10, timeout: float = 600.0) -> KernelSplit:
    """The split of `loop` ("c": the all-C loop, "python": the Python FMUs) in a child process."""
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
    return KernelSplit(loop, **record)


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] in LOOPS:
        _child(sys.argv[1], sys.argv[2], int(sys.argv[3]))
    sys.exit("usage: python -m clutch_fmu.studies.bench_kernel c|python FMU_DIR REPEAT (run by `bench`)")
