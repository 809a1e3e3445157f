"""Saturation-aware set-point planner: jumps of r followed along the controller model's own saturated
trajectory at duty +-margin, then a smooth braking blend (issue 19 item 5; an alternative to
`setpoint.SetpointGenerator`, docs/architecture.md#set-point-planner).

Same interface and the same jump/smooth split r = J + S as `SetpointGenerator` (see its module doc):
smooth changes pass through with backward-difference derivatives; a jump (|r_k - r_(k-1)| >
jump_threshold [m]) is not filtered but planned. The plan runs the controller's model of the plant,
eq. (5)-(6) with the regularized friction of `plant.dynamics` and no load, by RK4 at Ts / substeps
(plain arithmetic for a C port), from the reference's state (x1, x2, x3) at the jump (at rest: the
current whose thrust balances the spring, x3 = Fs(x1) / ((2 pi/h) Kt)) to the target r1,
s = sign(r1 - x1), m = duty_margin in (0, 1]:

    phase 1, 0 <= t < t_s:     u = s m, drive u * vbat (`voltage` [V], what the controller uses;
                               set it before `update`): the model's fastest trajectory at m vbat
    braking, t_s <= t < t_s + T_b:  the 7th-degree polynomial from (x1, x2, x2', x2'') at t_s to rest
                               (r1, 0, 0, 0) at t_s + T_b; T_b = braking_time, or that times
                               1.25^n, the first whose duty stays within the margin (else a warning)
    t_s: the first RK4 step at which s (r1 - x1) <= s (x2 T_b/2 + x2' T_b^2/12 + x2'' T_b^3/120), the
         distance the blend covers without reversing (the bound is 3/7, 1/14, 1/210 of those terms)

Sampled at the controller's instants t_k after the jump: y* = x1, y*' = x2, y*'' = x2' (the model
acceleration), y*''' = x2'' (its time derivative, Coulomb friction's slope taken away from x2 = 0 as
in `model.ControllerModel.a2`) plus the zero-order-hold correction B (u_mean - u(t_k)): the law's u at
the plan's state is the plan's duty u(t_k) (the law inverts the same model), while the duty held over
[t_k, t_k+1) must be the plan's mean duty there (ZOH_POINTS midpoints). Then exactly at rest on r1.
A jump during a plan replans from the plan's state at that sample. A target the model does not reach
within MAX_TIME at duty m is an error (ClutchFmuError), never silently shortened.

`follow` (`[setpoint] feedback = true`) decides the switch in feedback instead: phase 1 runs on the
observer's state at +-drive_margin, one sample looked ahead at each sample, and the braking blend is
planned from the state when the switch falls within that sample (bound: duty_margin against the
motion, drive_margin along it). A braking beyond the margin goes to `warn` (a Python warning, or the
FMU's log).

Units: m, m/s^n, A, V, s.
"""

from __future__ import annotations

import math
import warnings

from ..errors import ClutchFmuError
from .model import ControllerModel

ZOH_POINTS = 8  # midpoints of the mean planned duty over one sample
BLEND_TRIES = 10  # braking times T_b, T_b g, T_b g^2, ...: the first whose duty stays within the margin
BLEND_GROWTH = 1.25
SNAPSHOT_HEAD = 7  # numbers of `snapshot` before the plan's samples (5 each)
MAX_TIME = 1.0  # s: a plan whose phase 1 has not reached its switch by then is refused
_REST = (0.0, 0.0, 0.0, 0.0)

State = tuple[float, float, float]


def _warn(message: str) -> None:
    warnings.warn(f"TrajectoryPlanner: {message}", stacklevel=4)


def _check(name: str, value: float, low: float, high: float = math.inf) -> float:
    value = float(value)
    if not (math.isfinite(value) and low < value <= high):
        raise ClutchFmuError(f"TrajectoryPlanner: {name} must be in ({low:g}, {high:g}], got {value!r}")
    return value


class TrajectoryPlanner:
    """Rest-to-rest plans, saturated at duty +-`duty_margin` on `model`, then a braking blend (module
    doc), sampled at Ts [s].

    `update(r_k)` returns (y*_k, y*'_k, y*''_k, y*'''_k) [m, m/s, m/s^2, m/s^3].
    """

    def __init__(self, model: ControllerModel, sample_time: float, jump_threshold: float,
                 duty_margin: float, voltage: float, braking_time: float = 8e-3, substeps: int = 20) -> None:
        self.model = model
        self.sample_time = _check("sample_time", sample_time, 0.0)  # Ts [s]
        self.jump_threshold = float(jump_threshold)  # [m]
        if not (math.isfinite(self.jump_threshold) and self.jump_threshold >= 0.0):
            raise ClutchFmuError(f"TrajectoryPlanner: jump_threshold must be >= 0, got {jump_threshold!r}")
        self.duty_margin = _check("duty_margin", duty_margin, 0.0, 1.0)  # m [1]
        self.braking_time = _check("braking_time", braking_time, 0.0)  # T_b [s] of the septic blend
        self.voltage = _check("voltage", voltage, 0.0)  # vbat [V], set by the controller each sample
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ClutchFmuError(f"TrajectoryPlanner: substeps must be an integer >= 1, got {substeps!r}")
        self.step = self.sample_time / substeps  # h [s] of the RK4
        self.substeps = substeps
        p = model.plant
        self._kt, self._kv, self._m, self._la = (p.thrust_per_ampere, p.emf_per_speed, p.equivalent_mass,
                                                 p.inductance)
        self.warn = _warn  # message -> None: a Python warning; an FMU sets its log here (every time)
        self.drive_margin = self.duty_margin  # |u| [1] of phase 1 (the braking blend keeps duty_margin)
        self.reset(0.0)

    # -- interface of SetpointGenerator -----------------------------------------------------------
    def reset(self, value: float = 0.0) -> None:
        """At rest on `value` [m], no plan, smooth-part history zero."""
        self._r = float(value)
        self._plan: list[tuple[float, float, float, float, float]] = []  # (x1 - r1, x2, x2', x2'', x3)
        self._k = 0
        self._s1 = 0.0
        self._s2 = 0.0
        self._target: float | None = None  # r1 [m] while `follow` drives towards it (phase 1)
        self._braking = self.braking_time  # T_b [s] `follow` switches on: the open-loop plan's at the jump
        self.planned_braking_time = self.braking_time  # T_b [s] the last `plan` chose

    def update(self, r: float) -> tuple[float, float, float, float]:
        """Take the sample r_k [m]; return (y*, y*', y*'', y*''') at t_k."""
        ts = self.sample_time
        d = r - self._r
        r_prev, self._r = self._r, r
        if d > self.jump_threshold or d < -self.jump_threshold:
            w = self._current()
            x1 = r_prev + w[0]  # the reference's absolute position at this sample, before the jump
            x3 = w[4] if self._plan else self.model.spring.force(x1) / self._kt
            self._plan = self.plan((x1, w[1], x3), r)
            self._k = 0
            s1 = 0.0
        else:
            s1 = d / ts
        s2 = (s1 - self._s1) / ts
        s3 = (s2 - self._s2) / ts
        self._s1, self._s2 = s1, s2
        w0, w1, w2, w3, _ = self._current()
        if self._plan:
            self._k += 1
            if self._k >= len(self._plan):
                self._plan, self._k = [], 0
        return r + w0, w1 + s1, w2 + s2, w3 + s3

    def follow(self, r: float, state: State) -> tuple[float, float, float, float]:
        """`update` with the switch decided in feedback, on the observer's `state` (x1, x2, x3)
        [m, m/s, A] and the model as it is at this sample (its `voltage`, the estimated battery).

        Phase 1 (after a jump to r1, until the switch): the reference is the state itself driven at
        s drive_margin: (x1, x2, x2', x2'') with x2' the law model's acceleration at the state and
        x2'' that of `jerk` at this duty, so the law's u is the drive duty (its error terms act only
        on the observer's load estimate). Each such sample looks one sample of phase 1 ahead
        (`substeps` RK4 steps from the state); when the switch falls within it, the rest is planned
        from the state (`plan`: the braking blend at duty_margin) and tracked by the law as `update`
        tracks a plan. A model that is off (resistance, battery, mass) moves the switch, and the
        feedback takes the braking. Smooth changes of r during phase 1 move its target with them.
        """
        d = r - self._r
        if d > self.jump_threshold or d < -self.jump_threshold:
            self._r, self._s1, self._s2 = r, 0.0, 0.0
            self._plan, self._k, self._target = [], 0, r
            self.plan(state, r)  # the open-loop plan from here: the braking time this jump needs
            self._braking = self.planned_braking_time
        if self._target is None:
            return self.update(r)
        self._target += r - self._r
        self._r = r
        x1, x2, x3 = state
        um = self.drive_margin if self._target > x1 else -self.drive_margin
        sign = 1.0 if um > 0.0 else -1.0
        tb = self._braking
        z = state
        for _ in range(self.substeps):
            if sign * (self._target - z[0]) <= sign * self.blend_distance(z, um, tb):
                target, self._target = self._target, None
                self._plan, self._k = self.plan_braking(state, target, tb), 0
                return self.update(r)
            z = self.rk4(z, um, self.step)
        return x1, x2, self.model.acceleration(x1, x2, x3), self.jerk(state, um)[1]

    def _current(self) -> tuple[float, float, float, float, float]:
        return self._plan[self._k] if self._plan else (*_REST, 0.0)

    def snapshot(self) -> tuple:
        """(r_(k-1), S'_(k-1), S''_(k-1), k, 1 while `follow` drives to its target r1 else 0, r1, its
        braking time, plan samples...): finite numbers; `restore` continues bit-identically."""
        driving = self._target is not None
        return (self._r, self._s1, self._s2, self._k, 1.0 if driving else 0.0,
                self._target if driving else 0.0, self._braking, *(x for row in self._plan for x in row))

    def restore(self, snap: tuple) -> None:
        if len(snap) < SNAPSHOT_HEAD or (len(snap) - SNAPSHOT_HEAD) % 5:
            raise ClutchFmuError(f"TrajectoryPlanner.restore: expected {SNAPSHOT_HEAD} + 5 n values, "
                                 f"got {len(snap)}")
        v = [float(x) for x in snap]
        self._r, self._s1, self._s2, self._k = v[0], v[1], v[2], int(v[3])
        self._target = v[5] if v[4] else None
        self._braking = v[6]
        self._plan = [tuple(v[i:i + 5]) for i in range(SNAPSHOT_HEAD, len(v), 5)]

    # -- the plan ---------------------------------------------------------------------------------
    def rhs(self, y: State, u: float) -> State:
        """(x1', x2', x3') of the model at duty u, drive u * voltage, no load (eq. 5-6, the regularized
        friction of `plant.friction`, the saturated stick damper)."""
        x1, x2, x3 = y
        model = self.model
        net = self._kt * x3 - model.spring.force(x1)
        return (x2, (net - model.friction.regularized(x1, x2, net)) / self._m,
                (u * self.voltage - self._kv * x2 - model.va.value(x3)) / self._la)

    def rk4(self, y: State, u: float, h: float) -> State:
        """One classical Runge-Kutta step of `rhs` over h [s] at duty u."""
        f = self.rhs
        k1 = f(y, u)
        k2 = f((y[0] + 0.5 * h * k1[0], y[1] + 0.5 * h * k1[1], y[2] + 0.5 * h * k1[2]), u)
        k3 = f((y[0] + 0.5 * h * k2[0], y[1] + 0.5 * h * k2[1], y[2] + 0.5 * h * k2[2]), u)
        k4 = f((y[0] + h * k3[0], y[1] + h * k3[1], y[2] + h * k3[2]), u)
        return tuple(y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(3))

    def jerk(self, y: State, u: float) -> tuple[float, float]:
        """(x2', x2'') [m/s^2, m/s^3] at state y and duty u: x2'' = b2 x3' + A1 x2 + A2 x2' with the
        law's A1, A2 (`ControllerModel.a1`, `a2`: Coulomb friction's slopes away from x2 = 0)."""
        x1, x2, _ = y
        _, a, di = self.rhs(y, u)
        model = self.model
        return a, self._kt * di / self._m + model.a1(x1, x2) * x2 + model.a2() * a

    def plan(self, start: State, target: float) -> list[tuple[float, float, float, float, float]]:
        """The samples (x1 - target, x2, x2', x2'', x3) at t = 0, Ts, 2 Ts, ... < t_s + T_b of the plan
        from `start` to rest on `target` (module doc); [] if already at rest there (within 1e-12 m)."""
        if abs(target - start[0]) <= 1e-12 and start[1] == 0.0:
            return []
        tb = self.braking_time
        for _ in range(BLEND_TRIES):  # the first T_b whose blend needs at most the margin
            out, braking, driving = self._plan_with(start, target, tb)
            self.planned_braking_time = tb
            if self._within(braking, driving):
                return out
            tb *= BLEND_GROWTH
        self.warn(f"braking to {target:g} m needs duty {max(braking, driving):.3g} > margin "
                  f"{self.duty_margin:g} even over {tb / BLEND_GROWTH:.3g} s")
        return out

    def plan_braking(self, start: State, target: float, tb: float
                     ) -> list[tuple[float, float, float, float, float]]:
        """`plan` with the braking time tb [s] (the one `follow` switched on), a warning naming the
        duty when the braking needs more than the margin (the feedback takes the rest)."""
        out, braking, driving = self._plan_with(start, target, tb)
        if not self._within(braking, driving):
            self.warn(f"braking to {target:g} m needs duty {max(braking, driving):.3g} > margin "
                      f"{self.duty_margin:g} over {tb:.3g} s")
        return out

    def _within(self, braking: float, driving: float) -> bool:
        """The plan's duty within its bounds: against the motion at most duty_margin, along it at most
        drive_margin (the same bound when they are equal: |u| <= duty_margin)."""
        return braking <= self.duty_margin + 1e-9 and driving <= self.drive_margin + 1e-9

    def _plan_with(self, start: State, target: float, tb: float
              ) -> tuple[list[tuple[float, float, float, float, float]], float, float]:
        """`plan` with the braking time tb [s], and the largest duty the law is asked for against the
        motion (-s u) and along it (s u), s = sign(target - start)."""
        s = 1.0 if target > start[0] else -1.0
        um, h = s * self.drive_margin, self.step
        states = [start]  # phase 1 every h until the blend's natural distance covers the rest
        y = start
        while s * (target - y[0]) > s * self.blend_distance(y, um, tb):
            if len(states) * h > MAX_TIME:
                raise ClutchFmuError(f"TrajectoryPlanner: the model does not reach {target:g} m within "
                                     f"{MAX_TIME:g} s at duty {self.duty_margin:g} of {self.voltage:g} V")
            y = self.rk4(y, um, h)
            states.append(y)
        n_s = len(states) - 1  # the switch at t_s = n_s h, on the RK4 grid
        a, j = self.jerk(y, um)
        blend = septic_blend((y[0], y[1], a, j), target, tb)
        t_s = n_s * h

        def duty(t: float) -> float:  # the plan's duty at t [s]: +-m, then what the blend needs
            if t < t_s:
                return um
            x1, x2, a, j = blend(min(t - t_s, tb))
            return self.duty_for((x1, x2, self.current_for(x1, x2, a)), a, j)

        gain = self._kt / self._m * self.voltage / self._la  # B [m/s^3] of the law (model.gain)
        ts = self.sample_time
        out = []
        braking = driving = 0.0
        k = 0
        while True:
            t = k * ts
            if t < t_s - 1e-12:
                yk = states[int(round(t / h))]
                a, j = self.jerk(yk, um)
            elif t - t_s < tb - 1e-12:
                x1, x2, a, j = blend(t - t_s)
                yk = (x1, x2, self.current_for(x1, x2, a))
            else:
                return out, braking, driving
            # ZOH: the jerk that makes the law's u the plan's mean duty over [t_k, t_k+1] (midpoint rule)
            mean = _left_sum(duty(t + (q + 0.5) * ts / ZOH_POINTS) for q in range(ZOH_POINTS)) / ZOH_POINTS
            out.append((yk[0] - target, yk[1], a, j + gain * (mean - duty(t)), yk[2]))
            braking, driving = max(braking, -s * mean), max(driving, s * mean)
            k += 1

    def duty_for(self, y: State, a: float, j: float) -> float:
        """u [1] for which the model at y [m, m/s, A] has x2' = a [m/s^2] and x2'' = j [m/s^3]."""
        x1, x2, x3 = y
        model = self.model
        di = self._m * (j - model.a1(x1, x2) * x2 - model.a2() * a) / self._kt  # the inverse of `jerk`
        return (self._la * di + self._kv * x2 + model.va.value(x3)) / self.voltage

    def blend_distance(self, y: State, u: float, tb: float) -> float:
        """The distance [m] the braking blend covers from y at duty u: v T/2 + a T^2/12 + j T^3/120.
        The septic from (v, a, j) to rest over T is monotone iff the distance is at least
        3/7 v T + 1/14 a T^2 + 1/210 j T^3 (a linear bound, computed numerically; tests/control/
        test_planner.py): the switch comes with that margin, without overshoot in the plan."""
        a, j = self.jerk(y, u)
        return 0.5 * tb * y[1] + tb * tb / 12.0 * a + tb ** 3 / 120.0 * j

    def current_for(self, x1: float, x2: float, a: float) -> float:
        """x3 [A] whose thrust gives the acceleration a [m/s^2] at (x1, x2) on the model (Coulomb
        friction sliding, 0 at x2 = 0: at rest the current that balances the spring)."""
        model = self.model
        return (self._m * a + model.spring.force(x1) + model.friction.exact(x1, x2)) / self._kt


# inverse of the septic's end conditions in sigma = tau / T: rows c4..c7 (normalized), columns
# (position, speed T, acceleration T^2, jerk T^3) defects at sigma = 1
_SEPTIC = ((35.0, -15.0, 2.5, -1.0 / 6.0), (-84.0, 39.0, -7.0, 0.5), (70.0, -34.0, 6.5, -0.5),
           (-20.0, 10.0, -2.0, 1.0 / 6.0))


def _left_sum(values) -> float:
    """The floats added left to right, as C does (and `sum` up to Python 3.11; from 3.12 `sum` of
    floats is compensated, which would part the C twin's bits from these)."""
    total = 0.0
    for value in values:
        total += value
    return total


def septic_blend(begin: tuple[float, float, float, float], target: float, duration: float):
    """tau -> (p, dp, d2p, d3p) of the 7th-degree polynomial p on [0, T]: (p, dp, d2p, d3p) = `begin`
    at 0 and (target, 0, 0, 0) at T = `duration` [s] (rest on the target). Units m, m/s^n, s."""
    x, v, a, j = begin
    t = duration
    e = (target - (x + v * t + a * t * t / 2.0 + j * t ** 3 / 6.0), -(v + a * t + j * t * t / 2.0) * t,
         -(a + j * t) * t * t, -j * t ** 3)
    c = [_left_sum(row[i] * e[i] for i in range(4)) / t ** (n + 4) for n, row in enumerate(_SEPTIC)]

    def at(tau: float) -> tuple[float, float, float, float]:
        p = x + v * tau + a * tau * tau / 2.0 + j * tau ** 3 / 6.0
        d1 = v + a * tau + j * tau * tau / 2.0
        d2 = a + j * tau
        d3 = j
        for n, cn in enumerate(c):
            m = n + 4
            p += cn * tau ** m
            d1 += m * cn * tau ** (m - 1)
            d2 += m * (m - 1) * cn * tau ** (m - 2)
            d3 += m * (m - 1) * (m - 2) * cn * tau ** (m - 3)
        return p, d1, d2, d3

    return at
