"""One FMU (extracted safely, its model description read) and its instances, on fmpy.

`FmuModel` holds what the master needs to know before anything runs: variables by name with type,
causality, unit and direct dependencies; capability flags; the default step. `FmuInstance` is an
instance of one (`cosim.fmi.instance.Instance`: instantiated with routed log callbacks, freed
always) whose calls raise `SimulationError` naming the component, the call, the time and the FMU's
last messages; `cosim.master.step_calls.StepCalls` makes the per-step Real exchange. Every live
instance is registered in `LIVE_INSTANCES` until freed, so tests can prove nothing is leaked.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from fmpy.fmi1 import FMICallException

from ..errors import SimulationError, SystemFileError
from ..fmi.description import binary_member, model_description
from ..fmi.instance import Instance, InstantiateError, LibraryError, new_slave
from ..fmi.status import FATAL, status_name
from ..numbers import time_problem, value_problem
from ..ssp.archive import safe_extract
from ..ssp.units import Unit
from . import progress
from .step_calls import FmiCallError, StepCalls, TypedCalls

LIVE_INSTANCES: set[FmuInstance] = set()


@dataclass(frozen=True)
class VariableInfo:
    name: str
    value_reference: int
    type: str  # Real | Integer | Boolean | String | Enumeration
    causality: str
    variability: str
    unit_name: str | None
    unit: Unit | None
    start: str | None
    depends_on: tuple[str, ...] | None = None  # outputs: inputs they depend on directly; None = all


class FmuModel:
    """An FMU file: extracted into `workdir`, its interface indexed by variable name."""

    def __init__(self, path: Path, workdir: Path, used_by: str = ""):
        self.path = Path(path)
        if not self.path.is_file():
            raise SystemFileError(self.path, f"FMU not found{' (' + used_by + ')' if used_by else ''}")
        self.directory = safe_extract(self.path, workdir)
        md = model_description(self.directory, origin=self.path)
        if md.fmiVersion != "2.0":
            raise SystemFileError(self.path, f"FMI version {md.fmiVersion}: only FMI 2.0 is supported")
        if md.coSimulation is None:
            raise SystemFileError(self.path, "the FMU does not support co-simulation")
        self.description = md
        self.identifier = md.coSimulation.modelIdentifier
        binary = binary_member(self.identifier)
        if not (self.directory / binary).is_file():
            raise SystemFileError(self.path, f"no linux64 binary {binary}")
        units = {
            u.name: Unit.from_attributes(u.name, u.baseUnit) if u.baseUnit is not None else None
            for u in md.unitDefinitions
        }
        depends = {
            o.variable.name: (tuple(d.name for d in o.dependencies) if o.dependencies is not None else None)
            for o in md.outputs
        }
        self.variables: dict[str, VariableInfo] = {}
        for v in md.modelVariables:
            unit_name = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
            self.variables[v.name] = VariableInfo(
                v.name,
                v.valueReference,
                v.type,
                v.causality,
                v.variability,
                unit_name,
                units.get(unit_name) if unit_name else None,
                v.start,
                depends.get(v.name),
            )
        self.cs = md.coSimulation
        experiment = md.defaultExperiment
        self.default_start, self.default_stop, self.default_step, self.default_tolerance = (
            _number(self.path, name, getattr(experiment, name, None) if experiment is not None else None)
            for name in ("startTime", "stopTime", "stepSize", "tolerance")
        )

    def variable(self, name: str) -> VariableInfo:
        try:
            return self.variables[name]
        except KeyError:
            raise SystemFileError(self.path, f"the FMU has no variable '{name}'") from None


def _number(path: Path, attribute: str, text: object) -> float | None:
    """A DefaultExperiment attribute as a number [s] (None if absent); a text that is none refused."""
    if text is None or text == "":
        return None
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise SystemFileError(path, f"DefaultExperiment {attribute}='{text}' is not a number") from None
    step = attribute == "stepSize"
    problem = value_problem(value) if attribute == "tolerance" else time_problem(value, step)
    if problem:
        raise SystemFileError(path, f"DefaultExperiment {attribute}='{text}' {problem}")
    return value


class FmuInstance(Instance):
    """One instance of an `FmuModel` (instantiate at construction; `free()` always)."""

    def __init__(self, model: FmuModel, name: str, logging: bool = False):
        self.model = model
        binary = binary_member(model.identifier)
        progress.current().at(name, "fmi2Instantiate", None)  # loading the library included
        try:
            slave = new_slave(model.description, model.directory, name)
        except LibraryError as exc:  # refused before dlopen
            raise SystemFileError(model.path, f"binary {binary} {exc.problem}") from None
        except OSError as exc:  # dlopen's reason, with the member for the extracted path
            reason = str(exc).replace(str(model.directory / binary), "").lstrip(": ") or str(exc)
            raise SystemFileError(model.path, f"binary {binary} cannot be loaded: {reason}") from None
        try:
            super().__init__(slave, name, logging)
        except InstantiateError:
            raise SimulationError(name, "fmi2Instantiate", "no instance", 0.0, self.last_log()) from None
        LIVE_INSTANCES.add(self)

    # -- calls that raise SimulationError naming the component ------------------------------------
    def call(self, function: str, time: float, *args):
        progress.current().at(self.name, _fmi_name(function), time)
        try:
            return getattr(self.slave, function)(*args)
        except FMICallException as exc:
            status = getattr(exc, "status", 3)
            self.fatal = self.fatal or status == FATAL
            name = _fmi_name(function)
            raise SimulationError(self.name, name, status_name(status), time, self.last_log()) from None

    def failed(self, exc: FmiCallError, time: float) -> SimulationError:
        self.fatal = self.fatal or exc.status == FATAL
        return SimulationError(self.name, exc.function, status_name(exc.status), time, self.last_log())

    def set_values(self, values: dict[str, object], time: float) -> None:
        """Set variables by name with their declared types (start values, parameters, inputs)."""
        by_type: dict[str, tuple[list[int], list]] = {}
        for name, value in values.items():
            v = self.model.variable(name)
            refs, vals = by_type.setdefault(v.type, ([], []))
            refs.append(v.value_reference)
            vals.append(value)
        for kind, (refs, vals) in by_type.items():
            if kind == "Real":
                self.call("setReal", time, refs, [float(x) for x in vals])
            elif kind in ("Integer", "Enumeration"):
                self.call("setInteger", time, refs, [int(x) for x in vals])
            elif kind == "Boolean":
                self.call("setBoolean", time, refs, [bool(x) for x in vals])
            else:
                self.call("setString", time, refs, [str(x) for x in vals])

    def get_values(self, names: list[str], time: float) -> list:
        out = []
        for name in names:
            v = self.model.variable(name)
            getter = {
                "Real": "getReal",
                "Integer": "getInteger",
                "Enumeration": "getInteger",
                "Boolean": "getBoolean",
            }.get(v.type, "getString")
            out.append(self.call(getter, time, [v.value_reference])[0])
        return out

    def step_calls(self, inputs: list[str], outputs: list[str]) -> StepCalls:
        return StepCalls(
            self.slave,
            [self.model.variable(n).value_reference for n in inputs],
            [self.model.variable(n).value_reference for n in outputs],
        )

    def typed_calls(self, inputs: list[str], outputs: list[str]) -> TypedCalls:
        """The per-step Integer and Boolean exchange of the named variables (Enumeration as Integer), in
        the order given within each type."""

        def by_kind(names: list[str]) -> dict[str, list[int]]:
            out: dict[str, list[int]] = {}
            for n in names:
                v = self.model.variable(n)
                out.setdefault("Boolean" if v.type == "Boolean" else "Integer", []).append(v.value_reference)
            return out

        return TypedCalls(self.slave, by_kind(inputs), by_kind(outputs))

    def free(self) -> None:
        """Terminate (if it was initialized and is not broken) and free; never raises."""
        LIVE_INSTANCES.discard(self)
        if not self.freed:
            progress.current().at(self.name, "fmi2Terminate/fmi2FreeInstance", None)
        super().free()


_FMI_NAMES: dict[str, str] = {}  # fmpy's method name -> the FMI function's (`_fmi_name`, cached)


def _fmi_name(function: str) -> str:
    """fmpy's FMU2Slave method name as the FMI function's: setupExperiment -> fmi2SetupExperiment."""
    name = _FMI_NAMES.get(function)
    if name is None:
        name = _FMI_NAMES[function] = f"fmi2{function[0].upper()}{function[1:]}"
    return name
