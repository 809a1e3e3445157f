"""T_min: the settling time of the fastest saturated trajectory of one step, the physical bound of the
robustness envelope (`envelope.py`, issue 19 item 5). SI throughout (m, m/s, A, s).

The plant is `plant.actuator.ActuatorPlant` (paper eq. 1-6 in `plant/dynamics.py`, its default friction
model, the solver's default tolerances) with the case's parameters, no load. A step from r0 to r1 starts at
rest on r0 with the current that balances the spring there (as the loop starts), s = sign(r1 - r0):

    x(0) = (r0, 0, Fs(r0) / ((2 pi/h) Kt))
    u(t) = +s  for 0 <= t < t_s,    u(t) = -s  for t_s <= t <= t_r          (bang-bang, |u| <= 1)
    t_r: the first time after t_s with s x2(t_r) = 0 (the actuator comes to rest)
    g(t_s) = s (x1(t_r) - r1) = 0                                           (shooting)
    T_min = min{ t : |x1(t) - r1| <= delta },  delta = 0.1 mm (SETTLING_TOLERANCE)

g grows with t_s (a later switch stops farther on); its root is bracketed by [0, t_pass], t_pass the
time the u = +s trajectory passes r1, and found by Illinois regula falsi to 0.1 um. The trajectory is
monotone on [0, t_r], so once within the band it stays there until it rests on r1; holding it there
after t_r is left to the controller (T_min counts only the approach, as the settling time does). The
switch instants are found on states saved every 0.5 ms of the first phase (`snapshot`/`restore`); the
second phase is sampled every 0.2 ms, and crossings (x2 = 0, the band's edge) are located in a sample
interval by cubic Hermite interpolation of x1 (from x1, x2) and x2 (from x2, x2') at its ends.

What it bounds: a controller with |u| <= 1 does not settle faster than this in practice (checked
against the default controller on the nominal steps), but T_min is not a proven minimum of the
third-order plant: a trajectory resting on the band's far edge instead of on r1 enters the band
about 2 delta / v_max earlier (0.09 to 0.21 ms on the shipped steps, measured).
`tests/studies/test_fastest.py` checks it against the closed forms of a double integrator
(T = 2 sqrt(d/a), band entry T - sqrt(2 delta/a)) and of a linear DC motor (matrix exponential).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..plant.actuator import ActuatorPlant, SolverTolerances
from ..plant.parameters import ActuatorParameters
from .closed_loop import holding_current
from .metrics import SETTLING_TOLERANCE
from .scenarios import Segment

FIRST_CHUNK = 5e-4  # s: the first phase's states are saved this often (switch candidates)
SECOND_CHUNK = 2e-4  # s: the second phase's sampling (it lasts a few ms on the shipped plant)
MAX_TIME = 1.0  # s: a first phase that has not passed r1 by then: the step is out of reach
SHOOTING_TOLERANCE = 1e-7  # m: |g(t_s)| at which the switch instant is taken
# the solver's own defaults (1e-6, 1 nm): T_min within 0.03 us of rtol 1e-7 and 0.1 nm, 6x faster
TOLERANCES = SolverTolerances()

State = tuple[float, float, float]


@dataclass(frozen=True)
class FastestStep:
    """The bang-bang trajectory of one step from `previous` to `target` [m]: the switch instant
    `switch_time`, the rest instant `rest_time` and `settling_time` (T_min), all [s] after the step;
    all inf if the saturated plant does not reach the target."""

    previous: float
    target: float
    switch_time: float
    rest_time: float
    settling_time: float

    @property
    def reachable(self) -> bool:
        return math.isfinite(self.settling_time)


def fastest_steps(params: ActuatorParameters, segments: Sequence[Segment],
                  tolerance: float = SETTLING_TOLERANCE) -> list[FastestStep]:
    """`fastest_step` for each step segment (from rest on its previous target)."""
    return [fastest_step(params, seg.previous, seg.target, tolerance) for seg in segments]


def fastest_step(params: ActuatorParameters, previous: float, target: float,
                 tolerance: float = SETTLING_TOLERANCE) -> FastestStep:
    """The fastest saturated trajectory from rest on `previous` to rest on `target` [m] and its
    settling time into the band |x1 - target| <= `tolerance` [m] (module docstring)."""
    if abs(target - previous) <= tolerance:
        return FastestStep(previous, target, 0.0, 0.0, 0.0)
    s = 1.0 if target > previous else -1.0
    plant = ActuatorPlant(params, tolerances=TOLERANCES)
    plant.reset(previous, 0.0, holding_current(plant.model, previous))
    first = _first_phase(plant, s, target)
    if first is None:
        inf = math.inf
        return FastestStep(previous, target, inf, inf, inf)

    def shoot(ts: float) -> tuple[float, list[tuple[float, State]]]:
        k = min(int(ts / FIRST_CHUNK), len(first) - 1)
        while first[k][0] > ts:
            k -= 1
        t_k, snap, _ = first[k]
        plant.restore(snap)
        samples = [(t, y) for t, _, y in first[:k + 1]]
        if ts > t_k:
            plant.advance(s, 0.0, ts - t_k)
            samples.append((ts, plant.y))
        t_r, x_r = _second_phase(plant, s, ts, samples)
        return s * (x_r - target), samples + [(t_r, (x_r, 0.0, math.nan))]

    lo, hi = 0.0, first[-1][0]
    g_lo = -abs(target - previous)  # switching at once: no travel (the start is at rest)
    ts = hi
    g_hi, samples = shoot(hi)
    side = 0
    for _ in range(60):
        if g_hi < SHOOTING_TOLERANCE:  # passing the target at a saved state and stopping on it
            break
        ts = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        g, samples = shoot(ts)
        if abs(g) < SHOOTING_TOLERANCE or hi - lo < 1e-9:
            break
        if g > 0.0:
            hi, g_hi = ts, g
            if side > 0:
                g_lo /= 2.0  # Illinois: the end kept twice has its value halved
            side = 1
        else:
            lo, g_lo = ts, g
            if side < 0:
                g_hi /= 2.0
            side = -1
    t_r = samples[-1][0]
    return FastestStep(previous, target, ts, t_r, _band_entry(plant, s, ts, target, tolerance, samples))


def _first_phase(plant: ActuatorPlant, s: float, target: float) -> list[tuple[float, dict, State]] | None:
    """u = s from rest until x1 passes `target`: (time, snapshot, state) every FIRST_CHUNK, the last
    one past the target; None if it does not get there within MAX_TIME."""
    saved = [(0.0, plant.snapshot(), plant.y)]
    n = 0
    while s * (plant.y[0] - target) < 0.0:
        if (n + 1) * FIRST_CHUNK > MAX_TIME:
            return None
        plant.advance(s, 0.0, FIRST_CHUNK)
        n += 1
        saved.append((n * FIRST_CHUNK, plant.snapshot(), plant.y))
    return saved


def _second_phase(plant: ActuatorPlant, s: float, ts: float,
                  samples: list[tuple[float, State]]) -> tuple[float, float]:
    """u = -s from the plant's state at `ts` until s x2 <= 0; the samples appended to `samples`;
    returns the rest instant t_r and x1(t_r) (Hermite interpolation in the last interval)."""
    f = plant.model.rhs(-s, 0.0)
    t, y = ts, plant.y
    while True:
        if t - ts > MAX_TIME:
            raise RuntimeError(f"bang-bang: the actuator does not come to rest within {MAX_TIME:g} s "
                               "of the switch")
        plant.advance(-s, 0.0, SECOND_CHUNK)
        t_next, y_next = t + SECOND_CHUNK, plant.y
        if s * y_next[1] <= 0.0:
            a0, a1 = f(y)[1], f(y_next)[1]
            theta = _crossing(y[1], y_next[1], a0, a1, SECOND_CHUNK, 0.0)
            x1 = _hermite(y[0], y_next[0], y[1], y_next[1], SECOND_CHUNK, theta)
            return t + theta * SECOND_CHUNK, x1
        samples.append((t_next, y_next))
        t, y = t_next, y_next


def _band_entry(plant: ActuatorPlant, s: float, ts: float, target: float, tolerance: float,
                samples: list[tuple[float, State]]) -> float:
    """The first time the sampled trajectory (the last sample: the rest point) is within `tolerance`
    of `target`, by Hermite interpolation of x1 in its interval."""
    level = -tolerance  # s (x1 - target) rises through this
    for (t0, y0), (t1, y1) in zip(samples, samples[1:], strict=False):
        if s * (y1[0] - target) < level:
            continue
        if s * (y0[0] - target) >= level:
            return t0
        h = t1 - t0
        v1 = 0.0 if math.isnan(y1[2]) else y1[1]
        return t0 + h * _crossing(y0[0], y1[0], y0[1], v1, h, target + s * level)
    raise RuntimeError("bang-bang: the trajectory never enters the band")  # g = 0 puts it on the target


def _hermite(p0: float, p1: float, d0: float, d1: float, h: float, th: float) -> float:
    """The cubic Hermite interpolant of values p0, p1 and derivatives d0, d1 over an interval h, at
    th in [0, 1]."""
    h00 = (1.0 + 2.0 * th) * (1.0 - th) ** 2
    h10 = th * (1.0 - th) ** 2
    h01 = th * th * (3.0 - 2.0 * th)
    h11 = th * th * (th - 1.0)
    return h00 * p0 + h10 * h * d0 + h01 * p1 + h11 * h * d1


def _crossing(p0: float, p1: float, d0: float, d1: float, h: float, level: float) -> float:
    """th in [0, 1] where the Hermite interpolant (`_hermite`) crosses `level` (p0 and p1 on either
    side of it), by bisection (50 halvings)."""
    a, b = 0.0, 1.0
    below = p0 < level
    for _ in range(50):
        m = 0.5 * (a + b)
        if (_hermite(p0, p1, d0, d1, h, m) < level) == below:
            a = m
        else:
            b = m
    return 0.5 * (a + b)
