"""Outputs the ecosystem reads: every CSV we write loads with `fmpy.util.read_csv` and plots with
`fmpy.util.plot_result` (plain names, `time` first, SI), its units machine-readable in the JSON beside
it (`cosim.results`: X.csv -> X.json); every metrics.json key names its unit; the FMUs declare the
display units people read (rpm, km/h, mm).

`plot_result` writes a file through kaleido and a Chrome, which a test machine need not have; without a
file name it shows the figure through plotly's renderers, so a renderer registered here writes it to an
HTML file instead (and keeps the figure to look at).
"""

from __future__ import annotations

import base64
import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from clutch_fmu import cli
from clutch_fmu.fmi_export.units import BASE_UNITS, base_unit
from clutch_fmu.studies.demo import run_demo
from clutch_fmu.studies.experiment import RESULT_COLUMNS
from clutch_fmu.studies.launch import RECORD
from cosim.results import parse_base_unit, read_array, read_columns, read_units, sidecar_path
from cosim.ssp.units import BASE

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = "step-11-12"
MASTER_RECORD = ["position", "Plant.position", "Plant.velocity", "Plant.current", "Controller.u"]
SWEEP = """\
kind = "grid"
scenarios = ["step-11-12"]
controllers = ["pid"]

[parameters.mass]
unit = "%"
values = [0, 20]
"""
# metrics.json key suffix -> the unit it names (the style of the scenario metrics: settling_time_s)
UNIT_SUFFIXES = {"_s": "s", "_mm": "mm", "_m": "m", "_J": "J", "_per_s": "1/s", "_m_per_s": "m/s",
                 "_rad_per_s": "rad/s"}
PLAIN_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


@pytest.fixture(scope="module")
def written(fmu_dir, tmp_path_factory) -> dict[str, Path]:
    """Run every writer once into a fresh folder: name -> a CSV it wrote."""
    from clutch_fmu.studies.crosscheck_inputs import write_cross_check
    from clutch_fmu.studies.sweep import add_sweep_arguments, run_sweep
    from cosim.master.system import System

    root = tmp_path_factory.mktemp("outputs")
    assert cli.main(["run", SCENARIO, "--fmus", str(fmu_dir), "--out", str(root / "run")]) == 0
    assert cli.main(["run", "launch", "--fmus", str(fmu_dir), "--out", str(root / "launch")]) == 0
    run_demo(fmu_dir / "ClutchActuator.fmu", root / "demo", stop_time=0.3)
    with System.load(ROOT / "models" / "systems" / "clutch_loop.ssd",
                     replace={"Plant": fmu_dir / "ClutchActuator.fmu",
                              "Controller": fmu_dir / "TripleStepController.fmu"}) as system:
        system.run(0.2, inputs={"position_ref": lambda t: 0.005}, record=MASTER_RECORD,
                   out=root / "master" / "loop.csv")
    spec = root / "small.toml"
    spec.write_text(SWEEP)
    import argparse

    parser = argparse.ArgumentParser()
    add_sweep_arguments(parser)
    assert run_sweep(parser.parse_args([str(spec), "--fmus", str(fmu_dir), "--out", str(root / "sweep"),
                                        "--serial", "--no-progress"])) == 0
    (files,) = write_cross_check([fmu_dir / "PIDControllerC.fmu"], root / "cross-check", jobs=1)
    return {
        "run": root / "run" / "results.csv",
        "launch": root / "launch" / "results.csv",
        "demo": root / "demo" / "demo.csv",
        "master": root / "master" / "loop.csv",
        "sweep": root / "sweep" / "results.csv",
        "cross-check-in": files.in_csv,
        "cross-check-ref": files.ref_csv,
    }


SERIES = {  # writer -> (its columns, some of their SI units)
    "run": (list(RESULT_COLUMNS),
            {"time": "s", "position": "m", "velocity": "m/s", "current": "A", "u": "1"}),
    "launch": (["time", *RECORD], {"engine_speed": "rad/s", "vehicle_speed": "m/s", "clutch_torque": "N.m",
                                   "clutch_heat": "J", "release_force": "N"}),
    "demo": (["time", "position", "velocity", "current", "spring_force", "friction_force", "stop_force"],
             {"position": "m", "velocity": "m/s", "spring_force": "N", "stop_force": "N"}),
    "master": (["time", *MASTER_RECORD], {"position": "m", "Plant.position": "m", "Plant.velocity": "m/s",
                                          "Controller.u": "1"}),
}


class _HtmlFile:
    """A plotly renderer that writes the figure `plot_result` shows to an HTML file."""

    def __init__(self, path: Path):
        from plotly.io.base_renderers import ExternalRenderer

        outer = self

        class Renderer(ExternalRenderer):
            def render(self, fig_dict):
                import plotly.io as pio

                outer.figure = fig_dict
                pio.write_html(fig_dict, str(path))

        self.renderer = Renderer()
        self.figure: dict | None = None


def _values(array) -> np.ndarray:
    """A plotly trace's values (a list, or plotly's base64 typed array {"dtype", "bdata"})."""
    if isinstance(array, dict):
        return np.frombuffer(base64.b64decode(array["bdata"]), dtype=array["dtype"])
    return np.asarray(array, dtype=float)


def plot_to_file(data: np.ndarray, path: Path) -> dict:
    """`fmpy.util.plot_result(data)` into an HTML file; the figure it drew."""
    import plotly.io as pio
    from fmpy.util import plot_result

    target = _HtmlFile(path)
    pio.renderers["test-html-file"] = target.renderer
    previous = pio.renderers.default
    pio.renderers.default = "test-html-file"
    try:
        plot_result(data)
    finally:
        pio.renderers.default = previous
    assert target.figure is not None and path.stat().st_size > 10_000
    return target.figure


def check_units_file(csv_path: Path, names: list[str]) -> dict[str, str]:
    """The JSON beside `csv_path` names every column, in order, with a unit that parses to the SI
    base units as the FMUs define it; column -> unit."""
    info = json.loads(sidecar_path(csv_path).read_text())
    assert info["table"] == csv_path.name
    columns = read_columns(csv_path)
    assert [c.name for c in columns] == names
    for column in columns:
        if not column.unit:
            continue
        unit = parse_base_unit(column.unit, info["units"][column.unit])
        assert unit.name == column.unit
        assert column.unit in BASE_UNITS, column.unit
        expected = parse_base_unit(column.unit, base_unit(column.unit))
        assert (unit.exponents, unit.factor, unit.offset) == (expected.exponents, expected.factor,
                                                              expected.offset), column.unit
    parsed = read_units(csv_path)
    assert all((parsed[c.name].name if parsed[c.name] else "") == c.unit for c in columns)
    return {c.name: c.unit for c in columns}


@pytest.mark.parametrize("writer", sorted(SERIES))
def test_fmpy_reads_and_plots_every_time_series_we_write(written, writer, tmp_path):
    from fmpy.util import read_csv

    path = written[writer]
    names, some_units = SERIES[writer]
    header = path.read_text().splitlines()[0]
    assert header == ",".join(names)  # plain names, no "time [s]"
    assert all(PLAIN_NAME.match(n) for n in names)
    data = read_csv(path)
    assert list(data.dtype.names) == names and len(data) > 100
    assert np.all(np.diff(data["time"]) > 0) and data["time"][0] == 0.0
    ours = read_array(path)
    for name in names:
        assert np.array_equal(data[name], ours[name]), name  # the same doubles, bit for bit
        assert np.all(np.isfinite(data[name])), name
    units = check_units_file(path, names)
    assert all(units[n] for n in names), units  # every column of a time series has a unit
    assert {n: units[n] for n in some_units} == some_units
    figure = plot_to_file(data.copy(), tmp_path / f"{writer}.html")  # (fmpy rescales the time in place)
    traces = [t["name"] for t in figure["data"]]
    assert traces == names[1:20]  # fmpy plots up to 19 signals over time
    for trace in figure["data"]:
        assert np.array_equal(_values(trace["y"]), data[trace["name"]]), trace["name"]


def test_the_master_names_the_unit_of_what_it_records(fmu_dir, tmp_path):
    """A swapped-in C plant in mm: `Plant.position` (its connector in m) is recorded converted, and the
    units file says m; the FMU's own variable `Plant.pos_mm` is recorded as it is, in mm."""
    from cosim.master.system import System

    out = tmp_path / "c_plant.csv"
    replace = {"Plant": (fmu_dir / "ClutchActuatorC.fmu",
                         {"duty_percent": "u", "pos_mm": "position", "current_A": "current"}),
               "Controller": fmu_dir / "TripleStepController.fmu"}
    with System.load(ROOT / "models" / "systems" / "clutch_loop.ssd", replace=replace) as system:
        system.run(0.1, inputs={"position_ref": lambda t: 0.005}, record=["Plant.position", "Plant.pos_mm"],
                   out=out)
    data, units = read_array(out), read_units(out)
    assert (units["Plant.position"].name, units["Plant.pos_mm"].name) == ("m", "mm")
    assert units["Plant.pos_mm"].factor == 1e-3 and units["Plant.position"].factor == 1.0
    assert np.max(data["Plant.position"]) > 1e-4  # it moved
    in_m = data["Plant.pos_mm"] * units["Plant.pos_mm"].factor
    assert np.allclose(in_m, data["Plant.position"], rtol=1e-12, atol=0.0)


def test_the_run_results_are_si_and_read_back(written):
    from clutch_fmu.studies.experiment import read_results

    data = read_results(written["run"])
    assert 0.010 < np.max(data["position"]) < 0.013  # m (11 -> 12 mm), not mm
    assert np.array_equal(data["position"], read_array(written["run"])["position"])


def test_the_sweep_table_has_plain_names_and_its_units_beside(written):
    """The sweep's table is one row per run (text columns: scenario, controller, status), not a time
    series: numbers and text read with any CSV reader; the units are in results.json as for the rest."""
    path = written["sweep"]
    with open(path, encoding="utf-8", newline="") as handle:
        rows = list(csv.DictReader(handle))
    names = list(rows[0])
    assert all(PLAIN_NAME.match(n) for n in names)
    units = check_units_file(path, names)
    assert (units["mass"], units["settling_time"], units["overshoot"]) == ("1", "s", "m")
    assert units["scenario"] == units["status"] == ""  # text: no unit
    assert [r["mass"] for r in rows] == ["0.0", "0.2"] and all(r["status"] == "ok" for r in rows)
    assert all(0.0 < float(r["steady_state_error"]) < 1e-3 for r in rows)  # m, not mm


@pytest.mark.parametrize("which", ["cross-check-in", "cross-check-ref"])
def test_the_cross_check_files_stay_as_the_rules_say_and_plot(written, which, tmp_path):
    """FMI cross-check CSVs: names quoted, no units file (the rules fix the folder's files)."""
    from fmpy.util import read_csv

    path = written[which]
    header = path.read_text().splitlines()[0]
    assert header.startswith('"time",') and all(n.startswith('"') for n in header.split(","))
    assert not sidecar_path(path).exists()
    data = read_csv(path)
    figure = plot_to_file(data, tmp_path / "xc.html")
    assert [t["name"] for t in figure["data"]] == list(data.dtype.names[1:20])


def _unit_keys(value, where: str = "") -> list[tuple[str, object]]:
    """(key path, value) of every number or null in a JSON document (strings and booleans are labels)."""
    if isinstance(value, dict):
        return [kv for k, v in value.items() for kv in _unit_keys(v, f"{where}.{k}" if where else k)]
    if isinstance(value, list):
        return [kv for i, v in enumerate(value) for kv in _unit_keys(v, f"{where}[{i}]")]
    if value is None or (isinstance(value, int | float) and not isinstance(value, bool)):
        return [(where, value)]
    return []


def _suffix_unit(key: str) -> str | None:
    """The unit a key's suffix names (the longest matching suffix), None if none."""
    found = [s for s in UNIT_SUFFIXES if key.endswith(s)]
    return UNIT_SUFFIXES[max(found, key=len)] if found else None


def test_the_suffix_reader_sees_a_missing_unit():
    assert _suffix_unit("lockup_time_s") == "s" and _suffix_unit("stall_speed_rad_per_s") == "rad/s"
    assert _suffix_unit("lockup_time") is None and _suffix_unit("slip_energy") is None
    assert _unit_keys({"a": 1, "b": [{"c": None}], "d": "x", "e": True}) == [("a", 1), ("b[0].c", None)]


@pytest.mark.parametrize("writer", ["run", "launch"])
def test_every_metrics_key_names_its_unit(written, writer):
    metrics = json.loads((written[writer].parent / "metrics.json").read_text())
    keys = _unit_keys(metrics)
    assert len(keys) >= 6
    for path, _ in keys:
        key = re.sub(r"\[\d+\]$", "", path).rsplit(".", 1)[-1]
        unit = _suffix_unit(key)
        assert unit is not None, f"metrics.json key '{path}' ends in none of {', '.join(UNIT_SUFFIXES)}"
        assert unit in BASE_UNITS


def test_the_launch_metrics_keep_the_readme_numbers(written):
    m = json.loads((written["launch"].parent / "metrics.json").read_text())
    assert set(m) == {"launch", "lockup_time_s", "slip_energy_J", "slip_energy_recorded_J",
                      "vehicle_speed_at_3s_m_per_s", "engine_stalled", "stall_time_s",
                      "min_engine_speed_rad_per_s", "stall_speed_rad_per_s"}
    # README: locks at 1.07 s, 3103 J slip energy, 11.5 km/h at 3 s, lowest engine speed 539 rpm
    assert m["lockup_time_s"] == pytest.approx(1.07, abs=0.005)
    assert m["slip_energy_J"] == pytest.approx(3103, abs=0.5)
    assert m["vehicle_speed_at_3s_m_per_s"] * 3.6 == pytest.approx(11.5, abs=0.05)
    assert m["min_engine_speed_rad_per_s"] * 60 / (2 * math.pi) == pytest.approx(539, abs=0.5)
    assert m["engine_stalled"] is False and m["stall_time_s"] is None
    assert m["stall_speed_rad_per_s"] * 60 / (2 * math.pi) == pytest.approx(400, abs=0.01)


def _display_units(md) -> dict[str, dict[str, tuple[float, float]]]:
    return {u.name: {d.name: (d.factor, d.offset) for d in u.displayUnits} for u in md.unitDefinitions}


def test_the_driveline_declares_rpm_and_km_per_h(fmu_dir):
    from fmpy import read_model_description

    md = read_model_description(str(fmu_dir / "VehicleDriveline.fmu"), validate=True)
    shown = _display_units(md)
    assert set(shown["rad/s"]) == {"rpm"}
    assert shown["rad/s"]["rpm"][0] == pytest.approx(60.0 / (2.0 * math.pi), rel=1e-15)  # 1 rad/s in rpm
    assert shown["rad/s"]["rpm"][1] == 0.0
    assert shown["m/s"] == {"km/h": (3.6, 0.0)}  # 1 m/s = 3.6 km/h; no mm/s for a vehicle speed
    variables = {v.name: v for v in md.modelVariables}
    for name in ("engine_speed", "clutch_slip_speed", "idle_speed", "stall_speed", "engine_speed_start"):
        assert (variables[name].unit, variables[name].displayUnit) == ("rad/s", "rpm"), name
    for name in ("vehicle_speed", "vehicle_speed_start"):
        assert (variables[name].unit, variables[name].displayUnit) == ("m/s", "km/h"), name
    assert variables["kiss_point"].displayUnit == "mm" and shown["m"] == {"mm": (1000.0, 0.0)}


FMUS = ("ClutchActuator", "TripleStepController", "PIDController", "VehicleDriveline", "ClutchActuatorC",
        "PIDControllerC")


@pytest.mark.parametrize("model", FMUS)
def test_every_fmu_declares_consistent_display_units(fmu_dir, model):
    """Each DisplayUnit is one a variable of that unit names, each displayUnit attribute is defined under
    its unit, and every unit's BaseUnit is the SI table's."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu_dir / f"{model}.fmu"), validate=True)
    shown = _display_units(md)
    named: dict[str, set[str]] = {}
    for v in md.modelVariables:
        if v.displayUnit:
            assert v.unit in shown and v.displayUnit in shown[v.unit], (v.name, v.unit, v.displayUnit)
            named.setdefault(v.unit, set()).add(v.displayUnit)
    for unit, displays in shown.items():
        assert set(displays) == named.get(unit, set()), unit
    for u in md.unitDefinitions:
        attributes = {k: getattr(u.baseUnit, k) for k in BASE if getattr(u.baseUnit, k)}
        if u.baseUnit.factor != 1.0:
            attributes["factor"] = u.baseUnit.factor
        assert attributes == base_unit(u.name), u.name
    if model == "ClutchActuator":
        assert shown["m"] == {"mm": (1000.0, 0.0)} and shown["m/s"] == {"mm/s": (1000.0, 0.0)}
