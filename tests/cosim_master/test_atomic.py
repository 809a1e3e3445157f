"""cosim.atomic: files appear complete or not at all; an output folder's lock keeps two runs apart."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from cosim import exits
from cosim.atomic import OutputInUse, atomic_path, atomic_write_text, output_lock, partial_path
from cosim.cli import main as cosim_main
from cosim.results import Column, TableWriter


def test_a_file_is_renamed_into_place_only_when_complete(tmp_path):
    target = tmp_path / "sub" / "a.txt"
    atomic_write_text(target, "new\n")
    assert target.read_text() == "new\n"
    assert not partial_path(target).exists()
    with pytest.raises(RuntimeError), atomic_path(target) as partial:
        partial.write_text("half")
        raise RuntimeError("the writer failed")
    assert target.read_text() == "new\n"  # the old file stays whole
    assert not partial_path(target).exists()  # and the half-written one is gone
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.txt"]


def test_a_streamed_table_is_only_partial_until_closed(tmp_path):
    path = tmp_path / "t.csv"
    table = TableWriter(path, [Column("time", "s"), Column("x")])
    table.write_numbers((0.0, 1.0))
    assert not path.exists() and partial_path(path).exists()
    assert (tmp_path / "t.json").exists()  # the sidecar is written (whole) when the table opens
    table.close()
    table.close()  # a second close is harmless
    assert path.read_text() == "time,x\n0.0,1.0\n"
    assert not partial_path(path).exists()


def test_a_locked_folder_refuses_a_second_run_and_is_released_after(tmp_path):
    out = tmp_path / "out"
    with output_lock(out):
        with pytest.raises(OutputInUse, match=rf"{out} is in use by another run \(pid {os.getpid()}\)"):
            with output_lock(out):
                pass
        held = subprocess.run([sys.executable, "-c", (
            "import sys; from cosim.atomic import output_lock, OutputInUse\n"
            "try:\n    output_lock(sys.argv[1]).__enter__()\n"
            "except OutputInUse as e:\n    print(e); sys.exit(2)\n"), str(out)],
            capture_output=True, text=True, timeout=60)
        assert held.returncode == 2, held.stderr
        assert held.stdout.strip() == f"{out} is in use by another run (pid {os.getpid()})"
    with pytest.raises(ValueError), output_lock(out):
        raise ValueError("the run failed")
    with output_lock(out):  # released after a failure too
        pass
    assert not out.exists()  # the lock file and the folder the lock made are gone (nothing was written)
    with output_lock(out):
        (out / "kept.txt").write_text("")
    assert sorted(p.name for p in out.iterdir()) == ["kept.txt"]


def test_an_output_folder_that_is_a_file_is_one_line(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(Exception, match="not a folder"), output_lock(tmp_path / "f"):
        pass


def test_cosim_run_into_a_csv_another_run_writes_exits_2_with_one_line(tmp_path, capsys):
    out = tmp_path / "r.csv"
    with output_lock(out, file=True):
        status = cosim_main(["run", str(tmp_path / "any.ssd"), "--stop-time", "1", "--out", str(out)])
    assert status == exits.USAGE
    err = capsys.readouterr().err.strip()
    assert err == f"cosim: error: {out} is in use by another run (pid {os.getpid()})"
    assert not out.exists()
