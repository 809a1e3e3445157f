"""PIDControllerC: the interface of the C PID baseline, in another tool's names and units.

The same control law and sampling rule as the Python PIDController FMU (`control/pid.py`,
`python_fmus/controller_slave.py`), spoken in millimetres and percent: inputs `ref_mm`, `pos_mm` [mm],
output `duty_percent` [%] (discrete, held between samples). Gains stay SI (duty per metre, "1/m",
"1/(m.s)", "s/m"): the C code converts the inputs to metres and the duty to percent by the unit
factors (constants below, from `fmi_export/units.py`), so it computes exactly the Python law. Every start
value comes from models/controller.toml; the C code holds no number of its own.
"""

from __future__ import annotations

from ..control.pid import PERCENT as LITERAL_GAIN_SCALE
from ..control.settings import ControllerSettings, load_controller
from ..fmi_export import descriptions as text
from ..fmi_export.units import UNIT_FACTORS
from ..fmi_export.variables import Variable
from ..python_fmus.controller_slave import GRID_TOLERANCE

INPUTS = ("ref_mm", "pos_mm")


def pid_c_variables(settings: ControllerSettings | None = None) -> list[Variable]:
    settings = settings or load_controller()
    pid, adc = settings.pid, settings.adc
    mm = UNIT_FACTORS["mm"]
    return [
        Variable("ref_mm", "input", "position reference", "mm", start=0.0),
        Variable("pos_mm", "input", "measured position (before the ADC)", "mm", start=0.0),
        Variable("duty_percent", "output", "PWM duty in [-100, 100] %, changes only at sample instants",
                 "%", variability="discrete", min=-100.0, max=100.0, depends=INPUTS, initial_depends=None),
        Variable("t_sample", "parameter", "sample time; duty_percent changes only at its multiples from "
                 "the start time", "s", start=settings.sample_time, min=0.0),
        Variable("kp", "parameter", text.PID_KP, "1/m", start=pid.kp, min=0.0),
        Variable("ki", "parameter", text.PID_KI, "1/(m.s)", start=pid.ki, min=0.0),
        Variable("kd", "parameter", text.PID_KD, "s/m", start=pid.kd, min=0.0),
        Variable("t_filter", "parameter", text.DERIVATIVE_FILTER_TIME + " (> 0)", "s",
                 start=pid.derivative_filter_time, min=0.0),
        Variable("t_tracking", "parameter", text.ANTI_WINDUP_TIME + " (> 0)", "s",
                 start=pid.anti_windup_time, min=0.0),
        Variable("literal_gains", "parameter", "read kp, ki, kd as the paper prints them, in duty "
                 "(x100, docs/paper-findings.md#pid-gain-units)", None, type="Boolean",
                 start=pid.literal_gains),
        Variable("adc_enabled", "parameter", "quantize the position like the 12-bit ADC", None,
                 type="Boolean", start=adc.enabled),
        Variable("adc_bits", "parameter", "ADC resolution for the position", None, type="Integer",
                 start=adc.position_bits, min=1, max=24),
        Variable("adc_min_mm", "parameter", "ADC range for the position, low end", "mm",
                 start=adc.position_min / mm),
        Variable("adc_max_mm", "parameter", "ADC range for the position, high end (> adc_min_mm)", "mm",
                 start=adc.position_max / mm),
    ]


def pid_c_constants() -> dict[str, float]:
    """Unit factors (SI value = factor * value), the literal-gain scale and the sampling tolerance."""
    return {
        "M_PER_MM": UNIT_FACTORS["mm"],
        "DUTY_PER_PERCENT": UNIT_FACTORS["%"],
        "LITERAL_GAIN_SCALE": float(LITERAL_GAIN_SCALE),
        "GRID_TOLERANCE": GRID_TOLERANCE,
    }
