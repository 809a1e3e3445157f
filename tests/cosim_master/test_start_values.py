"""Start values, parameters and the start time from outside: `cosim run SYS --start UNIT.VARIABLE=VALUE`
(repeatable, read strictly as the variable's type), `--parameters FILE.ssv` (the top system's SSP names),
`--start-time`, and the same through `System.start_values`, `System.parameters_file` and
`System.run(start_time=...)`. Answers: the Signals test FMU alone through fmpy with the same values."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from fmpy import simulate_fmu
from typed_systems import SIGNALS, element, ssd

from clutch_fmu.c_fmus.build import build_c_fmu
from cosim import cli
from cosim.errors import CosimError
from cosim.master.system import System

OUTPUTS = ["x_out", "k_twice", "b_not", "count", "ticks"]


@pytest.fixture(scope="module")
def signals_fmu(tmp_path_factory) -> Path:
    return build_c_fmu(SIGNALS, tmp_path_factory.mktemp("signals"))


@pytest.fixture
def single(tmp_path, signals_fmu) -> Path:
    path = tmp_path / "single.ssd"
    path.write_text(ssd([], [element("A", signals_fmu, [])], []), encoding="utf-8")
    return path


def read_rows(path: Path) -> dict[str, list[float]]:
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    return {name: [float(row[i]) for row in rows[1:]] for i, name in enumerate(rows[0])}


def fmpy_rows(fmu: Path, start_values: dict, start: float, stop: float) -> dict[str, list[float]]:
    result = simulate_fmu(str(fmu), start_time=start, stop_time=stop, step_size=0.01, output_interval=0.01,
                          start_values=start_values, output=OUTPUTS)
    return {"time": list(result["time"]), **{n: [float(v) for v in result[n]] for n in OUTPUTS}}


def test_cli_start_values_parameters_file_and_start_time_match_fmpy(tmp_path, single, signals_fmu, capsys):
    ssv = tmp_path / "values.ssv"
    ssv.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet version="1.0" name="values" '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">'
        '<ssv:Parameters><ssv:Parameter name="A.gain"><ssv:Real value="7.0"/></ssv:Parameter>'
        '<ssv:Parameter name="A.k_offset"><ssv:Integer value="5"/></ssv:Parameter>'
        '<ssv:Parameter name="A.x_in"><ssv:Real value="250" unit="mm"/></ssv:Parameter>'
        "</ssv:Parameters><ssv:Units><ssc:Unit "
        'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
        'name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit></ssv:Units></ssv:ParameterSet>\n',
        encoding="utf-8")
    out = tmp_path / "out.csv"
    record = [f"A.{n}" for n in OUTPUTS]
    status = cli.main(["run", str(single), "--start-time", "0.5", "--stop-time", "0.55",
                       "--parameters", str(ssv),
                       "--start", "A.gain=3", "--start", "A.k_in=4", "--start", "A.b_in=1",
                       "--record", *record, "--out", str(out)])
    assert status == 0, capsys.readouterr().err
    rows = read_rows(out)
    # --start A.gain=3 wins over the file's 7; A.x_in = 250 mm = 0.25 m, k_offset 5 from the file
    expected = fmpy_rows(signals_fmu, {"gain": 3.0, "k_offset": 5, "x_in": 0.25, "k_in": 4, "b_in": True},
                         0.5, 0.55)
    assert rows["time"] == pytest.approx([0.5, 0.51, 0.52, 0.53, 0.54, 0.55])
    assert rows["time"] == pytest.approx(expected["time"])
    for name in OUTPUTS:
        assert rows[f"A.{name}"] == expected[name], name
    assert rows["A.x_out"][0] == 0.75 and rows["A.k_twice"][0] == 13.0 and rows["A.b_not"][0] == 0.0
    assert rows["A.count"] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_python_api_start_time_and_values(single, signals_fmu):
    with System.load(single) as system:
        values = system.start_values({"A.gain": "2.5", "A.k_offset": 2, "A.b_in": "false"})
        assert values == {"A": {"gain": 2.5, "k_offset": 2, "b_in": False}}
        result = system.run(1.03, start_time=1.0, start_values=values,
                            record=["A.x_out", "A.ticks", "A.b_not"])
        again = system.run(0.02, start_values={"A": {"x_in": 1.0}}, record=["A.x_out", "A.ticks"])
    assert result.data["time"] == pytest.approx([1.0, 1.01, 1.02, 1.03])
    assert list(result.data["A.ticks"]) == [0, 1, 2, 3]
    assert list(result.data["A.b_not"]) == [1, 1, 1, 1]
    assert list(again.data["time"]) == pytest.approx([0.0, 0.01, 0.02])  # the plan's own start again
    assert list(again.data["A.x_out"]) == [1.0, 1.0, 1.0]  # the FMU's gain 1 (no start values kept)


@pytest.mark.parametrize(
    ("item", "reason"),
    [
        ("A.k_offset=1.5", "--start A.k_offset: '1.5' is not an Integer (a whole number)"),
        ("A.b_in=yes", "--start A.b_in: 'yes' is not a Boolean (true, false, 1 or 0)"),
        ("A.gain=fast", "--start A.gain: 'fast' is not a number"),
        ("A.gain=nan", "--start A.gain: 'nan' is not a finite number"),
        ("A.gian=1", "--start A.gian: no unit variable of that name (units: A)"),
        ("B.gain=1", "--start B.gain: no unit variable of that name (units: A)"),
        ("A.x_out=1", "--start A.x_out: 'A.x_out' is output without a start value to set"),
        ("A.gain", "--start expects UNIT.VARIABLE=VALUE, got 'A.gain'"),
    ],
    ids=["integer", "boolean", "real", "nan", "variable", "unit", "output", "no-value"],
)
def test_a_bad_start_value_is_one_line(tmp_path, single, capsys, item, reason):
    out = tmp_path / "out.csv"
    status = cli.main(["run", str(single), "--stop-time", "0.02", "--start", item, "--out", str(out)])
    err = capsys.readouterr().err
    assert status == 2 and err == f"cosim: error: {reason}\n"
    assert not out.exists()


def test_start_time_not_in_whole_nanoseconds(single):
    with System.load(single) as system, pytest.raises(CosimError) as info:
        system.run(1.0, start_time=0.1234567891)
    assert str(info.value) == "start time 0.1234567891 s is not a whole number of nanoseconds"
