"""A flattened system (`Plan`) in libcosim, the Open Simulation Platform's co-simulation library
(through libcosimpy): the same FMUs, connections and start values on libcosim's fixed-step
(Jacobi) algorithm, for timing against our master. Root inputs are piecewise constant: libcosim's
override manipulator sets them at their switch times.

libcosim's C API (`connect_real_variables`) converts no units. A plan whose every Real link is an
identity is wired through that API; a plan with a scaled link (the C plant's mm and percent) is
written as a flat SSD whose connections carry `ssc:LinearTransformation factor offset` (the link's
scale and offset) and read by libcosim's own SSP reader (`from_ssp_file`), which applies
factor * value + offset in a function between the two units at every transfer.
libcosimpy is optional (it is in the test extra): `available()` says whether it imports.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

from .master.plan import Link, Plan

NS_PER_S = 1_000_000_000


def available() -> str | None:
    """None if libcosimpy imports, else the reason it does not."""
    try:
        import libcosimpy.CosimExecution  # noqa: F401
    except (ImportError, OSError) as exc:
        return f"libcosimpy is not usable: {exc}"
    return None


def _unit_links(plan: Plan) -> list[Link]:
    """The Real links between two units (what libcosim connects)."""
    return [lk for lk in plan.links if lk.type == "Real" and lk.source.component is not None
            and lk.target.component is not None and not lk.parameter]


def flat_ssd(plan: Plan) -> str:
    """The plan's units and unit-to-unit Real links as a flat SSD for libcosim's SSP reader: FMUs by
    absolute file URI, each unit's step as osp:StepSizeHint, a scaled link as ssc:LinearTransformation."""
    links = _unit_links(plan)
    parts = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssd:SystemStructureDescription name="flat" version="1.0" '
             'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
             'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
             'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">',
             f'<ssd:System name={quoteattr(plan.name or "flat")}><ssd:Elements>']
    for name, component in plan.components.items():
        outs = sorted({lk.source.variable for lk in links if lk.source.component == name})
        ins = sorted({lk.target.variable for lk in links if lk.target.component == name})
        connectors = "".join(f'<ssd:Connector name={quoteattr(v)} kind="{kind}"><ssc:Real/></ssd:Connector>'
                             for kind, names in (("input", ins), ("output", outs)) for v in names)
        parts.append(f'<ssd:Component name={quoteattr(_instance(name))} '
                     f'source={quoteattr(Path(component.model.path).resolve().as_uri())}>'
                     f'<ssd:Connectors>{connectors}</ssd:Connectors><ssd:Annotations>'
                     '<ssc:Annotation type="com.opensimulationplatform">'
                     f'<osp:StepSizeHint value="{component.step_ns / NS_PER_S!r}"/></ssc:Annotation>'
                     '</ssd:Annotations></ssd:Component>')
    parts.append("</ssd:Elements><ssd:Connections>")
    for lk in links:
        transform = "" if lk.identity else \
            f'<ssc:LinearTransformation factor="{lk.scale!r}" offset="{lk.offset!r}"/>'
        parts.append(f'<ssd:Connection startElement={quoteattr(_instance(lk.source.component))} '
                     f'startConnector={quoteattr(lk.source.variable)} '
                     f'endElement={quoteattr(_instance(lk.target.component))} '
                     f'endConnector={quoteattr(lk.target.variable)}>{transform}</ssd:Connection>')
    parts.append("</ssd:Connections></ssd:System></ssd:SystemStructureDescription>")
    return "\n".join(parts) + "\n"


def _instance(component: str) -> str:
    return component.replace(".", "_")


def time_plan(plan: Plan, inputs: Mapping[str, Sequence[tuple[float, float]]], stop: float,
              start_values: Mapping[str, Mapping[str, float]] | None = None,
              record: Sequence[tuple[str, str]] = ()) -> float | tuple[float, dict[str, list[float]]]:
    """Wall seconds of libcosim's initialization and stepping of `plan` to `stop` [s] at the plan's base
    step, the root inputs `inputs` (name -> (time [s], value) switch points, held) overridden at their
    times; Real start values {unit: {variable: value}}. The FMUs' loading is not timed.

    `record`: (unit, FMU variable) pairs read after every base step (t = 0 included) through libcosim's
    last-value observer; then (wall, {"time": [...], "unit.variable": [...]}) is returned, the wall
    including those reads (the run steps one base step at a time)."""
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    def check(ok: object, what: str) -> None:
        if ok is False or (not isinstance(ok, bool) and ok != 0):
            raise RuntimeError(f"libcosim: {what}: {get_last_error_message().strip()}")

    log_output_level(CosimLogLevel.WARNING)
    links = _unit_links(plan)
    slaves, index, refs = [], {}, {}
    with tempfile.TemporaryDirectory(prefix="libcosim_plan_") as folder:
        if all(lk.identity for lk in links):
            execution = CosimExecution.from_step_size(plan.base_ns)
            for name, component in plan.components.items():
                path = str(component.model.path)
                slaves.append(CosimLocalSlave(fmu_path=path, instance_name=_instance(name)))
                index[name] = execution.add_local_slave(slaves[-1])
                check(index[name] >= 0, f"cannot load {path}")
        else:  # libcosim's SSP reader applies the links' linear transformations
            (Path(folder) / "SystemStructure.ssd").write_text(flat_ssd(plan))
            execution = CosimExecution.from_ssp_file(folder, step_size=plan.base_ns)
            by_instance = {info.name.decode(): info.index for info in execution.slave_infos()}
            index = {name: by_instance[_instance(name)] for name in plan.components}
    for name in plan.components:
        refs[name] = {v.name.decode(): v.reference for v in execution.slave_variables(index[name])}
    if all(lk.identity for lk in links):
        for link in links:
            source = (index[link.source.component], refs[link.source.component][link.source.variable])
            target = (index[link.target.component], refs[link.target.component][link.target.variable])
            check(execution.connect_real_variables(*source, *target), f"cannot connect {link.description}")
    externals: dict[str, list[tuple[int, int, float, float]]] = {}
    for link in plan.links:
        if link.type == "Real" and link.source.component is None and link.target.component is not None \
                and not link.parameter:
            externals.setdefault(link.source.variable, []).append(
                (index[link.target.component], refs[link.target.component][link.target.variable],
                 link.scale, link.offset))
    for component, values in (start_values or {}).items():
        for variable, value in values.items():
            check(execution.real_initial_value(index[component], refs[component][variable], float(value)),
                  f"initial value of {component}.{variable}")
    switches = sorted({t for points in inputs.values() for t, _ in points})

    def held(name: str, t: float, scale: float, offset: float) -> float:
        """The input's value at t through its link (as the master's manipulator: scale * v + offset)."""
        value = float([v for s, v in inputs[name] if s <= t + 1e-12][-1])
        return value if scale == 1.0 and offset == 0.0 else scale * value + offset

    for name in inputs:
        for slave, ref, scale, offset in externals.get(name, []):
            check(execution.real_initial_value(slave, ref, held(name, 0.0, scale, offset)),
                  f"initial value of {name}")
    override = CosimManipulator.create_override()
    check(execution.add_manipulator(override), "cannot add the override manipulator")
    observer = None
    if record:
        observer = CosimObserver.create_last_value()
        check(execution.add_observer(observer), "cannot add the last-value observer")
    stop_ns = round(stop * NS_PER_S)
    points = range(0, stop_ns + 1, plan.base_ns) if record else [round(t * NS_PER_S) for t in switches]
    recorded: dict[str, list[float]] = {"time": [], **{f"{c}.{v}": [] for c, v in record}}
    pending = sorted(round(t * NS_PER_S) for t in switches)
    begin = time.perf_counter()
    for t_ns in [*points, stop_ns]:
        t_ns = min(t_ns, stop_ns)
        if t_ns > 0:
            check(execution.simulate_until(t_ns), f"the run to t = {t_ns / NS_PER_S:g} s failed")
        if record and t_ns == len(recorded["time"]) * plan.base_ns:
            recorded["time"].append(t_ns / NS_PER_S)
            for component, variable in record:
                value = observer.last_real_values(index[component], [refs[component][variable]])[0]
                recorded[f"{component}.{variable}"].append(value)
        while pending and pending[0] <= t_ns:
            t = pending.pop(0) / NS_PER_S
            for name in inputs:
                for slave, ref, scale, offset in externals.get(name, []):
                    check(override.slave_real_values(slave, [ref], [held(name, t, scale, offset)]),
                          f"cannot set {name}")
        if t_ns >= stop_ns:
            break
    wall = time.perf_counter() - begin
    return (wall, recorded) if record else wall
