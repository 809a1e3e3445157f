"""The recording in bounded memory: with `keep_data=False` the rows only go to the CSV (none held), kept
rows land in a float64 buffer that grows in chunks and give what the list of row tuples gave, bit for
bit, and a run that would record nowhere is refused."""

from __future__ import annotations

import numpy as np
import pytest
from cosim_systems import clutch_loop

from cosim import cli
from cosim.errors import CosimError
from cosim.master import recorder as recorder_module
from cosim.master.fmu import LIVE_INSTANCES
from cosim.master.recorder import CHUNK_ROWS, Recorder
from cosim.master.system import System
from cosim.results import read_array

RECORD = ["position", "Controller.u", "Plant.current"]


def reference(t: float) -> float:
    return 0.006 if t >= 0.02 - 1e-12 else 0.001


@pytest.fixture
def loop_file(tmp_path, fmu_dir):
    path = tmp_path / "loop.ssd"
    path.write_text(clutch_loop(fmu_dir))
    return path


@pytest.fixture
def spied(monkeypatch):
    """Each Recorder's rows as the old recorder held them (a list of tuples), and the recorders."""
    seen: list[tuple[Recorder, list[tuple]]] = []
    original_init, original_write, original_rows = Recorder.__init__, Recorder.write, Recorder.write_rows

    def init(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        seen.append((self, []))

    def write(self, time, values):
        next(rows for r, rows in seen if r is self).append((time, *values))
        original_write(self, time, values)

    def write_rows(self, block):  # the C kernel's blocks, row by row
        next(rows for r, rows in seen if r is self).extend(tuple(row) for row in block.tolist())
        original_rows(self, block)

    monkeypatch.setattr(Recorder, "__init__", init)
    monkeypatch.setattr(Recorder, "write", write)
    monkeypatch.setattr(Recorder, "write_rows", write_rows)
    return seen


def old_array(recorder: Recorder, rows: list[tuple]) -> np.ndarray:
    """What the recorder returned before: the row tuples as one structured array."""
    return np.array(rows, dtype=recorder.dtype)


def test_kept_rows_are_the_tuple_rows_bit_for_bit_across_chunks(loop_file, tmp_path, monkeypatch, spied):
    monkeypatch.setattr(recorder_module, "CHUNK_ROWS", 7)  # 61 rows: 8 chunks + 5, 5 buffer sizes
    with System.load(loop_file) as system:
        result = system.run(0.06, inputs={"position_ref": reference}, record=RECORD, out=tmp_path / "r.csv")
    recorder, rows = spied[0]
    expected = old_array(recorder, rows)
    assert len(rows) == 61 and result.rows == 61 and result.last_time == 0.06
    assert result.data.dtype == expected.dtype and result.data.dtype.names == ("time", *RECORD)
    assert result.data.tobytes() == expected.tobytes()
    assert read_array(tmp_path / "r.csv").tobytes() == expected.tobytes()
    assert len(recorder.buffer) == 0 and recorder.pending == []  # handed over, not held twice


def test_recorder_chunks_and_integer_values_match_the_tuple_array(tmp_path):
    """More rows than two chunks, with Integer (numpy int32) and Boolean values among the Reals."""
    rng = np.random.default_rng(5)
    recorder = Recorder(["x", "n", "flag"])
    rows = []
    count = 2 * CHUNK_ROWS + 123
    for k, (x, n) in enumerate(zip(rng.normal(size=count), rng.integers(-2**31, 2**31 - 1, count,
                                                                             dtype=np.int32), strict=True)):
        values = [float(x) * 1e300 if k % 97 == 0 else float(x), n, bool(k % 2)]
        rows.append((k * 1e-3, *values))
        recorder.write(k * 1e-3, values)
    data = recorder.close()
    expected = np.array(rows, dtype=recorder.dtype)
    assert data.dtype == expected.dtype and data.tobytes() == expected.tobytes()
    assert recorder.count == count and recorder.last_time == (count - 1) * 1e-3
    assert recorder.close() is data  # closing twice gives the same array


def test_not_kept_no_rows_in_memory_and_the_csv_holds_them_all(loop_file, tmp_path, spied):
    with System.load(loop_file) as system:
        kept = system.run(0.05, inputs={"position_ref": reference}, record=RECORD, out=tmp_path / "kept.csv")
        streamed = system.run(0.05, inputs={"position_ref": reference}, record=RECORD,
                              out=tmp_path / "streamed.csv", keep_data=False)
    recorder = spied[1][0]
    assert recorder.count == 51 and recorder.pending == [] and recorder.stored == 0
    assert len(recorder.buffer) == 0
    assert len(streamed.data) == 0 and streamed.data.dtype == kept.data.dtype
    assert streamed.rows == kept.rows == len(kept.data) == 51
    assert streamed.last_time == kept.last_time == kept.data["time"][-1] == 0.05
    assert streamed.steps == kept.steps
    assert read_array(tmp_path / "streamed.csv").tobytes() == kept.data.tobytes()
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "kept.csv").read_bytes()


def test_not_kept_without_a_csv_is_refused(loop_file, tmp_path):
    with System.load(loop_file) as system, pytest.raises(CosimError) as caught:
        system.run(0.05, inputs={"position_ref": reference}, keep_data=False)
    assert str(caught.value) == ("nothing would be recorded: keep_data=False needs out, a CSV to stream the "
                                 "rows into")
    assert not LIVE_INSTANCES and list(tmp_path.iterdir()) == [loop_file]


def test_cosim_run_keeps_no_rows_and_prints_the_summary(loop_file, tmp_path, capsys, spied):
    out, signal = tmp_path / "run.csv", tmp_path / "ref.csv"
    signal.write_text("time,position_ref\n0,0.001\n0.02,0.006\n")
    status = cli.main(["run", str(loop_file), "--in-process", "--stop-time", "0.03", "--input", str(signal),
                       "--record", *RECORD, "--out", str(out)])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    recorder = spied[0][0]
    assert not recorder.keep and recorder.stored == 0 and recorder.pending == []
    line = captured.out.strip()
    assert line.startswith(f"{loop_file}: 30 steps to t = 0.03 s in "), line
    assert line.endswith(f"; 31 rows -> {out}"), line
    assert len(read_array(out)) == 31
