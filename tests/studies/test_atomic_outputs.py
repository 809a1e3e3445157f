"""Two runs into one folder never mix, and a run killed midway leaves no half-written final file."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from cosim.atomic import output_lock

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = "step-11-12"
FILES = ("figure.png", "metrics.json", "results.csv", "results.json")
RUN = "import sys; from clutch_fmu.cli import main; sys.exit(main(sys.argv[1:]))"


def clutch_fmu(*args: str, prelude: str = "") -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", prelude + RUN, *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run_args(fmu_dir: Path, out: Path) -> list[str]:
    return ["run", SCENARIO, "--fmus", str(fmu_dir), "--out", str(out)]


def contents(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name != ".lock"}


def finish(proc: subprocess.Popen) -> tuple[int, str]:
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def test_two_runs_into_one_folder_one_wins_and_its_files_are_whole(fmu_dir, tmp_path):
    lone = tmp_path / "lone"
    status, err = finish(clutch_fmu(*run_args(fmu_dir, lone)))
    assert status == 0, err
    expected = contents(lone)
    assert sorted(expected) == sorted(FILES)

    shared = tmp_path / "shared"
    first, second = (clutch_fmu(*run_args(fmu_dir, shared)) for _ in range(2))
    outcomes = [finish(first), finish(second)]
    # they overlap (one exits 2) unless the machine ran them one after the other (both 0): either way
    # the folder holds one run's files whole (the refusal itself: the locked-folder test below)
    assert sorted(s for s, _ in outcomes) in ([0, 2], [0, 0]), outcomes
    for loser in [err for s, err in outcomes if s == 2]:
        assert loser.strip().startswith(f"clutch-fmu: error: {shared} is in use by another run (pid ")
        assert len(loser.strip().splitlines()) == 1
    assert contents(shared) == expected  # exactly one run's files, nothing mixed in


def test_a_run_into_a_locked_folder_fails_at_once_and_writes_nothing(fmu_dir, tmp_path):
    out = tmp_path / "out"
    with output_lock(out):
        status, err = finish(clutch_fmu(*run_args(fmu_dir, out)))
        assert status == 2
        assert err.strip() == f"clutch-fmu: error: {out} is in use by another run (pid {os.getpid()})"
        assert contents(out) == {}
    status, err = finish(clutch_fmu(*run_args(fmu_dir, out)))  # released: the next run writes
    assert status == 0, err
    assert sorted(contents(out)) == sorted(FILES)


KILL_IN_SAVEFIG = """\
import os, signal
import matplotlib.figure
_save = matplotlib.figure.Figure.savefig
def _dying(self, fname, **kw):
    _save(self, fname, **kw)
    with open(fname, "r+b") as f:
        f.truncate(os.path.getsize(fname) // 2)   # half a PNG on disk,
    os.kill(os.getpid(), signal.SIGKILL)          # and the run killed while writing it
matplotlib.figure.Figure.savefig = _dying
"""


def test_a_run_killed_while_writing_leaves_the_old_files_whole(fmu_dir, tmp_path):
    out = tmp_path / "out"
    status, err = finish(clutch_fmu(*run_args(fmu_dir, out)))
    assert status == 0, err
    before = contents(out)
    status, _ = finish(clutch_fmu(*run_args(fmu_dir, out), prelude=KILL_IN_SAVEFIG))
    assert status == -9
    after = contents(out)
    assert after.pop("figure.png.partial")  # the half-written figure is only the .partial
    assert after == before  # every final file whole (the same run's, so the same bytes)


KILL_MIDSTREAM = """\
import os, signal, sys
from pathlib import Path
from cosim.master.system import System
fmus, out = Path(sys.argv[1]), Path(sys.argv[2])
def reference(t):
    if t > 0.5:
        os.kill(os.getpid(), signal.SIGKILL)
    return 0.005
with System.load(sys.argv[3], replace={"Plant": fmus / "ClutchActuator.fmu",
                                       "Controller": fmus / "TripleStepController.fmu"}) as system:
    system.run(1.0, inputs={"position_ref": reference}, record=["position"], record_interval=1e-3,
               out=out)
"""


def test_a_streamed_csv_killed_midway_is_only_partial(fmu_dir, tmp_path):
    out = tmp_path / "loop.csv"
    proc = subprocess.run([sys.executable, "-c", KILL_MIDSTREAM, str(fmu_dir), str(out),
                           str(ROOT / "models" / "systems" / "clutch_loop.ssd")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == -9, proc.stderr
    assert not out.exists()
    lines = (tmp_path / "loop.csv.partial").read_text().splitlines()
    assert lines[0] == "time,position" and len(lines) > 1
    assert (tmp_path / "loop.json").exists()
