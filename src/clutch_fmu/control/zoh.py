"""Exact zero-order-hold discretization: the one home of x_(k+1) = Ad x_k + Bd u_k for x' = A x + b u
with u held constant over each sample [t_k, t_k + Ts) (Ts in seconds, the units of x and u as given).

- `zoh(A, b, Ts)`: any linear system, Ad and Bd from the exponential of the augmented matrix
  [[A, b], [0, 0]] (the loop analysis: the linearized plant, the observer's model).
- `companion_zoh(c, rate, Ts)`: the transition matrix of a chain x, x', ..., x^(n-1) whose
  characteristic polynomial is rate^n q(s / rate), q(sigma) = sigma^n + c_(n-1) sigma^(n-1) + ... + c_0
  (the shaping filter (34): q = sigma^2 + 2 xi sigma + 1, rate omega_n; the set-point generator:
  q = (sigma + 1)^4, rate p). It is computed in the scaled state x^(i) / rate^i, where the matrix is
  rate * companion(q) and well conditioned for the exponential whatever the rate, then unscaled:
  Ad_ij = Ad_scaled_ij * rate^(i - j). Run in error coordinates (x minus its held input, DC gain 1),
  the filters need only Ad: x_(k+1) - r_k = Ad (x_k - r_k).

Computed once per filter at construction (`companion_zoh` by `small_matrix.expm`: the same bits in
every process, as the C controller's; `zoh` by scipy.linalg.expm, for the analysis only); the
filters step with plain floats.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import expm

from . import small_matrix


def zoh(a: np.ndarray, b: np.ndarray, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization (Ad, Bd) of x' = A x + b u (b a column vector) over
    `sample_time` [s]."""
    n = a.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = a, b
    e = expm(aug * sample_time)
    return e[:n, :n], e[:n, n]


def companion_zoh(coefficients: Sequence[float], rate: float,
                  sample_time: float) -> tuple[tuple[float, ...], ...]:
    """Ad (rows of floats) over `sample_time` [s] of x^(n) = -sum_i c_i rate^(n-i) x^(i), the state
    (x, x', ..., x^(n-1)) in units of x per second^i; `coefficients` c_0 .. c_(n-1) of the monic q,
    `rate` [1/s] > 0 (see the module doc)."""
    n = len(coefficients)
    scaled = np.zeros((n, n))
    scaled[np.arange(n - 1), np.arange(1, n)] = 1.0
    scaled[n - 1] = [-float(c) for c in coefficients]
    ad = small_matrix.expm(rate * sample_time * scaled)
    return tuple(tuple(float(ad[i, j]) * rate ** (i - j) for j in range(n)) for i in range(n))
