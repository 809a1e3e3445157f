"""Model-based state observer of x1 [m], x2 [m/s], x3 [A] and an unknown axial force d [N]
(docs/paper-findings.md#observer-based-default), run once per sample from the measured position and
current and the applied duty.

Correct, then predict (a predictor-corrector Kalman filter with a constant gain):
    x_hat(k) = x_prior(k) + K (z(k) - C x_prior(k)),   z = (position, current), C picks x1 and x3
    x_prior(k+1) = nonlinear model over one sample from x_hat(k) with the applied duty held
The prediction integrates the controller's plant model (spring with x0, Coulomb friction that
sticks at zero speed, viscous friction, the va map) in `substeps` explicit substeps: semi-implicit
for the current (linearly implicit Euler: the winding's time constant is ~0.15 ms near zero
current), and a velocity that stops at zero and sticks while the driving force stays within the
Coulomb level. d is a random walk and pushes like the spring (towards smaller positions). Alongside
the current it integrates the current's sensitivity to the drive voltage vbat u, s' = (1 - va'(x3) s)/La
(the derivative of (5c), the same implicit substeps), for the battery estimator (battery.py); with
the model's va a `model.WindingEstimate` (the resistance estimated, supply.py) the map is shifted by
(R_hat - R_m) x3 and the sensitivity to R, s_R (supply.py, S2), is integrated too.

K comes once from the discrete algebraic Riccati equation (the Riccati recursion iterated from Q to
its fixed point, `small_matrix.kalman_prior`: the same bits in every process and as the C
controller's, which scipy's solve_discrete_are on OpenBLAS is not) of the
model linearized at `linearization_position` (at rest, holding current), discretized exactly;
process noise: a force (x1 and x2), a winding voltage (x3) and d's random walk, each rms per
sample; measurement noise: the sensors' plus the ADC's quantization (lsb^2/12).
"""

from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np

from ..errors import ParameterError
from .model import ControllerModel, WindingEstimate
from .settings import ObserverSettings
from .small_matrix import expm, kalman_gain, kalman_prior


def observer_gain(model: ControllerModel, settings: ObserverSettings, sample_time: float,
                  measurement_variances: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(K, Ad): the constant Kalman gain (4x2) and the discretized linear model (4x4)."""
    p, ts = model.plant, sample_time
    x_lin = settings.linearization_position
    current = model.spring.force(x_lin) / p.thrust_per_ampere
    m, la = model.mass, model.inductance
    a = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-model.spring.stiffness(x_lin) / m, -model.friction.viscous / m, p.thrust_per_ampere / m, -1.0 / m],
        [0.0, -p.emf_per_speed / la, -model.va(current)[1] / la, 0.0],
        [0.0, 0.0, 0.0, 0.0],
    ])
    ad = expm(a * ts)
    force = np.array([ts * ts / (2.0 * m), ts / m, 0.0, 0.0]) * settings.force_noise
    voltage = np.array([0.0, 0.0, ts / la, 0.0]) * settings.voltage_noise
    drift = np.array([0.0, 0.0, 0.0, 1.0]) * settings.disturbance_noise
    q = np.outer(force, force) + np.outer(voltage, voltage) + np.outer(drift, drift)
    c = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    r_diag = (settings.position_noise**2 + measurement_variances[0],
              settings.current_noise**2 + measurement_variances[1])
    if not (r_diag[0] > 0.0 and r_diag[1] > 0.0):
        raise ParameterError("observer: measurement noise must be > 0 (sensor noise or ADC quantization)")
    prior = kalman_prior(ad, q, r_diag)
    if prior is None:
        raise ParameterError("observer: no Kalman gain (Riccati iteration did not converge)")
    k = kalman_gain(prior, r_diag)
    radius = max(abs(np.linalg.eigvals(ad @ (np.eye(4) - k @ c))))  # a check only: its bits do not matter
    if not radius < 1.0:
        raise ParameterError(f"observer: gain does not stabilize the estimation error "
                             f"(spectral radius {radius:.4f} >= 1)")
    return k, ad


class StateObserver:
    """x_hat = (x1, x2, x3, d); `correct` at each sample, then `predict` with the applied duty."""

    def __init__(self, model: ControllerModel, settings: ObserverSettings, sample_time: float,
                 measurement_variances: tuple[float, float]):
        self.model = model
        self.sample_time = sample_time
        self.substeps = settings.substeps
        gain, self.transition = observer_gain(model, settings, sample_time, measurement_variances)
        self.gain = gain
        self._k = tuple(tuple(float(v) for v in row) for row in gain)
        self.state = (0.0, 0.0, 0.0, 0.0)
        self.sensitivity = 0.0  # d x3_prior / d(vbat u) [A/V] over the last prediction (battery.py)
        self.resistance_sensitivity = 0.0  # d x3_prior / d R [A/Ohm] (supply.py, S2), R estimated only

    @property
    def error_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the linear estimation-error map Ad (I - K C) (inside the unit circle)."""
        c = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
        return np.linalg.eigvals(self.transition @ (np.eye(4) - self.gain @ c))

    def reset(self, position: float, current: float, velocity: float = 0.0, force: float = 0.0) -> None:
        self.state = (position, velocity, current, force)

    def correct(self, position: float, current: float) -> tuple[float, float, float, float]:
        """Measurement update with the sampled position [m] and current [A]; returns x_hat."""
        x1, x2, x3, d = self.state
        ip, ic = position - x1, current - x3
        k = self._k
        self.state = (x1 + k[0][0] * ip + k[0][1] * ic, x2 + k[1][0] * ip + k[1][1] * ic,
                      x3 + k[2][0] * ip + k[2][1] * ic, d + k[3][0] * ip + k[3][1] * ic)
        return self.state

    def predict(self, duty: float, vbat: float) -> None:
        """Time update over one sample with the applied (saturated) duty [1] and battery voltage [V]."""
        x1, x2, x3, d = self.state
        model, plant = self.model, self.model.plant
        spring, friction, va = model.spring, model.friction, model.va
        shifted = isinstance(va, WindingEstimate)  # the resistance estimated (supply.py)
        shift, va = (va.shift, va.table) if shifted else (0.0, va)
        m, la, kt, kv = model.mass, model.inductance, plant.thrust_per_ampere, plant.emf_per_speed
        viscous = friction.viscous
        # Fs(x1) and Fc(x1) as spring.force and friction.level compute them, the data bound once
        c0, c1, c2, c3, xs = spring.c0, spring.c1, spring.c2, spring.c3, spring.x0
        coulomb, slope, xf = friction.coulomb, friction.load_slope, friction.x0
        knots, pieces, intervals = va.pieces
        dt = self.sample_time / self.substeps
        drive_voltage = vbat * duty
        sensitivity = resistance_sensitivity = 0.0
        copysign = math.copysign
        for _ in range(self.substeps):
            k = bisect_right(knots, x3) - 1
            if 0 <= k < intervals:  # va(x3) and its slope, as VoltageMap.__call__ computes them, inline
                xk, h, y0, m0, p2, p3, d2, d3 = pieces[k]
                t = (x3 - xk) / h
                v, dv = y0 + t * (m0 + t * (p2 + t * p3)), (m0 + t * (d2 + t * d3)) / h
            else:
                v, dv = va(x3)
            if shifted:
                v, dv = v + shift * x3, dv + shift                                  # va at R_hat (supply.py)
            x3_next = x3 + dt * (drive_voltage - kv * x2 - v) / (la + dt * dv)    # (5c), linearly implicit
            sensitivity += dt * (1.0 - dv * sensitivity) / (la + dt * dv)           # d x3 / d(vbat u) of (5c)
            if shifted:                                                     # d x3 / d R, supply.py (S2)
                resistance_sensitivity -= dt * (x3_next + dv * resistance_sensitivity) / (la + dt * dv)
            fs = 0.0 if x1 < xs else ((c3 * x1 + c2) * x1 + c1) * x1 + c0
            force = kt * x3 - fs - d                                                # (5b) without friction
            level = coulomb + slope * (x1 - xf) if x1 > xf else coulomb             # (36)-(37)
            if x2 == 0.0:
                if abs(force) <= level:
                    x2_next = 0.0                                                   # sticks
                else:
                    x2_next = dt * (force - copysign(level, force)) / m              # breaks away
            else:
                direction = 1.0 if x2 > 0.0 else -1.0
                x2_next = x2 + dt * (force - direction * level - viscous * x2) / m
                if x2_next * direction < 0.0:
                    x2_next = 0.0                                                   # stops at zero speed
            x1 += 0.5 * dt * (x2 + x2_next)
            x2, x3 = x2_next, x3_next
        self.state = (x1, x2, x3, d)
        self.sensitivity = sensitivity
        self.resistance_sensitivity = resistance_sensitivity

    def shift_current(self, change: float) -> None:
        """x3_prior += change [A] (the battery estimator's correction of the prior, battery.py)."""
        x1, x2, x3, d = self.state
        self.state = (x1, x2, x3 + change, d)

    def snapshot(self) -> tuple[float, float, float, float]:
        return self.state

    def restore(self, snap) -> None:
        self.state = tuple(float(v) for v in snap)
