"""The cosim master against independent references: fmpy.simulate_fmu, hand-written FMU2Slave loops
(same ordering, bit for bit), multi-rate transfer, units and transformations, nested systems and
parameter files, and a swap with a C FMU that pythonfmu did not build."""

from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
from cosim_systems import (
    FOOTER,
    clutch_loop,
    component,
    connection,
    connector,
    controller_component,
    document,
    parameter_set,
    plant_component,
    ssv_file,
    system,
)

from clutch_fmu.studies.scenarios import load_scenario
from cosim import cli
from cosim.master.fmu import LIVE_INSTANCES
from cosim.master.system import System

from fmi_host import plant_and_controller, run_fmu_loop

STEP_1_11 = load_scenario("step-1-11")


def reference(t: float) -> float:
    """A short step scenario: 1 mm, 6 mm at 0.02 s (SI)."""
    return 0.006 if t >= 0.02 - 1e-12 else 0.001


@pytest.fixture(scope="module")
def cfmu(actuator_mm_fmu):
    return actuator_mm_fmu


def run_loop(system: System, stop: float, position_ref) -> np.ndarray:
    """The clutch loop from 1 mm, recording the system's position and the controller's u."""
    return system.run(stop, inputs={"position_ref": position_ref}, record=["position", "Controller.u"],
                      start_values={"Plant": {"position_start": 1e-3}})


def by_hand(plant, ctrl, exchange, steps: int = 300, step: float = 1e-3) -> list:
    """The Gauss-Seidel loop written out: at each of the steps + 1 points `exchange()` reads the plant,
    feeds the controller and the plant and returns what the test compares; then both step. Closes both."""
    seen = []
    for k in range(steps + 1):
        seen.append(exchange())
        if k < steps:
            plant.slave.doStep(k * step, step)
            ctrl.slave.doStep(k * step, step)
    plant.close()
    ctrl.close()
    return seen


def run_cli(capsys, out, system_file, *options: str) -> np.ndarray:
    """`python -m cosim run SYSTEM OPTIONS --out OUT`, which must succeed; the CSV it wrote."""
    status = cli.main(["run", str(system_file), *options, "--out", str(out)])
    assert status == 0, capsys.readouterr().err
    return np.genfromtxt(out, delimiter=",", names=True)


def write(tmp_path, text: str, name: str = "system.ssd"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_single_fmu_equals_fmpy_simulate_fmu(fmu_dir, tmp_path):
    plant = component("Plant", fmu_dir / "ClutchActuator.fmu", [connector("position", "output", "m")])
    path = write(tmp_path, document("One", system("One", [], [plant], [])))
    with System.load(path) as s:
        result = s.run(0.2, record=["Plant.position", "Plant.current"], start_values={"Plant": {"u": 0.2}})
    ref = fmpy.simulate_fmu(
        str(fmu_dir / "ClutchActuator.fmu"),
        stop_time=0.2,
        step_size=1e-3,
        output_interval=1e-3,
        start_values={"u": 0.2},
        output=["position", "current"],
    )
    assert len(result.data) == len(ref) == 201
    np.testing.assert_allclose(result.data["time"], ref["time"], rtol=0, atol=1e-12)  # fmpy sums floats
    assert np.array_equal(result.data["time"], np.arange(201) * 1_000_000 / 1e9)  # ours: integer ns
    assert result.data["Plant.position"][-1] > 1e-3  # it moved
    # fmpy accumulates its time in floats, so its step sizes differ from 1 ms in the last bit
    np.testing.assert_allclose(result.data["Plant.position"], ref["position"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.data["Plant.current"], ref["current"], rtol=0, atol=1e-9)


@pytest.mark.parametrize("controller", ["TripleStepController", "PIDController"])
def test_clutch_loop_equals_hand_written_loop(fmu_dir, tmp_path, controller):
    """Gauss-Seidel order from the dependencies (plant, then controller) = the plain FMU2Slave loop."""
    path = write(tmp_path, clutch_loop(fmu_dir, controller=controller))
    sc = STEP_1_11
    with System.load(path) as s:
        assert [u for u in s.plan.components] == ["Controller", "Plant"]  # file order; the master reorders
        result = s.run(
            sc.stop_time,
            inputs={"position_ref": sc.reference},
            record=["position", "Controller.u"],
            start_values={"Plant": {"position_start": 1e-3}},
        )
    rows = np.array(
        run_fmu_loop(
            fmu_dir / "ClutchActuator.fmu",
            fmu_dir / f"{controller}.fmu",
            sc.reference,
            sc.stop_time,
            start_position=1e-3,
        )
    )
    assert np.array_equal(result.data["position"], rows[:, 1])
    assert np.array_equal(result.data["Controller.u"], rows[:, 4])
    assert abs(result.data["position"][-1] - 0.011) < 0.3e-3
    assert not LIVE_INSTANCES


def test_shipped_clutch_loop_runs_from_the_command_line(fmu_dir, tmp_path, monkeypatch, capsys):
    """models/systems/clutch_loop.ssd refers to ../../fmus/: run it on a copy beside the test FMUs."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    (tmp_path / "models" / "systems").mkdir(parents=True)
    (tmp_path / "fmus").symlink_to(fmu_dir)
    for name in ("clutch_loop.ssd", "clutch_reference.csv"):
        (tmp_path / "models" / "systems" / name).write_text((root / "models" / "systems" / name).read_text())
    data = run_cli(capsys, tmp_path / "results.csv", tmp_path / "models/systems/clutch_loop.ssd",
                   "--stop-time", "0.6", "--input", str(tmp_path / "models/systems/clutch_reference.csv"))
    assert data.dtype.names == ("time", "position", "u") and len(data) == 601
    assert abs(data["position"][data["time"] == 0.45][0] - 0.010) < 0.1e-3  # settled on 10 mm


def test_multirate_follows_the_transfer_rule(fmu_dir, tmp_path):
    """Plant at 5 ms, controller at 1 ms: values cross only at common communication points."""
    path = write(tmp_path, clutch_loop(fmu_dir, plant_step=0.005))
    with System.load(path) as s:
        assert s.plan.base_ns == 1_000_000
        result = run_loop(s, 0.1, reference)
    plant, ctrl = plant_and_controller(
        fmu_dir / "ClutchActuator.fmu",
        fmu_dir / "TripleStepController.fmu",
        {"position_start": 1e-3},
        controller_inputs=dict(position_ref=reference(0.0), position=1e-3, current=0.0),
    )
    rows = []
    for k in range(101):
        t = k * 1e-3
        plant_point = k % 5 == 0
        if plant_point:
            position, current = plant.get("position", "current")
            ctrl.set(position=position, current=current)
        ctrl.set(position_ref=reference(t))
        (u,) = ctrl.get("u")
        if plant_point:
            plant.set(u=u)
        rows.append((position, u))
        if k < 100:
            if plant_point:
                plant.slave.doStep(t, 5e-3)
            ctrl.slave.doStep(t, 1e-3)
    plant.close()
    ctrl.close()
    rows = np.array(rows)
    assert np.array_equal(result.data["position"], rows[:, 0])
    assert np.array_equal(result.data["Controller.u"], rows[:, 1])
    held = result.data["position"][1:5]
    assert np.all(held == held[0])  # between plant points the value is held


def test_units_and_linear_transformation_convert(fmu_dir, tmp_path):
    """A reference in mm converts to the controller's m; a LinearTransformation adds a 1 mm sensor offset."""
    base = clutch_loop(fmu_dir)
    text = base.replace(
        '<ssd:Connector name="position_ref" kind="input"><ssc:Real unit="m"/></ssd:Connector>'
        '<ssd:Connector name="position" kind="output">',
        '<ssd:Connector name="position_ref" kind="input"><ssc:Real unit="mm"/></ssd:Connector>'
        '<ssd:Connector name="position" kind="output">',
        1,
    ).replace(
        connection("Plant.position", "Controller.position"),
        connection("Plant.position", "Controller.position", factor=1.0, offset=0.001),
    )
    units = '<ssd:Units><ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit></ssd:Units>'
    text = text.replace(FOOTER, units + FOOTER)
    path = write(tmp_path, text)
    with System.load(path) as s:
        result = run_loop(s, 0.3, lambda t: 6.0)
    plant, ctrl = plant_and_controller(
        fmu_dir / "ClutchActuator.fmu",
        fmu_dir / "TripleStepController.fmu",
        {"position_start": 1e-3},
        controller_inputs=dict(position_ref=0.001 * 6.0, position=1e-3 + 0.001, current=0.0),
    )

    def exchange() -> float:
        position, current = plant.get("position", "current")
        ctrl.set(position_ref=0.001 * 6.0, position=1.0 * position + 0.001, current=current)
        plant.set(u=ctrl.get("u")[0])
        return position

    assert np.array_equal(result.data["position"], by_hand(plant, ctrl, exchange))
    assert abs(result.data["position"][-1] - 0.005) < 0.1e-3  # 6 mm commanded, sensor reads 1 mm high


def test_nested_systems_and_parameter_files_apply(fmu_dir, tmp_path):
    """The plant inside a subsystem, its start position from an .ssv bound at the subsystem (in mm),
    its current start inline: the same trajectory as the flat loop with those start values."""
    (tmp_path / "plant.ssv").write_text(ssv_file({"Plant.position_start": (2.0, "mm")}))
    plant = plant_component(
        fmu_dir / "ClutchActuator.fmu",
        inner="<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        '<ssv:ParameterSet version="1.0" name="inline">'
        + parameter_set({"current_start": (0.5, "A")})
        + "</ssv:ParameterSet></ssd:ParameterValues>"
        "</ssd:ParameterBinding></ssd:ParameterBindings>",
    )
    actuator = system(
        "Actuator",
        [connector("duty", "input", "1"), connector("x", "output", "m"), connector("i", "output", "A")],
        [plant],
        [
            connection(".duty", "Plant.u"),
            connection("Plant.position", ".x"),
            connection("Plant.current", ".i"),
        ],
        inner='<ssd:ParameterBindings><ssd:ParameterBinding source="plant.ssv"/></ssd:ParameterBindings>',
    )
    ctrl = controller_component(fmu_dir / "TripleStepController.fmu")
    root = system(
        "Nested",
        [connector("position_ref", "input", "m"), connector("position", "output", "m")],
        [ctrl, actuator],
        [
            connection(".position_ref", "Controller.position_ref"),
            connection("Actuator.x", "Controller.position"),
            connection("Actuator.i", "Controller.current"),
            connection("Controller.u", "Actuator.duty"),
            connection("Actuator.x", ".position"),
        ],
    )
    units = '<ssd:Units><ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit></ssd:Units>'
    nested = write(tmp_path, document("Nested", root, units=units))
    flat = write(tmp_path, clutch_loop(fmu_dir), "flat.ssd")
    with System.load(nested) as s:
        assert sorted(s.plan.components) == ["Actuator.Plant", "Controller"]
        assert s.plan.components["Actuator.Plant"].start_values == {
            "position_start": pytest.approx(0.002),
            "current_start": 0.5,
        }
        got = s.run(0.2, inputs={"position_ref": reference}, record=["position"]).data
    with System.load(flat) as s:
        want = s.run(
            0.2,
            inputs={"position_ref": reference},
            record=["position"],
            start_values={"Plant": {"position_start": 0.001 * 2.0, "current_start": 0.5}},
        ).data
    assert got["position"][0] == pytest.approx(0.002, abs=1e-15)
    assert np.array_equal(got["position"], want["position"])


MAP = {"duty_cycle": "u", "stroke": "position", "motor_current": "current"}


def test_swap_with_a_c_fmu_maps_names_and_converts_units(fmu_dir, tmp_path, cfmu):
    """ActuatorMM (C, not pythonfmu) speaks percent and mm: the master converts, the loop still runs."""
    path = write(tmp_path, clutch_loop(fmu_dir))
    with System.load(path, replace={"Plant": (cfmu, MAP)}) as s:
        result = s.run(
            0.3, inputs={"position_ref": lambda t: 0.005}, record=["position", "Controller.u", "Plant.stroke"]
        )
    data = result.data
    np.testing.assert_array_equal(
        data["position"], 0.001 * data["Plant.stroke"]
    )  # mm -> m, recorded both ways
    plant, ctrl = plant_and_controller(
        cfmu,
        fmu_dir / "TripleStepController.fmu",
        controller_inputs=dict(position_ref=0.005, position=0.0, current=0.0),
    )

    def exchange() -> float:
        stroke, current = plant.get("stroke", "motor_current")
        ctrl.set(position_ref=0.005, position=0.001 * stroke, current=current)
        (u,) = ctrl.get("u")
        plant.set(duty_cycle=100.0 * u)
        return u

    assert np.array_equal(data["Controller.u"], by_hand(plant, ctrl, exchange))
    assert np.ptp(data["position"]) > 1e-3  # the swapped plant moved


def test_swap_from_the_command_line(fmu_dir, tmp_path, cfmu, capsys):
    path = write(tmp_path, clutch_loop(fmu_dir))
    out = tmp_path / "swap.csv"
    (tmp_path / "ref.csv").write_text("time,position_ref\n0,0.001\n0.01,0.004\n")
    maps = [arg for inner, outer in MAP.items() for arg in ("--map", f"{inner}={outer}")]
    data = run_cli(capsys, out, path, "--stop-time", "0.05", "--replace", f"Plant={cfmu}", *maps,
                   "--record", "position", "Plant.motor_current", "--input", str(tmp_path / "ref.csv"))
    assert len(data) == 51 and math.isfinite(data["position"][-1])
    # the command ran the swap as the API does: the same map and conversion, the CSV's held reference
    with System.load(path, replace={"Plant": (cfmu, MAP)}) as s:
        api = s.run(0.05, inputs={"position_ref": lambda t: 0.004 if t >= 0.01 - 1e-12 else 0.001},
                    record=["position", "Plant.motor_current"]).data
    assert data.dtype.names == ("time", "position", "Plantmotor_current")  # genfromtxt drops the dot
    np.testing.assert_allclose(data["position"], api["position"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(data["Plantmotor_current"], api["Plant.motor_current"], rtol=1e-12, atol=0)
    assert data["position"][-1] > data["position"][10] + 1e-4  # it followed the step to 4 mm at 10 ms


def test_bad_swap_lists_every_mismatch(fmu_dir, tmp_path, cfmu):
    path = write(tmp_path, clutch_loop(fmu_dir))
    from cosim.errors import InterfaceError

    with pytest.raises(InterfaceError) as info:
        System.load(path, replace={"Plant": (cfmu, {"stroke": "position"})})
    problems = info.value.problems
    assert any("no variable 'u'" in p for p in problems)
    assert any("no variable 'current'" in p for p in problems)
    assert len(problems) >= 2 and "\n" not in str(info.value)


def _ssp(tmp_path, fmu_dir, source_prefix: str = "resources/"):
    """The clutch loop zipped as an .ssp with its FMUs inside."""
    import zipfile

    text = clutch_loop(fmu_dir)
    for name in ("TripleStepController", "ClutchActuator"):
        text = text.replace(str((fmu_dir / f"{name}.fmu").resolve()), f"{source_prefix}{name}.fmu")
    path = tmp_path / "loop.ssp"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("SystemStructure.ssd", text)
        for name in ("TripleStepController", "ClutchActuator"):
            archive.write(fmu_dir / f"{name}.fmu", f"resources/{name}.fmu")
    return path


def test_zipped_ssp_runs_like_the_bare_ssd(fmu_dir, tmp_path):
    ssd = write(tmp_path, clutch_loop(fmu_dir))
    runs = []
    for path in (_ssp(tmp_path, fmu_dir), ssd):
        with System.load(path) as s:
            runs.append(s.run(0.1, inputs={"position_ref": reference}, record=["position"]).data["position"])
    assert np.array_equal(runs[0], runs[1]) and np.ptp(runs[0]) > 1e-3


def test_ssp_component_source_may_not_leave_the_archive(fmu_dir, tmp_path):
    from cosim.errors import SystemFileError

    path = _ssp(tmp_path, fmu_dir, source_prefix="resources/../../")
    with pytest.raises(
        SystemFileError,
        match=r"loop.ssp!SystemStructure.ssd:\d+: <Component>: component "
        r"'Controller': source points outside the archive",
    ):
        System.load(path)


def test_signals_hold_and_linear(tmp_path):
    from cosim.master.signals import Signal, read_csv

    hold = Signal([0.0, 1.0, 2.0], [0.0, 10.0, 20.0], "hold")
    linear = Signal([0.0, 1.0, 2.0], [0.0, 10.0, 20.0], "linear")
    assert [hold(t) for t in (-1.0, 0.5, 1.0, 1.999, 5.0)] == [0.0, 0.0, 10.0, 10.0, 20.0]
    assert [linear(t) for t in (-1.0, 0.5, 1.25, 5.0)] == [0.0, 5.0, 12.5, 20.0]
    (tmp_path / "in.csv").write_text("time,a,b\n0,1,2\n0.5,3,4\n")
    signals = read_csv(tmp_path / "in.csv", "linear")
    assert sorted(signals) == ["a", "b"] and signals["b"](0.25) == 3.0
