"""Controller parameters as data: `models/controller.toml`, loaded and checked (SI).

The file points at the controller's own copy of the plant data (`plant_parameters`), so the
controller's model can differ from the simulated plant. Gains are checked here at load (Routh
conditions (21), k3 > 1/2) and again by the FMU when a host changes them (`check_law_gains`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path

from ..datafile import entry, models_dir, read_toml, reject_unknown, section
from ..errors import ParameterError
from ..plant.parameters import ActuatorParameters, load_actuator

VARIANTS = ("default", "paper", "full", "filtered")


@dataclass(frozen=True)
class AdcSettings:
    """12-bit conversion of the measured position [m] and current [A] over their ranges."""

    enabled: bool
    position_bits: int
    position_min: float
    position_max: float
    current_bits: int
    current_min: float
    current_max: float


@dataclass(frozen=True)
class LawGains:
    """Triple-step gains k0..k3 (33), filter (34) omega_n [rad/s] and xi, anti-windup tracking time [s]."""

    k0: float
    k1: float
    k2: float
    k3: float
    omega_n: float
    xi: float
    anti_windup_time: float


@dataclass(frozen=True)
class SetpointSettings:
    pole: float            # rad/s, of pole^4 / (s + pole)^4
    jump_threshold: float  # m per sample
    # saturation-aware planner (issue 19 item 5, control/planner.py): off = the shaping filter above
    planner: bool = False
    duty_margin: float = 0.9  # 1, the planned bang-bang's |u| (the rest is left to the feedback)
    braking_time: float = 8e-3  # s, of the planner's septic braking blend
    feedback: bool = False  # the planner's switch decided at every sample on the observer's state
    drive_margin: float = 1.0  # 1, |u| of the feedback planner's phase 1 (the braking keeps duty_margin)


@dataclass(frozen=True)
class ObserverSettings:
    substeps: int
    linearization_position: float  # m
    force_noise: float             # N rms per sample
    voltage_noise: float           # V rms per sample
    disturbance_noise: float       # N rms per sample
    position_noise: float          # m rms, measurement
    current_noise: float           # A rms, measurement


@dataclass(frozen=True)
class BatterySettings:
    """Whether the battery voltage is measured, and the online estimator used when it is not
    (`battery.BatteryEstimator`, the default variant only)."""

    measured: bool                 # True: the `battery_voltage` input is used as it comes
    prior_deviation: float         # V rms, of the nominal vbat before anything is learnt (sqrt P0)
    drift: float                   # V rms per sample, random walk of vbat (q)
    innovation_noise: float        # A rms, model error of the predicted current (added to the sensor's in R)
    inductance_error: float        # 1, relative error of the predicted current change (its share of R)
    winding_error: float           # V rms, model error of the winding's voltage (its share of R)
    minimum: float                 # V, the estimate is clamped to [minimum, maximum]
    maximum: float                 # V
    # the armature resistance estimated with vbat (control/supply.py), default variant only: off = as before
    resistance_estimated: bool = False
    resistance_prior_deviation: float = 0.05  # Ohm rms, of the model's armature_resistance (sqrt P0_R)
    resistance_drift: float = 1e-4   # Ohm rms per sample, random walk of R (q_R)
    emf_error: float = 0.2           # 1, relative error of the speed estimate's back-EMF (its share of R)
    correction_error: float = 30.0   # 1, the speed error per observer correction of x2 (its share of R)
    resistance_minimum: float = 0.075  # Ohm, the estimate is clamped to [resistance_minimum, _maximum]
    resistance_maximum: float = 0.3    # Ohm


RESISTANCE_KEYS = ("resistance_estimated", "resistance_prior_deviation", "resistance_drift", "emf_error",
                   "correction_error", "resistance_minimum", "resistance_maximum")


@dataclass(frozen=True)
class PidSettings:
    kp: float                      # 1/m   (duty per metre)
    ki: float                      # 1/(m s)
    kd: float                      # s/m
    derivative_filter_time: float  # s
    anti_windup_time: float        # s
    literal_gains: bool            # True: the paper's numbers read as duty per metre (x100)


@dataclass(frozen=True)
class ControllerSettings:
    """Everything a controller needs: its plant model, sampling, ADC, law gains per variant, PID."""

    plant: ActuatorParameters
    sample_time: float
    adc: AdcSettings
    variants: dict[str, LawGains]
    setpoint: SetpointSettings
    observer: ObserverSettings
    pid: PidSettings
    battery: BatterySettings

    def with_plant(self, plant: ActuatorParameters) -> ControllerSettings:
        return replace(self, plant=plant)


GAIN_UNITS = {"k0": "1/s3", "k1": "1/s2", "k2": "1/s", "k3": "1/s", "omega_n": "rad/s", "xi": "1",
              "anti_windup_time": "s"}


def check_law_gains(gains: LawGains, origin: str) -> LawGains:
    """Routh conditions (21) of the error dynamics, k3 > 1/2 (ISS margin), positive filter data."""
    if not gains.k0 < 0.0:
        raise ParameterError(f"{origin}: k0 must be < 0 (Routh, eq. 21), got {gains.k0}")
    if not gains.k2 < 0.0:
        raise ParameterError(f"{origin}: k2 must be < 0 (Routh, eq. 21), got {gains.k2}")
    if not gains.k0 + gains.k1 * gains.k2 > 0.0:
        raise ParameterError(f"{origin}: k0 + k1*k2 must be > 0 (Routh, eq. 21), got "
                             f"{gains.k0 + gains.k1 * gains.k2:g}")
    if not gains.k3 > 0.5:
        raise ParameterError(f"{origin}: k3 must be > 0.5 (robustness, k3 > gamma + 1/2), got {gains.k3}")
    for name in ("omega_n", "xi", "anti_windup_time"):
        if not getattr(gains, name) > 0.0:
            raise ParameterError(f"{origin}: {name} must be > 0, got {getattr(gains, name)}")
    return gains


def check_resistance_range(battery: BatterySettings, plant: ActuatorParameters, where: str) -> None:
    """The clamp of the resistance estimate: maximum > minimum > 0, and va(x3) of the model shifted to
    the minimum still rises (`VoltageMap.with_resistance` refuses it otherwise). ParameterError."""
    low, high = battery.resistance_minimum, battery.resistance_maximum
    if not high > low > 0.0:
        raise ParameterError(f"{where}: resistance_maximum must be > resistance_minimum > 0 Ohm, got {high} "
                             f"and {low}")
    plant.voltage_map.with_resistance(low, f"{where} resistance_minimum")


def load_controller(path: str | Path | None = None) -> ControllerSettings:
    """Load and check a controller file (default: the shipped `controller.toml`)."""
    path = Path(path) if path is not None else models_dir() / "controller.toml"
    data = read_toml(path)
    plant_name = data.get("plant_parameters")
    if not isinstance(plant_name, str):
        raise ParameterError(f"{path}: 'plant_parameters' must name the plant parameter file")
    plant = load_actuator(path.parent / plant_name)

    def table(name: str, known: set[str]) -> tuple[dict, str]:
        t = section(data, name, path)
        where = f"{path}: [{name}]"
        reject_unknown(t, known, where)
        return t, where

    t, w = table("sampling", {"sample_time"})
    sample_time = entry(t, "sample_time", "s", w, rule="positive")

    t, w = table("adc", {f.name for f in fields(AdcSettings)})
    adc = AdcSettings(
        enabled=entry(t, "enabled", "", w, bool),
        position_bits=entry(t, "position_bits", "", w, int, "positive"),
        position_min=entry(t, "position_min", "m", w), position_max=entry(t, "position_max", "m", w),
        current_bits=entry(t, "current_bits", "", w, int, "positive"),
        current_min=entry(t, "current_min", "A", w), current_max=entry(t, "current_max", "A", w))
    if not (adc.position_max > adc.position_min and adc.current_max > adc.current_min):
        raise ParameterError(f"{w}: each range must have max > min")
    if not (adc.position_bits <= 24 and adc.current_bits <= 24):
        raise ParameterError(f"{w}: at most 24 bits")

    t, w = table("sensor_noise", {"position", "current"})
    position_noise = entry(t, "position", "m", w, rule="nonnegative")
    current_noise = entry(t, "current", "A", w, rule="nonnegative")

    variants = {}
    missing = [v for v in VARIANTS if v not in data.get("variants", {})]
    if missing:
        raise ParameterError(f"{path}: missing table(s) {', '.join(f'[variants.{v}]' for v in missing)}")
    for variant in VARIANTS:
        t, w = table(f"variants.{variant}", set(GAIN_UNITS))
        gains = LawGains(**{k: entry(t, k, unit, w) for k, unit in GAIN_UNITS.items()})
        variants[variant] = check_law_gains(gains, w)
    reject_unknown(data["variants"], set(VARIANTS), f"{path}: [variants]")

    t, w = table("setpoint", {"pole", "jump_threshold", "planner", "duty_margin", "braking_time", "feedback",
                              "drive_margin"})
    setpoint = SetpointSettings(entry(t, "pole", "rad/s", w, rule="positive"),
                                entry(t, "jump_threshold", "m", w, rule="positive"))
    if {"planner", "duty_margin", "braking_time"} & set(t):  # optional (issue 19 item 5): all or none
        setpoint = replace(setpoint, planner=entry(t, "planner", "", w, bool),
                           duty_margin=entry(t, "duty_margin", "1", w, rule="positive"),
                           braking_time=entry(t, "braking_time", "s", w, rule="positive"))
        if not setpoint.duty_margin <= 1.0:
            raise ParameterError(f"{w} duty_margin: must be in (0, 1], got {setpoint.duty_margin}")
    if {"feedback", "drive_margin"} & set(t):  # optional: the planner's switch on the observer's state
        setpoint = replace(setpoint, feedback=entry(t, "feedback", "", w, bool),
                           drive_margin=entry(t, "drive_margin", "1", w, rule="positive"))
        if not setpoint.drive_margin <= 1.0:
            raise ParameterError(f"{w} drive_margin: must be in (0, 1], got {setpoint.drive_margin}")

    t, w = table("observer", {"substeps", "linearization_position", "force_noise", "voltage_noise",
                              "disturbance_noise"})
    observer = ObserverSettings(
        substeps=entry(t, "substeps", "", w, int, "positive"),
        linearization_position=entry(t, "linearization_position", "m", w),
        force_noise=entry(t, "force_noise", "N", w, rule="positive"),
        voltage_noise=entry(t, "voltage_noise", "V", w, rule="positive"),
        disturbance_noise=entry(t, "disturbance_noise", "N", w, rule="positive"),
        position_noise=position_noise, current_noise=current_noise)

    t, w = table("pid", {f.name for f in fields(PidSettings)})
    pid = PidSettings(
        kp=entry(t, "kp", "1/m", w, rule="nonnegative"), ki=entry(t, "ki", "1/(m.s)", w, rule="nonnegative"),
        kd=entry(t, "kd", "s/m", w, rule="nonnegative"),
        derivative_filter_time=entry(t, "derivative_filter_time", "s", w, rule="positive"),
        anti_windup_time=entry(t, "anti_windup_time", "s", w, rule="positive"),
        literal_gains=entry(t, "literal_gains", "", w, bool))

    t, w = table("battery", {f.name for f in fields(BatterySettings)})
    battery = BatterySettings(
        measured=entry(t, "measured", "", w, bool),
        prior_deviation=entry(t, "prior_deviation", "V", w, rule="nonnegative"),
        drift=entry(t, "drift", "V", w, rule="nonnegative"),
        innovation_noise=entry(t, "innovation_noise", "A", w, rule="nonnegative"),
        inductance_error=entry(t, "inductance_error", "1", w, rule="nonnegative"),
        winding_error=entry(t, "winding_error", "V", w, rule="nonnegative"),
        minimum=entry(t, "minimum", "V", w, rule="positive"), maximum=entry(t, "maximum", "V", w))
    if not battery.maximum > battery.minimum:
        raise ParameterError(f"{w}: maximum must be > minimum, got {battery.maximum} <= {battery.minimum}")
    if set(RESISTANCE_KEYS) & set(t):  # optional (the joint estimate of R, control/supply.py): all or none
        battery = replace(
            battery, resistance_estimated=entry(t, "resistance_estimated", "", w, bool),
            resistance_prior_deviation=entry(t, "resistance_prior_deviation", "Ohm", w, rule="nonnegative"),
            resistance_drift=entry(t, "resistance_drift", "Ohm", w, rule="nonnegative"),
            emf_error=entry(t, "emf_error", "1", w, rule="nonnegative"),
            correction_error=entry(t, "correction_error", "1", w, rule="nonnegative"),
            resistance_minimum=entry(t, "resistance_minimum", "Ohm", w, rule="positive"),
            resistance_maximum=entry(t, "resistance_maximum", "Ohm", w))
    check_resistance_range(battery, plant, w)

    known = {"plant_parameters", "sampling", "adc", "sensor_noise", "variants", "setpoint", "observer", "pid",
             "battery"}
    reject_unknown(data, known, str(path))
    return ControllerSettings(plant, sample_time, adc, variants, setpoint, observer, pid, battery)
