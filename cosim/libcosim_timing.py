"""A flattened system (`Plan`) in libcosim, the Open Simulation Platform's co-simulation library
(through libcosimpy): the same FMUs, connections and start values on libcosim's fixed-step
(Jacobi) algorithm, for timing against our master. Root inputs are piecewise constant: libcosim's
override manipulator sets them at their switch times.

libcosim converts no units: every link must be an identity (no scale or offset), else ValueError.
libcosimpy is optional (it is in the test extra): `available()` says whether it imports.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence

from .master.plan import Plan

NS_PER_S = 1_000_000_000


def available() -> str | None:
    """None if libcosimpy imports, else the reason it does not."""
    try:
        import libcosimpy.CosimExecution  # noqa: F401
    except (ImportError, OSError) as exc:
        return f"libcosimpy is not usable: {exc}"
    return None


def time_plan(plan: Plan, inputs: Mapping[str, Sequence[tuple[float, float]]], stop: float,
              start_values: Mapping[str, Mapping[str, float]] | None = None) -> float:
    """Wall seconds of libcosim's initialization and stepping of `plan` to `stop` [s] at the plan's base
    step, the root inputs `inputs` (name -> (time [s], value) switch points, held) overridden at their
    times; Real start values {unit: {variable: value}}. The FMUs' loading is not timed."""
    for link in plan.links:  # before libcosim loads anything
        if link.type == "Real" and link.target.component is not None and not link.identity:
            raise ValueError(f"libcosim converts no units: {link.description} has scale {link.scale}, "
                             f"offset {link.offset}")
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimSlave import CosimLocalSlave

    def check(ok: object, what: str) -> None:
        if ok is False or (not isinstance(ok, bool) and ok != 0):
            raise RuntimeError(f"libcosim: {what}: {get_last_error_message().strip()}")

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_step_size(plan.base_ns)
    slaves, index, refs = [], {}, {}
    for name, component in plan.components.items():
        path = str(component.model.path)
        slaves.append(CosimLocalSlave(fmu_path=path, instance_name=name.replace(".", "_")))
        index[name] = execution.add_local_slave(slaves[-1])
        check(index[name] >= 0, f"cannot load {path}")
        refs[name] = {v.name.decode(): v.reference for v in execution.slave_variables(index[name])}
    externals: dict[str, list[tuple[int, int]]] = {}
    for link in plan.links:
        if link.type != "Real" or link.target.component is None:
            continue
        target = (index[link.target.component], refs[link.target.component][link.target.variable])
        if link.source.component is None:
            externals.setdefault(link.source.variable, []).append(target)
        else:
            source = (index[link.source.component], refs[link.source.component][link.source.variable])
            check(execution.connect_real_variables(*source, *target), f"cannot connect {link.description}")
    for component, values in (start_values or {}).items():
        for variable, value in values.items():
            check(execution.real_initial_value(index[component], refs[component][variable], float(value)),
                  f"initial value of {component}.{variable}")
    switches = sorted({t for points in inputs.values() for t, _ in points})
    for name, points in inputs.items():
        for slave, ref in externals.get(name, []):
            check(execution.real_initial_value(slave, ref, float(points[0][1])), f"initial value of {name}")
    override = CosimManipulator.create_override()
    check(execution.add_manipulator(override), "cannot add the override manipulator")
    stop_ns = round(stop * NS_PER_S)
    begin = time.perf_counter()
    for t in [*switches, stop]:
        t_ns = min(round(t * NS_PER_S), stop_ns)
        if t_ns > 0:
            check(execution.simulate_until(t_ns), f"the run to t = {t_ns / NS_PER_S:g} s failed")
        for name, points in inputs.items():
            value = [v for s, v in points if s <= t + 1e-12][-1]
            for slave, ref in externals.get(name, []):
                check(override.slave_real_values(slave, [ref], [float(value)]), f"cannot set {name}")
        if t_ns >= stop_ns:
            break
    return time.perf_counter() - begin
