"""Several processes writing one FMU archive at once (two sweep or test workers finding the same FMU
stale): each writes aside into a file of its own and moves it in, so every writer succeeds and the
archive left is whole and the same as one writer's."""

from __future__ import annotations

import hashlib
import subprocess
import sys
import zipfile
from pathlib import Path

WRITERS = 4
# each writer waits for the go file, then writes 6 MB of seeded random (incompressible) entries:
# long enough that the writes overlap in time
WRITER = """
import sys, time
from pathlib import Path
import numpy as np
from clutch_fmu.fmi_export.archive import write_archive
files = {f"resources/block{k}.bin": np.random.default_rng(k).bytes(1 << 20) for k in range(6)}
go = Path(sys.argv[2])
while not go.exists():
    time.sleep(0.002)
write_archive(Path(sys.argv[1]), files)
"""


def test_writers_at_once_leave_one_whole_archive(tmp_path):
    target = tmp_path / "Model.fmu"
    go = tmp_path / "go"
    children = [subprocess.Popen([sys.executable, "-c", WRITER, str(target), str(go)],
                                 stderr=subprocess.PIPE, text=True) for _ in range(WRITERS)]
    go.touch()
    errors = [child.communicate(timeout=120)[1] for child in children]
    assert [child.returncode for child in children] == [0] * WRITERS, errors
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Model.fmu", "go"]  # no part file left
    with zipfile.ZipFile(target) as archive:
        assert archive.testzip() is None
        names = archive.namelist()
    assert len(names) == 6

    alone = tmp_path / "alone"
    alone.mkdir()
    single = subprocess.run([sys.executable, "-c", WRITER, str(alone / "Model.fmu"), str(go)], check=True)
    assert single.returncode == 0
    assert _digest(target) == _digest(alone / "Model.fmu")  # reproducible: every writer wrote these bytes


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()
