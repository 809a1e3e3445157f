"""The Signals test model on the cfmu layer (Integer, Boolean, a calculatedParameter): its interface."""

from pathlib import Path

from clutch_fmu.c_fmus.build import CFmuSpec
from clutch_fmu.fmi_export.variables import Variable


def signals_variables() -> list[Variable]:
    return [
        Variable("b_in", "input", "Boolean input", None, type="Boolean", start=0),
        Variable("k_in", "input", "Integer input", None, type="Integer", start=0),
        Variable("x_in", "input", "Real input", "m", start=0.0),
        Variable("b_not", "output", "not b_in", None, type="Boolean", depends=("b_in",),
                 initial_depends=("b_in",)),
        Variable("k_twice", "output", "2 k_in + k_offset", None, type="Integer", depends=("k_in",),
                 initial_depends=("k_in", "k_offset")),
        Variable("x_out", "output", "gain x_in", "m", depends=("x_in",), initial_depends=("x_in", "gain")),
        Variable("count", "output", "steps taken with b_in true", None, type="Integer", depends=(),
                 initial_depends=()),
        Variable("ticks", "output", "steps taken", None, type="Integer", depends=(), initial_depends=()),
        Variable("gain", "parameter", "gain of x_out", "1", start=1.0),
        Variable("k_offset", "parameter", "offset of k_twice", None, type="Integer", start=0),
        Variable("gain_x10", "calculatedParameter", "10 gain", "1", initial_depends=("gain",)),
    ]


SIGNALS = CFmuSpec("Signals", "Integer and Boolean signals (master test)", ("signals.c",), signals_variables,
                   default_step=0.01, source_dir=Path(__file__).resolve().parent)
