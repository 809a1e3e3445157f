"""Online estimate of the battery voltage vbat [V] when nobody measures it
(docs/paper-findings.md#battery-voltage).

With the current measured, the input gain b3 = vbat/La of (5c) is observable: over one sample with the
duty u held, the observer's predicted current depends on vbat through

    x3' = -(2 pi/h) Kv x2 / La - va(x3) / La + vbat u / La                               (5c)

and the measured current tells how far off it is. vbat is a random walk (a battery drifts slowly), kept
apart from the observer's four states (a separate-bias filter: no cross covariances), a scalar Kalman
filter on the current innovation:

    s(k)    = d x3_prior(k) / d(vbat u): the sensitivity of (5c) to the drive voltage over the last sample,
              s' = (1 - va'(x3) s)/La, s(0) = 0, integrated alongside the prediction in the same linearly
              implicit substeps (`StateObserver.predict`); phi = u s = d x3_prior / d vbat
    nu      = z3(k) - x3_prior(k)                                   current innovation [A]
    R       = current noise^2 + innovation noise^2 + (e_V s)^2 + (e_L (x3_prior(k) - x3_hat(k-1)))^2
    S       = phi^2 P + R,  g = P phi / S
    v(k)    = clamp(v_prior + g nu, v_min, v_max)
    x3_prior(k) += phi (v(k) - v_prior)                              the prior the observer then corrects
    P       = (1 - g phi) P;   P_prior(k+1) = min(P + q^2, P0)       q: drift per sample, P0: the prior's

The last two terms of R are the model's errors. e_V (`winding_error`) is one in the winding's voltage
(the back-EMF of a wrong speed estimate, the resistance): it moves the current as vbat u does, by s e_V,
and would pass for a battery off by e_V / u, large at small duty; with it in R the estimate learns from
large duties. e_L (`inductance_error`): an inductance off by that fraction gets the predicted change of
the current wrong by about that fraction, which must not pass for a battery voltage in a transient.

At u = 0 (nothing to learn) phi = 0: the estimate holds and P grows back to P0. A vbat above the true one
makes the predicted current too large for u > 0 and too small for u < 0: phi carries the sign of u, so
either direction of drive corrects it. All scalar and in a fixed order: the C controller's twin
(TripleStepControllerC's battery_correct, battery_predict) gives the same bits.
"""

from __future__ import annotations

from .settings import BatterySettings


class BatteryEstimator:
    """vbat [V] from the current innovation: `correct` at each sample before the observer's correction,
    `predict` after its prediction (with the sensitivity s it computed). State (v [V], P [V^2],
    phi [A/V], R [A^2])."""

    def __init__(self, settings: BatterySettings, prior: float, current_variance: float):
        self.prior = prior                                           # V, the controller's nominal vbat
        self.prior_variance = settings.prior_deviation ** 2          # V^2, P0
        self.drift_variance = settings.drift ** 2                    # V^2 per sample, q^2
        self.noise_variance = current_variance + settings.innovation_noise ** 2   # A^2, R without the model
        self.change_error = settings.inductance_error                # 1, e_L
        self.winding_error = settings.winding_error                  # V rms, e_V
        self.minimum, self.maximum = settings.minimum, settings.maximum
        self.state = (prior, self.prior_variance, 0.0, self.noise_variance)

    def reset(self) -> None:
        self.state = (self.prior, self.prior_variance, 0.0, self.noise_variance)

    @property
    def estimate(self) -> float:
        return self.state[0]

    def correct(self, innovation: float) -> float:
        """Update with the current innovation z3 - x3_prior [A]; returns phi (v_new - v_prior) [A], the
        change of the current prior that goes with it."""
        v, p, phi, r = self.state
        gain = p * phi / (phi * phi * p + r)
        estimate = v + gain * innovation
        low, high = self.minimum, self.maximum
        estimate = low if estimate < low else high if estimate > high else estimate
        self.state = (estimate, (1.0 - gain * phi) * p, phi, r)
        return phi * (estimate - v)

    def predict(self, duty: float, sensitivity: float, change: float) -> None:
        """After the observer's prediction with the applied duty [1]: phi = u s and R for the next
        correction from the sensitivity s [A/V] and the predicted current change [A] (x3_prior - x3_hat);
        P grows by the drift (to P0)."""
        v, p = self.state[0], self.state[1] + self.drift_variance
        winding, change_error = self.winding_error * sensitivity, self.change_error * change
        self.state = (v, self.prior_variance if p > self.prior_variance else p, duty * sensitivity,
                      self.noise_variance + winding * winding + change_error * change_error)

    def snapshot(self) -> tuple[float, float, float, float]:
        return self.state

    def restore(self, snap) -> None:
        self.state = tuple(float(x) for x in snap)
