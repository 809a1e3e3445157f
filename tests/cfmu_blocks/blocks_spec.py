"""Small purpose-built C FMUs on the cfmu layer for the SSP corpus (tests/ssp_corpus): a gain
(dimensionless, and in m/s), an adder, an integrator (dimensionless, and in mm), an Integer counter
and a Boolean threshold, each with Real, Integer or Boolean parameters, so that every system of the
corpus has a closed-form answer. (No Enumeration block: the cfmu layer has no Enumeration type.)"""

from pathlib import Path

from clutch_fmu.c_fmus.build import CFmuSpec
from clutch_fmu.fmi_export.variables import Variable

HERE = Path(__file__).resolve().parent


def gain_variables(unit: str = "1") -> list[Variable]:
    """y = k u (-k u when negate), u and y in `unit`."""
    return [
        Variable("u", "input", "input", unit, start=1.0),
        Variable("y", "output", "k u", unit, depends=("u",), initial_depends=("u", "k", "negate")),
        Variable("k", "parameter", "gain", "1", start=1.0),
        Variable("negate", "parameter", "y = -k u when true", None, type="Boolean", start=False),
    ]


def adder_variables() -> list[Variable]:
    """y = w1 u1 + w2 u2 (dimensionless)."""
    return [
        Variable("u1", "input", "first input", "1", start=0.0),
        Variable("u2", "input", "second input", "1", start=0.0),
        Variable("y", "output", "w1 u1 + w2 u2", "1", depends=("u1", "u2"),
                 initial_depends=("u1", "u2", "w1", "w2")),
        Variable("w1", "parameter", "weight of u1", "1", start=1.0),
        Variable("w2", "parameter", "weight of u2", "1", start=1.0),
    ]


def integrator_variables(length: str = "1", speed: str = "1") -> list[Variable]:
    """y' = u, y(0) = y0, in `length` (and u in `speed`)."""
    return [
        Variable("u", "input", "rate", speed, start=1.0),
        Variable("y", "output", "integral of u", length, depends=(), initial_depends=("y0",)),
        Variable("y0", "parameter", "initial value", length, start=0.0),
    ]


def counter_variables() -> list[Variable]:
    """n = n0 + increment * steps; total = n + offset; n_real, total_real: their Real copies."""
    return [
        Variable("offset", "input", "added to n in total", None, type="Integer", start=0),
        Variable("n", "output", "n0 + increment * steps", None, type="Integer", depends=(),
                 initial_depends=("n0",)),
        Variable("total", "output", "n + offset", None, type="Integer", depends=("offset",),
                 initial_depends=("n0", "offset")),
        Variable("n_real", "output", "n as a Real", "1", depends=(), initial_depends=("n0",)),
        Variable("total_real", "output", "total as a Real", "1", depends=("offset",),
                 initial_depends=("n0", "offset")),
        Variable("n0", "parameter", "initial count", None, type="Integer", start=0),
        Variable("increment", "parameter", "added each step", None, type="Integer", start=1),
    ]


def threshold_variables() -> list[Variable]:
    """above = (u > threshold) xor invert xor active_low; level = above as 1.0 or 0.0."""
    knowns = ("u", "invert", "threshold", "active_low")
    return [
        Variable("u", "input", "signal", "1", start=0.0),
        Variable("invert", "input", "inverts above", None, type="Boolean", start=False),
        Variable("above", "output", "u above the threshold", None, type="Boolean", depends=("u", "invert"),
                 initial_depends=knowns),
        Variable("level", "output", "above as 1 or 0", "1", depends=("u", "invert"), initial_depends=knowns),
        Variable("threshold", "parameter", "switching level", "1", start=0.5),
        Variable("active_low", "parameter", "inverts above", None, type="Boolean", start=False),
    ]


FEEDTHROUGH = ("adder.c", "gain.c", "threshold.c")  # stateless blocks: their shared part in feedthrough.h


def _spec(name: str, description: str, source: str, variables) -> CFmuSpec:
    sources = (source, "feedthrough.h") if source in FEEDTHROUGH else (source,)
    return CFmuSpec(name, description, sources, variables, default_step=0.1, source_dir=HERE)


GAIN = _spec("Gain", "y = k u, dimensionless (SSP corpus block)", "gain.c", gain_variables)
SPEED_GAIN = _spec("SpeedGain", "y = k u in m/s (SSP corpus block)", "gain.c",
                   lambda: gain_variables("m/s"))
ADDER = _spec("Adder", "y = w1 u1 + w2 u2 (SSP corpus block)", "adder.c", adder_variables)
INTEGRATOR = _spec("Integrator", "y' = u, dimensionless (SSP corpus block)", "integrator.c",
                   integrator_variables)
INTEGRATOR_MM = _spec("IntegratorMM", "y' = u in mm (SSP corpus block)", "integrator.c",
                      lambda: integrator_variables("mm", "mm/s"))
COUNTER = _spec("Counter", "Integer step counter (SSP corpus block)", "counter.c", counter_variables)
THRESHOLD = _spec("Threshold", "Boolean threshold (SSP corpus block)", "threshold.c", threshold_variables)

BLOCKS = {s.name: s for s in (GAIN, SPEED_GAIN, ADDER, INTEGRATOR, INTEGRATOR_MM, COUNTER, THRESHOLD)}
