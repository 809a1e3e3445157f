"""Reading SSP 1.0 and 2.0 system structure descriptions: a bare `.ssd` with files beside it, or a zipped
`.ssp`. `docs/ssp-support.md` lists, element by element, what is read, refused or warned about.

Why not `fmpy.ssp.ssd`: it reads zipped `.ssp` only, drops connector types and units and all
annotations, reports no line numbers, and its lxml parser resolves entities. Every file (`.ssd`,
`.ssv`, `.ssm`) is validated against the schema of its own `version` (1.0: fmpy's XSDs, 2.0:
pyssp-standard's; both versions share the `http://ssp-standard.org/SSP1/...` namespaces). What is read:
- Components (`source` = FMU path relative to the file; or another `.ssd`/`.ssp`, read as a nested
  system of either version), nested Systems, Connectors (kind, type, unit), Connections (also to
  and from system connectors) with `ssc:LinearTransformation` and `suppressUnitConversion`;
- ParameterBindings: inline `ssv:ParameterSet` or a `.ssv` file (`source`), with an optional
  ParameterMapping (inline `ssm:ParameterMapping` or a `.ssm` file) whose entries rename and transform
  the values (`ssc:LinearTransformation`, `ssc:Boolean/Integer/EnumerationMappingTransformation`);
  on components (names are the component's variables) and on systems (names are dotted paths
  `Component.variable` below that system); a binding's `prefix` is prepended to the source's names;
- Units (`ssc:Unit` with BaseUnit), DefaultExperiment (startTime, stopTime);
- step sizes from libcosim's annotations: `osp:StepSizeHint value=` on a component and
  `osp:FixedStepAlgorithm baseStepSize=` in the DefaultExperiment (type "com.opensimulationplatform").
Refused with one line (file:line: <element>: reason): what the master does not run (arrays, clocks,
structural parameters, FMI 3.0 types, transformations other than linear on connections). Warned
about (`SspWarning`, one line each, also kept in `SystemStructure.warnings`): what changes the meaning
but is ignored (signal dictionaries, variants, annotations of an unknown type).
"""

from __future__ import annotations

import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from ..errors import SystemFileError
from ..numbers import time_problem, value_problem
from .archive import safe_extract
from .units import Unit
from .xmlsafe import read_xml, ssp_version, validate

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSM = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
NS = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "ssm": SSM}
OSP_ANNOTATION_TYPES = ("com.opensimulationplatform", "org.open-simulation-platform")
KNOWN_ANNOTATION_TYPES = OSP_ANNOTATION_TYPES
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
FMI3_TYPES = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
              "Binary")
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSD_TYPE, SSP_TYPE = "application/x-ssp-definition", "application/x-ssp-package"
TRANSFORMATIONS = ("LinearTransformation", "BooleanMappingTransformation", "IntegerMappingTransformation",
                   "EnumerationMappingTransformation")


class SspWarning(UserWarning):
    """Something in a system file changes the meaning, and the master ignores it (the message names it)."""


@dataclass(frozen=True)
class Connector:
    name: str
    kind: str  # input | output | parameter | calculatedParameter | inout | (2.0) constant | local | ...
    type: str | None  # Real | Integer | Boolean | String | Enumeration, None if not declared
    unit: str | None
    line: int | None = None


@dataclass(frozen=True)
class Connection:
    start_element: str | None  # None: a connector of the system itself
    start_connector: str
    end_element: str | None
    end_connector: str
    factor: float = 1.0  # end = factor * start + offset (ssc:LinearTransformation)
    offset: float = 0.0
    line: int | None = None
    suppress_unit_conversion: bool = False  # suppressUnitConversion="true": the value crosses as it is

    @property
    def transformed(self) -> bool:
        return self.factor != 1.0 or self.offset != 0.0


@dataclass(frozen=True)
class ParameterValue:
    name: str
    type: str  # the type the file declares: Real | Integer | Boolean | String | Enumeration
    value: float | int | bool | str  # Enumeration: the text (an item's number or its name)
    unit: str | None
    origin: str  # file:line, for errors (of the mapping entry if the value was mapped)


@dataclass
class Component:
    name: str
    source: Path
    connectors: dict[str, Connector]
    parameters: list[ParameterValue]
    step_size: float | None
    line: int | None
    origin: str = ""  # the system file it is declared in (nested system files have their own)


@dataclass
class SystemDef:
    name: str
    connectors: dict[str, Connector]
    components: dict[str, Component]
    systems: dict[str, SystemDef]
    connections: list[Connection]
    parameters: list[ParameterValue]
    line: int | None
    origin: str = ""  # the file it was read from (nested system files have their own)
    version: str = "1.0"


@dataclass
class SystemStructure:
    path: Path
    name: str
    root: SystemDef
    units: dict[str, Unit]
    start_time: float | None = None  # None: the file is silent (the FMUs' startTime, else 0)
    stop_time: float | None = None
    base_step: float | None = None
    workdir: tempfile.TemporaryDirectory | None = field(default=None, repr=False)
    version: str = "1.0"
    warnings: list[str] = field(default_factory=list)  # every SspWarning the reading gave

    def close(self) -> None:
        """Remove the folder a `.ssp` was extracted to."""
        if self.workdir is not None:
            self.workdir.cleanup()
            self.workdir = None


class _Reader:
    """State of one read: the warnings given, the folder nested archives go to, the files being read."""

    def __init__(self, workdir: tempfile.TemporaryDirectory | None):
        self.workdir = workdir
        self.warnings: list[str] = []
        self.units: dict[str, Unit] = {}
        self.reading: list[Path] = []

    def warn(self, origin: object, line: int | None, element: str, reason: str) -> None:
        text = f"{origin}:{line}: <{element}>: {reason}" if line else f"{origin}: <{element}>: {reason}"
        if text not in self.warnings:
            self.warnings.append(text)
            warnings.warn(text, SspWarning, stacklevel=3)

    def folder(self) -> Path:
        if self.workdir is None:
            self.workdir = tempfile.TemporaryDirectory(prefix="cosim_ssp_")
        return Path(self.workdir.name)


def _local(element: etree._Element) -> str:
    return etree.QName(element).localname if isinstance(element.tag, str) else ""


def _refuse(origin: object, element: etree._Element, feature: str, what: str) -> SystemFileError:
    return SystemFileError(origin, f"{what}: {feature} not supported by the master", _local(element),
                           element.sourceline)


def _float(
    element: etree._Element, attribute: str, origin: object, default: float | None = None
) -> float | None:
    text = element.get(attribute)
    if text is None:
        return default
    problem = value_problem(text)  # a number, finite (NaN or INF make no factor, offset or time)
    if problem:
        raise SystemFileError(origin, f"{attribute}='{text}' {problem}", etree.QName(element).localname,
                              element.sourceline)
    return float(text)


def _seconds(element: etree._Element, attribute: str, origin: object, step: bool = False) -> float | None:
    """A time attribute [s] (None if absent): a number, finite, within the master's clock (> 0 if `step`)."""
    value = _float(element, attribute, origin)
    problem = time_problem(value, step) if value is not None else None
    if problem:
        raise SystemFileError(origin, f"{attribute}='{element.get(attribute)}' {problem}",
                              etree.QName(element).localname, element.sourceline)
    return value


def xs_boolean(text: str | None) -> bool | None:
    """An xs:boolean ("true", "1", "false", "0", surrounding blanks allowed); None if it is none."""
    return {"true": True, "1": True, "false": False, "0": False}.get((text or "").strip())


def _connectors(element: etree._Element, origin: object) -> dict[str, Connector]:
    out: dict[str, Connector] = {}
    for c in element.findall("ssd:Connectors/ssd:Connector", NS):
        name = c.get("name")
        what = f"connector '{name}'"
        if c.get("kind") == "structuralParameter":
            raise _refuse(origin, c, "structural parameters (kind 'structuralParameter') are", what)
        kind_type, unit = None, None
        for child in c:
            local = _local(child)
            if child.tag.startswith("{" + SSC) and local in TYPES:
                kind_type, unit = local, child.get("unit")
            elif local in FMI3_TYPES:
                raise _refuse(origin, child, f"the FMI 3.0 type {local} is", what)
            elif local == "Clock":
                raise _refuse(origin, child, "clocks are", what)
            elif local == "Dimension":
                raise _refuse(origin, child, "arrays (dimensions) are", what)
        if name in out:
            raise SystemFileError(origin, f"connector '{name}' declared twice", "Connector", c.sourceline)
        out[name] = Connector(name, c.get("kind"), kind_type, unit, c.sourceline)
    return out


def _osp_annotation(element: etree._Element, local: str) -> etree._Element | None:
    for annotation in element.findall("ssd:Annotations/ssc:Annotation", NS):
        if annotation.get("type") in OSP_ANNOTATION_TYPES:
            for child in annotation.iter():
                if isinstance(child.tag, str) and etree.QName(child).localname == local:
                    return child
    return None


def _scan(root: etree._Element, origin: object, reader: _Reader) -> None:
    """Warn about what changes the meaning and is ignored: unknown annotations, signal dictionaries."""
    for element in root.iter(f"{{{SSC}}}Annotation"):
        kind = element.get("type")
        if kind not in KNOWN_ANNOTATION_TYPES:
            reader.warn(origin, element.sourceline, "Annotation",
                        f"annotation type '{kind}' is not known to the master and ignored")
    for local in ("SignalDictionaries", "SignalDictionaryReference"):
        for element in root.iter(f"{{{SSD}}}{local}"):
            reader.warn(origin, element.sourceline, local,
                        f"signal dictionaries are not implemented; '{element.get('name') or local}' ignored")


def _value(typed: etree._Element, name: str, origin: object) -> float | int | bool | str:
    """The scalar value of an ssv type element, read strictly as its type."""
    kind = _local(typed)
    values = typed.findall("ssv:Value", NS)
    if len(values) > 1:
        raise _refuse(origin, typed, "array values are", f"parameter '{name}'")
    text = values[0].get("value") if values else typed.get("value")
    if kind in ("Real", "Integer", "Boolean") and text is not None and len(text.split()) > 1:
        raise _refuse(origin, typed, "array values are", f"parameter '{name}'")
    try:
        if kind == "Real":
            problem = value_problem(text) if text is not None else None
            if problem and problem != "is not a number":  # NaN or INF: no parameter value
                raise SystemFileError(origin, f"parameter '{name}': value '{text}' {problem}", kind,
                                      typed.sourceline)
            return float(text)
        if kind == "Integer":
            return int(text.strip())
        if kind == "Boolean":
            value = xs_boolean(text)
            if value is None:
                raise ValueError
            return value
        if text is None:
            raise ValueError
        return text if kind == "String" else text.strip()
    except (TypeError, ValueError, AttributeError):
        expected = "xs:boolean (true, false, 1, 0)" if kind == "Boolean" else kind
        raise SystemFileError(
            origin, f"parameter '{name}': value '{text}' is not a {expected}", kind, typed.sourceline
        ) from None


def _parameter_set(element: etree._Element, origin: object, prefix: str | None) -> list[ParameterValue]:
    out = []
    for p in element.findall("ssv:Parameters/ssv:Parameter", NS):
        name = (prefix or "") + p.get("name")
        if p.find("ssc:Dimension", NS) is not None or p.find("ssv:Dimension", NS) is not None:
            raise _refuse(origin, p, "array parameters (dimensions) are", f"parameter '{name}'")
        typed = next((child for child in p if _local(child) in TYPES + FMI3_TYPES), None)
        if typed is None:
            raise SystemFileError(
                origin, f"parameter '{p.get('name')}' has no value", "Parameter", p.sourceline
            )
        kind = _local(typed)
        if kind in FMI3_TYPES:
            raise _refuse(origin, typed, f"the FMI 3.0 type {kind} is", f"parameter '{name}'")
        value = _value(typed, name, origin)
        out.append(ParameterValue(name, kind, value, typed.get("unit"), f"{origin}:{typed.sourceline}"))
    return out


def read_ssv(path: Path, prefix: str | None = None, origin: object | None = None,
             reader: _Reader | None = None) -> list[ParameterValue]:
    """A parameter values file (.ssv), validated against its version's SystemStructureParameterValues.xsd;
    `prefix` is prepended to every name; its units and warnings go to `reader`."""
    origin = path if origin is None else origin
    root = read_xml(path, origin)
    _root_is(root, SSV, "ParameterSet", origin)
    validate(root, "SystemStructureParameterValues.xsd", origin, ssp_version(root, origin))
    reader = reader or _Reader(None)
    _scan(root, origin, reader)
    _add_units(root.findall("ssv:Units/ssc:Unit", NS), origin, reader)
    return _parameter_set(root, origin, prefix)


@dataclass(frozen=True)
class MappingEntry:
    """`ssm:MappingEntry`: the source's parameter `source` sets the target's `target`, transformed."""

    source: str
    target: str
    transformation: str | None  # one of TRANSFORMATIONS, None: the value as it is
    factor: float = 1.0
    offset: float = 0.0
    table: tuple[tuple[object, object], ...] = ()  # MapEntry (source, target) of the mapping kinds
    suppress_unit_conversion: bool = False
    origin: str = ""  # file:line


def _mapping_entries(element: etree._Element, origin: object) -> list[MappingEntry]:
    out = []
    seen: dict[str, str] = {}
    for e in element.findall("ssm:MappingEntry", NS):
        where = f"{origin}:{e.sourceline}"
        source, target = e.get("source"), e.get("target")
        if target in seen:
            raise SystemFileError(origin, f"mapping entry target '{target}' is also set at {seen[target]}",
                                  "MappingEntry", e.sourceline)
        seen[target] = where
        suppress = xs_boolean(e.get("suppressUnitConversion")) or False
        t = next((child for child in e if _local(child) in TRANSFORMATIONS), None)
        if t is None:
            out.append(MappingEntry(source, target, None, suppress_unit_conversion=suppress, origin=where))
            continue
        kind = _local(t)
        if kind == "LinearTransformation":
            out.append(MappingEntry(source, target, kind, _float(t, "factor", origin, 1.0),
                                    _float(t, "offset", origin, 0.0), (), suppress, where))
            continue
        table = []
        for m in t.findall("ssc:MapEntry", NS):
            pair = []
            for attribute in ("source", "target"):
                text = m.get(attribute)
                if kind == "BooleanMappingTransformation":
                    value = xs_boolean(text)
                elif kind == "IntegerMappingTransformation":
                    try:
                        value = int(text.strip())
                    except ValueError:
                        value = None
                else:
                    value = text.strip()
                if value is None:
                    raise SystemFileError(origin, f"mapping entry '{source}': {attribute}='{text}' does not "
                                          f"fit {kind}", "MapEntry", m.sourceline)
                pair.append(value)
            table.append(tuple(pair))
        out.append(MappingEntry(source, target, kind, table=tuple(table), suppress_unit_conversion=suppress,
                                origin=where))
    return out


def read_ssm(path: Path, origin: object | None = None, reader: _Reader | None = None) -> list[MappingEntry]:
    """A parameter mapping file (.ssm), validated against its version's ParameterMapping schema."""
    origin = path if origin is None else origin
    root = read_xml(path, origin)
    _root_is(root, SSM, "ParameterMapping", origin)
    validate(root, "SystemStructureParameterMapping.xsd", origin, ssp_version(root, origin))
    _scan(root, origin, reader or _Reader(None))
    return _mapping_entries(root, origin)


def _transform(p: ParameterValue, entry: MappingEntry) -> ParameterValue:
    """`p` renamed to the entry's target, its value transformed; SystemFileError if it does not fit."""
    value, unit = p.value, p.unit
    kind = entry.transformation
    where = entry.origin.rsplit(":", 1)
    fits = {"LinearTransformation": ("Real", "Integer"), "BooleanMappingTransformation": ("Boolean",),
            "IntegerMappingTransformation": ("Integer", "Enumeration"),
            "EnumerationMappingTransformation": ("Enumeration",)}
    if kind is not None and p.type not in fits[kind]:
        raise SystemFileError(where[0], f"mapping entry '{entry.source}': {kind} does not apply to the "
                              f"{p.type} parameter at {p.origin}", "MappingEntry", int(where[1]))
    if kind == "LinearTransformation":
        value = entry.factor * value + entry.offset
        if p.type == "Integer":
            if not float(value).is_integer():
                raise SystemFileError(where[0], f"mapping entry '{entry.source}': the Integer {p.value} "
                                      f"(from {p.origin}) maps to {value!r}, not an Integer", "MappingEntry",
                                      int(where[1]))
            value = int(value)
    elif kind is not None:
        key: object = value
        if kind == "IntegerMappingTransformation" and p.type == "Enumeration":
            try:
                key = int(str(value))
            except ValueError:
                key = None
        table = dict(entry.table)
        if key not in table:
            raise SystemFileError(where[0], f"mapping entry '{entry.source}': {kind} has no MapEntry for "
                                  f"the value '{p.value}' (from {p.origin})", "MappingEntry", int(where[1]))
        value = table[key]
        if p.type == "Enumeration":
            value = str(value)
    if entry.suppress_unit_conversion:
        unit = None
    return ParameterValue(entry.target, p.type, value, unit, f"{entry.origin} (mapped from {p.origin})")


def _apply_mapping(values: list[ParameterValue], entries: list[MappingEntry]) -> list[ParameterValue]:
    """The parameter source's values after the mapping: mapped ones renamed and transformed, the others as
    they are (SSP: names without an entry match as they are). A source that does not exist is an error."""
    by_name = {p.name: p for p in values}
    mapped = set()
    out = []
    for entry in entries:
        if entry.source not in by_name:
            path, line = entry.origin.rsplit(":", 1)
            raise SystemFileError(path, f"mapping entry source '{entry.source}': the parameter source has no "
                                  f"such parameter (it has: {', '.join(by_name) or 'none'})",
                                  "MappingEntry", int(line))
        mapped.add(entry.source)
        out.append(_transform(by_name[entry.source], entry))
    return [p for p in values if p.name not in mapped] + out


def _inside(base: Path, source: str, origin: object, element: etree._Element, what: str) -> Path:
    target = (base / source.removeprefix("file:")).resolve()
    if base.resolve() not in target.parents:
        raise SystemFileError(origin, f"{what} '{source}' lies outside the system's folder", _local(element),
                              element.sourceline)
    return target


def _bindings(element: etree._Element, origin: object, base: Path, reader: _Reader) -> list[ParameterValue]:
    out: list[ParameterValue] = []
    for b in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        kind = b.get("type", "application/x-ssp-parameter-set")
        if kind != "application/x-ssp-parameter-set":
            raise _refuse(origin, b, f"parameter sources of type '{kind}' are", "parameter binding")
        if b.get("sourceBase") == "component":
            raise _refuse(origin, b, "sourceBase='component' (a parameter file inside the FMU) is",
                          "parameter binding")
        prefix = b.get("prefix")
        source = b.get("source")
        values: list[ParameterValue] = []
        if source is not None:
            values += read_ssv(_inside(base, source, origin, b, "parameter file"), prefix, reader=reader)
        for s in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
            validate(s, "SystemStructureParameterValues.xsd", origin, ssp_version(s, origin))
            _add_units(s.findall("ssv:Units/ssc:Unit", NS), origin, reader)
            values += _parameter_set(s, origin, prefix)
        m = b.find("ssd:ParameterMapping", NS)
        if m is not None:
            entries: list[MappingEntry] = []
            if m.get("type", "application/x-ssp-parameter-mapping") != "application/x-ssp-parameter-mapping":
                raise _refuse(origin, m, f"parameter mappings of type '{m.get('type')}' are",
                              "parameter mapping")
            if m.get("source") is not None:
                entries += read_ssm(_inside(base, m.get("source"), origin, m, "parameter mapping file"),
                                    reader=reader)
            for inline in m.findall("ssm:ParameterMapping", NS):
                validate(inline, "SystemStructureParameterMapping.xsd", origin, ssp_version(inline, origin))
                entries += _mapping_entries(inline, origin)
            values = _apply_mapping(values, entries)
        out += values
    return out


def _root_is(root: etree._Element, namespace: str, local: str, origin: object) -> None:
    if root.tag != f"{{{namespace}}}{local}":
        raise SystemFileError(
            origin,
            f"root element is <{etree.QName(root).localname}>, not an SSP <{local}> "
            f"(namespace {namespace})",
            line=root.sourceline,
        )


def _system(element: etree._Element, origin: object, base: Path, reader: _Reader, version: str) -> SystemDef:
    name = element.get("name")
    components: dict[str, Component] = {}
    systems: dict[str, SystemDef] = {}
    for c in element.findall("ssd:Elements/ssd:Component", NS):
        source = c.get("source")
        kind = c.get("type")
        if source is None or "://" in source and not source.startswith("file:"):
            raise SystemFileError(
                origin,
                f"component '{c.get('name')}': source must be a relative FMU path",
                "Component",
                c.sourceline,
            )
        suffix = Path(source).suffix.lower()
        if kind in (SSD_TYPE, SSP_TYPE) or kind is None and suffix in (".ssd", ".ssp"):
            child = _nested(c, origin, base, reader)
            if child.name in components or child.name in systems:
                raise SystemFileError(origin, f"element '{child.name}' declared twice", "Component",
                                      c.sourceline)
            systems[child.name] = child
            continue
        if kind not in (None, FMU_TYPE):
            raise SystemFileError(
                origin,
                f"component '{c.get('name')}': type '{kind}' is not an FMU",
                "Component",
                c.sourceline,
            )
        if c.get("implementation") == "ModelExchange":
            raise _refuse(origin, c, "implementation='ModelExchange' is", f"component '{c.get('name')}'")
        hint = _osp_annotation(c, "StepSizeHint")
        step = _seconds(hint, "value", origin) if hint is not None else None
        if step is not None and not step > 0.0:
            raise SystemFileError(
                origin,
                f"component '{c.get('name')}': step size must be > 0, got {step}",
                "StepSizeHint",
                hint.sourceline,
            )
        component = Component(
            c.get("name"),
            (base / source.removeprefix("file:")).resolve(),
            _connectors(c, origin),
            _bindings(c, origin, base, reader),
            step,
            c.sourceline,
            str(origin),
        )
        if component.name in components or component.name in systems:
            raise SystemFileError(
                origin, f"element '{component.name}' declared twice", "Component", c.sourceline
            )
        components[component.name] = component
    for s in element.findall("ssd:Elements/ssd:System", NS):
        child = _system(s, origin, base, reader, version)
        if child.name in components or child.name in systems:
            raise SystemFileError(origin, f"element '{child.name}' declared twice", "System", s.sourceline)
        systems[child.name] = child
    connections = []
    for c in element.findall("ssd:Connections/ssd:Connection", NS):
        if c.get("startIndices") is not None or c.get("endIndices") is not None:
            raise _refuse(origin, c, "arrays (startIndices/endIndices) are",
                          f"connection {c.get('startElement') or '(system)'}.{c.get('startConnector')}")
        factor, offset = 1.0, 0.0
        for t in c:
            if _local(t) in TRANSFORMATIONS[1:]:
                raise _refuse(origin, t, f"{_local(t)} on a connection is",
                              f"connection {c.get('startElement') or '(system)'}.{c.get('startConnector')}")
        lt = c.find("ssc:LinearTransformation", NS)
        if lt is None:
            lt = c.find("ssd:LinearTransformation", NS)
        if lt is not None:
            factor = _float(lt, "factor", origin, 1.0)
            offset = _float(lt, "offset", origin, 0.0)
        connections.append(
            Connection(
                c.get("startElement"),
                c.get("startConnector"),
                c.get("endElement"),
                c.get("endConnector"),
                factor,
                offset,
                c.sourceline,
                xs_boolean(c.get("suppressUnitConversion")) or False,
            )
        )
    return SystemDef(
        name,
        _connectors(element, origin),
        components,
        systems,
        connections,
        _bindings(element, origin, base, reader),
        element.sourceline,
        str(origin),
        version,
    )


def _nested(c: etree._Element, origin: object, base: Path, reader: _Reader) -> SystemDef:
    """A component that references another `.ssd` or `.ssp`: its top-level system, named as the component.
    The component's connectors must be the system's; its bindings come after the system's (they win)."""
    name = c.get("name")
    path = _inside(base, c.get("source"), origin, c, "system file")
    if path in reader.reading:
        raise SystemFileError(origin, f"component '{name}': system file '{c.get('source')}' includes itself",
                              "Component", c.sourceline)
    if path.suffix.lower() == ".ssp":
        folder = reader.folder() / f"nested{len(reader.reading)}_{path.stem}"
        safe_extract(path, folder)
        ssd_path, shown = folder / "SystemStructure.ssd", f"{path}!SystemStructure.ssd"
        if not ssd_path.is_file():
            raise SystemFileError(path, "archive has no SystemStructure.ssd")
    else:
        ssd_path, shown = path, str(path)
    root, version = _root(ssd_path, shown, reader)
    reader.reading.append(path)
    system = _system(root.find("ssd:System", NS), shown, ssd_path.parent, reader, version)
    reader.reading.pop()
    outer = _connectors(c, origin)
    for connector in outer:
        if connector not in system.connectors:
            raise SystemFileError(origin, f"component '{name}': connector '{connector}' is not a connector "
                                  f"of the system in '{c.get('source')}'", "Component", c.sourceline)
    system.name = name
    system.parameters = system.parameters + _bindings(c, origin, base, reader)
    return system


def _root(ssd_path: Path, shown: object, reader: _Reader) -> tuple[etree._Element, str]:
    """A system file's root, validated against its version's schema; its units added to the reader's."""
    root = read_xml(ssd_path, shown)
    if root.tag != f"{{{SSD}}}SystemStructureDescription":
        raise SystemFileError(
            shown,
            f"root element is <{etree.QName(root).localname}>, not an SSP 1.0/2.0 "
            "<ssd:SystemStructureDescription>",
            line=root.sourceline,
        )
    version = ssp_version(root, shown)
    validate(root, "SystemStructureDescription.xsd", shown, version)
    _scan(root, shown, reader)
    _add_units(root.findall("ssd:Units/ssc:Unit", NS), shown, reader)
    return root, version


def _add_units(units: list[etree._Element], origin: object, reader: _Reader) -> None:
    """`ssc:Unit` definitions (of a system or parameter file) into the structure's units, by name: one name
    defined twice differently is an error."""
    for u in units:
        base = u.find("ssc:BaseUnit", NS)
        unit = Unit.from_attributes(u.get("name"), dict(base.attrib) if base is not None else {})
        known = reader.units.setdefault(u.get("name"), unit)
        if known != unit:
            raise SystemFileError(origin, f"unit '{u.get('name')}' is defined differently in another file "
                                  f"({known.describe()})", "Unit", u.sourceline)


def read_ssd(path: str | Path) -> SystemStructure:
    """Read a `.ssd` file or a `.ssp` archive (extracted safely to a temporary folder)."""
    path = Path(path)
    workdir = None
    ssd_path = path
    if path.suffix.lower() == ".ssp":
        workdir = tempfile.TemporaryDirectory(prefix="cosim_ssp_")
        try:
            safe_extract(path, Path(workdir.name))
        except BaseException:
            workdir.cleanup()
            raise
        ssd_path = Path(workdir.name) / "SystemStructure.ssd"
        if not ssd_path.is_file():
            workdir.cleanup()
            raise SystemFileError(path, "archive has no SystemStructure.ssd")
    reader = _Reader(workdir)
    try:
        return _read(ssd_path, path, reader)
    except BaseException:
        if reader.workdir is not None:
            reader.workdir.cleanup()
        raise


def _read(ssd_path: Path, origin: Path, reader: _Reader) -> SystemStructure:
    shown = origin if ssd_path == origin else f"{origin}!SystemStructure.ssd"
    archive = reader.workdir is not None
    if archive:
        variants = sorted(p.name for p in ssd_path.parent.glob("*.ssd") if p.name != "SystemStructure.ssd")
        if variants:
            reader.warn(origin, None, "SystemStructureDescription",
                        f"the archive holds variants ({', '.join(variants)}); only SystemStructure.ssd "
                        "is run")
    root, version = _root(ssd_path, shown, reader)
    reader.reading.append(ssd_path.resolve())
    system = _system(root.find("ssd:System", NS), shown, ssd_path.parent, reader, version)
    if archive:
        _check_inside(system, ssd_path.parent.resolve(), shown)
    structure = SystemStructure(origin, root.get("name"), system, reader.units, workdir=reader.workdir,
                                version=version, warnings=reader.warnings)
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        structure.start_time = _seconds(experiment, "startTime", shown)
        structure.stop_time = _seconds(experiment, "stopTime", shown)
        algorithm = _osp_annotation(experiment, "FixedStepAlgorithm")
        if algorithm is not None:
            structure.base_step = _seconds(algorithm, "baseStepSize", shown, step=True)
    return structure


def _check_inside(system: SystemDef, folder: Path, origin: object) -> None:
    """In an .ssp every FMU must come from the archive itself (a source may not climb out of it)."""
    for component in system.components.values():
        if folder not in component.source.parents:
            raise SystemFileError(origin, f"component '{component.name}': source points outside the archive",
                                  "Component", component.line)
    for child in system.systems.values():
        _check_inside(child, folder, origin)
