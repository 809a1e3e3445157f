"""Reading SSP 1.0 system structure descriptions: a bare `.ssd` with files beside it, or a zipped `.ssp`.

Why not `fmpy.ssp.ssd`: it reads zipped `.ssp` only, drops connector types and units and all
annotations, reports no line numbers, and its lxml parser resolves entities. Its XSD schemas are
reused here (every file is validated against them). What is read:
- Components (`source` = FMU path relative to the file), nested Systems, Connectors (kind, type,
  unit), Connections (also to and from system connectors) with `ssc:LinearTransformation`;
- ParameterBindings: inline `ssv:ParameterSet` or a `.ssv` file (`source`), on components (names
  are the component's variables, an optional `prefix` is stripped) and on systems (names are
  dotted paths `Component.variable` below that system);
- Units (`ssc:Unit` with BaseUnit), DefaultExperiment (startTime, stopTime);
- step sizes from libcosim's annotations: `osp:StepSizeHint value=` on a component and
  `osp:FixedStepAlgorithm baseStepSize=` in the DefaultExperiment (type "com.opensimulationplatform").
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from ..errors import SystemFileError
from .archive import safe_extract
from .units import Unit
from .xmlsafe import read_xml, validate

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS = {"ssd": SSD, "ssc": SSC, "ssv": SSV}
OSP_ANNOTATION_TYPES = ("com.opensimulationplatform", "org.open-simulation-platform")
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


@dataclass(frozen=True)
class Connector:
    name: str
    kind: str  # input | output | parameter | calculatedParameter | inout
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
    type: str
    value: float | int | bool | str
    unit: str | None
    origin: str  # file:line, for errors


@dataclass
class Component:
    name: str
    source: Path
    connectors: dict[str, Connector]
    parameters: list[ParameterValue]
    step_size: float | None
    line: int | None


@dataclass
class SystemDef:
    name: str
    connectors: dict[str, Connector]
    components: dict[str, Component]
    systems: dict[str, SystemDef]
    connections: list[Connection]
    parameters: list[ParameterValue]
    line: int | None


@dataclass
class SystemStructure:
    path: Path
    name: str
    root: SystemDef
    units: dict[str, Unit]
    start_time: float = 0.0
    stop_time: float | None = None
    base_step: float | None = None
    workdir: tempfile.TemporaryDirectory | None = field(default=None, repr=False)

    def close(self) -> None:
        """Remove the folder a `.ssp` was extracted to."""
        if self.workdir is not None:
            self.workdir.cleanup()
            self.workdir = None


def _float(
    element: etree._Element, attribute: str, origin: Path, default: float | None = None
) -> float | None:
    text = element.get(attribute)
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        raise SystemFileError(
            origin,
            f"{attribute}='{text}' is not a number",
            etree.QName(element).localname,
            element.sourceline,
        ) from None


def _connectors(element: etree._Element, origin: Path) -> dict[str, Connector]:
    out: dict[str, Connector] = {}
    for c in element.findall("ssd:Connectors/ssd:Connector", NS):
        kind_type, unit = None, None
        for child in c:
            local = etree.QName(child).localname
            if child.tag.startswith("{" + SSC) and local in TYPES:
                kind_type, unit = local, child.get("unit")
        name = c.get("name")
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


def _parameter_set(element: etree._Element, origin: Path, prefix: str | None) -> list[ParameterValue]:
    out = []
    for p in element.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        if prefix and name.startswith(prefix):
            name = name[len(prefix) :]
        typed = next((child for child in p if etree.QName(child).localname in TYPES), None)
        if typed is None:
            raise SystemFileError(
                origin, f"parameter '{p.get('name')}' has no value", "Parameter", p.sourceline
            )
        kind = etree.QName(typed).localname
        text = typed.get("value")
        try:
            value: float | int | bool | str = (
                float(text)
                if kind == "Real"
                else int(text)
                if kind in ("Integer", "Enumeration")
                else text == "true"
                if kind == "Boolean"
                else text
            )
        except (TypeError, ValueError):
            raise SystemFileError(
                origin, f"parameter '{name}': value '{text}' is not a {kind}", kind, typed.sourceline
            ) from None
        out.append(ParameterValue(name, kind, value, typed.get("unit"), f"{origin}:{typed.sourceline}"))
    return out


def read_ssv(path: Path, prefix: str | None = None) -> list[ParameterValue]:
    """A parameter values file (.ssv), validated against SystemStructureParameterValues.xsd."""
    root = read_xml(path)
    validate(root, "SystemStructureParameterValues.xsd", path)
    return _parameter_set(root, path, prefix)


def _bindings(element: etree._Element, origin: Path, base: Path) -> list[ParameterValue]:
    out: list[ParameterValue] = []
    for b in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        prefix = b.get("prefix")
        source = b.get("source")
        if source is not None:
            target = (base / source).resolve()
            if base.resolve() not in target.parents:
                raise SystemFileError(
                    origin,
                    f"parameter file '{source}' lies outside the system's folder",
                    "ParameterBinding",
                    b.sourceline,
                )
            out += read_ssv(target, prefix)
        for s in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
            out += _parameter_set(s, origin, prefix)
    return out


def _system(element: etree._Element, origin: Path, base: Path) -> SystemDef:
    name = element.get("name")
    components: dict[str, Component] = {}
    systems: dict[str, SystemDef] = {}
    for c in element.findall("ssd:Elements/ssd:Component", NS):
        source = c.get("source")
        if c.get("type") not in (None, "application/x-fmu-sharedlibrary"):
            raise SystemFileError(
                origin,
                f"component '{c.get('name')}': type '{c.get('type')}' is not an FMU",
                "Component",
                c.sourceline,
            )
        if source is None or "://" in source and not source.startswith("file:"):
            raise SystemFileError(
                origin,
                f"component '{c.get('name')}': source must be a relative FMU path",
                "Component",
                c.sourceline,
            )
        hint = _osp_annotation(c, "StepSizeHint")
        step = _float(hint, "value", origin) if hint is not None else None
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
            _bindings(c, origin, base),
            step,
            c.sourceline,
        )
        if component.name in components:
            raise SystemFileError(
                origin, f"element '{component.name}' declared twice", "Component", c.sourceline
            )
        components[component.name] = component
    for s in element.findall("ssd:Elements/ssd:System", NS):
        child = _system(s, origin, base)
        if child.name in components or child.name in systems:
            raise SystemFileError(origin, f"element '{child.name}' declared twice", "System", s.sourceline)
        systems[child.name] = child
    connections = []
    for c in element.findall("ssd:Connections/ssd:Connection", NS):
        factor, offset = 1.0, 0.0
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
                c.get("suppressUnitConversion") in ("true", "1"),
            )
        )
    return SystemDef(
        name,
        _connectors(element, origin),
        components,
        systems,
        connections,
        _bindings(element, origin, base),
        element.sourceline,
    )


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
    try:
        return _read(ssd_path, path, workdir)
    except BaseException:
        if workdir is not None:
            workdir.cleanup()
        raise


def _read(ssd_path: Path, origin: Path, workdir) -> SystemStructure:
    root = read_xml(ssd_path)
    shown = origin if ssd_path == origin else f"{origin}!SystemStructure.ssd"
    if root.tag != f"{{{SSD}}}SystemStructureDescription":
        raise SystemFileError(
            shown,
            f"root element is <{etree.QName(root).localname}>, not an SSP 1.0 "
            "<ssd:SystemStructureDescription>",
            line=root.sourceline,
        )
    validate(root, "SystemStructureDescription.xsd", shown)
    units = {}
    for u in root.findall("ssd:Units/ssc:Unit", NS):
        base = u.find("ssc:BaseUnit", NS)
        units[u.get("name")] = Unit.from_attributes(
            u.get("name"), dict(base.attrib) if base is not None else {}
        )
    system = _system(root.find("ssd:System", NS), shown, ssd_path.parent)
    if workdir is not None:
        _check_inside(system, Path(workdir.name).resolve(), shown)
    structure = SystemStructure(origin, root.get("name"), system, units, workdir=workdir)
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        structure.start_time = _float(experiment, "startTime", shown, 0.0)
        structure.stop_time = _float(experiment, "stopTime", shown)
        algorithm = _osp_annotation(experiment, "FixedStepAlgorithm")
        if algorithm is not None:
            structure.base_step = _float(algorithm, "baseStepSize", shown)
    return structure


def _check_inside(system: SystemDef, folder: Path, origin: object) -> None:
    """In an .ssp every FMU must come from the archive itself (a source may not climb out of it)."""
    for component in system.components.values():
        if folder not in component.source.parents:
            raise SystemFileError(origin, f"component '{component.name}': source points outside the archive",
                                  "Component", component.line)
    for child in system.systems.values():
        _check_inside(child, folder, origin)
