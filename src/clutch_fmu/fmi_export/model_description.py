"""Write a complete FMI 2.0 co-simulation modelDescription.xml from a list of `Variable`s.

pythonfmu's own description lacks units, InitialUnknowns and dependencies (fmpy's validator rejects
it); this writer produces all of them. The GUID is derived from the content, so the same inputs give
the same file, bit for bit.
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from xml.dom import minidom
from xml.etree.ElementTree import Element, SubElement, tostring

from .units import DISPLAY_UNITS, base_unit, display_unit
from .variables import Variable

LOG_CATEGORIES = {
    "logStatusWarning": "Log messages with fmi2Warning status.",
    "logStatusDiscard": "Log messages with fmi2Discard status.",
    "logStatusError": "Log messages with fmi2Error status.",
    "logStatusFatal": "Log messages with fmi2Fatal status.",
    "logAll": "Log all messages.",
}


@dataclass(frozen=True)
class ModelInfo:
    """Model-level attributes of the description."""

    model_name: str
    description: str
    generation_tool: str
    version: str
    can_get_and_set_state: bool = True
    can_serialize_state: bool = True
    needs_execution_tool: bool = True  # the Python interpreter executes the model
    default_step: float | None = None
    default_stop: float | None = None
    default_tolerance: float | None = None
    source_files: tuple[str, ...] = ()  # C sources in sources/ (a source FMU)


def _number(value: float) -> str:
    return repr(float(value))


def model_description_xml(info: ModelInfo, variables: Sequence[Variable], content_hash: str = "") -> bytes:
    """The modelDescription.xml bytes; `content_hash` (of the FMU's other files) enters the GUID."""
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    if len(index) != len(variables):
        raise ValueError("duplicate variable names")
    root = _root(info)
    _co_simulation(root, info)
    _unit_definitions(root, variables)
    _log_categories(root)
    _default_experiment(root, info)
    _model_variables(root, variables, index)
    _model_structure(root, variables, index)
    return _with_guid(root, content_hash)


def _root(info: ModelInfo) -> Element:
    """fmiModelDescription with the model's attributes; the GUID a placeholder until `_with_guid`."""
    return Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": info.model_name,
        "guid": "{GUID}",
        "description": info.description,
        "generationTool": info.generation_tool,
        "version": info.version,
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    })


def _co_simulation(root: Element, info: ModelInfo) -> None:
    """CoSimulation: the capabilities, and the C sources of a source FMU."""
    cosim = SubElement(root, "CoSimulation", {
        "modelIdentifier": info.model_name,
        "needsExecutionTool": str(info.needs_execution_tool).lower(),
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": str(info.can_get_and_set_state).lower(),
        "canSerializeFMUstate": str(info.can_serialize_state).lower(),
        "providesDirectionalDerivative": "false",
    })
    if info.source_files:
        files = SubElement(cosim, "SourceFiles")
        for name in info.source_files:
            SubElement(files, "File", {"name": name})


def _unit_definitions(root: Element, variables: Sequence[Variable]) -> None:
    """UnitDefinitions: every unit a Real variable uses, its BaseUnit (`units.py`) and display units."""
    used_units = sorted({v.unit for v in variables if v.type == "Real" and v.unit is not None})
    shown: dict[str, set[str]] = {}  # unit -> the display units its variables name
    for v in variables:
        if v.display_unit is not None:
            if v.type != "Real" or v.unit is None:
                raise ValueError(f"variable '{v.name}': a display unit needs a Real with a unit")
            try:
                display_unit(v.display_unit, v.unit)
            except ValueError as exc:
                raise ValueError(f"variable '{v.name}': {exc}") from None
            shown.setdefault(v.unit, set()).add(v.display_unit)
    units = SubElement(root, "UnitDefinitions")
    for name in used_units:
        unit = SubElement(units, "Unit", {"name": name})
        SubElement(unit, "BaseUnit", {k: _number(e) if k == "factor" else str(e)
                                      for k, e in base_unit(name).items()})
        for display in (d for d in DISPLAY_UNITS if d in shown.get(name, ())):
            factor, offset = display_unit(display, name)
            attrs = {"name": display, "factor": _number(factor)}
            if offset:
                attrs["offset"] = _number(offset)
            SubElement(unit, "DisplayUnit", attrs)


def _log_categories(root: Element) -> None:
    categories = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        SubElement(categories, "Category", {"name": name, "description": text})


def _default_experiment(root: Element, info: ModelInfo) -> None:
    """DefaultExperiment, if the model gives a stop time, a step size or a tolerance."""
    experiment = {}
    if info.default_stop is not None:
        experiment["startTime"] = "0.0"
        experiment["stopTime"] = _number(info.default_stop)
    if info.default_step is not None:
        experiment["stepSize"] = _number(info.default_step)
    if info.default_tolerance is not None:
        experiment["tolerance"] = _number(info.default_tolerance)
    if experiment:
        SubElement(root, "DefaultExperiment", experiment)


def _model_variables(root: Element, variables: Sequence[Variable], index: dict[str, int]) -> None:
    """ModelVariables: one ScalarVariable per variable, value reference = its position."""
    model_variables = SubElement(root, "ModelVariables")
    for v in variables:
        attrs = {"name": v.name, "valueReference": str(index[v.name] - 1), "description": v.description,
                 "causality": v.causality, "variability": v.resolved_variability}
        if v.initial is not None:
            attrs["initial"] = v.initial
        sv = SubElement(model_variables, "ScalarVariable", attrs)
        SubElement(sv, v.type, _type_attributes(v))


def _type_attributes(v: Variable) -> dict[str, str]:
    """The attributes of a variable's Real, Integer or Boolean element: unit, display unit, min, max,
    start."""
    type_attrs: dict[str, str] = {}
    if v.type == "Real":
        if v.unit is None:
            raise ValueError(f"Real variable '{v.name}' needs a unit")
        type_attrs["unit"] = v.unit
        if v.display_unit:
            type_attrs["displayUnit"] = v.display_unit
    for key in ("min", "max"):
        value = getattr(v, key)
        if value is not None:
            type_attrs[key] = _number(value) if v.type == "Real" else str(int(value))
    if v.start is not None:
        if v.type == "Real":
            type_attrs["start"] = _number(v.start)
        elif v.type == "Boolean":
            type_attrs["start"] = str(bool(v.start)).lower()
        else:
            type_attrs["start"] = str(int(v.start))
    return type_attrs


def _model_structure(root: Element, variables: Sequence[Variable], index: dict[str, int]) -> None:
    """ModelStructure: the outputs with their direct dependencies on inputs, the initial unknowns with
    theirs on inputs and exact parameters."""
    structure = SubElement(root, "ModelStructure")
    outputs = [v for v in variables if v.causality == "output"]
    knowns = [v.name for v in variables if v.causality == "input"
              or (v.causality == "parameter" and v.initial == "exact")]
    if outputs:
        node = SubElement(structure, "Outputs")
        for v in outputs:
            _unknown(node, index, v.name, v.depends, [x.name for x in variables if x.causality == "input"])
    initial_unknowns = [v for v in variables if (v.causality == "output" and v.initial != "exact")
                        or v.causality == "calculatedParameter"]
    if initial_unknowns:
        node = SubElement(structure, "InitialUnknowns")
        for v in sorted(initial_unknowns, key=lambda x: index[x.name]):
            _unknown(node, index, v.name, v.initial_depends, knowns)


def _with_guid(root: Element, content_hash: str) -> bytes:
    """The pretty-printed document with its GUID: a hash of the document and `content_hash`."""
    text = minidom.parseString(tostring(root, "utf-8")).toprettyxml(indent="  ", encoding="UTF-8")
    guid = "{" + str(uuid.UUID(hashlib.sha256(text + content_hash.encode()).hexdigest()[:32])) + "}"
    return text.replace(b"{GUID}", guid.encode())


def _unknown(parent: Element, index: dict[str, int], name: str, depends, allowed: list[str]) -> None:
    attrs = {"index": str(index[name])}
    if depends is not None:
        bad = [d for d in depends if d not in allowed]
        if bad:
            raise ValueError(f"'{name}' depends on {bad}, which are not inputs/known parameters")
        refs = sorted(index[d] for d in depends)
        attrs["dependencies"] = " ".join(str(r) for r in refs)
        if refs:
            attrs["dependenciesKind"] = " ".join("dependent" for _ in refs)
    SubElement(parent, "Unknown", attrs)
