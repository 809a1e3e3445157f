"""Third-party hosts judge our FMUs (issue 6).

- cosim.conformance.hosts.compare_hosts: one FMU on recorded inputs in fmpy, libcosim and Ecos, each in
  a child process; they agree to 1e-9, and a host that cannot run is named with the reason;
- Ecos (tests/ecos_host.py) runs the clutch loop like our master's `algorithm="jacobi"`, to the bit;
- fmpy's own SSP runner (`fmpy.ssp.simulation.simulate_ssp`) on the clutch loop zipped as an .ssp: it is
  fixed-step Jacobi, but its connectors start at 0 (no exchange in initialization: the first step
  runs on zero inputs), a row stamped t_k holds the values after the step to t_{k+1}, there is no row
  for the initial state and none at the stop time, and it ignores the SSD's ParameterBindings (start
  values must be passed as `parameter_set`). Each of these is asserted on its output below.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from cfmu_build import patched_c_fmu
from cosim_systems import (
    clutch_loop,
    component,
    connection,
    connector,
    document,
    parameter_set,
    plant_component,
    system,
)
from ecos_host import run_ecos
from libcosim_host import run_fmpy_jacobi

from cosim.conformance.hosts import HOSTS, compare_hosts, input_table
from cosim.master.system import System

from fmi_host import Host

CONNECTIONS = [
    ("plant", "position", "ctrl", "position"),
    ("plant", "current", "ctrl", "current"),
    ("ctrl", "u", "plant", "u"),
]
START = {("plant", "position_start"): 1e-3, ("plant", "current_start"): 0.0, ("ctrl", "position_ref"): 5e-3}
RECORD = [("plant", "position"), ("plant", "current"), ("ctrl", "u")]
STEP, STOP = 1e-3, 0.3
N = round(STOP / STEP)


def loop_fmus(fmu_dir: Path) -> dict[str, Path]:
    return {"plant": fmu_dir / "ClutchActuator.fmu", "ctrl": fmu_dir / "TripleStepController.fmu"}


def our_master(path: Path, algorithm: str, **options) -> np.ndarray:
    with System.load(path) as s:
        return s.run(
            STOP, algorithm=algorithm, record=["Plant.position", "Plant.current", "Controller.u"], **options
        ).data


# -- compare_hosts ----------------------------------------------------------------------------------


@pytest.mark.hosts("libcosim", "ecos")
def test_fmpy_libcosim_and_ecos_agree_on_the_actuator(actuator_fmu):
    step_input = {"u": [(0.0, 0.0), (0.05, 0.3)]}
    comparison = compare_hosts(actuator_fmu, step_input, ["position", "current"], 1e-3, 0.2)
    report = "\n".join(comparison.lines())
    assert comparison.unavailable == {}, report
    assert set(comparison.results) == set(HOSTS) and comparison.missing == {h: 0 for h in HOSTS}
    assert comparison.agree(1e-9), report
    assert all(d <= 1e-9 for host in ("libcosim", "ecos") for d in comparison.differences[host].values())
    position = comparison.results["fmpy"]["position"]
    assert len(position) == 201 and comparison.time[-1] == pytest.approx(0.2, abs=1e-12)
    # the input is held: 0 up to t = 0.05 s (the plant rests), 0.3 from the step that starts there
    assert np.all(position[:51] == position[0]) and position[51] > position[50]
    assert np.ptp(position) > 1e-3  # the step moves the plant: the agreement is not about a constant
    assert "libcosim: max |libcosim - fmpy|: position" in report and "agrees" in report


@pytest.mark.hosts("libcosim")
@pytest.mark.parametrize(("failure", "reason"), [
    ('raise OSError("libtbb.so.12: cannot open shared object file: No such file or directory")',
     "ecospy's native library cannot be loaded: libtbb.so.12: cannot open shared object file"),
    ('raise ImportError("No module named ecospy")', "ecospy is not installed"),
])
def test_a_host_that_cannot_load_is_named_with_the_reason_and_the_others_still_run(
        actuator_fmu, tmp_path, monkeypatch, failure, reason):
    """An ecospy whose native library does not load (as without Debian's libtbb12), or that is not
    installed: a package of that name first on the children's PYTHONPATH fails its import like the
    real one; compare_hosts names Ecos with the reason and the install command, fmpy and libcosim
    still run and agree."""
    (tmp_path / "ecospy").mkdir()
    (tmp_path / "ecospy" / "__init__.py").write_text(failure + "\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    comparison = compare_hosts(actuator_fmu, {"u": [(0.0, 0.3)]}, ["position"], 1e-3, 0.02)
    assert set(comparison.unavailable) == {"ecos"}, comparison.lines()
    why = comparison.unavailable["ecos"]
    assert why.startswith(reason), why
    assert ("apt-get install libtbb12" if "libtbb" in failure else "pip install ecospy") in why
    assert comparison.agree(1e-9) and set(comparison.differences) == {"libcosim"}
    assert comparison.lines()[2] == f"ecos: could not run: {why}"


def test_inputs_are_held_on_the_nanosecond_grid():
    table = input_table({"u": [(0.0, 1.0), (0.0025, 2.0), (0.003, 3.0)]}, 1_000_000, 5)
    assert [row["u"] for row in table] == [1.0, 1.0, 1.0, 3.0, 3.0]
    assert input_table({"u": [(0.002, 7.0)]}, 1_000_000, 3) == [{"u": 7.0}] * 3


def test_wrong_arguments_raise(actuator_fmu):
    with pytest.raises(ValueError, match="whole number"):
        compare_hosts(actuator_fmu, None, ["position"], 1e-3, 0.0105)
    with pytest.raises(ValueError, match="no variable 'nope'"):
        compare_hosts(actuator_fmu, None, ["nope"], 1e-3, 0.01)
    with pytest.raises(ValueError, match="'position' is not an input"):
        compare_hosts(actuator_fmu, {"position": [(0.0, 1.0)]}, ["current"], 1e-3, 0.01)


INTEGRATE = "    integrate(comp, communicationStepSize);\n"
DO_STEP_END = "    comp->time = currentCommunicationPoint + communicationStepSize;\n    return fmi2OK;"
LATE = "currentCommunicationPoint >= 0.0095"
C_VARIANTS = {
    "ActuatorMM": [],
    # from t = 0.01 s doStep logs an error and returns fmi2Error
    "ActuatorMMLateError": [
        (INTEGRATE, f'    if ({LATE}) return fail(comp, "fmi2DoStep", "broken on purpose");\n' + INTEGRATE)
    ],
    # from t = 0.01 s doStep computes the step and returns fmi2Error without a word
    "ActuatorMMSilentError": [(DO_STEP_END, DO_STEP_END.replace("fmi2OK", f"{LATE} ? fmi2Error : fmi2OK"))],
    # from t = 0.01 s doStep crashes
    "ActuatorMMCrash": [
        ("#include <math.h>\n", "#include <math.h>\n#include <signal.h>\n"),
        (INTEGRATE, f"    if ({LATE}) raise(SIGSEGV);\n" + INTEGRATE),
    ],
}


@pytest.fixture(scope="module")
def c_fmus(tmp_path_factory, actuator_mm_fmu) -> dict[str, Path]:
    """The hand-written C FMU (tests/cfmu) and copies broken on purpose in doStep from t = 0.01 s."""
    out = tmp_path_factory.mktemp("cfmus_hosts")
    return {name: patched_c_fmu(out, name, replacements) if replacements else actuator_mm_fmu
            for name, replacements in C_VARIANTS.items()}


def c_comparison(fmu: Path):
    return compare_hosts(
        fmu,
        {"duty_cycle": [(0.0, 0.0), (0.005, 40.0)]},
        ["stroke", "motor_current"],
        1e-3,
        0.02,
        start_values={"stroke_start": 2.0},
    )


@pytest.mark.hosts("libcosim", "ecos")
def test_the_hosts_agree_on_a_c_fmu(c_fmus):
    comparison = c_comparison(c_fmus["ActuatorMM"])
    assert comparison.unavailable == {} and comparison.agree(1e-9), comparison.lines()
    assert comparison.results["fmpy"]["stroke"][0] == 2.0  # the start value reached every host
    assert np.ptp(comparison.results["fmpy"]["motor_current"]) > 1.0


@pytest.mark.hosts("libcosim", "ecos")
def test_an_fmu_error_is_a_reason_not_a_crash(c_fmus):
    comparison = c_comparison(c_fmus["ActuatorMMLateError"])
    assert set(comparison.unavailable) == set(HOSTS) and not comparison.agree()
    why = comparison.unavailable
    assert why["fmpy"].startswith("in the step from t = 0.01 s: ") and "broken on purpose" in why["fmpy"]
    assert "the step from t = 0.01 s failed" in why["libcosim"] and "broken on purpose" in why["libcosim"]
    assert why["ecos"].startswith("the FMU reported fmi2Error: ") and "broken on purpose" in why["ecos"]
    assert all(
        line.startswith(f"{host}: could not run: ")
        for host, line in zip(HOSTS, comparison.lines(), strict=True)
    )


@pytest.mark.hosts("libcosim", "ecos")
def test_ecos_does_not_see_an_error_status_without_a_message(c_fmus):
    """Ecos 0.7.2 does not check what fmi2DoStep returns: an fmi2Error the FMU does not log goes by."""
    comparison = c_comparison(c_fmus["ActuatorMMSilentError"])
    assert set(comparison.unavailable) == {"fmpy", "libcosim"}
    assert "fmi2DoStep failed with status 3 (error)" in comparison.unavailable["fmpy"]
    assert len(comparison.results["ecos"]["stroke"]) == 21 and not comparison.agree()
    assert "ecos: ran, but there is nothing to compare with" in comparison.lines()[2]


@pytest.mark.hosts("libcosim", "ecos")
def test_a_crashing_host_is_reported_and_the_others_still_run(c_fmus):
    comparison = c_comparison(c_fmus["ActuatorMMCrash"])
    assert set(comparison.unavailable) == set(HOSTS)
    for host in HOSTS:
        assert comparison.unavailable[host].startswith("the host process crashed (SIGSEGV)"), host


# -- Ecos runs the clutch loop ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def ecos_loop(fmu_dir) -> dict[str, np.ndarray]:
    return run_ecos(loop_fmus(fmu_dir), CONNECTIONS, START, STEP, STOP, RECORD)


@pytest.mark.hosts("ecos")
def test_ecos_runs_the_clutch_loop_like_our_jacobi_master(ecos_loop, fmu_dir, tmp_path):
    path = tmp_path / "loop.ssd"
    path.write_text(clutch_loop(fmu_dir))
    start = {
        "start_values": {"Plant": {"position_start": 1e-3, "current_start": 0.0}},
        "inputs": {"position_ref": 5e-3},
    }
    jacobi, seidel = our_master(path, "jacobi", **start), our_master(path, "gauss-seidel", **start)
    assert len(ecos_loop["time"]) == N + 1
    np.testing.assert_allclose(ecos_loop["time"], jacobi["time"], rtol=0, atol=1e-12)  # a float sum
    np.testing.assert_allclose(ecos_loop["plant.position"], jacobi["Plant.position"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ecos_loop["ctrl.u"], jacobi["Controller.u"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ecos_loop["plant.current"], jacobi["Plant.current"], rtol=0, atol=1e-6)
    # Gauss-Seidel is visibly different: the agreement above says Ecos is Jacobi
    assert np.max(np.abs(ecos_loop["plant.position"] - seidel["Plant.position"])) > 1e-5
    # and its Jacobi is libcosim's (the fmpy loop of libcosim_host matches libcosim, test_libcosim.py)
    fmpy_jacobi = run_fmpy_jacobi(loop_fmus(fmu_dir), CONNECTIONS, START, STEP, STOP, RECORD)
    np.testing.assert_allclose(ecos_loop["plant.position"], fmpy_jacobi["plant.position"], rtol=0, atol=1e-9)
    position = ecos_loop["plant.position"]
    assert position[0] == 1e-3 and abs(position[-1] - 5e-3) < 1e-4


# -- fmpy's SSP runner ------------------------------------------------------------------------------

FMPY_COLUMNS = [
    "Controller.position",
    "Controller.current",
    "Controller.u",
    "Plant.u",
    "Plant.position",
    "Plant.current",
]  # every connector, in the order simulate_ssp lists them


def loop_ssp(tmp_path: Path, fmu_dir: Path) -> Path:
    """The clutch loop as an .ssp with its FMUs inside (resources/X.fmu, relative to the archive root,
    as fmpy's reader needs). The reference is no system connector: Controller.position_ref, like the
    plant's start state, is a start value in a system-level ParameterBinding (and the controller
    declares no connector for it: fmpy's runner sets every input connector, from 0 on)."""
    ctrl = component(
        "Controller",
        fmu_dir / "TripleStepController.fmu",
        [
            connector("position", "input", "m"),
            connector("current", "input", "A"),
            connector("u", "output", "1"),
        ],
    )
    plant = plant_component(
        fmu_dir / "ClutchActuator.fmu",
    )
    values = parameter_set(
        {
            "Plant.position_start": (1e-3, "m"),
            "Plant.current_start": (0.0, "A"),
            "Controller.position_ref": (5e-3, "m"),
        }
    )
    binding = (
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        f'<ssv:ParameterSet version="1.0" name="start">{values}</ssv:ParameterSet>'
        "</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )
    links = [
        connection("Plant.position", "Controller.position"),
        connection("Plant.current", "Controller.current"),
        connection("Controller.u", "Plant.u"),
    ]
    text = document("ClutchLoop", system("ClutchLoop", [], [ctrl, plant], links, inner=binding))
    path = tmp_path / "loop.ssp"
    with zipfile.ZipFile(path, "w") as archive:
        for name in ("TripleStepController", "ClutchActuator"):
            text = text.replace(str((fmu_dir / f"{name}.fmu").resolve()), f"resources/{name}.fmu")
            archive.write(fmu_dir / f"{name}.fmu", f"resources/{name}.fmu")
        archive.writestr("SystemStructure.ssd", text)
    return path


def fmpy_runner_by_hand(
    fmu_dir: Path, zero_start: bool = True, seidel: bool = False
) -> dict[str, np.ndarray]:
    """simulate_ssp's loop written out on FMU2Slave: components in SSD order (Controller, Plant), start
    values between setupExperiment and enterInitializationMode, nothing exchanged in initialization and
    every connector at 0.0 (`zero_start`); then while time < stop: each component sets its inputs from
    the connectors, doStep(time, step), gets its outputs; the connections are applied after all stepped
    (Jacobi; `seidel`: right after each component); a row stamped `time` (before the step); time += step.

    `zero_start=False`: the inputs of the first step come from an initialization like our master's
    (plant outputs to the controller before it initializes, its first sample read after)."""
    ctrl = Host(fmu_dir / "TripleStepController.fmu", "Controller", logging=False)
    plant = Host(fmu_dir / "ClutchActuator.fmu", "Plant", logging=False)
    value = dict.fromkeys(FMPY_COLUMNS, 0.0)
    plant.initialize(position_start=1e-3, current_start=0.0)
    if zero_start:
        ctrl.initialize(position_ref=5e-3)
    else:
        position, current = plant.get("position", "current")
        ctrl.initialize(position_ref=5e-3, position=position, current=current)
        value.update(
            {"Controller.position": position, "Controller.current": current, "Plant.u": ctrl.get("u")[0]}
        )
    links = [
        ("Plant.position", "Controller.position"),
        ("Plant.current", "Controller.current"),
        ("Controller.u", "Plant.u"),
    ]
    units = [
        ("Controller", ctrl, ["position", "current"], ["u"]),
        ("Plant", plant, ["u"], ["position", "current"]),
    ]
    rows, time = [], 0.0
    try:
        while time < STOP:
            for name, host, ins, outs in units:
                host.set(**{i: value[f"{name}.{i}"] for i in ins})
                host.slave.doStep(currentCommunicationPoint=time, communicationStepSize=STEP)
                value.update({f"{name}.{o}": v for o, v in zip(outs, host.get(*outs), strict=True)})
                if seidel:
                    value.update({b: value[a] for a, b in links})
            value.update({b: value[a] for a, b in links})
            rows.append([time] + [value[c] for c in FMPY_COLUMNS])
            time += STEP
    finally:
        ctrl.close()
        plant.close()
    data = np.array(rows)
    return {c: data[:, i] for i, c in enumerate(["time", *FMPY_COLUMNS])}


@pytest.fixture(scope="module")
def fmpy_ssp(fmu_dir, tmp_path_factory) -> tuple[Path, np.ndarray]:
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    path = loop_ssp(tmp_path_factory.mktemp("fmpy_ssp"), fmu_dir)
    start = read_ssd(str(path)).system.parameterBindings[0].parameterValues[0]  # fmpy's own reading
    assert [p.name for p in start.parameters] == [
        "Plant.position_start",
        "Plant.current_start",
        "Controller.position_ref",
    ]
    return path, simulate_ssp(str(path), stop_time=STOP, step_size=STEP, parameter_set=start)


def test_fmpy_ssp_runner_records_one_step_early(fmpy_ssp):
    """N rows stamped t_0 .. t_{N-1}: no row for the state after initialization, none at stop."""
    _, result = fmpy_ssp
    assert list(result.dtype.names) == ["time", *FMPY_COLUMNS]
    assert len(result) == N
    np.testing.assert_allclose(result["time"], np.arange(N) * STEP, rtol=0, atol=1e-12)
    # a row is taken after the connections were applied: its input connectors already hold the values
    # of the next step
    np.testing.assert_array_equal(result["Controller.position"], result["Plant.position"])
    np.testing.assert_array_equal(result["Plant.u"], result["Controller.u"])


def test_fmpy_ssp_runner_is_jacobi_on_zero_inputs_in_the_first_step(fmpy_ssp, fmu_dir):
    _, result = fmpy_ssp
    by_hand = fmpy_runner_by_hand(fmu_dir)
    for column in ["time", *FMPY_COLUMNS]:
        np.testing.assert_array_equal(result[column], by_hand[column], err_msg=column)  # bit for bit
    seidel = fmpy_runner_by_hand(fmu_dir, seidel=True)
    assert np.max(np.abs(seidel["Plant.position"] - result["Plant.position"])) > 1e-5  # not Gauss-Seidel
    # the first step ran on zero inputs: with u = 0 the plant did not leave its start (static friction)
    assert result["Plant.position"][0] == 1e-3 and result["Plant.current"][0] == 0.0


def test_fmpy_ssp_runner_is_our_jacobi_one_step_early_but_for_the_first_inputs(fmpy_ssp, fmu_dir):
    path, result = fmpy_ssp
    ours = our_master(path, "jacobi")  # the same .ssp, its ParameterBinding read by our master
    assert len(ours) == N + 1 and ours["Plant.position"][0] == 1e-3
    # the runner with our initialization (no zeros) is our jacobi run shifted by one step, to 1e-9
    initialized = fmpy_runner_by_hand(fmu_dir, zero_start=False)
    np.testing.assert_allclose(initialized["Plant.position"], ours["Plant.position"][1:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(initialized["Controller.u"], ours["Controller.u"][1:], rtol=0, atol=1e-9)
    # so what sets fmpy's trajectory apart from ours (shifted) is the zero inputs of the first step:
    # the plant starts one step late, and the controller's first samples saw position 0, not 1 mm
    shifted = result["Plant.position"] - ours["Plant.position"][1:]
    assert abs(shifted[0]) > 1e-6 and np.max(np.abs(shifted)) > 1e-5
    assert abs(result["Plant.position"][-1] - 5e-3) < 1e-4  # both still reach the reference


def test_fmpy_ssp_runner_ignores_parameter_bindings(fmpy_ssp):
    from fmpy.ssp.simulation import simulate_ssp

    path, _ = fmpy_ssp
    bare = simulate_ssp(str(path), stop_time=10 * STEP, step_size=STEP)
    assert bare["Plant.position"][0] == 0.0  # the FMU's default position_start, not the binding's 1 mm
    assert bare["Controller.u"][0] < 0.0  # and the default reference (0), not 5 mm


@pytest.mark.hosts("ecos")
def test_shipped_clutch_loop_in_ecos_ssp_reader_matches_our_master(fmu_dir, tmp_path):
    """models/systems/clutch_loop.ssd, flattened as for libcosim, read by Ecos's own SSP reader, equals
    our master's jacobi run to 1e-9 m."""
    import shutil
    import zipfile

    from cosim_systems import flat_clutch_loop
    from ecos_host import run_ecos_ssp

    from cosim.master.system import System

    root = Path(__file__).resolve().parents[2]
    folder = tmp_path / "flat"
    folder.mkdir()
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(flat_clutch_loop(root / "models" / "systems" / "clutch_loop.ssd"))
    fmus = {}
    for unit, name in (("Plant", "ClutchActuator"), ("Controller", "TripleStepController")):
        fmus[unit] = shutil.copy(fmu_dir / f"{name}.fmu", folder / f"{name}.fmu")
    archive = tmp_path / "clutch_loop.ssp"  # Ecos reads zipped .ssp files
    with zipfile.ZipFile(archive, "w") as zf:
        for member in (ssd, *fmus.values()):
            zf.write(member, Path(member).name)
    start = {("Plant", "position_start"): 1e-3, ("Controller", "position_ref"): 5e-3}
    judge = run_ecos_ssp(archive, fmus, start, 1e-3, 0.3, [("Plant", "position"), ("Controller", "u")])
    with System.load(ssd) as system:
        ours = system.run(
            0.3,
            algorithm="jacobi",
            record=["Plant.position", "Controller.u"],
            start_values={"Plant": {"position_start": 1e-3}, "Controller": {"position_ref": 5e-3}},
        )
    assert abs(judge["Plant.position"][-1] - 5e-3) < 1e-4
    np.testing.assert_allclose(ours.data["Plant.position"], judge["Plant.position"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.data["Controller.u"], judge["Controller.u"], rtol=0, atol=1e-9)


# -- the C FMUs we build: libcosimpy, ecospy and fmpy agree on each ---------------------------------
C_CASES = {
    # model: (inputs, recorded outputs, stop [s])
    "ClutchActuatorC": ({"duty_percent": [(0.0, 0.0), (0.02, 30.0), (0.15, -20.0)]},
                        ["pos_mm", "current_A", "friction_force_N"], 0.3),
    "PIDControllerC": ({"ref_mm": [(0.0, 0.0), (0.01, 8.0)], "pos_mm": [(0.0, 0.0), (0.1, 4.0), (0.2, 7.9)]},
                       ["duty_percent"], 0.3),
    "TripleStepControllerC": ({"position_ref": [(0.0, 0.0), (0.01, 8e-3)],
                               "position": [(0.0, 0.0), (0.1, 4e-3), (0.2, 7.9e-3)], "current": [(0.0, 2.0)],
                               "battery_voltage": [(0.0, 12.0)]},
                              ["u", "velocity_estimate", "force_estimate"], 0.3),
    "VehicleDriveline": ({"clutch_position_mm": [(0.0, 11.0), (0.3, 6.0), (0.6, 4.0), (1.0, 1.0)],
                          "throttle": [(0.0, 0.0), (0.2, 0.4)], "gear": [(0.0, 1)]},
                         ["engine_speed", "vehicle_speed", "clutch_slip_speed", "clutch_torque"], 1.5),
}


@pytest.mark.hosts("libcosim", "ecos")
@pytest.mark.parametrize("model", list(C_CASES))
def test_the_hosts_agree_on_our_c_fmus(fmu_dir, model):
    """The cfmu layer in three independent hosts: the same outputs to 1e-9 (libcosim's time is
    integer nanoseconds, its observer reads Real and Integer outputs: the driveline's Booleans are
    not recorded)."""
    inputs, outputs, stop = C_CASES[model]
    comparison = compare_hosts(fmu_dir / f"{model}.fmu", inputs, outputs, 1e-3, stop)
    report = "\n".join(comparison.lines())
    assert comparison.unavailable == {}, report
    assert comparison.agree(1e-9), report
    assert all(np.ptp(comparison.results["fmpy"][name]) > 0 for name in outputs), report
