"""Small dense matrices (n <= 4) in a fixed order of operations: the same bits in every process and
on every platform, and the same as TripleStepControllerC's C (its matmul, expm, Riccati iteration).

Why not numpy's `@` and scipy's expm / solve_discrete_are: they call OpenBLAS, which picks its kernel
per process (on one AMD EPYC: "Haswell" in a Python started from a shell, "SkylakeX" in the same
Python embedded in a C host), and the kernels round differently, so the observer gain, and with it
every u, differed in the last bits between two hosts of the same FMU. Here every sum runs over k in
order with elementwise numpy operations (IEEE, correctly rounded each), as the C loops do.
"""

from __future__ import annotations

import math

import numpy as np

TAYLOR_TERMS = 30      # of exp(A / 2^s) with ||A / 2^s||_1 <= 1/2: the remainder is below 1e-40
RICCATI_ITERATIONS = 1_000_000  # at most (converges in a few thousand)


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a b, the sum over k in order from 0.0 (as `s += a[i][k] * b[k][j]` in C)."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for k in range(a.shape[1]):
        out = out + a[:, k:k + 1] * b[k:k + 1, :]
    return out


def expm(a: np.ndarray) -> np.ndarray:
    """exp(a): scaling by 2^-s to a 1-norm <= 1/2, TAYLOR_TERMS terms of the series, s squarings."""
    norm = 0.0
    for j in range(a.shape[1]):
        column = 0.0
        for i in range(a.shape[0]):
            column += abs(float(a[i, j]))
        norm = max(norm, column)
    squarings = 0
    while norm > 0.5:
        norm *= 0.5
        squarings += 1
    scaled = np.ldexp(a, -squarings)
    out = term = np.eye(a.shape[0])
    for k in range(1, TAYLOR_TERMS + 1):
        term = matmul(term, scaled) / k
        out = out + term
    for _ in range(squarings):
        out = matmul(out, out)
    return out


def kalman_prior(ad: np.ndarray, q: np.ndarray, r_diag: tuple[float, float]) -> np.ndarray | None:
    """The prior covariance P (4x4) of the Kalman filter measuring x1 and x3 (C = [e1; e3]) with
    noise variances r_diag: the Riccati recursion P <- Ad P Ad' - G S^-1 G' + Q, G = Ad P C',
    S = C P C' + R, from P = Q to its fixed point (change <= 1e-15 of the largest entry). None if it
    does not converge."""
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow ends in None, not in a warning
        return _riccati_fixed_point(ad, q, r_diag)


def _riccati_fixed_point(ad: np.ndarray, q: np.ndarray, r_diag: tuple[float, float]) -> np.ndarray | None:
    r0, r1 = r_diag
    p = q.copy()
    pt_ad = ad.T.copy()
    for _ in range(RICCATI_ITERATIONS):
        s00, s01, s10, s11 = p[0, 0] + r0, p[0, 2], p[2, 0], p[2, 2] + r1
        g0 = matmul(ad, p[:, 0:1])[:, 0]  # Ad P C': the columns of P for x1 and x3
        g1 = matmul(ad, p[:, 2:3])[:, 0]
        det = s00 * s11 - s01 * s10
        apa = matmul(matmul(ad, p), pt_ad)
        h0 = (s11 * g0 - s01 * g1) / det  # S^-1 G', row j
        h1 = (-s10 * g0 + s00 * g1) / det
        nxt = apa - (g0[:, None] * h0[None, :] + g1[:, None] * h1[None, :]) + q
        nxt = 0.5 * (nxt + nxt.T)
        change, size = float(np.max(np.abs(nxt - p))), float(np.max(np.abs(nxt)))
        p = nxt
        if not math.isfinite(change):
            return None
        if change <= 1e-15 * size:
            return p
    return None


def kalman_gain(p: np.ndarray, r_diag: tuple[float, float]) -> np.ndarray:
    """K = P C' (C P C' + R)^-1 (4x2), C = [e1; e3], by the 2x2 inverse written out."""
    t00, t01, t10, t11 = p[0, 0] + r_diag[0], p[0, 2], p[2, 0], p[2, 2] + r_diag[1]
    dt = t00 * t11 - t01 * t10
    return np.column_stack([(p[:, 0] * t11 - p[:, 2] * t10) / dt, (-p[:, 0] * t01 + p[:, 2] * t00) / dt])
