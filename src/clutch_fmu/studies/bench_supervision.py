"""What supervision costs (`clutch-fmu bench --supervision`): `clutch-fmu run` end to end, each a fresh
process as a user starts it, supervised (the loop in a child, `cosim.supervisor`) and `--in-process`,
taken in turn (s, i, s, i, ...) so a slow spell of the shared machine falls on both alike; the medians
and the overhead in percent. Nothing is asserted: the numbers are printed and returned.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

SCENARIO = "step-0-10-11-0"


@dataclass(frozen=True)
class SupervisionCost:
    """Wall seconds of each `clutch-fmu run`, supervised and in-process."""

    supervised: list[float]
    in_process: list[float]

    @property
    def overhead(self) -> float:
        """Median supervised over median in-process, minus 1 (0.02: 2 % slower)."""
        return statistics.median(self.supervised) / statistics.median(self.in_process) - 1.0

    def line(self) -> str:
        supervised, in_process = statistics.median(self.supervised), statistics.median(self.in_process)
        return (f"supervision: clutch-fmu run {SCENARIO} end to end {supervised:.3f} s supervised, "
                f"{in_process:.3f} s in-process (median of {len(self.supervised)}): overhead "
                f"{self.overhead:+.1%} (aim < 5 %)")


def _run_once(fmu_dir: Path, out: Path, in_process: bool) -> float:
    command = [sys.executable, "-c", "import sys; from clutch_fmu.cli import main; sys.exit(main())",
               "run", SCENARIO, "--fmus", str(fmu_dir), "--out", str(out)]
    start = time.perf_counter()
    done = subprocess.run(command + (["--in-process"] if in_process else []), capture_output=True, text=True,
                          check=False)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or [f"exit status {done.returncode}"])[-1]
        raise RuntimeError(f"bench --supervision: clutch-fmu run failed: {last}")
    return wall


def measure_supervision(fmu_dir: Path, repeat: int = 5) -> SupervisionCost:
    """`repeat` runs each way, in turn, after one warm-up run of each (caches, the built FMUs)."""
    supervised, in_process = [], []
    with tempfile.TemporaryDirectory(prefix="bench-supervision-") as folder:
        out = Path(folder) / "out"
        _run_once(fmu_dir, out, False)
        _run_once(fmu_dir, out, True)
        for _ in range(max(repeat, 1)):
            supervised.append(_run_once(fmu_dir, out, False))
            in_process.append(_run_once(fmu_dir, out, True))
    return SupervisionCost(supervised, in_process)
