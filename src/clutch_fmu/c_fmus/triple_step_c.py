"""TripleStepControllerC: the interface of the C triple-step controller, the Python FMU's own.

The variables (names, SI units, causalities, start values) are `triple_step_variables` of the Python
TripleStepController FMU (`python_fmus/controller_slave.py`); the constants give the C code the data
that are not parameters: the controller's va(x3) table with its PCHIP slopes, the spring contact point
of the shipped coefficients, each variant's gains (controller.toml), the sampling tolerance and the
filters' flush level, the set-point planner's constants (control/planner.py). Registered in
`c_fmus()`, so `clutch-fmu build` builds it with the other C FMUs.
"""

from __future__ import annotations

import inspect

from ..control import planner
from ..control.settings import GAIN_UNITS, VARIANTS, load_controller
from ..control.shaping import TINY
from ..fmi_export.variables import Variable
from ..plant.parameters import PLANT_SCHEMA
from ..plant.spring import MAX_CONTACT_POSITION, SpringLoad
from ..python_fmus.controller_slave import GRID_TOLERANCE, MODEL_PREFIX, triple_step_variables


def triple_step_c_variables() -> list[Variable]:
    return triple_step_variables(load_controller())


def triple_step_c_constants() -> dict[str, float | list[float]]:
    settings = load_controller()
    va = settings.plant.voltage_map
    names = [v.name for v in triple_step_c_variables()]
    gains = list(GAIN_UNITS)
    if names[names.index("k0"):names.index("k0") + len(gains)] != gains:
        raise AssertionError("the gain parameters must follow each other in GAIN_UNITS' order")
    return {
        "VA_CURRENT": list(va.current),
        "VA_VOLTAGE": list(va.voltage),
        "VA_SLOPE": list(va.slope),
        "VA_RESISTANCE": va.resistance,
        "SPRING_X0": SpringLoad.from_parameters(settings.plant).x0,
        "SPRING_X0_MAX": MAX_CONTACT_POSITION,
        "GRID_TOLERANCE": GRID_TOLERANCE,
        "TINY": TINY,
        "VARIANT_GAINS": [float(getattr(settings.variants[v], g)) for v in VARIANTS for g in gains],
        **planner_constants(),
    }


def planner_constants() -> dict[str, float | list[float]]:
    """planner.py's constants for the C port of TrajectoryPlanner (issue 19 item 5): the ZOH midpoints,
    the braking-time tries and growth, MAX_TIME [s], the RK4 substeps per sample (the constructor's
    default, what TripleStepController uses) and the septic's end-condition inverse (row major)."""
    substeps = inspect.signature(planner.TrajectoryPlanner).parameters["substeps"].default
    return {
        "PLANNER_ZOH_POINTS": planner.ZOH_POINTS,
        "PLANNER_BLEND_TRIES": planner.BLEND_TRIES,
        "PLANNER_BLEND_GROWTH": planner.BLEND_GROWTH,
        "PLANNER_MAX_TIME": planner.MAX_TIME,
        "PLANNER_SUBSTEPS": substeps,
        "PLANNER_SEPTIC": [x for row in planner._SEPTIC for x in row],
    }


def triple_step_c_positive() -> tuple[str, ...]:
    """The parameters the Python FMU refuses at fmi2Set unless > 0 (their min is 0): sample_time and
    the model parameters of rule "positive" (check_parameter, plant.parameters.check_value), the
    planner's duty margins and braking time."""
    return ("sample_time", *(MODEL_PREFIX + spec.key for spec in PLANT_SCHEMA if spec.rule == "positive"),
            "setpoint_duty_margin", "setpoint_braking_time", "setpoint_drive_margin")


def triple_step_c_spec():
    """The CFmuSpec of TripleStepControllerC."""
    from .build import CFmuSpec

    return CFmuSpec(
        "TripleStepControllerC",
        "Triple-step nonlinear position controller (Gao et al. 2014), sampled, with state observer; "
        "hand-written C twin of the Python TripleStepController",
        ("triple_step_c.c",), triple_step_c_variables, triple_step_c_constants,
        ("controller.toml", "actuator.toml", "va_map.csv"),
        shared=("spring_root.h", "numpy_normal.h", "numpy_ziggurat.h", "va_winding.h"),
        positive=triple_step_c_positive)
