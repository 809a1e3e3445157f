"""Declarative FMU variables: one list per FMU serves the slave (registration, validation) and the
modelDescription.xml writer, so the two cannot disagree."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from ..plant.parameters import PLANT_SCHEMA
from .descriptions import plant_parameter

if TYPE_CHECKING:
    from ..plant.actuator import SolverTolerances


@dataclass(frozen=True)
class Variable:
    """One FMI 2.0 ScalarVariable.

    `depends`: for outputs, the inputs they depend on directly (ModelStructure/Outputs); None means
    all. `initial_depends`: the knowns (parameters, inputs) an output depends on at initialization
    (ModelStructure/InitialUnknowns); None means all.
    """

    name: str
    causality: str                 # parameter | input | output | local | calculatedParameter
    description: str
    unit: str | None = "1"         # SI unit (Real only)
    type: str = "Real"             # Real | Integer | Boolean
    variability: str | None = None  # default: fixed for parameters, continuous for Real, discrete else
    start: float | int | bool | None = None
    min: float | None = None
    max: float | None = None
    display_unit: str | None = None
    depends: tuple[str, ...] | None = ()
    initial_depends: tuple[str, ...] | None = None
    extra: dict = field(default_factory=dict)

    @property
    def resolved_variability(self) -> str:
        if self.variability:
            return self.variability
        if self.causality in ("parameter", "calculatedParameter"):
            return "fixed"
        return "continuous" if self.type == "Real" else "discrete"

    @property
    def initial(self) -> str | None:
        """FMI 2.0 `initial` for the combinations used here (spec table of section 2.2.7)."""
        if self.causality == "parameter":
            return "exact"
        if self.causality in ("output", "calculatedParameter", "local"):
            return "calculated" if self.start is None else "exact"
        return None  # inputs: no initial attribute, start required


def solver_variables(tol: SolverTolerances, rejected: bool = False) -> list[Variable]:
    """The solver's tolerances (parameters) and work counters (Integer locals) of a plant FMU;
    `rejected`: also the rejected steps."""
    return [
        Variable("rtol", "parameter", "relative tolerance of the variable-step solver", "1",
                 start=tol.rtol, min=0.0),
        Variable("atol_position", "parameter", "absolute tolerance on position", "m",
                 start=tol.atol_position, min=0.0),
        Variable("atol_velocity", "parameter", "absolute tolerance on speed", "m/s",
                 start=tol.atol_velocity, min=0.0),
        Variable("atol_current", "parameter", "absolute tolerance on current", "A",
                 start=tol.atol_current, min=0.0),
        Variable("solver_steps", "local", "accepted solver steps since initialization", None, type="Integer"),
        *([Variable("solver_rejected", "local", "rejected solver steps since initialization", None,
                    type="Integer")] if rejected else []),
        Variable("rhs_evaluations", "local", "right-hand-side evaluations since initialization", None,
                 type="Integer"),
    ]


def plant_parameter_variables(values: Mapping[str, float], prefix: str = "",
                              described_as: str = "") -> list[Variable]:
    """One parameter per entry of `PLANT_SCHEMA` (SI, start values from `values`, min 0 unless the
    sign is free): named `prefix` + key, described `described_as` + the schema's text and symbol."""
    return [Variable(prefix + spec.key, "parameter",
                     described_as + plant_parameter(spec.description, spec.symbol), spec.unit,
                     start=values[spec.key], min=0.0 if spec.rule != "any" else None)
            for spec in PLANT_SCHEMA]
