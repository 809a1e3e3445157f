"""Online estimate of the supply: battery voltage vbat [V] AND armature resistance R [Ohm] together
(`[battery] resistance_estimated`; docs/paper-findings.md#battery-voltage). The joint extension of
`battery.BatteryEstimator`, which estimates vbat alone and soaks a wrong resistance into it.

The winding's voltage of (5c) at resistance R is va(x3) = va_m(x3) + (R - R_m) x3 (plant/voltage_map.py,
va_m the controller model's map at its armature_resistance R_m). Over one sample with the duty u held,
the observer's predicted current x3_prior depends on theta = (vbat, R) through

    x3' = (-(2 pi/h) Kv x2 - va_m(x3) - (R - R_m) x3 + vbat u) / La                     (5c)

integrated in the observer's linearly implicit substeps (`StateObserver.predict`, dt = Ts/N, D = La + dt va'):
    x3(n+1) = x3(n) + dt (vbat u - (2 pi/h) Kv x2 - va(x3(n))) / D                         (P1)
Its derivatives, with va'' taken as 0 over a substep (as for s_V) and x2 frozen (the back-EMF's share
of one sample), are the regressors phi = (phi_V, phi_R) = d x3_prior / d theta:

    s_V(n+1) = s_V(n) + dt (1 - va' s_V(n)) / D,               phi_V = u s_V              (S1)
    s_R(n+1) = s_R(n) - dt (x3(n+1) + va' s_R(n)) / D,          phi_R = s_R                (S2)

(S2): d/dR of (P1) is s_R - dt (x3(n) + va' s_R)/D - dt (x3(n+1) - x3(n)) dt/D (dD/dR = dt, the
winding's slope moves with R) = s_R - dt (x3(n+1) + va' s_R)/D: the same implicit Euler applied to
s_R' = (-x3 - va'(x3) s_R)/La with x3 at the new point. s_V(0) = s_R(0) = 0 at each sample.

theta is a random walk, kept apart from the observer's four states (a separate-bias filter), a 2x2
Kalman filter on the current innovation nu = z3 - x3_prior:

    a = P phi,  S = phi' a + Rn,  g = a / S                                            (K1)
    theta(k) = clamp(theta_prior + g nu)  (each to its range)                          (K2)
    x3_prior(k) += phi' (theta(k) - theta_prior)          the prior the observer then corrects
    P = P - g a'  (= (I - g phi') P, symmetric as written)                              (K3)
    P_prior(k+1) = P + diag(q_V^2, q_R^2), each diagonal at most its P0, the off-diagonal scaled by
                   sqrt of the caps' ratios (the correlation kept: P stays positive semidefinite)   (K4)
    Rn = current noise^2 + innovation noise^2 + (e_V s_V)^2 + (e_E (2 pi/h) Kv x2 s_V)^2
         + (e_C (2 pi/h) Kv (x2_hat - x2_prior) s_V)^2 + (e_L (x3_prior - x3_hat))^2   (R2)

Observability: holding at rest, u vbat = va(x3) is one equation for two unknowns: phi ~ s_V (u, -x3)
(s_R -> -x3 s_V as x3 settles), and theta only moves along P phi. Only a transient (u and x3 changing
apart: the back-EMF while u is saturated, the current's rise) separates them; in between, P grows
along the unobserved direction at the drift's pace and the estimate holds. The winding and inductance
errors in Rn keep a wrong back-EMF or inductance from passing for (vbat, R): e_E (`emf_error`) is the
relative error of the back-EMF of the speed estimate, which lags when the model's mass is off (the
reflected mass +20 % alone biased R by -11 % without it, measured); it makes the filter learn from the
current's rise at low speed rather than from the fast part of a step. e_C (`correction_error`) scales
the speed error the observer's own correction of x2 at the sample reveals (a fraction of the prior's
error, the gain's share): when the model sticks while the plant creeps (friction -50 %) x2_hat is 0
and the e_E term is blind. Without it corner 85 of the envelope slid along the holding line to R -19 %
(at e_C = 30: -9 %, measured; the holding slide, below).

With the battery measured (`voltage` given to `correct`), vbat is the input and P_V = 0: the filter is
the scalar one of R alone. All scalar arithmetic in a fixed order: the C controller's twin
(TripleStepControllerC's supply_correct, supply_predict) gives the same bits.
"""

from __future__ import annotations

import math

from .settings import BatterySettings

# (v [V], R [Ohm], P_VV [V^2], P_VR [V Ohm], P_RR [Ohm^2], phi_V [A/V], phi_R [A/Ohm], Rn [A^2])
SupplyState = tuple[float, float, float, float, float, float, float, float]


class SupplyEstimator:
    """(vbat [V], R [Ohm]) from the current innovation: `correct` at each sample before the observer's
    correction, `predict` after its prediction (with the sensitivities s_V, s_R it computed)."""

    def __init__(self, settings: BatterySettings, voltage: float, resistance: float, current_variance: float,
                 emf_per_speed: float, voltage_measured: bool = False):
        self.prior = (voltage, resistance)                                   # V, Ohm: the model's
        self.voltage_measured = voltage_measured                              # vbat is an input: P_V = 0
        self.voltage_variance = 0.0 if voltage_measured else settings.prior_deviation ** 2   # V^2
        self.resistance_variance = settings.resistance_prior_deviation ** 2  # Ohm^2
        self.voltage_drift = 0.0 if voltage_measured else settings.drift ** 2  # V^2 per sample
        self.resistance_drift = settings.resistance_drift ** 2               # Ohm^2 per sample
        self.noise_variance = current_variance + settings.innovation_noise ** 2   # A^2
        self.change_error = settings.inductance_error                        # 1, e_L
        self.winding_error = settings.winding_error                          # V rms, e_V
        self.emf_error = settings.emf_error * emf_per_speed                  # V s/m, e_E (2 pi/h) Kv
        self.correction_error = settings.correction_error * emf_per_speed    # V s/m, e_C (2 pi/h) Kv
        self.voltage_range = (settings.minimum, settings.maximum)
        self.resistance_range = (settings.resistance_minimum, settings.resistance_maximum)
        self.reset()

    def reset(self) -> None:
        v, r = self.prior
        self.state: SupplyState = (v, r, self.voltage_variance, 0.0, self.resistance_variance, 0.0, 0.0,
                                   self.noise_variance)

    @property
    def voltage(self) -> float:
        return self.state[0]

    @property
    def resistance(self) -> float:
        return self.state[1]

    def correct(self, innovation: float, voltage: float | None = None) -> float:
        """Update with the current innovation z3 - x3_prior [A] (K1)-(K3); `voltage` [V]: the measured
        vbat (voltage_measured). Returns phi' (theta_new - theta_prior) [A], the shift of x3_prior."""
        v, r, pvv, pvr, prr, fv, fr, noise = self.state
        if voltage is not None:
            v = voltage
        a, b = pvv * fv + pvr * fr, pvr * fv + prr * fr                    # P phi
        s = fv * a + fr * b + noise
        gv, gr = a / s, b / s
        low, high = self.voltage_range
        v_new = v + gv * innovation
        v_new = low if v_new < low else high if v_new > high else v_new
        low, high = self.resistance_range
        r_new = r + gr * innovation
        r_new = low if r_new < low else high if r_new > high else r_new
        self.state = (v_new, r_new, pvv - gv * a, pvr - gv * b, prr - gr * b, fv, fr, noise)
        return fv * (v_new - v) + fr * (r_new - r)

    def predict(self, duty: float, voltage_sensitivity: float, resistance_sensitivity: float,
                change: float, speed: float, correction: float) -> None:
        """After the observer's prediction with the applied duty [1]: phi = (u s_V, s_R) from the
        sensitivities s_V [A/V] (S1) and s_R [A/Ohm] (S2), Rn from s_V and the predicted current change
        x3_prior - x3_hat [A], the predicted speed x2 [m/s] and the observer's correction of the speed at
        this sample x2_hat - x2_prior [m/s] (R2); P grows by the drifts (K4)."""
        v, r, pvv, pvr, prr = self.state[:5]
        pvv, prr = pvv + self.voltage_drift, prr + self.resistance_drift
        ratio = 1.0
        if pvv > self.voltage_variance:
            ratio = self.voltage_variance / pvv
            pvv = self.voltage_variance
        if prr > self.resistance_variance:
            ratio = ratio * (self.resistance_variance / prr)
            prr = self.resistance_variance
        if ratio < 1.0:
            pvr = pvr * math.sqrt(ratio)
        winding, change_error = self.winding_error * voltage_sensitivity, self.change_error * change
        emf = self.emf_error * speed * voltage_sensitivity
        lag = self.correction_error * correction * voltage_sensitivity
        self.state = (v, r, pvv, pvr, prr, duty * voltage_sensitivity, resistance_sensitivity,
                      self.noise_variance + winding * winding + emf * emf + lag * lag
                      + change_error * change_error)

    def snapshot(self) -> SupplyState:
        return self.state

    def restore(self, snap) -> None:
        self.state = tuple(float(x) for x in snap)
