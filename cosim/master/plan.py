"""From a system structure to a flat plan: components (FMU instances to be), links (output -> input
with the composed linear map of unit conversions and transformations), parameter values, step sizes.

Words (libcosim's and SSP's): a *component* is an FMU instance of the system (SSP's ssd:Component,
libcosim's simulator); a *unit* is only ever a physical unit. The public words stay as they were:
messages, `--replace UNIT`, `SimulationError.unit` and `Plan.units` (an alias of `Plan.components`)
say "unit" for a component.

Nested systems are flattened: components are named by their path below the root system ("Plant",
"Driveline.Clutch"); connections through system connectors are followed to their ends. Every
mismatch (missing variable, wrong causality or type, inconvertible unit, step not a multiple of
the base step, a capability the plan needs, two connections into one input) is collected, and
`InterfaceError` lists them all, one message per mistake.

Direction: the connectors' kinds decide which end of a connection gives the value, whichever is
written as start (SSP): a unit's output or calculatedParameter and a system's own input or parameter
connector (seen from inside the system) give it; a unit's input or parameter and a system's own output
or calculatedParameter take it; a child system's connectors, seen from outside, the other way round;
an inout connector takes the role the other end leaves. A link from a parameter or calculatedParameter
(`Link.parameter`) may end at parameters and inputs and is propagated during initialization only; one
from a system parameter connector carries that connector's bound value (a system parameter value of
the connector's name). A parameter takes its value only from a parameter or calculatedParameter.
Types: Real, Integer, Enumeration and Boolean links (String between parameters); no conversion, no
transformation but for Real.

Units along a link: a value leaves an FMU output in the variable's unit, is converted to the unit
its connector declares (if any), follows connections (a connection without transformation
converts to the next connector's declared unit; one with `ssc:LinearTransformation` maps
end = factor * start + offset in the two connectors' own units, in place of a conversion), and is
finally converted to the input variable's unit. Unit names are looked up in the SSD's Units, then
the FMU's UnitDefinitions, then a table of coherent SI units (`SI_UNITS`). A connection with
`suppressUnitConversion="true"` passes the number as it is (it is then in the end connector's unit).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InterfaceError
from ..ssp.ssd import Component, Connection, Connector, ParameterValue, SystemDef, SystemStructure
from ..ssp.units import Unit, UnitError, conversion
from .fmu import FmuModel, VariableInfo

NS_PER_S = 1_000_000_000


def _si(name: str, **exp: int) -> Unit:
    from ..ssp.units import BASE

    return Unit(name, tuple(exp.get(k, 0) for k in BASE))


SI_UNITS = {
    u.name: u
    for u in (
        _si("1"),
        _si("m", m=1),
        _si("s", s=1),
        _si("kg", kg=1),
        _si("A", A=1),
        _si("K", K=1),
        _si("rad", rad=1),
        _si("mol", mol=1),
        _si("cd", cd=1),
        _si("N", kg=1, m=1, s=-2),
        _si("V", kg=1, m=2, s=-3, A=-1),
        _si("W", kg=1, m=2, s=-3),
        _si("Ohm", kg=1, m=2, s=-3, A=-2),
        _si("Hz", s=-1),
        _si("m/s", m=1, s=-1),
        _si("m/s2", m=1, s=-2),
        _si("rad/s", rad=1, s=-1),
        _si("N.m", kg=1, m=2, s=-2),
        _si("Pa", kg=1, m=-1, s=-2),
        _si("J", kg=1, m=2, s=-2),
    )
}


@dataclass
class ComponentPlan:
    """One component (FMU instance to be) of the flat system."""

    name: str  # path below the root system
    model: FmuModel
    element: Component  # the ssd:Component it comes from (connectors, parameters, step hint)
    variable_of: dict[str, str]  # connector (outer) name -> FMU variable (inner) name
    dropped: frozenset[str] = frozenset()  # input connectors a replacing FMU does not serve
    step_ns: int = 0
    start_values: dict[str, object] = field(default_factory=dict)
    start_origins: dict[str, str] = field(default_factory=dict)  # variable -> the binding's file:line

    def variable(self, outer: str) -> VariableInfo | None:
        """The FMU variable behind connector `outer` (None if there is none or it was dropped)."""
        if outer in self.dropped:
            return None
        return self.model.variables.get(self.variable_of.get(outer, outer))


@dataclass(frozen=True)
class Endpoint:
    component: str | None  # None: a connector of the root system (external input or system output)
    variable: str  # FMU variable name (inner) or root connector name


@dataclass(frozen=True)
class Link:
    source: Endpoint
    target: Endpoint
    type: str
    scale: float = 1.0
    offset: float = 0.0
    description: str = ""
    parameter: bool = False  # from a parameter or calculatedParameter: exchanged during initialization only
    value: object = None  # from a system parameter connector: its bound value (in the connector's unit)

    @property
    def identity(self) -> bool:
        return self.scale == 1.0 and self.offset == 0.0


@dataclass
class Plan:
    name: str
    components: dict[str, ComponentPlan]
    links: list[Link]
    inputs: dict[str, Connector]  # root input connectors (external signals)
    outputs: dict[str, Connector]  # root output connectors
    base_ns: int
    start_ns: int
    stop_ns: int | None

    @property
    def units(self) -> dict[str, ComponentPlan]:
        """The components by name: the name callers outside the master know them by."""
        return self.components


class _Collector:
    def __init__(self):
        self.problems: list[str] = []

    def add(self, text: str) -> None:
        if text not in self.problems:
            self.problems.append(text)


def _lookup_unit(name: str | None, structure: SystemStructure, model: FmuModel | None) -> Unit | None:
    if not name:
        return None
    if name in structure.units:
        return structure.units[name]
    if model is not None:
        for v in model.variables.values():
            if v.unit_name == name and v.unit is not None:
                return v.unit
    return SI_UNITS.get(name)


def _to_ns(seconds: float, what: str, problems: _Collector) -> int:
    ns = round(seconds * NS_PER_S)
    if ns <= 0 or abs(ns - seconds * NS_PER_S) > 1e-3:  # within a picosecond of whole nanoseconds
        problems.add(f"{what} = {seconds!r} s is not a positive whole number of nanoseconds")
    return ns


def build_plan(
    structure: SystemStructure,
    default_step: float | None = None,
    replacements: dict[str, tuple] | None = None,
    workroot: Path | None = None,
    stop_time: float | None = None,
) -> Plan:
    """Flatten and check `structure`; `replacements` maps a component path to (FMU path, {inner: outer})
    or (FMU path, {inner: outer}, {input connectors the FMU does not serve: their connections end})."""
    problems = _Collector()
    root = structure.root
    components = _collect_components(structure, dict(replacements or {}), workroot, problems)
    systems = _index_systems(root)
    edges = _edges(structure, components, systems, problems)
    links = _links(structure, components, systems, edges, problems)
    _apply_parameters(structure, components, systems, problems)
    base_ns = _steps(structure, components, default_step, problems)
    stop = stop_time if stop_time is not None else structure.stop_time
    if stop is None:  # the system file is silent: the FMUs' DefaultExperiment stopTime, if they agree
        stops = {c.model.default_stop for c in components.values()} - {None}
        stop = stops.pop() if len(stops) == 1 else None
    start = structure.start_time
    if start is None:  # the system file is silent: the FMUs' DefaultExperiment startTime (if they agree) or 0
        starts = {c.model.default_start for c in components.values()} - {None}
        start = starts.pop() if len(starts) == 1 else 0.0
    start_ns = round(start * NS_PER_S)
    stop_ns = round(stop * NS_PER_S) if stop is not None else None
    _check_capabilities(components, start_ns, stop_ns, problems)
    if problems.problems:
        raise InterfaceError(f"{structure.path}: the system does not fit together", problems.problems)
    return Plan(
        root.name,
        components,
        links,
        {c.name: c for c in root.connectors.values() if c.kind in ("input", "inout")},
        {c.name: c for c in root.connectors.values() if c.kind == "output"},
        base_ns,
        start_ns,
        stop_ns,
    )


def _collect_components(
    structure: SystemStructure, replacements: dict[str, tuple], workroot: Path | None, problems: _Collector
) -> dict[str, ComponentPlan]:
    """Every component of the (nested) system by its path, on its FMU (or its replacement's); one
    `FmuModel` per FMU file."""
    components: dict[str, ComponentPlan] = {}
    models: dict[Path, FmuModel] = {}

    def model_for(path: Path, used_by: str) -> FmuModel:
        if path not in models:
            models[path] = FmuModel(path, workroot / f"fmu{len(models)}_{path.stem}", used_by)
        return models[path]

    def collect(system: SystemDef, prefix: str) -> None:
        for comp in system.components.values():
            name = prefix + comp.name
            mapping: dict[str, str] = {}
            dropped: frozenset[str] = frozenset()
            source = comp.source
            if name in replacements:
                source, inner_to_outer, *rest = replacements.pop(name)
                mapping = {outer: inner for inner, outer in inner_to_outer.items()}
                dropped = frozenset(rest[0]) if rest else frozenset()
                for connector in sorted(dropped - set(comp.connectors)):
                    problems.add(f"--drop {name}.{connector}: component '{name}' has no connector "
                                 f"'{connector}' (connectors: {', '.join(comp.connectors)})")
            used_by = f"component '{name}' at {structure.path}:{comp.line}"
            components[name] = ComponentPlan(name, model_for(Path(source), used_by), comp, mapping, dropped)
        for child in system.systems.values():
            collect(child, prefix + child.name + ".")

    collect(structure.root, "")
    for name in replacements:
        problems.add(f"--replace {name}: the system has no unit '{name}' (units: {', '.join(components)})")
    return components


def _index_systems(root: SystemDef) -> dict[str, SystemDef]:
    """Every system by its path ("" the root)."""
    systems: dict[str, SystemDef] = {}

    def index(system: SystemDef, path: str) -> None:
        systems[path] = system
        for child in system.systems.values():
            index(child, f"{path}.{child.name}" if path else child.name)

    index(root, "")
    return systems


Port = tuple[str, str]  # (element path: a component or a system, connector name)
Edges = dict[Port, list[tuple[Port, Connection, str]]]  # source -> (sink, connection, system path)

# what a connection end does with values, by the kind of the FMU variable (component) or of the system
# connector, seen from inside the system (its own connector) or from the system around it (a child's)
_COMPONENT_ROLE = {"output": "source", "calculatedParameter": "source", "input": "sink", "parameter": "sink"}
_INSIDE_ROLE = {"input": "source", "parameter": "source", "output": "sink", "calculatedParameter": "sink"}
_OUTSIDE_ROLE = {"input": "sink", "parameter": "sink", "output": "source", "calculatedParameter": "source"}
_PARAMETER_KINDS = ("parameter", "calculatedParameter")


@dataclass(frozen=True)
class _End:
    """A checked connection end: its port, whether it gives (source) or takes (sink) the value (or
    either: an inout system connector), and its kind in words (for messages)."""

    key: Port
    role: str
    kind: str
    shown: str  # 'Plant.u' or 'system input position_ref'


def _an(word: str) -> str:
    return ("an " if word[:1].lower() in "aeiou" else "a ") + word


def _where(structure: SystemStructure, connection: Connection) -> str:
    return (
        f"{structure.path}:{connection.line}: connection {connection.start_element or '(system)'}."
        f"{connection.start_connector} -> {connection.end_element or '(system)'}.{connection.end_connector}"
    )


def _edges(structure: SystemStructure, components: dict[str, ComponentPlan],
           systems: dict[str, SystemDef], problems: _Collector) -> Edges:
    """Every connection as an edge from the end that gives the value to the end that takes it (the
    connectors' kinds decide, not which end is called start), both ends checked; an end fed by two
    connections is refused naming both."""
    edges: Edges = {}
    feeding: dict[Port, list[Connection]] = {}
    for path, system in systems.items():
        for c in system.connections:
            where = _where(structure, c)
            ends = [
                _check_port(_port(path, element, connector), element, connector, path, system, components,
                            systems, where, structure, problems)
                for element, connector in ((c.start_element, c.start_connector),
                                           (c.end_element, c.end_connector))
            ]
            if None in ends:
                continue
            start, end = ends
            if start.role == end.role != "either":  # both give or both take the value
                problems.add(
                    f"{where}: {start.shown} is {_an(start.kind)} and {end.shown} is {_an(end.kind)}: "
                    "a connection joins an end that gives the value (an output or parameter) to one that "
                    "takes it (an input or parameter)"
                )
                continue
            first, second = (end, start) if start.role == "sink" or end.role == "source" else (start, end)
            if second.kind == "parameter" and first.kind not in (*_PARAMETER_KINDS, "inout"):
                problems.add(
                    f"{where}: {first.shown} is {_an(first.kind)} and {second.shown} is a parameter: a "
                    "parameter takes its value from a parameter or calculatedParameter (once, at "
                    "initialization)"
                )
                continue
            edges.setdefault(first.key, []).append((second.key, c, path))
            feeding.setdefault(second.key, []).append(c)
    for (element, connector), connections in feeding.items():
        if len(connections) > 1:
            shown = f"{element}.{connector}" if element else connector
            problems.add(
                f"'{shown}' is fed by {len(connections)} connections ("
                + "; ".join(_where(structure, c) for c in connections)
                + "): an input takes its value from one"
            )
    return edges


def _port_connector(components: dict[str, ComponentPlan], systems: dict[str, SystemDef]) -> Callable:
    """port -> (its connector declaration or None, its component or None for a system's connector)."""

    def port_connector(key: Port) -> tuple[Connector | None, ComponentPlan | None]:
        element, connector = key
        if element in components:
            return components[element].element.connectors.get(connector), components[element]
        if element in systems:
            return systems[element].connectors.get(connector), None
        return None, None

    return port_connector


def _connector_values(structure: SystemStructure, systems: dict[str, SystemDef],
                      problems: _Collector) -> dict[Port, object]:
    """The bound values of system parameter connectors (a system's parameter value named as its own
    parameter connector), converted to the connector's unit (Real)."""
    values: dict[Port, object] = {}
    for path, system in systems.items():
        for p in system.parameters:
            decl = system.connectors.get(p.name)
            if decl is None or decl.kind != "parameter":
                continue
            value = p.value
            if (decl.type or "Real") == "Real" and p.unit and decl.unit and p.unit != decl.unit:
                try:
                    s, o = conversion(_lookup_unit(p.unit, structure, None),
                                      _lookup_unit(decl.unit, structure, None), p.unit, decl.unit)
                except UnitError as exc:
                    problems.add(f"{p.origin}: parameter '{p.name}': {exc}")
                    continue
                value = s * float(value) + o
            values[(path, p.name)] = value
    return values


def _links(structure: SystemStructure, components: dict[str, ComponentPlan],
           systems: dict[str, SystemDef], edges: Edges, problems: _Collector) -> list[Link]:
    """From every component output (or parameter), root input and system parameter connector (not fed
    from outside; its bound value, if any, travels with the link) that starts a connection, the links
    to every input, parameter (or system output) it reaches, with the composed linear map."""
    port_connector = _port_connector(components, systems)
    links: list[Link] = []
    walk = _Walk(edges, port_connector, structure, links, problems)
    root = structure.root
    bound = _connector_values(structure, systems, problems)
    sources = [(name, c) for name, comp in components.items() for c in _connected_names(comp, edges, "start")]
    sources += [("", c.name) for c in root.connectors.values() if c.kind in ("input", "inout")]
    fed = {end for targets in edges.values() for end, _, _ in targets}
    sources += [(path, c.name) for path, system in systems.items() for c in system.connectors.values()
                if c.kind == "parameter" and (path, c.name) in edges and (path, c.name) not in fed]
    for key in sources:
        element, connector = key
        start = _link_start(structure, key, port_connector, problems)
        if start is None:
            continue
        origin, kind, value, parameter = start
        walk.parameter, walk.value = parameter, bound.get(key) if origin.component is None else None
        walk.follow(key, origin, kind, value, [f"{element + '.' if element else ''}{connector}"], set())
    return links


def _link_start(structure: SystemStructure, key: Port, port_connector: Callable,
                problems: _Collector) -> tuple[Endpoint, str, tuple, bool] | None:
    """Where a link starts: (its endpoint, its type, the value map (scale, offset, unit, unit name)
    from the source's value to its connector, whether it is a parameter); None if it cannot start
    (reported)."""
    element, connector = key
    decl, component = port_connector(key)
    if component is None:
        shown = f"{element}.{connector}" if element else connector
        return (Endpoint(None, shown), decl.type or "Real",
                (1.0, 0.0, _lookup_unit(decl.unit, structure, None), decl.unit), decl.kind == "parameter")
    var = component.variable(connector)
    if var is None:
        return None  # reported by _check_port
    value_unit, value_name = var.unit, var.unit_name
    scale, offset = 1.0, 0.0
    if decl is not None and decl.unit and var.type == "Real":
        target = _lookup_unit(decl.unit, structure, component.model)
        try:
            scale, offset = conversion(value_unit, target, value_name or "", decl.unit)
        except UnitError as exc:
            problems.add(f"{component.name}.{connector}: {exc} (variable '{var.name}' to its connector)")
            return None
        value_unit, value_name = target, decl.unit
    return (Endpoint(component.name, var.name), var.type, (scale, offset, value_unit, value_name),
            var.causality in _PARAMETER_KINDS)


def _apply_parameters(structure: SystemStructure, components: dict[str, ComponentPlan],
                      systems: dict[str, SystemDef], problems: _Collector) -> None:
    """Each component's parameter values as start values, converted strictly to the variable's type (Real:
    also to its unit). SSP's precedence: the component's own bindings, then those of the systems above it
    that name it, innermost first (a higher level wins; within one level a later binding wins). A system
    binding that names neither a component's variable below it nor a connector is a problem."""
    for path, system in systems.items():
        _check_system_names(path, system, components, systems, problems)
    for name, component in components.items():
        values = list(component.element.parameters)
        parts = name.split(".")
        for depth in reversed(range(len(parts))):
            system_path = ".".join(parts[:depth])
            rest = ".".join(parts[depth:]) + "."
            values += [
                ParameterValue(p.name[len(rest) :], p.type, p.value, p.unit, p.origin)
                for p in systems[system_path].parameters
                if p.name.startswith(rest)
            ]
        for p in values:
            var = component.variable(p.name)
            if var is None:
                problems.add(f"{p.origin}: parameter '{p.name}': unit '{name}' has no such variable")
                continue
            if var.causality not in ("parameter", "input"):
                kind = _an(var.causality)
                problems.add(f"{p.origin}: parameter '{p.name}': '{name}.{var.name}' is {kind}, "
                             "not a parameter or input")
                continue
            try:
                value = _binding_value(p, var, component, structure)
            except (ValueError, UnitError) as exc:
                problems.add(f"{p.origin}: parameter '{p.name}': {exc}")
                continue
            component.start_values[var.name] = value
            component.start_origins[var.name] = p.origin


def _check_system_names(path: str, system: SystemDef, components: dict[str, ComponentPlan],
                        systems: dict[str, SystemDef], problems: _Collector) -> None:
    """Every name a system's bindings give must be a connector of it or start with an element below it."""
    prefix = f"{path}." if path else ""
    for p in system.parameters:
        if p.name in system.connectors:
            continue
        parts = p.name.split(".")
        if not any(prefix + ".".join(parts[:k]) in components for k in range(1, len(parts))):
            nested = prefix + ".".join(parts[:-1])
            if nested in systems and parts[-1] in systems[nested].connectors:
                continue
            problems.add(f"{p.origin}: parameter '{p.name}': system '{system.name}' has no such connector, "
                         "and no component below it of that name")


def _binding_value(p: ParameterValue, var: VariableInfo, component: ComponentPlan,
                   structure: SystemStructure) -> object:
    """The value of binding `p` for variable `var`: its type strictly (ValueError says why), a Real in the
    variable's unit."""
    value = p.value
    if var.type == "Real":
        if p.type not in ("Real", "Integer"):
            raise ValueError(f"a {p.type} value '{value}' cannot set the Real '{var.name}'")
        value = float(value)
        if p.unit and var.unit_name and p.unit != var.unit_name:
            source = _lookup_unit(p.unit, structure, component.model)
            s, o = conversion(source, var.unit, p.unit, var.unit_name)
            value = s * value + o
        return value
    if p.unit and p.unit != var.unit_name:
        raise ValueError(f"unit '{p.unit}' on the {var.type} '{var.name}': only Real values are converted")
    if var.type == "Integer":
        if p.type == "Integer":
            return int(value)
        if p.type == "Real" and math.isfinite(value) and float(value).is_integer():
            return int(value)
        raise ValueError(f"the {p.type} value {value!r} is not an Integer (variable '{var.name}')")
    if var.type == "Boolean":
        if p.type != "Boolean":
            raise ValueError(f"the {p.type} value {value!r} is not a Boolean (variable '{var.name}')")
        return bool(value)
    if var.type == "String":
        if p.type != "String":
            raise ValueError(f"the {p.type} value {value!r} is not a String (variable '{var.name}')")
        return str(value)
    if var.type == "Enumeration":
        items = _enumeration_items(component, var.name)
        if p.type == "Integer" or p.type == "Enumeration" and str(value).lstrip("+-").isdigit():
            number = int(value)
            if items and number not in items.values():
                raise ValueError(f"{number} is no item of the Enumeration '{var.name}' "
                                 f"(items: {', '.join(f'{k}={v}' for k, v in items.items())})")
            return number
        if p.type == "Enumeration":
            if str(value) in items:
                return items[str(value)]
            raise ValueError(f"'{value}' is no item of the Enumeration '{var.name}' "
                             f"(items: {', '.join(f'{k}={v}' for k, v in items.items()) or 'none declared'})")
        raise ValueError(f"the {p.type} value {value!r} is not an Enumeration (variable '{var.name}')")
    raise ValueError(f"variable '{var.name}' has the type {var.type}")


def _enumeration_items(component: ComponentPlan, variable: str) -> dict[str, int]:
    """Item name -> number of the Enumeration type of an FMU variable (empty if its FMU names none)."""
    for v in component.model.description.modelVariables:
        if v.name == variable:
            declared = getattr(v, "declaredType", None)
            return {i.name: int(i.value) for i in getattr(declared, "items", None) or []}
    return {}


def _steps(structure: SystemStructure, components: dict[str, ComponentPlan], default_step: float | None,
           problems: _Collector) -> int:
    """Each component's step [ns] (its hint, --step, the system's base step or the FMU's default); the base
    step [ns] (the system's, else the greatest common divisor), of which every step is a multiple."""
    for name, component in components.items():
        element, model = component.element, component.model
        step = element.step_size or default_step or structure.base_step or model.default_step
        if step is None:
            problems.add(f"unit '{name}': no step size (no osp:StepSizeHint, --step or default experiment)")
            continue
        component.step_ns = _to_ns(step, f"step of unit '{name}'", problems)
    steps = [c.step_ns for c in components.values() if c.step_ns > 0]
    base_ns = (
        _to_ns(structure.base_step, "base step", problems)
        if structure.base_step
        else (math.gcd(*steps) if steps else 0)
    )
    for name, component in components.items():
        if base_ns and component.step_ns and component.step_ns % base_ns:
            problems.add(
                f"unit '{name}': step {component.step_ns / NS_PER_S:g} s is not a multiple of the base step "
                f"{base_ns / NS_PER_S:g} s"
            )
    return base_ns


def _check_capabilities(components: dict[str, ComponentPlan], start_ns: int, stop_ns: int | None,
                        problems: _Collector) -> None:
    """A shorter last step only for FMUs that can take one; several instances only of FMUs that allow it."""
    if stop_ns is not None:
        for name, component in components.items():
            if (
                component.step_ns
                and (stop_ns - start_ns) % component.step_ns
                and not component.model.cs.canHandleVariableCommunicationStepSize
            ):
                problems.add(
                    f"unit '{name}': the stop time is not a multiple of its step "
                    f"{component.step_ns / NS_PER_S:g} s and it cannot handle a shorter last step "
                    "(canHandleVariableCommunicationStepSize=false)"
                )
    shared = {}
    for component in components.values():
        shared.setdefault(component.model.path, []).append(component.name)
    for path, names in shared.items():
        if len(names) > 1 and components[names[0]].model.cs.canBeInstantiatedOnlyOncePerProcess:
            problems.add(f"{path}: canBeInstantiatedOnlyOncePerProcess, but used by {', '.join(names)}")


def _port(path: str, element: str | None, connector: str) -> tuple[str, str]:
    if element is None:
        return path, connector
    return (f"{path}.{element}" if path else element), connector


def _connected_names(component: ComponentPlan, edges, role: str) -> list[str]:
    return sorted({key[1] for key in edges if key[0] == component.name})


def _check_port(
    key: Port, element: str | None, connector: str, path: str, system: SystemDef,
    components: dict[str, ComponentPlan], systems: dict[str, SystemDef], where: str,
    structure: SystemStructure, problems: _Collector,
) -> _End | None:
    """The end `key` of a connection checked (its variable or system connector exists, declared kind
    and type agree with the variable's) and its role; None if it cannot take part (reported)."""
    name = key[0]
    if name in components:
        component = components[name]
        decl = component.element.connectors.get(connector)
        if connector in component.dropped:
            if decl is not None and decl.kind == "output":
                problems.add(f"{where}: --drop {name}.{connector}: other units read this output; only "
                             "an input connector can be dropped")
                return None
            return _End(key, "sink", "input", f"'{name}.{connector}'")
        var = component.variable(connector)
        if var is None:
            inner = component.variable_of.get(connector, connector)
            problems.add(
                f"{where}: unit '{name}' ({component.model.path.name}) has no variable '{inner}'"
                + (f" (mapped from '{connector}')" if inner != connector else "")
            )
            return None
        shown = f"'{name}.{var.name}'"
        role = _COMPONENT_ROLE.get(var.causality)
        if role is None:
            problems.add(f"{where}: {shown} is {_an(var.causality)} variable: only inputs, outputs and "
                         "parameters can be connected")
            return None
        if decl is not None and decl.type and decl.type != var.type:  # once per connector
            problems.add(f"{structure.path}:{decl.line}: connector '{name}.{connector}' is {decl.type}, "
                         f"variable '{var.name}' is {var.type}")
        if decl is not None and decl.kind and decl.kind not in (var.causality, "inout"):
            problems.add(f"{structure.path}:{decl.line}: connector '{name}.{connector}' has kind "
                         f"'{decl.kind}', but variable '{var.name}' is {_an(var.causality)}")
        return _End(key, role, var.causality, shown)
    if name in systems:
        decl = systems[name].connectors.get(connector)
        if decl is None:
            problems.add(f"{where}: system '{name or systems[name].name}' has no connector '{connector}'")
            return None
        inside = element is None
        role = (_INSIDE_ROLE if inside else _OUTSIDE_ROLE).get(decl.kind, "either")
        shown = f"system {decl.kind} '{name + '.' if name else ''}{connector}'"
        return _End(key, role, f"{decl.kind}" if decl.kind != "inout" else "inout", shown)
    problems.add(f"{where}: no element '{element}' in system '{system.name}'")
    return None


@dataclass
class _Walk:
    """Follows connections from a source port to every input, parameter (or system output) it reaches."""

    edges: dict
    port_connector: Callable
    structure: SystemStructure
    links: list[Link]
    problems: _Collector
    parameter: bool = False  # the current source is a parameter or calculatedParameter
    value: object = None  # the current source's bound value (a system parameter connector's)

    def _link(self, origin: Endpoint, target: Endpoint, kind: str, s: float, o: float, trail: list[str]):
        self.links.append(Link(origin, target, kind, s, o, " -> ".join(trail), self.parameter, self.value))

    def follow(self, key, origin: Endpoint, kind: str, value: tuple, trail: list[str], seen: set) -> None:
        """`value` = (scale, offset, unit, unit name): the map from the source's value to here."""
        edges, port_connector, structure = self.edges, self.port_connector, self.structure
        problems = self.problems
        scale, offset, value_unit, value_name = value
        for end, connection, _path in edges.get(key, []):
            if end in seen:
                problems.add(f"connections form a cycle through {' -> '.join(trail)}")
                continue
            decl, component = port_connector(end)
            s, o, u, n = scale, offset, value_unit, value_name
            step = f"{end[0] + '.' if end[0] else ''}{end[1]}"
            here = " -> ".join(trail + [step])
            if connection.transformed:
                if kind != "Real":
                    problems.add(f"{here}: a LinearTransformation on a {kind} value (only Real values are "
                                 "transformed)")
                    continue
                s, o = connection.factor * s, connection.factor * o + connection.offset
            if connection.transformed or connection.suppress_unit_conversion:  # the value in the end's unit
                u, n = (
                    (_lookup_unit(decl.unit, structure, component.model if component else None), decl.unit)
                    if decl is not None and decl.unit
                    else (None, None)
                )
            elif decl is not None and decl.unit and kind == "Real":
                target = _lookup_unit(decl.unit, structure, component.model if component else None)
                try:
                    cs, co = conversion(u, target, n or "", decl.unit)
                except UnitError as exc:
                    problems.add(f"{here}: {exc}")
                    continue
                s, o, u, n = cs * s, cs * o + co, target, decl.unit
            if component is not None:
                var = component.variable(end[1])
                if var is None:
                    continue
                if var.type != kind:
                    problems.add(f"{here}: {_an(kind)} value reaches the {var.type} {var.causality} "
                                 f"'{component.name}.{var.name}'")
                    continue
                if kind == "String" and not self.parameter:
                    problems.add(f"{here}: a String value reaches the input '{component.name}.{var.name}' "
                                 "(String values connect only parameters)")
                    continue
                if kind == "Real":
                    try:
                        cs, co = conversion(u, var.unit, n or "", var.unit_name or "")
                    except UnitError as exc:
                        problems.add(f"{here}: {exc} (connector to variable '{var.name}')")
                        continue
                    s, o = cs * s, cs * o + co
                self._link(origin, Endpoint(component.name, var.name), kind, s, o, trail + [step])
            elif end[0] == "" and decl is not None and decl.kind == "output":
                self._link(origin, Endpoint(None, end[1]), kind, s, o, trail + [step])
            else:
                self.follow(end, origin, kind, (s, o, u, n), trail + [step], seen | {end})
