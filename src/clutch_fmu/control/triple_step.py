"""The triple-step controller at one sample time: measurement, states for the law, the law, anti-windup.

Four variants, all kept so they can be compared (docs/paper-findings.md#dropping-fdd and the sections
after it):
- `paper`: (39)-(40) as printed; y*, y*', y*'' and y, y', y'' from the input-shaping filter (34)
  applied to the reference and to the measured position; fs, A1, A2 at (y, y', measured current).
- `full`: (31)-(32) with y*''' fed forward and fDD e1'' kept, same filters.
- `filtered`: the paper's structure with the filter at omega_n = 900, (s + 130)^4 (see controller.toml
  and docs/paper-findings.md#the-printed-law-oscillates).
- `default`: the full law on the state observer's estimates (docs/paper-findings.md#observer-based-default):
  e1 = y* - x1_hat, e1' = y*' - x2_hat, e1'' = y*'' - (model acceleration at x_hat, d_hat); fs, A1, A2
  at x_hat; the reference shaped by the rest-to-rest set-point generator (jumps) or passed through
  (smooth); with `[setpoint] planner = true` the jumps are planned by `planner.TrajectoryPlanner`
  instead (off by default; it gets the battery voltage the law uses at every sample).
Every variant saturates u to [-1, 1] and uses back-calculation anti-windup (`law.back_calculation`).
The battery voltage enters B and fs (and the observer's prediction): the measured one
(`settings.battery.measured`, the default), else for `default` the online estimate of
`battery.BatteryEstimator` (eq. 5c, from the current innovation), for the other variants the plant
model's nominal battery_voltage; unmeasured, the `vbat` argument of `sample` is not read. With
`settings.battery.resistance_estimated` (default variant) `supply.SupplyEstimator` estimates the armature
resistance with vbat (or with the measured vbat); the model's va is then shifted to the estimate at each
sample (`model.WindingEstimate`): the observer's prediction, fs of the law and the planner use it.
"""

from __future__ import annotations

from ..errors import ParameterError
from ..plant.dynamics import clip_duty
from .battery import BatteryEstimator
from .law import LawTerms, TripleStepLaw, back_calculation
from .model import ControllerModel
from .observer import StateObserver
from .planner import TrajectoryPlanner
from .sensors import SensorNoise, Sensors
from .setpoint import SetpointGenerator
from .settings import VARIANTS, ControllerSettings, LawGains, check_law_gains
from .shaping import InputShapingFilter
from .supply import SupplyEstimator


class TripleStepController:
    """One controller instance; `reset()` at rest, then `sample()` once per sample time."""

    def __init__(self, settings: ControllerSettings, variant: str = "default", gains: LawGains | None = None,
                 noise: SensorNoise | None = None):
        if variant not in VARIANTS:
            raise ParameterError(f"unknown variant '{variant}': choose one of {', '.join(VARIANTS)}")
        self.variant = variant
        self.gains = check_law_gains(gains or settings.variants[variant], f"variant '{variant}'")
        self.sample_time = ts = settings.sample_time
        if not ts > 0.0:
            raise ParameterError(f"sample_time must be > 0 s, got {ts}")
        self.model = ControllerModel(settings.plant)
        self.law = TripleStepLaw(self.gains, self.model, full=variant != "paper" and variant != "filtered")
        self.sensors = Sensors(settings.adc, noise)
        self.position_adc, self.current_adc = self.sensors.position_adc, self.sensors.current_adc
        self.uses_observer = variant == "default"
        self.setpoint_planned = self.uses_observer and settings.setpoint.planner
        self.setpoint_feedback = self.setpoint_planned and settings.setpoint.feedback
        if self.uses_observer:
            self.observer = StateObserver(self.model, settings.observer, ts,
                                          (self.position_adc.noise_variance, self.current_adc.noise_variance))
            sp = settings.setpoint
            if sp.planner:  # saturation-aware planner (issue 19 item 5), off by default
                self.setpoint = TrajectoryPlanner(self.model, ts, sp.jump_threshold, sp.duty_margin,
                                                  settings.plant.battery_voltage, sp.braking_time)
                if sp.feedback:
                    self.setpoint.drive_margin = sp.drive_margin
            else:
                self.setpoint = SetpointGenerator(sp.pole, ts, sp.jump_threshold)
        else:
            self.reference_filter = InputShapingFilter(self.gains.omega_n, self.gains.xi, ts)
            self.position_filter = InputShapingFilter(self.gains.omega_n, self.gains.xi, ts)
        self.battery_measured = settings.battery.measured
        self.nominal_battery = settings.plant.battery_voltage   # V: what an unmeasured battery starts from
        self.battery: BatteryEstimator | None = None
        self.supply: SupplyEstimator | None = None   # (vbat, R) together (supply.py)
        self.resistance = self.model.resistance  # armature resistance the model used at the last sample [Ohm]
        current_variance = settings.observer.current_noise ** 2 + self.current_adc.noise_variance
        if self.uses_observer and settings.battery.resistance_estimated:
            self.supply = SupplyEstimator(settings.battery, self.nominal_battery, self.model.resistance,
                                          current_variance, self.model.plant.emf_per_speed,
                                          self.battery_measured)
            self.winding = self.model.estimate_resistance()
        elif self.uses_observer and not self.battery_measured:
            self.battery = BatteryEstimator(settings.battery, self.nominal_battery, current_variance)
        self.integral = 0.0         # chi [m s]
        self.unsaturated = 0.0      # u before saturation [1]
        self.speed = 0.0            # x2 the law used at the last sample [m/s]
        self.vbat = self.nominal_battery  # battery voltage the law used at the last sample [V]
        self.terms: LawTerms | None = None

    def reset(self, reference: float, position: float, current: float) -> None:
        """At rest on the measured position [m] and current [A], reference [m]; no integral."""
        z_pos, z_cur = self.sensors.quantize(position, current)
        if self.uses_observer:
            self.observer.reset(z_pos, z_cur)
            self.setpoint.reset(reference)
            if self.battery is not None:
                self.battery.reset()
            if self.supply is not None:
                self.supply.reset()
                self.winding.shift = 0.0
        else:
            self.reference_filter.reset(reference)
            self.position_filter.reset(z_pos)
        self.integral = 0.0
        self.unsaturated = 0.0
        self.speed = 0.0
        self.vbat = self.nominal_battery
        self.resistance = self.model.resistance
        self.terms = None

    def sample(self, reference: float, position: float, current: float, vbat: float) -> float:
        """The duty [1], saturated to [-1, 1], from the reference [m], measured position [m] and
        current [A] and measured battery voltage [V] (not read when unmeasured) at this sample instant."""
        z_pos, z_cur = self.sensors.measure(position, current)
        battery, supply = self.battery, self.supply
        if battery is not None:   # battery.py: vbat from the current innovation, then the prior moved with it
            self.observer.shift_current(battery.correct(z_cur - self.observer.state[2]))
            vbat = battery.state[0]
        elif supply is not None:  # supply.py: (vbat, R) from the innovation; va shifted to R_hat
            innovation = z_cur - self.observer.state[2]
            self.observer.shift_current(supply.correct(innovation, vbat if self.battery_measured else None))
            vbat = supply.state[0]
            self.resistance = supply.state[1]
            self.winding.shift = self.resistance - self.model.resistance
        elif not self.battery_measured:
            vbat = self.nominal_battery
        if self.uses_observer:
            x2_prior = self.observer.state[1]
            x1, x2, x3, d = self.observer.correct(z_pos, z_cur)
            if self.setpoint_planned:
                self.setpoint.voltage = vbat
            if self.setpoint_feedback:
                ref = self.setpoint.follow(reference, (x1, x2, x3))
            else:
                ref = self.setpoint.update(reference)
            acceleration = self.model.acceleration(x1, x2, x3, d)
            errors = (ref[0] - x1, ref[1] - x2, ref[2] - acceleration)
            state = (x1, x2, x3)
        else:
            ref = self.reference_filter.update(reference)
            y, y1, y2, _ = self.position_filter.update(z_pos)
            errors = (ref[0] - y, ref[1] - y1, ref[2] - y2)
            state = (y, y1, z_cur)
        terms = self.law.terms(state, ref, errors, self.integral, vbat)
        u = terms.total
        applied = clip_duty(u)
        self.integral = back_calculation(self.integral, errors[0], u, applied, self.law.integral_gain(vbat),
                                         self.gains.anti_windup_time, self.sample_time)
        if self.uses_observer:
            self.observer.predict(applied, vbat)
            if battery is not None:
                battery.predict(applied, self.observer.sensitivity, self.observer.state[2] - x3)
            elif supply is not None:
                supply.predict(applied, self.observer.sensitivity, self.observer.resistance_sensitivity,
                               self.observer.state[2] - x3, self.observer.state[1], x2 - x2_prior)
        self.vbat = vbat
        self.unsaturated, self.terms, self.speed = u, terms, state[1]
        return applied

    # -- state capture: everything that determines the next samples --------------------------
    def snapshot(self) -> dict:
        snap = {"integral": self.integral, "unsaturated": self.unsaturated, "speed": self.speed,
                "sensors": self.sensors.snapshot()}
        if self.uses_observer:
            snap["observer"] = list(self.observer.snapshot())
            snap["setpoint"] = list(self.setpoint.snapshot())
            if self.battery is not None:
                snap["battery"] = list(self.battery.snapshot())
            if self.supply is not None:
                snap["supply"] = list(self.supply.snapshot())
        else:
            snap["reference_filter"] = list(self.reference_filter.snapshot())
            snap["position_filter"] = list(self.position_filter.snapshot())
        return snap

    def restore(self, snap: dict) -> None:
        self.integral, self.unsaturated = float(snap["integral"]), float(snap["unsaturated"])
        self.speed = float(snap["speed"])
        self.sensors.restore(snap["sensors"])
        if self.uses_observer:
            self.observer.restore(snap["observer"])
            self.setpoint.restore(tuple(snap["setpoint"]))
            if self.battery is not None:
                self.battery.restore(snap["battery"])
            if self.supply is not None:
                self.supply.restore(snap["supply"])
                self.winding.shift = self.supply.state[1] - self.model.resistance
        else:
            self.reference_filter.restore(tuple(snap["reference_filter"]))
            self.position_filter.restore(tuple(snap["position_filter"]))
        self.terms = None
