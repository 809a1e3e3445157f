"""`--kernel c|python` on the command lines: `cosim run` writes the same CSV either way and names the
loop that ran; a bad value is refused by argparse in one line; `clutch-fmu run --kernel` reaches
`System.run` (an invalid $COSIM_KERNEL, which the default would read, is then never consulted)."""

from __future__ import annotations

import pytest
from typed_systems import SIGNALS, element, link, ssd, typed_connector

from clutch_fmu import cli as clutch_cli
from clutch_fmu.c_fmus.build import build_c_fmu
from cosim import cli
from cosim.master import kernel as kernel_module


@pytest.fixture(scope="module")
def chain_file(tmp_path_factory):
    """System inputs b (Boolean), k (Integer), x (Real, m) -> A -> B (the Signals C FMU, 10 ms), with an
    input CSV of all three, linear in x."""
    folder = tmp_path_factory.mktemp("kernel_cli")
    fmu = build_c_fmu(SIGNALS, folder)
    path = folder / "chain.ssd"
    path.write_text(ssd(
        [typed_connector("b", "input", "Boolean"), typed_connector("k", "input", "Integer"),
         typed_connector("x", "input", "Real", "m")],
        [element("A", fmu, []), element("B", fmu, [])],
        [link(".b", "A.b_in"), link(".k", "A.k_in"), link(".x", "A.x_in"), link("A.b_not", "B.b_in"),
         link("A.k_twice", "B.k_in"), link("A.x_out", "B.x_in")]), encoding="utf-8")
    inputs = folder / "inputs.csv"
    inputs.write_text("time,b,k,x\n0,0,1,0.0\n0.05,1,3,0.25\n0.2,0,-2,-0.5\n", encoding="utf-8")
    return path, inputs


def run(capsys, chain_file, out, *options: str) -> tuple[str, str]:
    path, inputs = chain_file
    status = cli.main(["run", str(path), "--stop-time", "0.3", "--input", str(inputs), "--interpolation",
                       "linear", "--record", "B.k_twice", "B.b_not", "B.x_out", "A.x_out", "--start",
                       "A.gain=2.5", "--out", str(out), *options])
    printed = capsys.readouterr()
    assert status == 0, printed.err
    return out.read_text(encoding="utf-8"), printed.out


@pytest.mark.skipif(kernel_module.available() is not None, reason=f"C kernel: {kernel_module.available()}")
def test_cosim_run_writes_the_same_csv_with_either_kernel(tmp_path, chain_file, capsys):
    for kernel in ("python", "c"):
        (tmp_path / kernel).mkdir()
    python, said_python = run(capsys, chain_file, tmp_path / "python" / "out.csv", "--kernel", "python",
                              "--in-process")
    c, said_c = run(capsys, chain_file, tmp_path / "c" / "out.csv", "--kernel", "c")  # the supervised child
    assert c == python
    assert len(c.splitlines()) == 32 and c.splitlines()[0] == "time,B.k_twice,B.b_not,B.x_out,A.x_out"
    assert len({line.split(",")[3] for line in c.splitlines()[1:]}) > 15  # x interpolated to 0.2 s, not held
    assert "(kernel python); 31 rows" in said_python and "(kernel c); 31 rows" in said_c
    assert (tmp_path / "c" / "out.json").read_text() == (tmp_path / "python" / "out.json").read_text()


def test_a_bad_kernel_is_refused_in_one_line(tmp_path, chain_file, capsys):
    path, _ = chain_file
    status = cli.main(["run", str(path), "--kernel", "fortran", "--out", str(tmp_path / "x.csv")])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1
    assert err.startswith("cosim: error: argument --kernel: invalid choice: 'fortran' (choose from 'c', "
                          "'python')")
    assert not (tmp_path / "x.csv").exists()
    assert clutch_cli.main(["run", "--kernel", "C"]) == 2
    assert "argument --kernel: invalid choice: 'C'" in capsys.readouterr().err


@pytest.mark.skipif(kernel_module.available() is not None, reason=f"C kernel: {kernel_module.available()}")
def test_clutch_fmu_run_passes_the_kernel_to_the_master(fmu_dir, tmp_path, monkeypatch, capsys):
    """With $COSIM_KERNEL invalid the master's default refuses to run; `--kernel c` and `--kernel python`
    are given to System.run, which then does not read it: both runs succeed, with the same results."""
    monkeypatch.setenv(kernel_module.ENVIRONMENT, "fortran")
    common = ["run", "step-1-11", "--all-c", "--fmus", str(fmu_dir), "--in-process"]
    assert clutch_cli.main([*common, "--out", str(tmp_path / "default")]) == 2  # refused: a bad setting
    assert "$COSIM_KERNEL='fortran'" in capsys.readouterr().err
    tables = {}
    for kernel in ("c", "python"):
        out = tmp_path / kernel
        assert clutch_cli.main([*common, "--kernel", kernel, "--out", str(out)]) == 0, capsys.readouterr().err
        tables[kernel] = (out / "results.csv").read_text(encoding="utf-8")
    assert tables["c"] == tables["python"] and len(tables["c"].splitlines()) > 100
