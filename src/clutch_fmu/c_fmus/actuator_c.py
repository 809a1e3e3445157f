"""The interface of ClutchActuatorC: the Python ClutchActuator's plant in C, other names and units.

Inputs duty_percent [%] (the duty ratio x 100, clipped to +-100 % like the Python plant's u) and
load_force_N [N]; outputs pos_mm [mm], speed_mm_s [mm/s], current_A [A], spring_force_N [N],
friction_force_N [N], stop_force_N [N] (the end stops', issue 19 item 1). Parameters: every plant
parameter of models/actuator.toml under the Python FMU's keys (SI; start values from the file; the
end stops' positions and restitution among them), pos_start_mm [mm], current_start_A [A],
external_spring (Boolean: the spring force left out, as the Python plant's), and the solver tolerances (start
values from `clutch_fmu.plant.actuator.DEFAULT_TOLERANCES`). The va(x3) table and the spring contact point
x0 of the shipped parameters go into the generated header as constants (`actuator_c_constants`).
"""

from __future__ import annotations

from ..fmi_export import descriptions as text
from ..fmi_export.variables import Variable, plant_parameter_variables, solver_variables
from ..plant.actuator import DEFAULT_TOLERANCES
from ..plant.parameters import PLANT_SCHEMA, load_actuator
from ..plant.spring import MAX_CONTACT_POSITION, SpringLoad

SPRING_KEYS = ("spring_c0", "spring_c1", "spring_c2", "spring_c3")
TOLERANCE_KEYS = ("rtol", "atol_position", "atol_velocity", "atol_current")


def actuator_c_variables() -> list[Variable]:
    """The FMU interface; parameter start values from models/actuator.toml and DEFAULT_TOLERANCES."""
    params = load_actuator()
    values = params.values()
    tol = DEFAULT_TOLERANCES
    out = [
        Variable("duty_percent", "input", "PWM duty ratio x 100, clipped to [-100, 100] %; positive "
                 "drives towards release", "%", start=0.0, min=-100.0, max=100.0),
        Variable("load_force_N", "input", text.LOAD_FORCE, "N", start=0.0),
        Variable("pos_mm", "output", text.POSITION, "mm", depends=(), initial_depends=("pos_start_mm",)),
        Variable("speed_mm_s", "output", text.SPEED, "mm/s", depends=(), initial_depends=()),
        Variable("current_A", "output", text.CURRENT, "A", depends=(), initial_depends=("current_start_A",)),
        Variable("spring_force_N", "output", text.SPRING_FORCE + " (0 with external_spring)", "N", depends=(),
                 initial_depends=("pos_start_mm", *SPRING_KEYS, "external_spring")),
        # regularized friction only; while sticking it holds the net force, load_force_N included
        # (direct feedthrough), and at initialization it depends on the start state and the parameters
        Variable("friction_force_N", "output", "regularized friction force Ff, positive opposing "
                 "positive speed; while sticking the force that holds", "N", depends=("load_force_N",),
                 initial_depends=None),
    ]
    out += plant_parameter_variables(values)
    out += [
        Variable("pos_start_mm", "parameter", "initial position x1(0); the speed starts at 0",
                 "mm", start=0.0),
        *solver_variables(tol, rejected=True),
        # last, so the value references above stay those of the hosts written before them
        Variable("current_start_A", "parameter", "initial current x3(0)", "A", start=0.0),
        Variable("external_spring", "parameter", "true: the diaphragm spring load Fs(x1) is left out of "
                 "the plant and arrives through load_force_N (a clutch or driveline model's release force)",
                 None, type="Boolean", start=False),
        # end stops (issue 19 item 1): last, for the same reason; direct feedthrough of the load at rest
        Variable("stop_force_N", "output", text.STOP_FORCE, "N", depends=("load_force_N",),
                 initial_depends=None),
    ]
    return out


def actuator_c_constants() -> dict[str, float | list[float]]:
    """The va(x3) table (knots, as read from va_map.csv) and the resistance it describes (the C model
    shifts it to its armature_resistance); the spring contact point x0 of the shipped spring
    coefficients and the range it must lie in (the C model finds x0 itself only when a host
    changes the coefficients); the value references of the parameters that must be > 0 (the schema's
    positive plant parameters and the tolerances; the others are >= 0 by their min)."""
    params = load_actuator()
    va = params.voltage_map
    names = [v.name for v in actuator_c_variables()]
    positive = [spec.key for spec in PLANT_SCHEMA if spec.rule == "positive"] + list(TOLERANCE_KEYS)
    return {
        "VA_CURRENT": list(va.current),
        "VA_VOLTAGE": list(va.voltage),
        "VA_RESISTANCE": va.resistance,
        "SPRING_X0": SpringLoad.from_parameters(params).x0,
        "SPRING_X0_MAX": MAX_CONTACT_POSITION,
        "POSITIVE_VR": [float(names.index(key)) for key in positive],
    }
