"""The TripleStepController and PIDController FMUs: sampled controllers behind FMI 2.0 co-simulation.

Inputs position_ref [m], position [m], current [A], battery_voltage [V] (start 12 V, so leaving it
unconnected works); output u [1], a discrete Real that changes only at sample instants
t0 + k sample_time and is held in between.

Sampling rule. A sample is taken at each sample instant that is a communication point, once, at the
first fmi2GetReal or fmi2DoStep at that time, with the inputs set by then (inputs set later at the
same instant are after the conversion and wait for the next sample). A communication step must not
span a sample instant: steps of sample_time or of a divisor of it (0.5 ms, 0.25 ms at 1 ms) are
accepted; 0.7 ms, 1.5 ms or 2 ms are refused with fmi2Error. A longer step would hold, at the plant,
a duty the controller never chose for it, or hide the duties of the samples inside it.

Parameters: sample time, ADC, the law's gains and filter, and `model_*`: the controller's own copy
of the plant data (start values from the FMU's controller.toml and the plant file it names), so
model mismatch can be studied by changing them. For the triple-step controller, `variant` selects
the law (0 default, 1 paper, 2 full, 3 filtered); the gain parameters a host does not set take the
selected variant's values from controller.toml (their start values are the default variant's).
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from pathlib import Path

from pythonfmu.enums import Fmi2Status

from ..control.pid import PidController
from ..control.planner import SNAPSHOT_HEAD
from ..control.sensors import SensorNoise
from ..control.settings import (
    GAIN_UNITS,
    VARIANTS,
    ControllerSettings,
    LawGains,
    check_resistance_range,
    load_controller,
)
from ..control.triple_step import TripleStepController
from ..datafile import models_dir
from ..errors import ClutchFmuError
from ..fmi_export import descriptions as text
from ..fmi_export.variables import Variable, plant_parameter_variables
from ..plant.parameters import PLANT_SCHEMA, check_value, from_values
from .slave_base import INF, INITIALIZING, STEPPING, SlaveBase, _is_real

GRID_TOLERANCE = 1e-6  # samples: a time within 1e-6 sample periods of an instant is on it
INPUTS = ("position_ref", "position", "current", "battery_voltage")
MODEL_PREFIX = "model_"


def _settings_from_resources(resources: str | None) -> ControllerSettings:
    shipped = Path(resources) / "models" if resources else None
    folder = shipped if shipped is not None and shipped.is_dir() else models_dir()
    return load_controller(folder / "controller.toml")


# -- the interfaces, as data ----------------------------------------------------------------------------
# One row per variable: (name, causality, unit, start, description, options). `start` is a constant or
# the dotted path of its value in the ControllerSettings ("adc.position_bits", "variants.default.k0");
# `options` are the other `Variable` fields. The rows' order is the FMUs' value-reference order.
Row = tuple[str, str, "str | None", object, str, dict]
BOOLEAN = {"type": "Boolean"}
SAMPLED = {"variability": "discrete", "depends": INPUTS, "initial_depends": None}  # set at each sample

COMMON_ROWS: tuple[Row, ...] = (
    ("position_ref", "input", "m", 0.0, "reference position y*", {"display_unit": "mm"}),
    ("position", "input", "m", 0.0, "measured position x1 (before the ADC)", {"display_unit": "mm"}),
    ("current", "input", "A", 0.0, "measured armature current x3 (before the ADC)", {}),
    ("battery_voltage", "input", "V", "plant.battery_voltage",
     "measured battery voltage (B and fs of the triple-step law, unless its battery_measured is false)",
     {"min": 0.0}),
    ("u", "output", "1", None, "PWM duty ratio in [-1, 1], held between samples",  # depends: per FMU
     {"variability": "discrete", "min": -1.0, "max": 1.0, "initial_depends": None}),
    ("sample_time", "parameter", "s", "sample_time",
     "controller sample time; u changes only at its multiples", {"min": 0.0}),
    ("adc_enabled", "parameter", None, "adc.enabled", "quantize position and current like the 12-bit ADC",
     BOOLEAN),
    ("adc_position_bits", "parameter", None, "adc.position_bits", "ADC resolution for position",
     {"type": "Integer", "min": 1, "max": 24}),
    ("adc_position_min", "parameter", "m", "adc.position_min", "ADC range for position, low end",
     {"display_unit": "mm"}),
    ("adc_position_max", "parameter", "m", "adc.position_max", "ADC range for position, high end",
     {"display_unit": "mm"}),
    ("adc_current_bits", "parameter", None, "adc.current_bits", "ADC resolution for current",
     {"type": "Integer", "min": 1, "max": 24}),
    ("adc_current_min", "parameter", "A", "adc.current_min", "ADC range for current, low end", {}),
    ("adc_current_max", "parameter", "A", "adc.current_max", "ADC range for current, high end", {}),
    ("sensor_position_noise", "parameter", "m", "observer.position_noise",
     "position sensor noise, rms (the observer's design value; added to the input when sensor_noise is on)",
     {"min": 0.0}),
    ("sensor_current_noise", "parameter", "A", "observer.current_noise",
     "current sensor noise, rms (as sensor_position_noise)", {"min": 0.0}),
    ("sensor_noise", "parameter", None, False,
     "add seeded Gaussian sensor noise to position and current before the ADC (off: ideal sensors)", BOOLEAN),
    ("noise_seed", "parameter", None, 1, "seed of the sensor noise (repeatable runs)",
     {"type": "Integer", "min": 0}),
)  # then the controller's plant model: `model_` + every PLANT_SCHEMA key

GAIN_DESCRIPTIONS = {  # GAIN_UNITS' order; the start values are the default variant's
    "k0": "gain k0 of (33)",
    "k1": "gain k1 of (33)",
    "k2": "gain k2 of (33)",
    "k3": "gain k3 of (33), > 0.5",
    "omega_n": "natural frequency of the shaping filter (34)",
    "xi": "damping of the shaping filter (34)",
    "anti_windup_time": text.ANTI_WINDUP_TIME,
}

TRIPLE_STEP_ROWS: tuple[Row, ...] = (
    ("velocity_estimate", "output", "m/s", None,
     "speed the law uses: observer estimate (default) or filtered speed (paper, full, filtered)",
     {**SAMPLED, "display_unit": "mm/s"}),
    ("force_estimate", "output", "N", None,
     "axial force estimated by the observer (default; 0 otherwise), pushing towards smaller positions",
     SAMPLED),
    ("variant", "parameter", None, 0,
     "law: 0 default (observer, full law), 1 paper (39)-(40) as printed, 2 full (31)-(32), 3 filtered "
     "(omega_n 900)", {"type": "Integer", "min": 0, "max": 3}),
    *((name, "parameter", unit, f"variants.default.{name}",
       GAIN_DESCRIPTIONS[name] + " (unset: the variant's value)", {}) for name, unit in GAIN_UNITS.items()),
    ("setpoint_pole", "parameter", "rad/s", "setpoint.pole",
     "pole of the rest-to-rest set-point generator (default)", {"min": 0.0}),
    ("jump_threshold", "parameter", "m", "setpoint.jump_threshold",
     "reference change per sample treated as a set-point jump", {"min": 0.0, "display_unit": "mm"}),
    # the saturation-aware set-point planner (issue 19 item 5, control/planner.py; plannerc's part)
    ("setpoint_planner", "parameter", None, "setpoint.planner",
     "default variant: plan set-point jumps along the model's trajectory at duty +-setpoint_duty_margin, "
     "then a septic braking blend (false: the p^4/(s+p)^4 shaping of setpoint_pole)", BOOLEAN),
    ("setpoint_duty_margin", "parameter", "1", "setpoint.duty_margin",
     "set-point planner: |duty| of the planned saturated phase, in (0, 1]", {"min": 0.0, "max": 1.0}),
    ("setpoint_braking_time", "parameter", "s", "setpoint.braking_time",
     "set-point planner: first braking time of the septic blend (lengthened x1.25 until within the margin)",
     {"min": 0.0}),
    ("setpoint_feedback", "parameter", None, "setpoint.feedback",
     "set-point planner: decide the switch to braking at every sample on the observer's state (false: the "
     "open-loop plan at the jump)", BOOLEAN),
    ("setpoint_drive_margin", "parameter", "1", "setpoint.drive_margin",
     "set-point planner with setpoint_feedback: |duty| of the driving phase, in (0, 1]",
     {"min": 0.0, "max": 1.0}),
    ("observer_substeps", "parameter", None, "observer.substeps",
     "explicit substeps of the observer's prediction", {"type": "Integer", "min": 1}),
    ("observer_linearization_position", "parameter", "m", "observer.linearization_position",
     "operating point of the Kalman gain", {"display_unit": "mm"}),
    ("observer_force_noise", "parameter", "N", "observer.force_noise", "process noise: force, rms per sample",
     {"min": 0.0}),
    ("observer_voltage_noise", "parameter", "V", "observer.voltage_noise",
     "process noise: winding voltage, rms per sample", {"min": 0.0}),
    ("observer_disturbance_noise", "parameter", "N", "observer.disturbance_noise",
     "process noise: axial force random walk, rms per sample", {"min": 0.0}),
    # the battery voltage when nobody measures it (issue 19 item 4, control/battery.py)
    ("battery_measured", "parameter", None, "battery.measured",
     "true: battery_voltage is measured and used; false: it is not read, the default variant estimates "
     "vbat online from the current (5c) starting from model_battery_voltage, the others assume that",
     BOOLEAN),
    ("battery_prior_deviation", "parameter", "V", "battery.prior_deviation",
     "battery estimator: rms deviation of model_battery_voltage from the true vbat", {"min": 0.0}),
    ("battery_drift", "parameter", "V", "battery.drift",
     "battery estimator: random walk of vbat, rms per sample", {"min": 0.0}),
    ("battery_innovation_noise", "parameter", "A", "battery.innovation_noise",
     "battery estimator: model error of the predicted current, rms", {"min": 0.0}),
    ("battery_inductance_error", "parameter", "1", "battery.inductance_error",
     "battery estimator: relative error of the predicted current change", {"min": 0.0}),
    ("battery_winding_error", "parameter", "V", "battery.winding_error",
     "battery estimator: model error of the winding voltage, rms", {"min": 0.0}),
    ("battery_minimum", "parameter", "V", "battery.minimum", "battery estimator: lower clamp of the estimate",
     {"min": 0.0}),
    ("battery_maximum", "parameter", "V", "battery.maximum", "battery estimator: upper clamp of the estimate",
     {"min": 0.0}),
    ("battery_voltage_estimate", "output", "V", None,
     "battery voltage the law used: the input (measured), the online estimate (default, unmeasured) or "
     "model_battery_voltage", SAMPLED),
    # the armature resistance estimated with vbat (issue 19 item 5, control/supply.py)
    ("resistance_estimated", "parameter", None, "battery.resistance_estimated",
     "true: the default variant estimates the armature resistance online with vbat (or with the measured "
     "vbat), from model_armature_resistance; the observer, fs and the planner use va at the estimate",
     BOOLEAN),
    ("resistance_prior_deviation", "parameter", "Ohm", "battery.resistance_prior_deviation",
     "resistance estimator: rms deviation of model_armature_resistance from the true R", {"min": 0.0}),
    ("resistance_drift", "parameter", "Ohm", "battery.resistance_drift",
     "resistance estimator: random walk of R, rms per sample", {"min": 0.0}),
    ("resistance_emf_error", "parameter", "1", "battery.emf_error",
     "resistance estimator: relative error of the back-EMF of the speed estimate", {"min": 0.0}),
    ("resistance_correction_error", "parameter", "1", "battery.correction_error",
     "resistance estimator: the speed error per observer correction of the speed", {"min": 0.0}),
    ("resistance_minimum", "parameter", "Ohm", "battery.resistance_minimum",
     "resistance estimator: lower clamp of the estimate (va(x3) must still rise there)", {"min": 0.0}),
    ("resistance_maximum", "parameter", "Ohm", "battery.resistance_maximum",
     "resistance estimator: upper clamp of the estimate", {"min": 0.0}),
    ("armature_resistance_estimate", "output", "Ohm", None,
     "armature resistance the controller's model used: the online estimate (resistance_estimated, default "
     "variant) or model_armature_resistance", SAMPLED),
)

PID_ROWS: tuple[Row, ...] = (
    ("kp", "parameter", "1/m", "pid.kp", text.PID_KP, {"min": 0.0}),
    ("ki", "parameter", "1/(m.s)", "pid.ki", text.PID_KI, {"min": 0.0}),
    ("kd", "parameter", "s/m", "pid.kd", text.PID_KD, {"min": 0.0}),
    ("derivative_filter_time", "parameter", "s", "pid.derivative_filter_time", text.DERIVATIVE_FILTER_TIME,
     {"min": 0.0}),
    ("anti_windup_time", "parameter", "s", "pid.anti_windup_time", text.ANTI_WINDUP_TIME, {"min": 0.0}),
    ("literal_gains", "parameter", None, "pid.literal_gains",
     "read kp, ki, kd as the paper prints them in duty (x100, "
     "a bang-bang limit cycle: docs/paper-findings.md#pid-gain-units)",
     BOOLEAN),
)


def _setting(settings: ControllerSettings, path: str) -> object:
    """The value at a dotted path of the settings (attributes, or keys of the variants table)."""
    value: object = settings
    for part in path.split("."):
        value = value[part] if isinstance(value, dict) else getattr(value, part)
    return value


def variables_of(rows: tuple[Row, ...], settings: ControllerSettings, **more: dict) -> list[Variable]:
    """The `Variable`s of `rows` with their start values from `settings`; `more[name]`: further options
    of one row."""
    return [Variable(name, causality, description, unit,
                     start=_setting(settings, start) if isinstance(start, str) else start,
                     **options, **more.get(name, {}))
            for name, causality, unit, start, description, options in rows]


def common_variables(settings: ControllerSettings, u_depends: tuple[str, ...]) -> list[Variable]:
    """Inputs, the output u (depending directly on `u_depends`), sampling, ADC, sensor noise and the
    controller's plant-model parameters."""
    return (variables_of(COMMON_ROWS, settings, u={"depends": u_depends})
            + plant_parameter_variables(settings.plant.values(), MODEL_PREFIX, "controller's plant model: "))


def triple_step_variables(settings: ControllerSettings | None = None) -> list[Variable]:
    settings = settings or load_controller()
    return common_variables(settings, INPUTS) + variables_of(TRIPLE_STEP_ROWS, settings)


def pid_variables(settings: ControllerSettings | None = None) -> list[Variable]:
    settings = settings or load_controller()
    return common_variables(settings, ("position_ref", "position")) + variables_of(PID_ROWS, settings)


class SampledControllerSlave(SlaveBase):
    """What both controller FMUs share: settings from the FMU's parameters, the sampling rule,
    the lazily taken sample, and the FMU state. Subclasses build `self.controller`."""

    def __init__(self, **kwargs):
        self.nominal = _settings_from_resources(kwargs.get("resources"))
        self.controller = None
        self.model_time = 0.0
        self.sample_due = False
        self.host_set: set[str] = set()
        super().__init__(**kwargs)

    # -- parameters -> settings ---------------------------------------------------------------------
    def check_parameter(self, name, value):
        self.host_set.add(name)
        if name.startswith(MODEL_PREFIX):
            return check_value(name[len(MODEL_PREFIX) :], value, self.instance_name)
        if name == "sample_time" and not value > 0.0:
            raise self.fail(f"sample_time must be > 0 s, got {value}")
        return value

    def settings(self) -> ControllerSettings:
        """ControllerSettings from the current parameter values (validated)."""
        plant = from_values(
            {spec.key: getattr(self, MODEL_PREFIX + spec.key) for spec in PLANT_SCHEMA},
            self.nominal.plant.voltage_map,
            self.instance_name,
        )
        adc = dataclasses.replace(
            self.nominal.adc,
            enabled=bool(self.adc_enabled),
            position_bits=int(self.adc_position_bits),
            position_min=self.adc_position_min,
            position_max=self.adc_position_max,
            current_bits=int(self.adc_current_bits),
            current_min=self.adc_current_min,
            current_max=self.adc_current_max,
        )
        if not (adc.position_max > adc.position_min and adc.current_max > adc.current_min):
            raise self.fail("ADC ranges must have max > min")
        if not (1 <= adc.position_bits <= 24 and 1 <= adc.current_bits <= 24):
            raise self.fail("ADC resolution must be 1..24 bits")
        return dataclasses.replace(self.nominal, plant=plant, sample_time=self.sample_time, adc=adc)

    def build_controller(self, settings: ControllerSettings):
        raise NotImplementedError

    def sensor_noise_model(self) -> SensorNoise | None:
        if not self.sensor_noise:
            return None
        if self.noise_seed < 0:
            raise self.fail(f"noise_seed must be >= 0, got {self.noise_seed}")
        return SensorNoise(self.sensor_position_noise, self.sensor_current_noise, int(self.noise_seed))

    def configure(self) -> None:
        self.controller = self.build_controller(self.settings())
        self.controller.reset(self.position_ref, self.position, self.current)
        self.model_time = self.start_time
        self.sample_due = True
        self.u = 0.0

    # -- sampling -----------------------------------------------------------------------------------
    def take_sample(self) -> None:
        self.u = self.controller.sample(self.position_ref, self.position, self.current, self.battery_voltage)
        self.sample_due = False
        self.after_sample()

    def after_sample(self) -> None:
        """Hook: copy secondary outputs after a sample."""

    def get_real(self, vrs):
        if self.sample_due and self.phase is STEPPING:
            self.take_sample()
        elif self.phase == INITIALIZING and self.controller is not None:
            self._preview_sample()
        return SlaveBase.get_real(self, vrs)

    def _preview_sample(self) -> None:
        """During initialization, outputs show the first sample from the current inputs (not taken)."""
        snap = self.controller.snapshot()
        try:
            self.controller.reset(self.position_ref, self.position, self.current)
            self.take_sample()
        finally:
            self.controller.restore(snap)
            self.sample_due = True

    def refresh_outputs(self) -> None:
        """Outputs wait for the first sample (taken at the first getReal or doStep)."""

    def advance(self, current_time: float, step_size: float) -> None:
        model_time = self.model_time
        if not (self.phase is STEPPING and 0.0 < step_size < INF  # check_step's test, inline: the hot path
                and abs(current_time - model_time) <= 1e-9 * max(1.0, abs(model_time))):
            self.check_step(current_time, step_size, model_time)  # raises with the reason
        if self.sample_due:
            self.take_sample()
        t0, ts = self.start_time, self.controller.sample_time
        start, end = (current_time - t0) / ts, (current_time + step_size - t0) / ts  # in sample periods
        inner = math.floor(start + GRID_TOLERANCE) + 1  # the first sample instant after `start`
        if inner < end - GRID_TOLERANCE:
            raise self.fail(
                f"doStep from t = {current_time:.9g} s over {step_size:.9g} s spans the sample instant "
                f"t = {self.start_time + inner * ts:.9g} s: communication points must include every sample "
                f"instant (sample_time = {ts:g} s); use a step of sample_time or a divisor of it"
            )
        self.model_time = current_time + step_size
        self.sample_due = abs(end - round(end)) <= GRID_TOLERANCE

    # -- FMU state ----------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        return {
            "controller": self.controller.snapshot(),
            "model_time": self.model_time,
            "sample_due": self.sample_due,
            "host_set": sorted(self.host_set),
        }

    def restore(self, snap: dict) -> None:
        self.controller.restore(snap["controller"])
        self.model_time = snap["model_time"]
        self.sample_due = snap["sample_due"]
        self.host_set = set(snap["host_set"])

    def check_snapshot(self, snap) -> None:
        super().check_snapshot(snap)
        unknown = set(snap["host_set"]) - {v.name for v in self.interface if v.causality == "parameter"}
        if unknown:
            raise ValueError(f"model.host_set: {sorted(unknown)[:5]} are not parameters")

    def _restore_state(self, state: dict) -> None:
        if state["model"] is not None:
            self.host_set = set(state["model"]["host_set"])
        super()._restore_state(state)


class TripleStepSlave(SampledControllerSlave):
    """pythonfmu slave of the triple-step controller (all four variants)."""

    author = "clutch-fmu"
    description = "Triple-step nonlinear position controller (Gao et al. 2014), sampled, with state observer"

    def variables(self) -> list[Variable]:
        return triple_step_variables(self.nominal)

    def check_parameter(self, name, value):
        value = super().check_parameter(name, value)
        if name == "variant" and not 0 <= value < len(VARIANTS):
            raise self.fail(f"variant must be 0..{len(VARIANTS) - 1} ({', '.join(VARIANTS)}), got {value}")
        if name == "observer_substeps" and not value >= 1:
            raise self.fail(f"observer_substeps must be >= 1, got {value}")
        if name == "setpoint_duty_margin" and not 0.0 < value <= 1.0:
            raise self.fail(f"setpoint_duty_margin must be in (0, 1], got {value}")
        if name == "setpoint_drive_margin" and not 0.0 < value <= 1.0:
            raise self.fail(f"setpoint_drive_margin must be in (0, 1], got {value}")
        if name == "setpoint_braking_time" and not value > 0.0:
            raise self.fail(f"setpoint_braking_time must be > 0 s, got {value}")
        return value

    def check_snapshot(self, snap) -> None:
        """As the base's, but the set-point planner's snapshot holds its plan: h + 5 n finite numbers
        (planner.TrajectoryPlanner.snapshot, h = SNAPSHOT_HEAD), n the plan's samples, not the fresh
        instance's 0."""
        controller = snap.get("controller") if isinstance(snap, dict) else None
        if self.controller.setpoint_planned and isinstance(controller, dict) and "setpoint" in controller:
            setpoint, head = controller["setpoint"], SNAPSHOT_HEAD
            if not (isinstance(setpoint, list) and len(setpoint) >= head and (len(setpoint) - head) % 5 == 0
                    and all(_is_real(x) for x in setpoint)):
                raise ValueError(f"model.controller.setpoint: not a list of {head} + 5 n finite numbers")
            snap = {**snap, "controller": {**controller, "setpoint": setpoint[:head]}}
        super().check_snapshot(snap)

    def build_controller(self, settings: ControllerSettings) -> TripleStepController:
        variant = VARIANTS[self.variant]
        preset = settings.variants[variant]
        for name in GAIN_UNITS:  # gains the host did not set follow the variant
            if name not in self.host_set:
                setattr(self, name, getattr(preset, name))
        gains = LawGains(**{name: getattr(self, name) for name in GAIN_UNITS})
        observer = dataclasses.replace(
            settings.observer,
            substeps=int(self.observer_substeps),
            linearization_position=self.observer_linearization_position,
            force_noise=self.observer_force_noise,
            voltage_noise=self.observer_voltage_noise,
            disturbance_noise=self.observer_disturbance_noise,
            position_noise=self.sensor_position_noise,
            current_noise=self.sensor_current_noise,
        )
        setpoint = dataclasses.replace(
            settings.setpoint, pole=self.setpoint_pole, jump_threshold=self.jump_threshold,
            planner=bool(self.setpoint_planner), duty_margin=self.setpoint_duty_margin,
            braking_time=self.setpoint_braking_time, feedback=bool(self.setpoint_feedback),
            drive_margin=self.setpoint_drive_margin,
        )
        battery = dataclasses.replace(
            settings.battery, measured=bool(self.battery_measured),
            prior_deviation=self.battery_prior_deviation, drift=self.battery_drift,
            innovation_noise=self.battery_innovation_noise, inductance_error=self.battery_inductance_error,
            winding_error=self.battery_winding_error,
            minimum=self.battery_minimum, maximum=self.battery_maximum,
            resistance_estimated=bool(self.resistance_estimated),
            resistance_prior_deviation=self.resistance_prior_deviation,
            resistance_drift=self.resistance_drift,
            emf_error=self.resistance_emf_error, correction_error=self.resistance_correction_error,
            resistance_minimum=self.resistance_minimum,
            resistance_maximum=self.resistance_maximum,
        )
        if not (battery.maximum > battery.minimum > 0.0):
            raise self.fail(f"battery_maximum must be > battery_minimum > 0 V, got {battery.maximum} and "
                            f"{battery.minimum}")
        settings = dataclasses.replace(settings, observer=observer, setpoint=setpoint, battery=battery)
        try:
            check_resistance_range(battery, settings.plant, self.instance_name)
            controller = TripleStepController(settings, variant, gains, self.sensor_noise_model())
        except ClutchFmuError as exc:
            raise self.fail(str(exc)) from None
        if controller.setpoint_planned:  # weakly: no cycle slave -> controller -> planner -> slave
            log = weakref.WeakMethod(self.planner_warning)
            controller.setpoint.warn = lambda message: log()(message)
        return controller

    def planner_warning(self, message: str) -> None:
        """The planner's warning as TripleStepControllerC logs it: an fmi2Warning message with the sample
        instant, every time (Python's warnings would show it once per process)."""
        self.log(f"{self.instance_name}: set-point planner at t = {self.model_time:.9g} s: {message}",
                 Fmi2Status.warning)

    def after_sample(self) -> None:
        ctrl = self.controller
        if ctrl.uses_observer:
            _, self.velocity_estimate, _, self.force_estimate = ctrl.observer.state
        else:
            self.velocity_estimate = ctrl.speed
            self.force_estimate = 0.0
        self.battery_voltage_estimate = ctrl.vbat
        self.armature_resistance_estimate = ctrl.resistance


class PidSlave(SampledControllerSlave):
    """pythonfmu slave of the PID baseline."""

    author = "clutch-fmu"
    description = "PID baseline of Gao et al. 2014 (gains in percent duty), sampled"

    def variables(self) -> list[Variable]:
        return pid_variables(self.nominal)

    def build_controller(self, settings: ControllerSettings) -> PidController:
        pid = dataclasses.replace(
            settings.pid,
            kp=self.kp,
            ki=self.ki,
            kd=self.kd,
            derivative_filter_time=self.derivative_filter_time,
            anti_windup_time=self.anti_windup_time,
            literal_gains=bool(self.literal_gains),
        )
        for name in ("derivative_filter_time", "anti_windup_time"):
            if not getattr(pid, name) > 0.0:
                raise self.fail(f"{name} must be > 0 s, got {getattr(pid, name)}")
        return PidController(dataclasses.replace(settings, pid=pid), self.sensor_noise_model())
