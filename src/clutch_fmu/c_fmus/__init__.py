"""The C FMUs: stand-ins for models from other tools, and the C twin of the triple-step controller
(no pythonfmu, no Python at run time).

Each has its C model in `c_fmus/<Name>/`, the shared FMI layer in `c_fmus/common/`, and its interface
(a `Variable` list with start values from `models/`, and constants such as tables) in a module here;
`clutch_fmu.c_fmus.build` turns them into source FMUs with a gcc-built binary.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable


def _lazy(module: str, function: str) -> Callable:
    """`module.function`, imported when called (the registry is read before the interfaces are)."""
    def call(*args, **kwargs):
        return getattr(importlib.import_module(f"{__name__}.{module}"), function)(*args, **kwargs)
    return call


def c_fmus() -> dict:
    """Name -> CFmuSpec of every C FMU `clutch-fmu build` builds."""
    from .build import CFmuSpec

    return {
        "VehicleDriveline": CFmuSpec(
            "VehicleDriveline",
            "Vehicle driveline: engine with torque map and idle governor, dry single-plate clutch "
            "(capacity from the release-bearing position, exact stick/slip), gearbox, final drive, "
            "longitudinal vehicle; hand-written C",
            ("driveline.c",), _lazy("driveline", "driveline_variables"),
            _lazy("driveline", "driveline_constants"), ("driveline.toml",)),
        "ClutchActuatorC": CFmuSpec(
            "ClutchActuatorC",
            "Electric clutch actuator plant in C: the equations of the Python ClutchActuator, "
            "other names and units (mm, percent duty); hand-written C",
            ("actuator_c.c",), _lazy("actuator_c", "actuator_c_variables"),
            _lazy("actuator_c", "actuator_c_constants"), ("actuator.toml", "va_map.csv"),
            shared=("spring_root.h", "va_winding.h")),
        "PIDControllerC": CFmuSpec(
            "PIDControllerC",
            "PID position controller of the clutch actuator in C (the paper's baseline, sampled, "
            "mm and percent duty); hand-written C",
            ("pid_c.c",), _lazy("pid_c", "pid_c_variables"), _lazy("pid_c", "pid_c_constants"),
            ("controller.toml", "actuator.toml", "va_map.csv")),
        "TripleStepControllerC": _lazy("triple_step_c", "triple_step_c_spec")(),
    }
