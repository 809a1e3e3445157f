"""Every FMI 2.0 type through the master: Integer and Boolean connections exchanged with
fmi2Get/SetInteger and fmi2Get/SetBoolean at every communication point (system inputs and outputs of
those types too), recorded like Real; type mismatches all listed at load, before anything runs; an
FMU's DefaultExperiment read as numbers and used where the system file and the caller are silent.

FMUs: the Signals test model (tests/cosim_master/cfmu_signals: b_not = !b_in, k_twice = 2 k_in +
k_offset, x_out = gain x_in, count = steps taken with b_in true) whose answers are known in closed
form, and VehicleDriveline (Integer gear input, Boolean outputs) checked against fmpy driving the
single FMU with the same gear sequence.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmu_edit import with_default_experiment
from typed_systems import SIGNALS, element, link, ssd, typed_connector

from clutch_fmu.c_fmus.build import build_c_fmu
from cosim.errors import InterfaceError
from cosim.master import fmu as master_fmu
from cosim.master.system import System

H = 0.01  # the components' step [s]


@pytest.fixture(scope="module")
def signals_fmu(tmp_path_factory) -> Path:
    return build_c_fmu(SIGNALS, tmp_path_factory.mktemp("signals"))


def signals(name: str, fmu: Path, *connectors: str, step: float | None = H) -> str:
    return element(name, fmu, list(connectors), step)


def chain(fmu: Path) -> str:
    """System inputs b (Boolean), k (Integer), x (Real) -> A -> B -> system output k_out (Integer)."""
    return ssd(
        [typed_connector("b", "input", "Boolean"), typed_connector("k", "input", "Integer"),
         typed_connector("x", "input", "Real", "m"), typed_connector("k_out", "output", "Integer")],
        [signals("A", fmu), signals("B", fmu)],
        [link(".b", "A.b_in"), link(".k", "A.k_in"), link(".x", "A.x_in"),
         link("A.b_not", "B.b_in"), link("A.k_twice", "B.k_in"), link("A.x_out", "B.x_in"),
         link("B.k_twice", ".k_out")],
    )


def test_integer_and_boolean_values_cross_connections_at_every_step(tmp_path, signals_fmu):
    path = tmp_path / "chain.ssd"
    path.write_text(chain(signals_fmu), encoding="utf-8")
    record = ["B.b_not", "B.k_twice", "B.count", "A.ticks", "B.x_out", "k_out", "A.b_in"]
    with System.load(path) as system:
        assert set(record) <= set(system.recordable())
        result = system.run(
            0.1, record=record, out=tmp_path / "chain.csv",
            inputs={"b": lambda t: 1.0 if t > 0.015 else 0.0, "k": lambda t: round(100 * t),
                    "x": lambda t: t},
            start_values={"A": {"k_offset": 1, "gain": 2.0}, "B": {"k_offset": 10, "gain": 3.0}},
        )
    data = result.data
    n = np.arange(11)
    assert data["time"] == pytest.approx(n * H)
    b = (n >= 2).astype(float)
    assert list(data["A.b_in"]) == list(b)
    assert list(data["B.b_not"]) == list(b)  # not(not b)
    assert list(data["B.k_twice"]) == list(4 * n + 12)  # 2 (2 k + 1) + 10, k = n
    assert list(data["k_out"]) == list(4 * n + 12)  # an Integer system output
    assert list(data["B.count"]) == list(np.minimum(n, 2))  # B.b_in = not b: true for the first two steps
    assert list(data["A.ticks"]) == list(n)
    assert data["B.x_out"] == pytest.approx(6 * n * H, abs=1e-15)
    lines = (tmp_path / "chain.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0] == "time," + ",".join(record)
    assert lines[3].split(",")[1:4] == ["1.0", "20.0", "2.0"]  # t = 0.02: b true, 4*2 + 12, two counted


def driveline_system(fmu_dir: Path, lag: Path) -> str:
    """Lag.steps (Integer: the steps taken) drives VehicleDriveline.gear: gear n after n steps."""
    return ssd(
        [typed_connector("throttle", "input", "Real", "1")],
        [signals("Lag", lag), signals("Driveline", fmu_dir / "VehicleDriveline.fmu")],
        [link(".throttle", "Driveline.throttle"), link("Lag.steps", "Driveline.gear")],
    )


@pytest.fixture(scope="module")
def lag_fmu(tmp_path_factory) -> Path:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cfmu_lag"))
    from lag_spec import LAG

    return build_c_fmu(LAG, tmp_path_factory.mktemp("lag"))


def fmpy_driveline(fmu: Path, steps: int, names: list[str]) -> dict[str, list]:
    """VehicleDriveline alone through fmpy: gear n set before the outputs at t_n are read, then doStep."""
    md = read_model_description(str(fmu))
    refs = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="driveline")
    slave.instantiate()
    rows: dict[str, list] = {n: [] for n in names}
    try:
        slave.setupExperiment(startTime=0.0, stopTime=steps * H)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        for n in range(steps + 1):
            slave.setReal([refs["throttle"][0]], [0.3])
            slave.setInteger([refs["gear"][0]], [n])
            for name in names:
                ref, kind = refs[name]
                getter = {"Real": slave.getReal, "Integer": slave.getInteger,
                          "Boolean": slave.getBoolean}[kind]
                rows[name].append(float(getter([ref])[0]))
            if n < steps:
                slave.doStep(n * H, H)
        slave.terminate()
    finally:
        slave.freeInstance()
    return rows


def test_driveline_integer_gear_and_boolean_outputs_match_fmpy(tmp_path, fmu_dir, lag_fmu):
    """The issue's case: VehicleDriveline's Boolean outputs recorded (refused before), its Integer gear
    fed by another FMU's Integer output; the same numbers as fmpy on the single FMU."""
    path = tmp_path / "driveline.ssd"
    path.write_text(driveline_system(fmu_dir, lag_fmu), encoding="utf-8")
    names = ["gear", "clutch_locked", "engine_stalled", "vehicle_speed", "clutch_slip_speed", "engine_speed"]
    with System.load(path) as system:
        result = system.run(5 * H, inputs={"throttle": 0.3}, record=[f"Driveline.{n}" for n in names])
    expected = fmpy_driveline(fmu_dir / "VehicleDriveline.fmu", 5, names)
    assert list(result.data["Driveline.gear"]) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    for name in names:
        assert list(result.data[f"Driveline.{name}"]) == expected[name], name
    assert len(set(expected["clutch_slip_speed"])) > 1  # the gear changes something
    assert set(expected["clutch_locked"]) <= {0.0, 1.0}


def test_type_mismatches_are_all_listed_before_anything_runs(tmp_path, signals_fmu):
    text = ssd(
        [],
        [signals("A", signals_fmu), signals("B", signals_fmu)],
        [link("A.x_out", "B.k_in"), link("A.b_not", "B.x_in"), link("A.k_twice", "B.b_in")],
    )
    path = tmp_path / "mismatch.ssd"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InterfaceError) as info:
        System.load(path)
    assert not master_fmu.LIVE_INSTANCES
    assert sorted(info.value.problems) == [
        "A.b_not -> B.x_in: a Boolean value reaches the Real input 'B.x_in'",
        "A.k_twice -> B.b_in: an Integer value reaches the Boolean input 'B.b_in'",
        "A.x_out -> B.k_in: a Real value reaches the Integer input 'B.k_in'",
    ]



def test_default_experiment_step_and_stop_are_numbers_and_used(tmp_path, signals_fmu):
    """No step hint, no step argument, no stop time in the system file: the FMU's DefaultExperiment
    stepSize (it used to stay a string: a TypeError) and stopTime."""
    fmu = with_default_experiment(signals_fmu, tmp_path / "Signals.fmu", 'stopTime="0.06" stepSize="0.02"')
    path = tmp_path / "default.ssd"
    path.write_text(ssd([], [signals("A", fmu, step=None)], []), encoding="utf-8")
    with System.load(path) as system:
        assert system.plan.components["A"].step_ns == 20_000_000
        result = system.run(record=["A.ticks"])
    assert result.data["time"] == pytest.approx([0.0, 0.02, 0.04, 0.06])
    assert list(result.data["A.ticks"]) == [0, 1, 2, 3]
    with System.load(path, step=0.01) as system:  # the caller's step wins over the FMU's
        assert list(system.run(record=["A.ticks"]).data["A.ticks"]) == list(range(7))


def test_default_experiment_start_time_is_used_where_the_system_file_is_silent(tmp_path, signals_fmu):
    """The FMU's startTime 0.5 s: the run starts there (its records at 0.5, 0.52, ...); a system file
    that names a startTime, 0 included, wins."""
    fmu = with_default_experiment(signals_fmu, tmp_path / "Signals.fmu",
                                  'startTime="0.5" stopTime="0.56" stepSize="0.02"')
    path = tmp_path / "default.ssd"
    path.write_text(ssd([], [signals("A", fmu, step=None)], []), encoding="utf-8")
    with System.load(path) as system:
        assert system.plan.start_ns == 500_000_000
        result = system.run(record=["A.ticks"])
    assert result.data["time"] == pytest.approx([0.5, 0.52, 0.54, 0.56])
    assert list(result.data["A.ticks"]) == [0, 1, 2, 3]
    text = path.read_text(encoding="utf-8")
    named = tmp_path / "named.ssd"
    named.write_text(text.replace("</ssd:Units>", "</ssd:Units>\n  <ssd:DefaultExperiment startTime=\"0\" "
                                  "stopTime=\"0.04\"/>", 1), encoding="utf-8")
    with System.load(named) as system:
        assert system.plan.start_ns == 0
        assert system.run(record=["A.ticks"]).data["time"] == pytest.approx([0.0, 0.02, 0.04])


def test_default_experiment_that_is_not_a_number_is_one_line(tmp_path, signals_fmu):
    fmu = with_default_experiment(signals_fmu, tmp_path / "Signals.fmu", 'stepSize="fast"')
    path = tmp_path / "default.ssd"
    path.write_text(ssd([], [signals("A", fmu, step=None)], []), encoding="utf-8")
    with pytest.raises(Exception) as info:
        System.load(path)
    assert str(info.value) == f"{fmu}: DefaultExperiment stepSize='fast' is not a number"


def test_jacobi_delays_integer_values_as_it_delays_real_ones(tmp_path, signals_fmu):
    """Jacobi (all outputs read, then all inputs set): B reads A's outputs of the communication point
    before (B's outputs, direct feedthrough, are read again once its inputs are set, for the record),
    the Integer value exactly as the Real one."""
    path = tmp_path / "chain.ssd"
    path.write_text(chain(signals_fmu), encoding="utf-8")
    with System.load(path) as system:
        data = system.run(0.1, record=["B.k_twice", "B.x_out"], algorithm="jacobi",
                          inputs={"b": 0.0, "k": lambda t: round(100 * t), "x": lambda t: t},
                          start_values={"A": {"k_offset": 1, "gain": 2.0}, "B": {"k_offset": 10, "gain": 3.0}}
                          ).data
    n = np.arange(11)
    delayed = np.maximum(n - 1, 0)  # the system input at t_(n-1); at the start the consistent values
    assert list(data["B.k_twice"]) == list(4 * delayed + 12)
    assert data["B.x_out"] == pytest.approx(6 * delayed * H, abs=1e-15)


def enumeration_copy(fmu: Path, out: Path) -> Path:
    """A copy of Signals.fmu whose k_in and k_twice are declared Enumeration (type Level, items 0..40);
    the C model is the same (an Enumeration travels as fmi2Integer)."""
    items = "".join(f'<Item name="level{i}" value="{i}"/>' for i in range(41))
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w") as target:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                text = text.replace("</UnitDefinitions>", "</UnitDefinitions><TypeDefinitions><SimpleType "
                                    f'name="Level"><Enumeration>{items}</Enumeration></SimpleType>'
                                    "</TypeDefinitions>", 1)
                for name, old, new in (("k_in", '<Integer start="0"/>', '<Enumeration declaredType="Level" '
                                        'start="0"/>'),
                                       ("k_twice", "<Integer/>", '<Enumeration declaredType="Level"/>')):
                    start = text.index(f'<ScalarVariable name="{name}"')
                    end = text.index("</ScalarVariable>", start)
                    assert old in text[start:end]
                    text = text[:start] + text[start:end].replace(old, new) + text[end:]
                data = text.encode()
            target.writestr(info, data)
    return out


def test_enumeration_connections_and_recording(tmp_path, signals_fmu):
    enum = enumeration_copy(signals_fmu, tmp_path / "SignalsEnum.fmu")
    path = tmp_path / "enum.ssd"
    path.write_text(ssd([], [signals("A", enum), signals("B", enum)], [link("B.k_in", "A.k_twice")]),
                    encoding="utf-8")
    with System.load(path) as system:
        assert system.plan.components["A"].model.variables["k_twice"].type == "Enumeration"
        data = system.run(0.02, record=["A.k_twice", "B.k_in", "B.k_twice"],
                          start_values={"A": {"k_in": 3, "k_offset": 1}, "B": {"k_offset": 10}}).data
    assert list(data["A.k_twice"]) == [7, 7, 7]
    assert list(data["B.k_in"]) == [7, 7, 7]
    assert list(data["B.k_twice"]) == [24, 24, 24]

    mixed = tmp_path / "mixed.ssd"  # an Enumeration output into an Integer input, and back
    mixed.write_text(ssd([], [signals("E", enum), signals("I", signals_fmu)],
                         [link("E.k_twice", "I.k_in"), link("I.k_twice", "E.k_in")]), encoding="utf-8")
    with pytest.raises(InterfaceError) as info:
        System.load(mixed)
    assert sorted(info.value.problems) == [
        "E.k_twice -> I.k_in: an Enumeration value reaches the Integer input 'I.k_in'",
        "I.k_twice -> E.k_in: an Integer value reaches the Enumeration input 'E.k_in'",
    ]


def test_cli_without_step_uses_the_fmus_default_step(tmp_path, signals_fmu, capsys):
    """The issue's case: no --step, no step hint: it used to die with a TypeError traceback."""
    from cosim import cli

    path = tmp_path / "nostep.ssd"
    path.write_text(ssd([], [signals("A", signals_fmu, step=None)], []), encoding="utf-8")
    out = tmp_path / "out.csv"
    assert cli.main(["run", str(path), "--stop-time", "0.05", "--record", "A.ticks", "--out", str(out)]) == 0
    assert "6 rows" in capsys.readouterr().out
    lines = out.read_text(encoding="utf-8").splitlines()
    assert lines[0] == "time,A.ticks"
    rows = [[float(v) for v in line.split(",")] for line in lines[1:]]
    assert [r[0] for r in rows] == pytest.approx([k * 0.01 for k in range(6)], abs=1e-15)
    assert [r[1] for r in rows] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
