"""The report's "Edges" section (issue 19 item 7): the plant and the controller at the edges.

Four experiments, each run here (SI inside; the section shows mm, ms, um):

1. end-stop impact: `ActuatorPlant` from rest at 8 mm driven at duty +1 (-1) into the upper (lower)
   stop, restitution 0 and 0.5, sampled every 0.1 ms: position and stop force against time; impact
   speed (the last sample before the first contact), peak and resting stop force, final position
   against the stop's.
2. holding: released from 8 mm at u = 0, and at rest at 8 mm with a thrust exceeding the spring by 0.5
   and 0.9 of the break-away force Fc(8 mm) (as tests/plant/test_holding.py), each model: the travel
   over 10 s (the release: from 1 s to 11 s, after it has come to rest).
3. unmeasured battery: 9, 10, 12, 14, 16 V measured and unmeasured (the controller estimates it),
   the worst settling, overshoot and steady error over the step scenarios in the all-C loop; the
   estimate against time for one run of the plain-Python loop (`TripleStepController.vbat`).
4. the robustness envelope (models/requirements/robustness.toml, `envelope.verify_envelope`): its pass
   fractions; the quick report runs only the first QUICK_SAMPLES Monte Carlo samples.

`edges_section(out_dir, fmu_dir, quick)` runs them, writes the figures beside report.md and returns
the section's lines.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..control.settings import load_controller
from ..plant.actuator import DEFAULT_TOLERANCES, EXACT, REGULARIZED, ActuatorPlant
from ..plant.parameters import ActuatorParameters, load_actuator
from .figures import save_figure
from .markdown import mm, table
from .metrics import SETTLING_TOLERANCE
from .mismatch import Mismatch
from .scenarios import load_scenario

IMPACT_SAMPLE = 1e-5          # s: the impact runs' sampling
IMPACT_TIME = 0.12            # s: from rest at 8 mm to resting on a stop at |u| = 1 (measured: < 80 ms)
START = 8e-3                  # m: where the impact and holding experiments start
RESTITUTIONS = (0.0, 0.5)
HOLD_STEP = 1e-3              # s: the holding runs' communication step (the issue's release)
HOLD_TIME = 10.0              # s: the travel is measured over it
SETTLE_TIME = 1.0             # s: the release has come to rest by then (measured: ~0.6 s)
HOLD_FRACTIONS = (0.5, 0.9)   # of the break-away force Fc(8 mm)
BATTERY_VOLTAGES = (9.0, 10.0, 12.0, 14.0, 16.0)   # V
ESTIMATE_RUN = ("step-0-10-11-0", 14.0)            # the run whose estimate is plotted, V
QUICK_SAMPLES = 8             # the quick report's envelope: the first Monte Carlo samples


# -- 1. end-stop impact --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Impact:
    """A run into a stop: side (+1 upper), restitution [1], samples (time [s], position [m], stop force
    [N]), the impact speed [m/s] (the last sample before the first impact), the stop's position [m]."""

    side: int
    restitution: float
    time: np.ndarray
    position: np.ndarray
    stop_force: np.ndarray
    impact_speed: float
    stop_position: float
    impact_time: float  # s: the end of the sample in which it first reached the stop


    def at_rest(self) -> float:
        """The first sample from which on the position stays at the stop [s]."""
        off = np.flatnonzero(self.position != self.stop_position)
        return float(self.time[off[-1] + 1]) if len(off) < len(self.time) else math.nan

    @property
    def rebound(self) -> float:
        """The largest distance from the stop after the first impact [m]."""
        after = self.time >= self.impact_time
        return float(np.max(self.side * (self.stop_position - self.position[after])))

    @property
    def peak_force(self) -> float:
        return float(np.max(np.abs(self.stop_force)))

    @property
    def resting_force(self) -> float:
        return float(self.stop_force[-1])


def held_at(params: ActuatorParameters, model: str, x1: float, net: float) -> tuple[ActuatorPlant, float]:
    """A plant at rest at x1 [m] with the current whose thrust exceeds the spring by `net` [N], and the
    duty that holds that current at rest (va(i) = vbat u)."""
    plant = ActuatorPlant(params, model)
    m = plant.model
    current = (m.spring.force(x1) + net) / m.thrust_per_ampere
    plant.reset(x1, 0.0, current)
    return plant, m.va(current)[0] / m.battery_voltage


def impact_run(params: ActuatorParameters, side: int, restitution: float) -> Impact:
    """From rest at 8 mm on its holding current, duty `side` (+-1) for IMPACT_TIME."""
    plant, _ = held_at(params.replace("edges", stop_restitution=restitution), REGULARIZED, START, 0.0)
    n = int(round(IMPACT_TIME / IMPACT_SAMPLE))
    t, x, f = np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1)
    x[0] = plant.y[0]
    speed = hit = math.nan
    for k in range(1, n + 1):
        before = plant.y[1]
        plant.advance(float(side), 0.0, IMPACT_SAMPLE)
        t[k], x[k], f[k] = k * IMPACT_SAMPLE, plant.y[0], plant.stop_force
        if math.isnan(speed) and (plant.contact or plant.y[1] * side < 0.0):
            speed, hit = abs(before), t[k]
    return Impact(side, restitution, t, x, f, speed, plant.stops.position(side), hit)


# -- 2. holding ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Holding:
    """A holding experiment with one friction model: its name, time [s] and position [m] samples, and
    the travel [m] over HOLD_TIME from `start` [s]."""

    experiment: str
    model: str
    time: np.ndarray
    position: np.ndarray
    start: float

    @property
    def travel(self) -> float:
        k = int(round(self.start / HOLD_STEP))
        window = self.position[k:]
        return float(np.max(np.abs(window - window[0])))


def holding_run(params: ActuatorParameters, model: str, fraction: float | None) -> Holding:
    """`fraction` None: the release from 8 mm at u = 0 (HOLD_TIME after SETTLE_TIME); else at rest at
    8 mm with a net force of `fraction` Fc(8 mm) for HOLD_TIME."""
    if fraction is None:
        plant = ActuatorPlant(params, model)
        plant.reset(START, 0.0, 0.0)
        u, start, name = 0.0, SETTLE_TIME, "release from 8 mm at u = 0"
    else:
        level = ActuatorPlant(params).model.friction.level(START)
        plant, u = held_at(params, model, START, fraction * level)
        start, name = 0.0, f"at rest at 8 mm, net force {fraction:g} Fc"
    n = int(round((start + HOLD_TIME) / HOLD_STEP))
    x = np.zeros(n + 1)
    x[0] = plant.y[0]
    for k in range(1, n + 1):
        plant.advance(u, 0.0, HOLD_STEP)
        x[k] = plant.y[0]
    return Holding(name, model, np.arange(n + 1) * HOLD_STEP, x, start)


# -- 3. unmeasured battery -----------------------------------------------------------------------------
@dataclass(frozen=True)
class BatteryRow:
    """Worst over the step scenarios' steps: settling [s] (None: a step never settles), overshoot [m],
    steady error [m]."""

    voltage: float
    measured: bool
    settling: float | None
    overshoot: float
    steady: float


def battery_row(voltage: float, measured: bool, scenarios: Sequence[str], system) -> BatteryRow:
    from .experiment import run_scenario

    segments = []
    for name in scenarios:
        run = run_scenario(name, "default", Mismatch(battery_voltage=voltage, battery_measured=measured),
                           system=system, all_c=True)
        segments += list(run.metrics)
    settle = [m.settling_time for m in segments]
    return BatteryRow(voltage, measured, None if None in settle else max(settle),
                      max(m.overshoot for m in segments), max(m.steady_state_error for m in segments))


def battery_rows(fmu_dir: Path, scenarios: Sequence[str]) -> list[BatteryRow]:
    """Every voltage measured then unmeasured, through one loaded all-C loop."""
    from .experiment import load_loop

    with load_loop("default", Path(fmu_dir), all_c=True) as system:
        return [battery_row(v, measured, scenarios, system)
                for v in BATTERY_VOLTAGES for measured in (True, False)]


def estimate_trace(scenario: str, voltage: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time [s], position [m], the controller's vbat [V]) of the plain-Python loop (as closed_loop.py's)
    on a plant at `voltage` [V], the controller told the battery is unmeasured (`sample`'s vbat unread)."""
    from .closed_loop import holding_current, make_controller

    settings = load_controller()
    settings = replace(settings, battery=replace(settings.battery, measured=False))
    ctrl = make_controller(settings, "default")
    plant = ActuatorPlant(settings.plant.replace("edges", battery_voltage=voltage), REGULARIZED,
                          DEFAULT_TOLERANCES)
    sc = load_scenario(scenario)
    plant.reset(sc.initial_position, 0.0, holding_current(plant.model, sc.initial_position))
    ts = settings.sample_time
    n = int(round(sc.stop_time / ts))
    out = np.zeros((3, n + 1))
    ctrl.reset(sc.reference(0.0), plant.y[0], plant.y[2])
    for k in range(n + 1):
        u = ctrl.sample(sc.reference(k * ts), plant.y[0], plant.y[2], math.nan)
        out[:, k] = (k * ts, plant.y[0], ctrl.vbat)
        if k < n:
            plant.time = k * ts
            plant.advance(u, 0.0, ts)
    return out[0], out[1], out[2]


# -- 4. the envelope -----------------------------------------------------------------------------------
def envelope_run(fmu_dir: Path, quick: bool):
    """`verify_envelope` on models/requirements/robustness.toml: every case, or (quick) the first
    QUICK_SAMPLES Monte Carlo samples."""
    from .envelope import verify_envelope
    from .envelope_spec import SAMPLE
    from .requirements import load_requirements

    spec = load_requirements("robustness")
    cases = None
    if quick:
        cases = [c for c in spec.envelope.cases() if c.kind == SAMPLE][:QUICK_SAMPLES]
    return verify_envelope(spec, spec.controller, Path(fmu_dir), cases=cases)


def step_medians(result) -> list[tuple[str, int, float, float]]:
    """(scenario, step, median T_min [s], median settling [s]) over the cases, per step; a step that
    never settles (or a failed run) counts as inf, and a step whose median is inf is left out."""
    out = []
    for name, nominal in result.nominal_t_min.items():
        for step in range(len(nominal)):
            settle = [_settling(c, name, step) for c in result.cases]
            median = statistics.median(settle) if settle else math.inf
            if math.isfinite(median):
                out.append((name, step + 1, statistics.median(c.t_min[name][step] for c in result.cases),
                            median))
    return out


def _settling(case, name: str, step: int) -> float:
    """A case's settling time [s] of a step (from 0); inf if it never settles or the run failed."""
    metrics = case.metrics[name]
    value = None if isinstance(metrics, str) else metrics[step].settling_time
    return math.inf if value is None else value


def _shown(requirement, value: float) -> str:
    return requirement.shown(value) if math.isfinite(value) else "never"


def envelope_reading(result) -> str:
    """Which required requirements fail and how far, from the numbers; and whether the settling times
    follow T_min over the steps or stay near a floor (the controller's set-point shaping)."""
    failing = [r for r in result.requirements if not r.requirement.aim and not r.passed]
    n = len(result.cases)
    if not failing:
        text = f"Every required requirement holds on the {n} cases run."
    else:
        parts = []
        for r in failing:
            q = r.requirement
            parts.append(f"`{q.name}` (< {q.shown(q.bound)}) is met by {r.met['all']}/{n} cases (median of "
                         f"each case's worst step {_shown(q, r.median)}, worst {_shown(q, r.worst[0])} at "
                         f"{r.worst[1]})")
        text = "Failing: " + "; ".join(parts) + "."
    steps = step_medians(result)
    if len(steps) < 2:
        return text
    t_lo, t_hi = min(s[2] for s in steps), max(s[2] for s in steps)
    s_lo, s_hi = min(s[3] for s in steps), max(s[3] for s in steps)
    best = min(steps, key=lambda s: s[3] / s[2])
    worst = max(steps, key=lambda s: s[3] / s[2])
    text += (f" Over the steps (medians over the cases) T_min ranges from {t_lo * 1e3:.1f} to "
             f"{t_hi * 1e3:.1f} ms ({t_hi / t_lo:.1f}x), the settling time from {s_lo * 1e3:.0f} to "
             f"{s_hi * 1e3:.0f} ms ({s_hi / s_lo:.1f}x); settling / T_min from {best[3] / best[2]:.2f} "
             f"({best[0]} step {best[1]}) to {worst[3] / worst[2]:.2f} ({worst[0]} step {worst[1]}).")
    pole = load_controller().setpoint.pole
    name, step = worst[0], worst[1]
    segment = load_scenario(name).segments()[step - 1]
    size = abs(segment.target - segment.previous)
    t_ref = shaped_settling(size, pole)
    text += (f" The set-point shaping pole⁴/(s + pole)⁴ at {pole:g} rad/s alone brings the reference of that "
             f"{size * 1e3:g} mm step within {SETTLING_TOLERANCE * 1e3:g} mm of its target after "
             f"{t_ref * 1e3:.0f} ms, against the loop's {worst[3] * 1e3:.0f} ms and T_min "
             f"{worst[2] * 1e3:.1f} ms")
    if s_hi / s_lo < 0.5 * t_hi / t_lo and t_ref > 0.8 * worst[3]:
        text += (": the settling time does not scale with what the plant can do, the fixed set-point "
                 "shaping, not the plant, limits the settling against T_min.")
    else:
        text += "."
    return text


def shaped_settling(size: float, pole: float) -> float:
    """The time [s] after which the step response of pole^4 / (s + pole)^4 to a jump of `size` [m] stays
    within the settling band: size e^(-pt) (1 + pt + (pt)^2/2 + (pt)^3/6) = band (it falls monotonically)."""
    from scipy.optimize import brentq

    def left(t: float) -> float:
        a = pole * t
        return size * math.exp(-a) * (1.0 + a + a * a / 2.0 + a ** 3 / 6.0) - SETTLING_TOLERANCE

    return 0.0 if left(0.0) <= 0.0 else float(brentq(left, 0.0, 100.0 / pole, xtol=1e-9))


# -- the figures ---------------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finish(plt, fig, axes, png: Path) -> None:
    """Grids on every axis, the layout tightened, saved atomically at 100 dpi, closed."""
    for ax in np.ravel(axes):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    save_figure(fig, png, dpi=100)
    plt.close(fig)


def impact_figure(runs: Sequence[Impact], png: Path) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex="col")
    for col, side in enumerate((1, -1)):
        for r in (r for r in runs if r.side == side):
            axes[0, col].plot(r.time * 1e3, r.position * 1e3, label=f"e = {r.restitution:g}")
            axes[1, col].plot(r.time * 1e3, r.stop_force, label=f"e = {r.restitution:g}")
        axes[0, col].set_title(f"duty {side:+d}: into the {'upper' if side > 0 else 'lower'} stop")
        axes[0, col].set_ylabel("position [mm]")
        axes[1, col].set_ylabel("stop force [N]")
        axes[1, col].set_xlabel("time [ms]")
        for ax in axes[:, col]:
            ax.legend(loc="best")
    _finish(plt, fig, axes, png)


def holding_figure(runs: Sequence[Holding], png: Path) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6))
    for r in runs:
        style = "-" if r.model == REGULARIZED else "--"
        if r.start == 0.0:
            axes[1].plot(r.time, (r.position - r.position[0]) * 1e6, style,
                         label=f"{r.experiment}, {r.model}")
        else:
            axes[0].plot(r.time, r.position * 1e3, style, label=r.model)
    axes[0].set_title("release from 8 mm at u = 0")
    axes[0].set_ylabel("position [mm]")
    axes[1].set_title("at rest at 8 mm with a net force below break-away")
    axes[1].set_ylabel("travel [µm]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.legend(loc="best", fontsize=8)
    _finish(plt, fig, axes, png)


def estimate_figure(trace: tuple[np.ndarray, np.ndarray, np.ndarray], voltage: float, scenario: str,
                    png: Path) -> None:
    plt = _pyplot()
    t, x, v = trace
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axes[0].plot(t, x * 1e3)
    axes[0].set_ylabel("position [mm]")
    axes[1].plot(t, v, label="estimate")
    axes[1].axhline(voltage, color="tab:gray", linestyle=":", label="the plant's battery")
    axes[1].set_ylabel("battery voltage [V]")
    axes[1].set_xlabel("time [s]")
    axes[1].legend(loc="best")
    fig.suptitle(f"{scenario}, default controller, battery {voltage:g} V unmeasured (plain-Python loop)")
    _finish(plt, fig, axes, png)


# -- the section ---------------------------------------------------------------------------------------
def um(x: float) -> str:
    return f"{x * 1e6:.3f}"


def ms(x: float | None) -> str:
    return "never" if x is None or not math.isfinite(x) else f"{x * 1e3:.1f}"


def edges_section(out_dir: Path, fmu_dir: Path, quick: bool = False) -> list[str]:
    """Run the four experiments, write their figures into out_dir/edges/, return the section's lines."""
    from .requirements import load_requirements

    folder = Path(out_dir) / "edges"
    folder.mkdir(parents=True, exist_ok=True)
    params = load_actuator()
    lines = ["## Edges: end stops, holding, an unmeasured battery, the robustness envelope", ""]

    impacts = [impact_run(params, side, e) for side in (1, -1) for e in RESTITUTIONS]
    impact_figure(impacts, folder / "impact.png")
    lines += ["**End-stop impact.** The plant alone (`ActuatorPlant`, default friction), from rest at 8 mm "
              "on its holding current, driven at duty +1 (−1) into the upper (lower) stop, sampled every "
              f"{IMPACT_SAMPLE * 1e3:g} ms. Impact speed: at the last sample before the first impact; "
              "stop force positive towards larger positions; final position against the stop's "
              "(0: no travel through it). [figure](edges/impact.png)", ""]
    lines += table(["duty", "restitution", "first impact [ms]", "impact speed [mm/s]", "at rest [ms]",
                    "largest rebound [µm]", "peak stop force [N]", "resting stop force [N]",
                    "final − stop [µm]"],
                   [[f"{r.side:+d}", f"{r.restitution:g}", ms(r.impact_time), f"{r.impact_speed * 1e3:.1f}",
                     ms(r.at_rest()), um(r.rebound), f"{r.peak_force:.0f}", f"{r.resting_force:.0f}",
                     um(r.position[-1] - r.stop_position)] for r in impacts])
    lines.append("")

    holding = [holding_run(params, model, f) for model in (REGULARIZED, EXACT)
               for f in (None, *HOLD_FRACTIONS)]
    holding_figure(holding, folder / "holding.png")
    lines += [f"**Holding.** Each friction model at {HOLD_STEP * 1e3:g} ms steps: released from 8 mm "
              f"at u = 0 (the travel from {SETTLE_TIME:g} s, after it has come to rest, for "
              f"{HOLD_TIME:g} s), and at rest at 8 mm with the thrust exceeding the spring by 0.5 and 0.9 of "
              f"the break-away force Fc(8 mm) = {ActuatorPlant(params).model.friction.level(START):.1f} N "
              f"(for {HOLD_TIME:g} s). "
              "Required (issue 19): less than 1 µm in 10 s. [figure](edges/holding.png)", ""]
    lines += table(["experiment", "friction model", "rests at [mm]", f"travel in {HOLD_TIME:g} s [µm]"],
                   [[h.experiment, f"`{h.model}`", mm(h.position[-1]), um(h.travel)] for h in holding],
                   "llrr")
    lines.append("")

    spec = load_requirements()  # the paper's step scenarios
    rows = battery_rows(fmu_dir, spec.scenarios)
    scenario, voltage = ESTIMATE_RUN
    estimate_figure(estimate_trace(scenario, voltage), voltage, scenario, folder / "battery-estimate.png")
    lines += [f"**Unmeasured battery.** The default controller in the all-C loop on {len(spec.scenarios)} "
              "step scenarios (" + ", ".join(f"`{s}`" for s in spec.scenarios) + "), worst over their steps, "
              "the battery measured (the controller reads it) or unmeasured (it estimates it, "
              "`control/battery.py`). "
              f"The estimate against time, {scenario} at {voltage:g} V: "
              "[figure](edges/battery-estimate.png)", ""]
    lines += table(["battery [V]", "battery", "settling, worst [ms]", "overshoot, worst [mm]",
                    "steady error, worst [mm]"],
                   [[f"{r.voltage:g}", "measured" if r.measured else "estimated", ms(r.settling),
                     mm(r.overshoot), mm(r.steady)] for r in rows], "llrrr")
    lines.append("")

    result = envelope_run(fmu_dir, quick)
    lines += ["**Robustness envelope** (`models/requirements/robustness.toml`, as `clutch-fmu verify` "
              "runs it)" + (f": **quick**, the first {QUICK_SAMPLES} Monte Carlo samples only, no corners; "
                            "the full report runs every case." if quick else "."), "",
              "```", *_envelope_text(result).splitlines(), "```", "", envelope_reading(result)]
    return lines


def _envelope_text(result) -> str:
    from .envelope import envelope_table

    return envelope_table(result)
