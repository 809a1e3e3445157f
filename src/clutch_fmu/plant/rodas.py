"""Rodas3: a stiffly accurate, L-stable Rosenbrock method of order 3 with an embedded order-2
error estimate (Sandu et al., Atmos. Environ. 31, 1997; the KPP coefficient set), with step control.

Written here, not taken from scipy, because scipy has no Rosenbrock method and its solvers cost
0.1-0.2 ms of overhead per call, which the FMU pays at every 1 ms communication step; this one is
scalar pure Python, L-stable (the stiff current and friction modes do not limit its step) and
takes about two steps per millisecond on the actuator (benchmarks/plant_fmu.py).

As in scipy's OdeSolver, the solver's state (`RodasState`: the step size to try next) is separate
from the stepping (`Rodas3.integrate`), so a caller can save and restore it exactly. The problem is
autonomous over one call (inputs held constant) and supplies:
    f(y) -> dy/dt,
    linear_solver(y, inv_hg) -> (r -> (I*inv_hg - J(y))^-1 r)   or None if singular.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from ..errors import IntegrationError

Vector = tuple[float, ...]
Rhs = Callable[[Vector], Vector]                                   # y -> dy/dt
LinearSolver = Callable[[Vector, float], Callable[[Vector], Vector] | None]  # (y, 1/(h gamma)) -> solve
INF = float("inf")

# Rodas3 coefficients in the form (I/(h g) - J) k_i = f(y + sum a_ij k_j) + sum (c_ij/h) k_j
GAMMA = 0.5
A31, A41, A43 = 2.0, 2.0, 1.0          # a21 = a32 = a42 = 0
C21, C31, C32 = 4.0, 1.0, -1.0
C41, C42, C43 = 1.0, -1.0, -8.0 / 3.0
# y_new = y + 2 k1 + k3 + k4 (= stage 4 point + k4: stiffly accurate); error estimate = k4


@dataclass
class RodasStats:
    """Work counters, cumulative: accepted and rejected steps, f and Jacobian evaluations."""

    steps: int = 0
    rejected: int = 0
    rhs_evaluations: int = 0
    jacobian_evaluations: int = 0


@dataclass
class RodasState:
    """Everything of the solver that carries over from one call to the next."""

    next_step: float = 0.0  # step size to try first [s]; 0 means: choose one
    stats: RodasStats = field(default_factory=RodasStats)


@dataclass(frozen=True)
class Rodas3:
    """Error-controlled Rodas3 with tolerances `rtol` and per-component `atol` (units of y)."""

    rtol: float
    atol: Sequence[float]
    max_step: float = float("inf")
    safety: float = 0.9
    min_factor: float = 0.2
    max_factor: float = 5.0

    def integrate(self, f: Rhs, linear_solver: LinearSolver, y: Vector, span: float,
                  state: RodasState) -> Vector:
        """Advance y over `span` seconds; update `state` (next step size, counters) in place."""
        return self.integrate_bounded(f, linear_solver, y, span, state)[0]

    def integrate_bounded(self, f: Rhs, linear_solver: LinearSolver, y: Vector, span: float,
                          state: RodasState, index: int = 0, lower: float = -INF,
                          upper: float = INF) -> tuple[Vector, float, int]:
        """Advance y over `span` seconds or until y[index] reaches `lower` or `upper` (an event).

        Returns (y, time reached [s] from the start, side): side 0 if the span was completed, +1 if
        y[index] reached `upper`, -1 `lower`. An accepted step that ends beyond a bound is cut to land
        on it (the crossing located on the step's cubic Hermite interpolant, `crossing_fraction`) and
        retried, until it ends beyond the bound by at most atol[index]; y[index] is then set to the
        bound. Far from the bounds this costs one comparison per accepted step.
        """
        if span <= 0.0:
            return y, 0.0, 0
        stats = state.stats
        atol, rtol = self.atol, self.rtol
        n = len(y)
        h = state.next_step if state.next_step > 0.0 else min(1e-4, span)
        h = min(h, self.max_step)
        t = 0.0
        min_step = 1e-14 * span + 1e-15
        f0 = f(y)
        stats.rhs_evaluations += 1
        while True:
            remaining = span - t
            last = h >= remaining * (1.0 - 1e-12)
            step = remaining if last else h
            solve = linear_solver(y, 1.0 / (GAMMA * step))
            stats.jacobian_evaluations += 1
            if solve is None:
                err = float("inf")
            elif n == 3:
                y_new, err = _stages3(f, solve, y, f0, 1.0 / step, atol, rtol)
                stats.rhs_evaluations += 2
            else:
                ih = 1.0 / step
                k1 = solve(f0)
                k2 = solve(tuple(f0[i] + C21 * ih * k1[i] for i in range(n)))
                f3 = f(tuple(y[i] + A31 * k1[i] for i in range(n)))
                k3 = solve(tuple(f3[i] + ih * (C31 * k1[i] + C32 * k2[i]) for i in range(n)))
                y4 = tuple(y[i] + A41 * k1[i] + A43 * k3[i] for i in range(n))
                f4 = f(y4)
                k4 = solve(tuple(f4[i] + ih * (C41 * k1[i] + C42 * k2[i] + C43 * k3[i]) for i in range(n)))
                stats.rhs_evaluations += 2
                y_new = tuple(y4[i] + k4[i] for i in range(n))
                err = 0.0
                for i in range(n):
                    scale = atol[i] + rtol * max(abs(y[i]), abs(y_new[i]))
                    err = max(err, abs(k4[i]) / scale)
            if err != err:  # NaN
                err = float("inf")
            if err <= 1.0:
                xe = y_new[index]
                if xe > upper or xe < lower:  # the step crossed a bound: land on it (event)
                    side = 1 if xe > upper else -1
                    bound = upper if side > 0 else lower
                    tol = atol[index]
                    if side * (xe - bound) > tol:  # beyond the tolerance: cut the step, retry
                        f_new = f(y_new)
                        stats.rhs_evaluations += 1
                        stats.rejected += 1
                        h = step * crossing_fraction(y[index], f0[index], xe, f_new[index],
                                                     bound + 0.5 * side * tol, step)
                        if h < min_step:
                            raise IntegrationError(f"step size {h:.3g} s below the minimum at t+{t:.6g} s "
                                                   f"(locating a bound of y[{index}])")
                        continue
                    stats.steps += 1
                    factor = self.max_factor if err == 0.0 else min(
                        self.max_factor, max(self.min_factor, self.safety * err ** (-1.0 / 3.0)))
                    if step >= h * (1.0 - 1e-12):
                        h = min(step * factor, self.max_step)
                    state.next_step = h
                    return tuple(bound if i == index else y_new[i] for i in range(n)), t + step, side
                stats.steps += 1
                t = span if last else t + step
                y = y_new
                factor = self.max_factor if err == 0.0 else min(
                    self.max_factor, max(self.min_factor, self.safety * err ** (-1.0 / 3.0)))
                if not last or step >= h * (1.0 - 1e-12):
                    h = min(step * factor, self.max_step)
                if last:
                    state.next_step = h
                    return y, span, 0
                f0 = f(y)
                stats.rhs_evaluations += 1
            else:
                stats.rejected += 1
                factor = self.min_factor if err == float("inf") else max(
                    self.min_factor, self.safety * err ** (-1.0 / 3.0))
                h = step * factor
                if h < min_step:
                    raise IntegrationError(f"step size {h:.3g} s below the minimum at t+{t:.6g} s")


def crossing_fraction(a: float, da: float, b: float, db: float, target: float, step: float) -> float:
    """The fraction theta in (0, 1] of a step of `step` s at which the cubic Hermite interpolant of one
    component (a, da/dt at the start; b, db/dt at the end) reaches `target`, which lies between a
    and b: 60 bisections (deterministic; the same operations as the C plant's crossing_fraction)."""
    pa, pb = a - target, b - target
    ha, hb = step * da, step * db
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        s2 = mid * mid
        s3 = s2 * mid
        g = (2.0 * s3 - 3.0 * s2 + 1.0) * pa + (s3 - 2.0 * s2 + mid) * ha + (3.0 * s2 - 2.0 * s3) * pb \
            + (s3 - s2) * hb
        if (g > 0.0) == (pa > 0.0):
            lo = mid
        else:
            hi = mid
    return hi


def _stages3(f, solve, y, f0, ih, atol, rtol):
    """The four stages and the error norm of one step for three states: the general loop's arithmetic
    written out, operation for operation (the same results to the bit, without the per-component
    generator overhead that dominates at n = 3)."""
    y0, y1, y2 = y
    a, b, c = f0
    k1 = solve(f0)
    p0, p1, p2 = k1
    k2 = solve((a + C21 * ih * p0, b + C21 * ih * p1, c + C21 * ih * p2))
    q0, q1, q2 = k2
    a, b, c = f((y0 + A31 * p0, y1 + A31 * p1, y2 + A31 * p2))
    r0, r1, r2 = solve((a + ih * (C31 * p0 + C32 * q0), b + ih * (C31 * p1 + C32 * q1),
                        c + ih * (C31 * p2 + C32 * q2)))
    y4 = (y0 + A41 * p0 + A43 * r0, y1 + A41 * p1 + A43 * r1, y2 + A41 * p2 + A43 * r2)
    a, b, c = f(y4)
    s0, s1, s2 = solve((a + ih * (C41 * p0 + C42 * q0 + C43 * r0), b + ih * (C41 * p1 + C42 * q1 + C43 * r1),
                        c + ih * (C41 * p2 + C42 * q2 + C43 * r2)))
    n0, n1, n2 = y4[0] + s0, y4[1] + s1, y4[2] + s2
    err = max(0.0, abs(s0) / (atol[0] + rtol * max(abs(y0), abs(n0))))
    err = max(err, abs(s1) / (atol[1] + rtol * max(abs(y1), abs(n1))))
    err = max(err, abs(s2) / (atol[2] + rtol * max(abs(y2), abs(n2))))
    return (n0, n1, n2), err
