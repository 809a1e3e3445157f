"""The Lag test model on the cfmu layer: its interface, as a CFmuSpec."""

from pathlib import Path

from clutch_fmu.c_fmus.build import CFmuSpec
from clutch_fmu.fmi_export.variables import Variable


def lag_variables() -> list[Variable]:
    return [
        Variable("u", "input", "input", "1", start=0.0, min=-10.0, max=10.0),
        Variable("y", "output", "lagged input", "1", depends=(), initial_depends=("y0",)),
        Variable("u_twice", "output", "2 u (direct feedthrough)", "1", depends=("u",),
                 initial_depends=("u",)),
        Variable("steps", "output", "steps taken", None, type="Integer", depends=(), initial_depends=()),
        Variable("tau", "parameter", "time constant", "s", start=0.1),
        Variable("y0", "parameter", "initial output", "1", start=0.0),
        Variable("fail_above", "parameter", "doStep fails when u exceeds this", "1", start=5.0,
                 variability="tunable"),
    ]


LAG = CFmuSpec("Lag", "first-order lag (cfmu layer test)", ("lag.c",), lag_variables,
               source_dir=Path(__file__).resolve().parent)
