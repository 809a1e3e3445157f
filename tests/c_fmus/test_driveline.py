"""The VehicleDriveline C FMU: engine, dry clutch with exact stick/slip, gearbox, vehicle.

Built from src/clutch_fmu/c_fmus/VehicleDriveline/driveline.c with the interface of
clutch_fmu.c_fmus.driveline; driven with fmpy's FMU2Slave, inputs held over each communication step.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from clutch_fmu.c_fmus.driveline import load_driveline, spring
from cosim.conformance.check import check_fmu, failures
from cosim.master.fmilog import release, routed_callbacks

DATA = load_driveline()
P = DATA.values
STEP = 1e-3  # s, communication step
REALS = ("engine_speed", "vehicle_speed", "clutch_slip_speed", "clutch_torque", "clutch_capacity",
         "release_force", "engine_work", "clutch_heat", "driveline_loss", "resistance_work", "kinetic_energy")
BOOLS = ("clutch_locked", "engine_stalled")


def gear_factor(gear: int) -> float:
    """Input shaft speed per vehicle speed [1/m]."""
    return DATA.gear_ratios[gear - 1] * P["final_drive_ratio"] / P["wheel_radius"]


def ramp(t0: float, duration: float, start: float, end: float):
    """A position ramp [mm] from `start` at t0 to `end` at t0 + duration, held outside."""
    return lambda t: start + (end - start) * min(max((t - t0) / duration, 0.0), 1.0)


def launch_position(duration: float = 1.0):
    """Clutch released (11 mm) for 0.2 s, then engaged to 1 mm over `duration`."""
    return ramp(0.2, duration, 11.0, 1.0)


@pytest.fixture(scope="module")
def fmu(fmu_dir):
    return fmu_dir / "VehicleDriveline.fmu"  # built once, by clutch-fmu build's registry (conftest)


@pytest.fixture(scope="module")
def unzipped(fmu, tmp_path_factory):
    return extract(str(fmu), unzipdir=str(tmp_path_factory.mktemp("drv_unzipped")))


class LogCapture:
    def __init__(self):
        self.messages: list[str] = []
        self.callbacks, self.key = routed_callbacks(lambda status, category, text: self.messages.append(text))

    def __del__(self):
        release(self.key)


def instantiate(unzipped, callbacks=None, **parameters) -> tuple[FMU2Slave, dict[str, int]]:
    md = read_model_description(unzipped)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="driveline")
    s.instantiate(callbacks=callbacks)
    s.setupExperiment(startTime=0.0)
    for name, value in parameters.items():
        s.setReal([vr[name]], [value])
    return s, vr


def run(unzipped, position, throttle, gear, stop: float, step: float = STEP, **parameters) -> dict:
    """Simulate to `stop`; `position` [mm], `throttle`, `gear` are functions of t, set at the start of
    each step and held over it. The outputs are read at each communication point after the inputs
    there were set; returns name -> array, with `time`."""
    s, vr = instantiate(unzipped, **parameters)
    real_vrs, bool_vrs = [vr[n] for n in REALS], [vr[n] for n in BOOLS]
    rows, flags, times = [], [], []
    n = int(round(stop / step))

    def set_inputs(t):
        s.setReal([vr["clutch_position_mm"], vr["throttle"]], [position(t), throttle(t)])
        s.setInteger([vr["gear"]], [gear(t)])

    try:
        set_inputs(0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        for k in range(n + 1):
            t = k * step
            set_inputs(t)
            rows.append(s.getReal(real_vrs))
            flags.append(s.getBoolean(bool_vrs))
            times.append(t)
            if k < n:
                s.doStep(t, step)
        s.terminate()
    finally:
        s.freeInstance()
    result = {name: np.array(col) for name, col in zip(REALS, np.array(rows).T, strict=True)}
    result.update({name: np.array(col, dtype=bool)
                   for name, col in zip(BOOLS, np.array(flags).T, strict=True)})
    result["time"] = np.array(times)
    return result


def const(value):
    return lambda t: value


def balance(r) -> np.ndarray:
    """engine work - (change of kinetic energy + clutch heat + driveline loss + resistance work) [J]."""
    return r["engine_work"] - (r["kinetic_energy"] - r["kinetic_energy"][0] + r["clutch_heat"]
                               + r["driveline_loss"] + r["resistance_work"])


def transitions(flag: np.ndarray) -> int:
    return int(np.count_nonzero(np.diff(flag.astype(int))))


@pytest.fixture(scope="module")
def default_launch(unzipped):
    """Throttle 0.3, first gear, clutch 11 mm -> 1 mm over 1 s, 5 s."""
    return run(unzipped, launch_position(1.0), const(0.3), const(1), 5.0)


def test_energy_balance_of_a_launch(default_launch):
    r = default_launch
    residual = balance(r)
    work = r["engine_work"][-1]
    print(f"launch: engine work {work:.1f} J, residual {residual[-1]:.3g} J ({residual[-1] / work:.2e}), "
          f"clutch heat {r['clutch_heat'][-1]:.1f} J, v(3 s) = {r['vehicle_speed'][3000]:.3f} m/s")
    assert work > 1e4 and r["clutch_heat"][-1] > 100.0 and r["driveline_loss"][-1] > 0.0
    assert r["resistance_work"][-1] > 0.0 and r["kinetic_energy"][-1] > 1e3
    assert abs(residual[-1]) < 0.01 * work
    assert np.max(np.abs(residual)) < 1e-6 * work  # the scheme closes it to truncation error throughout


def test_energy_balance_with_a_gear_change(unzipped):
    """1st, clutch released at 2 s, 2nd at 2.3 s (the synchronizer's loss counts), re-engaged."""
    def position(t):
        return launch_position(1.0)(t) if t < 2.0 else ramp(2.0, 0.1, 1.0, 11.0)(t) if t < 2.4 \
            else ramp(2.4, 0.8, 11.0, 1.0)(t)

    r = run(unzipped, position, const(0.3), lambda t: 1 if t < 2.3 else 2, 5.0)
    k = int(2.3 / STEP)
    sync = r["driveline_loss"][k] - r["driveline_loss"][k - 1]
    print(f"gear change: synchronizer loss {sync:.2f} J, residual {balance(r)[-1]:.3g} J")
    assert sync > 0.0
    input_speed = r["engine_speed"][k] - r["clutch_slip_speed"][k]  # synchronized with the wheels
    assert input_speed == pytest.approx(gear_factor(2) * r["vehicle_speed"][k], rel=1e-12)
    assert np.max(np.abs(balance(r))) < 1e-6 * r["engine_work"][-1]
    assert r["clutch_locked"][-1] and transitions(r["clutch_locked"]) == 3  # lock, release, lock


def test_the_clutch_locks_once_when_the_slip_reaches_zero(default_launch):
    r = default_launch
    locked = r["clutch_locked"]
    assert transitions(locked) == 1 and not locked[0] and locked[-1]  # exactly one lock, no chatter
    k = int(np.argmax(locked))
    print(f"lock-up at t = {r['time'][k]:.3f} s, {r['engine_speed'][k]:.1f} rad/s, "
          f"clutch heat {r['clutch_heat'][k]:.1f} J")
    before, after = slice(int(0.5 / STEP), k), slice(k, None)
    assert np.all(r["clutch_slip_speed"][before] > 0.0)  # engine ahead until it locks
    assert r["clutch_slip_speed"][k - 1] < 2.0  # it closed to zero, did not jump
    assert np.all(r["clutch_slip_speed"][after] == 0.0)
    # one speed: the engine turns with the gearbox input shaft
    np.testing.assert_allclose(r["engine_speed"][after], gear_factor(1) * r["vehicle_speed"][after],
                               rtol=1e-12)
    torque, capacity = r["clutch_torque"][after], r["clutch_capacity"][after]
    assert np.all(np.abs(torque) <= capacity) and torque[0] > 0.0
    assert np.all(np.diff(r["clutch_heat"][after]) == 0.0)  # no slip, no heat


def test_the_events_are_located_inside_the_step(unzipped):
    """Halving the internal step changes nothing that matters: the lock is found where it is, not at
    the end of a substep. With inputs constant between 0.5 ms grid points."""
    def position(t):
        return 11.0 if t < 0.2 else 5.0 if t < 0.6 else 1.0

    fine, coarse = (run(unzipped, position, const(0.3), const(1), 2.0, internal_step=h)
                    for h in (1e-4, 2.5e-5))
    for name in ("engine_speed", "vehicle_speed", "clutch_heat", "engine_work"):
        np.testing.assert_allclose(fine[name][-1], coarse[name][-1], rtol=1e-7, err_msg=name)
    assert transitions(fine["clutch_locked"]) == transitions(coarse["clutch_locked"]) == 1


def test_engine_braking_power_flows_back(unzipped):
    """Coasting at 10 m/s in 2nd, engine at idle, clutch engaged with throttle 0: the slip is negative
    (the wheels pull the engine up), it locks once, the clutch torque is negative while locked, and the
    efficiency losses still only grow."""
    r = run(unzipped, ramp(0.1, 0.5, 11.0, 1.0), const(0.0), const(2), 2.0, vehicle_speed_start=10.0)
    locked = r["clutch_locked"]
    k = int(np.argmax(locked))
    assert transitions(locked) == 1 and np.all(r["clutch_slip_speed"][:k] < 0.0)
    assert np.all(r["clutch_torque"][k:] < 0.0) and r["engine_work"][-1] < 0.0
    assert np.all(np.diff(r["driveline_loss"]) >= 0.0) and np.all(np.diff(r["clutch_heat"]) >= 0.0)
    assert np.max(np.abs(balance(r))) < 1e-6 * abs(r["engine_work"][-1])


@pytest.mark.parametrize("position", [8.5, 12.0])
def test_no_torque_past_the_kiss_point(unzipped, position):
    r = run(unzipped, const(position), const(0.0), const(1), 1.0)
    assert np.all(r["clutch_torque"] == 0.0) and np.all(r["clutch_capacity"] == 0.0)
    assert np.all(r["vehicle_speed"] == 0.0) and not r["clutch_locked"].any()
    np.testing.assert_allclose(r["engine_speed"], P["idle_speed"], rtol=1e-9)  # the governor holds idle


def test_a_locked_clutch_released_past_the_kiss_point_unlocks(unzipped):
    r = run(unzipped, lambda t: launch_position(1.0)(t) if t < 2.0 else 9.0, const(0.3), const(1), 2.5)
    k = int(2.0 / STEP)
    assert r["clutch_locked"][k - 1] and not r["clutch_locked"][k:].any()
    assert np.all(r["clutch_torque"][k:] == 0.0)


def test_neutral_engaged_clutch_spins_the_input_shaft_only(unzipped):
    r = run(unzipped, const(0.0), const(0.0), const(0), 1.0)
    assert r["clutch_locked"].all() and np.all(r["vehicle_speed"] == 0.0)
    np.testing.assert_allclose(r["engine_speed"], P["idle_speed"], rtol=1e-9)


def test_release_force_and_capacity_follow_the_position_directly(unzipped):
    s, vr = instantiate(unzipped)
    load, x0, kiss = spring(), spring().x0, P["kiss_point"]
    full = 2.0 * P["clutch_friction_coefficient"] * P["clutch_mean_radius"] * P["clutch_clamp_force"]
    try:
        s.enterInitializationMode()
        s.exitInitializationMode()
        for x, capacity in ((0.0, full), (x0, full), ((x0 + kiss) / 2, full / 2), (kiss, 0.0), (0.011, 0.0)):
            s.setReal([vr["clutch_position_mm"]], [1e3 * x])  # direct feedthrough: no step
            force, cap = s.getReal([vr["release_force"], vr["clutch_capacity"]])
            assert force == pytest.approx(load.force(x), rel=1e-9, abs=1e-9)
            assert cap == pytest.approx(capacity, rel=1e-9, abs=1e-12)
    finally:
        s.freeInstance()
    assert 1.4 < full / max(DATA.torque_map_torque) < 1.6  # capacity ~1.5 x peak engine torque


def test_a_locked_clutch_breaks_away_when_the_torque_exceeds_the_capacity(unzipped):
    """Locked after the launch, then released slowly towards the kiss point: it slips once the torque
    it carries exceeds the (static) capacity, with the engine ahead."""
    r = run(unzipped, lambda t: launch_position(1.0)(t) if t < 2.5 else ramp(2.5, 2.0, 1.0, 7.9)(t),
            const(0.3), const(1), 4.5)
    locked = r["clutch_locked"]
    assert transitions(locked) == 2  # locks, breaks away, no relock
    k = len(locked) - int(np.argmax(locked[::-1]))  # first sample after the last locked one
    static = P["clutch_static_friction_coefficient"] / P["clutch_friction_coefficient"]
    held = slice(int(np.argmax(locked)), k)
    assert np.all(np.abs(r["clutch_torque"][held]) <= static * r["clutch_capacity"][held])
    print(f"break-away at t = {r['time'][k]:.3f} s: torque {r['clutch_torque'][k - 1]:.2f} N.m, "
          f"static capacity {static * r['clutch_capacity'][k - 1]:.2f} N.m")
    assert r["clutch_torque"][k - 1] > 0.95 * static * r["clutch_capacity"][k - 1]  # at the limit
    assert np.all(r["clutch_slip_speed"][k + 1:] > 0.0)
    np.testing.assert_array_equal(r["clutch_torque"][k:], r["clutch_capacity"][k:])


def test_an_aggressive_launch_stalls_the_engine(unzipped, default_launch):
    r = run(unzipped, launch_position(0.1), const(0.0), const(1), 3.0)
    stalled = r["engine_stalled"]
    assert stalled[-1] and transitions(stalled) == 1  # latched
    assert r["engine_speed"][-1] == 0.0 and r["vehicle_speed"][-1] == 0.0  # at rest, held
    k = int(np.argmax(stalled))
    assert r["engine_speed"][k - 1] >= P["stall_speed"] > r["engine_speed"][k]
    assert np.max(np.abs(balance(r))) < 1e-6 * np.max(np.abs(r["clutch_heat"]))
    # the default launch does not stall
    assert not default_launch["engine_stalled"].any()
    print(f"default launch: lowest engine speed {default_launch['engine_speed'].min():.1f} rad/s "
          f"(stall {P['stall_speed']:.1f})")
    assert default_launch["engine_speed"].min() > P["stall_speed"]


def test_clutch_fmu_check_passes(fmu):
    assert failures(check_fmu(fmu)) == []


def test_bad_parameters_are_a_clear_fmi2_error(unzipped):
    for name, value, reason in (("vehicle_mass", -1.0, "parameter vehicle_mass = -1 must be > 0 kg"),
                                ("kiss_point", 0.001, "parameter kiss_point = 0.001 must be > the diaphragm "
                                 "spring's contact point x0"),
                                ("stall_speed", 100.0, "below idle_speed")):
        log = LogCapture()
        s, _ = instantiate(unzipped, callbacks=log.callbacks, **{name: value})
        try:
            s.enterInitializationMode()
            with pytest.raises(FMICallException):
                s.exitInitializationMode()
        finally:
            s.freeInstance()
        assert any(reason in m for m in log.messages), log.messages


def test_a_gear_outside_the_gearbox_is_refused(unzipped):
    log = LogCapture()
    s, vr = instantiate(unzipped, callbacks=log.callbacks)
    try:
        with pytest.raises(FMICallException):
            s.setInteger([vr["gear"]], [6])
        s.enterInitializationMode()
        s.exitInitializationMode()  # the refused set changed nothing
    finally:
        s.freeInstance()
    assert any("gear = 6 is outside [0, 5]" in m for m in log.messages), log.messages
