"""The saturation-aware set-point planner (control/planner.py, issue 19 item 5): the septic blend against
its closed form and an independent linear solve, the plan rest-to-rest within its duty bound and on the
variable-step plant's trajectory, the controller switch off by default, and the closed loop near T_min."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from clutch_fmu.control.model import ControllerModel
from clutch_fmu.control.planner import TrajectoryPlanner, septic_blend
from clutch_fmu.control.setpoint import SetpointGenerator
from clutch_fmu.control.settings import load_controller
from clutch_fmu.control.triple_step import TripleStepController
from clutch_fmu.errors import ClutchFmuError, ParameterError
from clutch_fmu.plant.actuator import ActuatorPlant, SolverTolerances
from clutch_fmu.studies.closed_loop import holding_current, run_closed_loop
from clutch_fmu.studies.fastest import fastest_steps
from clutch_fmu.studies.metrics import segment_metrics
from clutch_fmu.studies.scenarios import load_scenario

TS = 1e-3
MARGIN = 0.9
STEPS = ((1e-3, 11e-3), (11e-3, 1e-3), (11e-3, 12e-3), (12e-3, 11e-3), (0.0, 13e-3), (13e-3, 0.0),
         (10e-3, 10.2e-3))


@pytest.fixture(scope="module")
def settings():
    return load_controller()


def planner(settings, voltage: float = 12.0, substeps: int = 20) -> TrajectoryPlanner:
    return TrajectoryPlanner(ControllerModel(settings.plant), TS, 1e-4, MARGIN, voltage, braking_time=8e-3,
                             substeps=substeps)


def rest(p: TrajectoryPlanner, x: float) -> tuple[float, float, float]:
    return (x, 0.0, p.model.spring.force(x) / p.model.plant.thrust_per_ampere)


def test_septic_from_rest_is_the_closed_form_smoothstep():
    x0, x1, t = 2e-3, 7e-3, 0.01
    blend = septic_blend((x0, 0.0, 0.0, 0.0), x1, t)
    for sigma in np.linspace(0.0, 1.0, 11):
        d = x1 - x0
        p = x0 + d * sigma**4 * (35 - 84 * sigma + 70 * sigma**2 - 20 * sigma**3)
        v = d / t * 140 * sigma**3 * (1 - sigma) ** 3
        got = blend(sigma * t)
        assert got[0] == pytest.approx(p, abs=1e-15)
        assert got[1] == pytest.approx(v, abs=1e-12)


def test_septic_meets_its_eight_end_conditions_as_a_linear_solve_does():
    begin, target, t = (1e-3, 0.12, -15.0, 4.0e3), 2.1e-3, 8e-3
    blend = septic_blend(begin, target, t)
    # independent: the 8 coefficients of p(tau) from p, p', p'', p''' at 0 and T by numpy
    rows, rhs = [], [*begin, target, 0.0, 0.0, 0.0]
    for tau in (0.0, t):
        for d in range(4):
            rows.append([math.perm(n, d) * tau ** (n - d) if n >= d else 0.0 for n in range(8)])
    c = np.linalg.solve(np.array(rows), np.array(rhs))
    for tau in np.linspace(0.0, t, 9):
        ref = [sum(math.perm(n, d) * c[n] * tau ** (n - d) for n in range(d, 8)) for d in range(4)]
        got = blend(tau)
        for d in range(4):
            assert got[d] == pytest.approx(ref[d], rel=1e-9, abs=1e-8 * abs(begin[d]))  # rounding
    end = blend(t)  # rest on the target, to rounding of each derivative's scale
    for d, want in enumerate((target, 0.0, 0.0, 0.0)):
        assert end[d] == pytest.approx(want, abs=1e-10 * abs(begin[d]))


def _monotone(begin, target, t) -> bool:
    blend = septic_blend(begin, target, t)
    speeds = [blend(tau)[1] for tau in np.linspace(0.0, t, 2001)]
    return min(speeds) >= -1e-12 * max(speeds)


@pytest.mark.parametrize("v, a, j", [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 6.0, 0.0),
                                     (1.0, -3.0, 0.0), (1.0, 10.0, -20.0)])
def test_the_switch_distance_gives_a_monotone_blend_and_3_7_v_t_is_its_edge(v, a, j):
    t = 1.0
    assert _monotone((0.0, v, a, j), v * t / 2 + a * t**2 / 12 + j * t**3 / 120, t)
    if a == j == 0.0:
        assert _monotone((0.0, v, a, j), 0.43 * v * t, t)
        assert not _monotone((0.0, v, a, j), 0.42 * v * t, t)  # below 3/7 v T the speed reverses


@pytest.mark.parametrize("voltage", [9.0, 12.0, 16.0])
def test_plan_is_rest_to_rest_monotone_and_within_the_duty_margin(settings, voltage):
    p = planner(settings, voltage)
    for a, b in STEPS:
        plan = p.plan(rest(p, a), b)
        s = math.copysign(1.0, b - a)
        assert plan[0][:2] == (a - b, 0.0)  # starts at rest on a
        assert all(s * row[0] <= 1e-12 for row in plan)  # never past the target
        assert all(s * row[1] >= -1e-9 for row in plan)  # never backwards
        assert abs(plan[-1][0]) < 1e-5 and abs(plan[-1][1]) < 5e-3  # within a sample of rest on b
        # the duty the law asks at each sample (the plan's mean over the sample, ZOH): |u| <= margin
        duties = [p.duty_for((row[0] + b, row[1], row[4]), row[2], row[3]) for row in plan]
        assert max(abs(u) for u in duties) <= MARGIN + 1e-9
        if abs(b - a) >= 1e-3:  # saturated start (a 0.2 mm step switches within the first sample)
            assert duties[0] == pytest.approx(s * MARGIN, abs=1e-9)


def test_plan_follows_the_variable_step_plant_at_the_margin_duty(settings):
    """Phase 1 (before the braking blend) is the plant's own trajectory at u = margin: the RK4 of the
    planner against ActuatorPlant's Rosenbrock solver at tight tolerances. At the shipped 20 substeps
    the RK4 is 3e-6 m/s off (the kinks of the va table), at 100 within 2e-8 m/s."""
    p = planner(settings, settings.plant.battery_voltage, substeps=100)
    a, b = 1e-3, 11e-3
    plan = p.plan(rest(p, a), b)
    plant = ActuatorPlant(settings.plant, tolerances=SolverTolerances(1e-9, 1e-12))
    plant.reset(a, 0.0, holding_current(plant.model, a))
    n_blend = int(p.braking_time / TS) + 1
    for k, row in enumerate(plan[:-n_blend]):
        x1, x2, x3 = plant.y
        assert row[0] + b == pytest.approx(x1, abs=1e-9), k
        assert row[1] == pytest.approx(x2, abs=1e-7), k
        assert row[4] == pytest.approx(x3, abs=1e-4), k
        plant.advance(MARGIN, 0.0, TS)


def test_update_outputs_the_plan_then_exact_rest_and_passes_smooth_changes(settings):
    p = planner(settings)
    p.reset(1e-3)
    assert p.update(1e-3) == (1e-3, 0.0, 0.0, 0.0)
    first = p.update(11e-3)
    assert first[0] == pytest.approx(1e-3, abs=1e-18) and first[1:3] == (0.0, 0.0)  # rest on 1 mm
    assert first[3] > 0.0  # the jerk of the saturated start
    n = len(p.plan(rest(p, 1e-3), 11e-3))
    out = [p.update(11e-3) for _ in range(n + 2)]
    assert out[-1] == (11e-3, 0.0, 0.0, 0.0)
    assert all(y[0] <= 11e-3 + 1e-12 for y in out)
    snap = p.snapshot()
    d = (11e-3 + 5e-5) - 11e-3  # below the threshold: passed through, backward differences
    smooth = p.update(11e-3 + 5e-5)
    assert smooth == (11e-3 + 5e-5, d / TS, d / TS / TS, d / TS / TS / TS)
    p.restore(snap)
    assert p.update(11e-3 + 5e-5) == smooth  # the snapshot continues bit for bit


def test_a_target_out_of_reach_is_an_error_naming_it(settings):
    p = TrajectoryPlanner(ControllerModel(settings.plant), TS, 1e-4, 0.02, 9.0)
    with pytest.raises(ClutchFmuError, match="does not reach 0.016 m"):
        p.plan(rest(p, 1e-3), 16e-3)
    with pytest.raises(ClutchFmuError, match="duty_margin"):
        TrajectoryPlanner(ControllerModel(settings.plant), TS, 1e-4, 1.2, 12.0)


def test_the_shipped_default_shapes_and_the_switch_selects_the_planner(settings, tmp_path):
    assert not settings.setpoint.planner
    assert isinstance(TripleStepController(settings).setpoint, SetpointGenerator)
    on = replace(settings, setpoint=replace(settings.setpoint, planner=True))
    assert isinstance(TripleStepController(on).setpoint, TrajectoryPlanner)
    path = edited_controller(tmp_path, 'duty_margin = { value = 0.9,', 'duty_margin = { value = 1.5,')
    with pytest.raises(ParameterError, match=r"controller.toml: \[setpoint\] duty_margin"):
        load_controller(path)


def edited_controller(tmp_path, old: str, new: str):
    """A copy of the shipped models/ data in tmp_path with `old` replaced by `new` in controller.toml."""
    from clutch_fmu.datafile import models_dir
    text = (models_dir() / "controller.toml").read_text()
    assert old in text
    (tmp_path / "controller.toml").write_text(text.replace(old, new))
    for name in ("actuator.toml", "va_map.csv"):
        (tmp_path / name).write_text((models_dir() / name).read_text())
    return tmp_path / "controller.toml"


def test_closed_loop_with_the_planner_settles_within_1_25_t_min(settings):
    """The 1 mm steps: today's shaping takes 4.5-5.3 T_min; the planner at margin 0.9 within 1.25."""
    scenario = load_scenario("step-11-12")
    on = replace(settings, setpoint=replace(settings.setpoint, planner=True, duty_margin=MARGIN))
    out = run_closed_loop(scenario, "default", settings=on)
    segments = scenario.segments()
    metrics = segment_metrics(out["time"], out["reference"], out["position"], out["u"], segments)
    for m, fast in zip(metrics, fastest_steps(settings.plant, segments), strict=True):
        assert m.settling_time is not None and m.settling_time < 1.25 * fast.settling_time
        assert m.overshoot < 0.1e-3 and m.steady_state_error < 0.05e-3


def test_a_braking_that_would_need_more_than_the_margin_is_lengthened(settings):
    """The envelope's slowest plant at 9 V (R +35 %): braking 12 -> 11 mm within 8 ms needs more than
    the margin; the planner lengthens T_b by 1.25 until it does not."""
    from clutch_fmu.studies.planner_study import CASES

    slow = ControllerModel(CASES["slowest"].apply(settings.plant))
    p = TrajectoryPlanner(slow, TS, 1e-4, MARGIN, 9.0, braking_time=8e-3)
    start = (12e-3, 0.0, slow.spring.force(12e-3) / slow.plant.thrust_per_ampere)
    _, braking, driving = p._plan_with(start, 11e-3, 8e-3)
    assert max(braking, driving) > MARGIN
    plan = p.plan(start, 11e-3)
    duties = [p.duty_for((row[0] + 11e-3, row[1], row[4]), row[2], row[3]) for row in plan]
    assert max(abs(u) for u in duties) <= MARGIN + 1e-9


def test_follow_on_the_plans_own_states_switches_where_the_plan_does(settings):
    """Fed the plan's own states (an observer on the planner's model), `follow` drives at the margin,
    switches in the plan's switch sample and then gives the plan's braking rows: the feedback form of
    the same plan (differences only from the blend's clock, 1e-12 m)."""
    for a, b in ((1e-3, 11e-3), (11e-3, 1e-3), (12e-3, 11e-3)):
        p = planner(settings)
        plan = p.plan(rest(p, a), b)
        q = planner(settings)
        q.reset(a)
        s = 1.0 if b > a else -1.0
        for row in plan:
            state = (row[0] + b, row[1], row[4])
            out = q.follow(b, state)
            assert out[0] == pytest.approx(row[0] + b, abs=1e-12)
            assert out[1] == pytest.approx(row[1], abs=1e-9)
            assert out[3] == pytest.approx(row[3], rel=1e-6, abs=1e-6), (a, b)
        assert q.follow(b, (b, 0.0, plan[-1][4])) == (b, 0.0, 0.0, 0.0)  # then at rest on the target
        phase1 = [k for k, row in enumerate(plan) if q.duty_for((row[0] + b, row[1], row[4]), row[2],
                                                                  row[3]) == pytest.approx(s * MARGIN)]
        assert phase1 and phase1 == list(range(len(phase1)))  # the drive samples come first


@pytest.mark.parametrize("scenario_name", ["step-0-10-11-0", "step-1-11", "step-11-12", "full-stroke"])
def test_feedback_at_full_drive_settles_within_1_1_t_min_on_the_nominal_plant(settings, scenario_name):
    """The envelope's aim on the nominal plant: the switch in feedback with phase 1 at full duty
    settles within 1.1 T_min (1.01-1.08 measured, the band's crossing interpolated), the open-loop plan
    at margin 0.9 in 1.10-1.14 T_min on every step."""
    scenario = load_scenario(scenario_name)
    segments = scenario.segments()
    fast = fastest_steps(settings.plant, segments)
    ratios = {}
    for label, extra in (("feedback", dict(feedback=True, drive_margin=1.0)), ("open", {})):
        on = replace(settings, setpoint=replace(settings.setpoint, planner=True, duty_margin=MARGIN, **extra))
        out = run_closed_loop(scenario, "default", settings=on)
        metrics = segment_metrics(out["time"], out["reference"], out["position"], out["u"], segments)
        ratios[label] = [m.settling_time_interpolated / f.settling_time
                         for m, f in zip(metrics, fast, strict=True)]
        assert all(m.overshoot < 0.1e-3 and m.steady_state_error < 0.05e-3 for m in metrics), label
    assert max(ratios["feedback"]) < 1.1
    assert min(ratios["open"]) > 1.09


def test_a_drive_margin_above_one_is_refused_naming_it(settings, tmp_path):
    path = edited_controller(tmp_path, 'drive_margin = { value = 1.0,', 'drive_margin = { value = 1.2,')
    with pytest.raises(ParameterError, match=r"\[setpoint\] drive_margin: must be in \(0, 1\]"):
        load_controller(path)
    assert not settings.setpoint.feedback and settings.setpoint.drive_margin == 1.0
