"""The paper's PID baseline, sampled, with the triple-step law's saturation and anti-windup.

    u = kp e + ki chi + D,   e = y* - y [m],  chi = int e dt,  D = kd s / (Tf s + 1) e
in unit duty (gains per unit duty and metre: the paper's Kp = 70000, Ki = 28000, Kd = 2000 are in
percent duty, docs/paper-findings.md#pid-gain-units; `literal_gains` reads them as duty instead, x100,
for the record).
D is discretized by backward Euler: D_k = (Tf D_(k-1) + kd (e_k - e_(k-1))) / (Tf + Ts). Anti-windup
by back-calculation with tracking time Tt: chi_(k+1) = chi_k + Ts (e_k + (sat(u) - u) / (ki Tt)).
The measured position goes through the same sensors (noise, ADC) as the triple-step controller's.
"""

from __future__ import annotations

from ..plant.dynamics import clip_duty
from .sensors import SensorNoise, Sensors
from .settings import ControllerSettings

PERCENT = 100.0


class PidController:
    """PID on the (quantized) position error; `sample()` once per sample time."""

    def __init__(self, settings: ControllerSettings, noise: SensorNoise | None = None):
        pid = settings.pid
        scale = PERCENT if pid.literal_gains else 1.0
        self.kp, self.ki, self.kd = pid.kp * scale, pid.ki * scale, pid.kd * scale
        self.filter_time = pid.derivative_filter_time
        self.tracking_time = pid.anti_windup_time
        self.sample_time = settings.sample_time
        self.sensors = Sensors(settings.adc, noise)
        self.integral = 0.0      # chi [m s]
        self.derivative = 0.0    # D [1]
        self.last_error = 0.0    # e(k-1) [m]
        self.unsaturated = 0.0   # u before saturation [1]

    def reset(self, reference: float, position: float, current: float = 0.0) -> None:
        """At rest: no integral, no derivative, the error of the first sample remembered."""
        self.integral = 0.0
        self.derivative = 0.0
        self.last_error = reference - self.sensors.quantize(position, current)[0]
        self.unsaturated = 0.0

    def sample(self, reference: float, position: float, current: float = 0.0, vbat: float = 0.0) -> float:
        """The duty [1], saturated to [-1, 1], from the reference and measured position [m]; current
        and battery voltage are accepted for a common interface and not used."""
        error = reference - self.sensors.measure(position, current)[0]
        ts, tf = self.sample_time, self.filter_time
        self.derivative = (tf * self.derivative + self.kd * (error - self.last_error)) / (tf + ts)
        self.last_error = error
        u = self.kp * error + self.ki * self.integral + self.derivative
        applied = clip_duty(u)
        if self.ki > 0.0:
            self.integral += ts * (error + (applied - u) / (self.ki * self.tracking_time))
        self.unsaturated = u
        return applied

    def snapshot(self) -> dict:
        return {"pid": [self.integral, self.derivative, self.last_error, self.unsaturated],
                "sensors": self.sensors.snapshot()}

    def restore(self, snap: dict) -> None:
        self.integral, self.derivative, self.last_error, self.unsaturated = (float(v) for v in snap["pid"])
        self.sensors.restore(snap["sensors"])
