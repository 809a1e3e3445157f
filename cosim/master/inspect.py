"""`cosim inspect`: the flattened system the master will run, as text, without instantiating an FMU.

    with System.load("models/systems/clutch_loop.ssd") as system:
        print("\\n".join(describe(system)))

The lines name the components (FMU path, model identifier, step), the links after mapping
(`Source.var [unit] -> Target.var [unit]: scale S, offset O`, parameter links marked), every start value
and where it comes from (a binding's file:line, a parameter file, `--start`, the FMU's own start), what
a run records by default (the system outputs) and the reader's warnings.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from .plan import NS_PER_S, Endpoint, Link
from .system import System

FMU_START = "FMU start"


def _seconds(ns: int | None) -> str:
    return "none" if ns is None else f"{ns / NS_PER_S:g} s"


def _unit_of(system: System, end: Endpoint) -> str:
    """The unit name of a link end: the FMU variable's, or the root connector's ("" if none)."""
    if end.component is None:
        connector = system.plan.inputs.get(end.variable) or system.plan.outputs.get(end.variable)
        if connector is None:  # a system parameter connector ('Sub.k' or 'k')
            owner, _, name = end.variable.rpartition(".")
            found = _system_connector(system, owner, name)
            return found.unit or "" if found is not None else ""
        return connector.unit or ""
    info = system.plan.components[end.component].model.variables.get(end.variable)
    return (info.unit_name or "") if info is not None else ""


def _fmu_path(system: System, path: Path) -> str:
    """An FMU's path; one inside an `.ssp` as `ARCHIVE!member` (not the folder it is extracted to)."""
    workdir = system.structure.workdir
    folder = Path(workdir.name).resolve() if workdir is not None else None
    if folder is not None and folder in path.resolve().parents:
        return f"{system.structure.path}!{path.resolve().relative_to(folder).as_posix()}"
    return str(path)


def _system_connector(system: System, path: str, name: str):
    current = system.structure.root
    for part in [p for p in path.split(".") if p]:
        current = current.systems.get(part)
        if current is None:
            return None
    return current.connectors.get(name)


def _end(system: System, end: Endpoint) -> str:
    shown = f"{end.component}.{end.variable}" if end.component is not None else end.variable
    unit = _unit_of(system, end)
    return f"{shown} [{unit}]" if unit else shown


def link_line(system: System, link: Link) -> str:
    """`Source.var [unit] -> Target.var [unit]: scale S, offset O` (Real), the type otherwise; a parameter
    link marked, a system parameter connector's bound value shown."""
    text = f"{_end(system, link.source)} -> {_end(system, link.target)}"
    if link.type == "Real":
        text += f": scale {link.scale:.12g}, offset {link.offset:.12g}"
    else:
        text += f": {link.type}"
    if link.parameter:
        text += " (parameter, at initialization"
        text += f"; value {link.value!r})" if link.value is not None else ")"
    return text


def start_values(system: System, given: Mapping[str, str] | None = None,
                 parameters: str | Path | None = None) -> dict[str, dict[str, tuple[object, str]]]:
    """{component: {FMU variable: (value, origin)}}, in the master's order (a later one wins): the FMU's own
    starts of its parameters, the system file's bindings, the bound values of system parameter connectors,
    the parameter file, `given` (`--start`); last the parameter connections from another unit's
    parameter (set during initialization)."""
    out: dict[str, dict[str, tuple[object, str]]] = {}
    for name, component in system.plan.components.items():
        values = out.setdefault(name, {})
        for v in component.model.variables.values():
            if v.causality == "parameter" and v.start is not None:
                values[v.name] = (v.start, FMU_START)
        for variable, value in component.start_values.items():
            values[variable] = (value, component.start_origins.get(variable, "system file"))
    for link in system.plan.links:  # a system parameter connector's bound value, set with the starts
        if link.parameter and link.source.component is None and link.target.component is not None \
                and link.value is not None:
            value = link.scale * float(link.value) + link.offset if link.type == "Real" else link.value
            out[link.target.component][link.target.variable] = (
                value, f"parameter connection from system parameter {link.source.variable}")
    layers = []
    if parameters is not None:
        layers.append((system.parameters_file(parameters), str(parameters)))
    if given:
        layers.append((system.start_values(given), "--start"))
    for layer, origin in layers:
        for name, values in layer.items():
            for variable, value in values.items():
                out.setdefault(name, {})[variable] = (value, origin)
    for link in system.plan.links:  # a unit's parameter into another's: read at initialization, set last
        if link.parameter and link.source.component is not None and link.target.component is not None:
            source = f"{link.source.component}.{link.source.variable}"
            out[link.target.component][link.target.variable] = (
                f"(the value of {source})", f"parameter connection from {source}, at initialization")
    return out


def describe(system: System, given: Mapping[str, str] | None = None,
             parameters: str | Path | None = None) -> list[str]:
    """The lines `cosim inspect` prints (module docstring)."""
    plan, structure = system.plan, system.structure
    lines = [f"system {plan.name} ({structure.path}, SSP {structure.version}): "
             f"start {_seconds(plan.start_ns)}, stop {_seconds(plan.stop_ns)}, "
             f"base step {_seconds(plan.base_ns)}"]
    lines.append(f"components ({len(plan.components)}):")
    for name, component in plan.components.items():
        line = (f"  {name}: {_fmu_path(system, component.model.path)} (model {component.model.identifier}), "
                f"step {_seconds(component.step_ns)}")
        mapped = {outer: inner for outer, inner in component.variable_of.items() if outer != inner}
        if mapped:
            line += "; connectors " + ", ".join(f"{o} = {i}" for o, i in mapped.items())
        if component.dropped:
            line += "; dropped " + ", ".join(sorted(component.dropped))
        lines.append(line)
    lines.append(f"connections ({len(plan.links)}):")
    lines += [f"  {link_line(system, link)}" for link in plan.links]
    values = start_values(system, given, parameters)
    lines.append("start values:")
    for name, variables in values.items():
        for variable, (value, origin) in variables.items():
            lines.append(f"  {name}.{variable} = {value} ({origin})")
    lines.append("recorded by default: " + (", ".join(plan.outputs) or "nothing (the system has no outputs)"))
    lines.append(f"inputs: {', '.join(plan.inputs) or 'none'}")
    lines.append(f"warnings ({len(structure.warnings)}):")
    lines += [f"  {w}" for w in structure.warnings]
    return lines
