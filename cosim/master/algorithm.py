"""The fixed-step, multi-rate master algorithm on an integer time base (nanoseconds).

Each component steps at its own step, a multiple of the base step; a component is at a communication point
when (t - t0) is a multiple of its step. Values cross a link only at times that are communication
points of both ends (libcosim's rule); between them an input keeps its last value. At every
communication point, before the components step:
- `gauss-seidel` (default): components in the order of their direct feedthrough (an output that depends
  directly on an input is read after that input is set), so outputs at t are consistent with inputs
  at t; a loop of direct feedthrough (an algebraic loop) is refused with the loop named;
- `jacobi`: all outputs are read, then all inputs set (each input sees the other components' outputs
  as they were before this exchange: libcosim's fixed-step ordering).
Initialization: all components enter initialization mode, start values and bindings are set, then
outputs are propagated to inputs until nothing changes (at most `MAX_INIT_ITERATIONS` sweeps), and
all components exit initialization mode. So no input sees a made-up 0 at t0.

`Master.run` calls, as libcosim does, manipulators (`cosim.master.manipulators`: the system's inputs)
and observers (`cosim.master.observers`: the recording) at fixed points: manipulators once the components
are in initialization mode and before the exchange at every base-step time; observers once the values
at the start are exchanged and after every step once the values at the new time are. The master
itself knows no signal and no recording.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from ..errors import CosimError, SimulationError
from ..fmi.status import DISCARD, WARNING
from .fmu import FmuInstance
from .manipulators import Manipulator
from .observers import Observer
from .plan import NS_PER_S, ComponentPlan, Link, Plan
from .step_calls import FmiCallError, StepCalls

ALGORITHMS = ("gauss-seidel", "jacobi")
MAX_INIT_ITERATIONS = 20


@dataclass
class Feed:
    """Copy out_values[source_index] of a component into in_values[target_index] of `target`."""

    target: Runtime
    source_index: int
    target_index: int
    scale: float
    offset: float


@dataclass
class Runtime:
    """A component while it runs: its instance, its exchanged Real variables and where its outputs go."""

    plan: ComponentPlan
    instance: FmuInstance
    inputs: list[str]
    outputs: list[str]
    calls: StepCalls | None = None
    feeds: list[Feed] = field(default_factory=list)
    dirty: bool = True  # an input value changed since the last fmi2SetReal
    reread: bool = False  # an observed variable changes when the inputs are set: read it again then

    @property
    def name(self) -> str:
        return self.plan.name


def feedthrough_order(plan: Plan) -> list[str]:
    """Unit names ordered so that every direct-feedthrough dependency is evaluated first.

    Raises CosimError naming the loop if outputs depend on themselves through connections, or if a
    component's output that feeds a link depends on an input fed by a component evaluated after it (an output
    no link reads may: the recorder reads it again after that input is set, `Runtime.reread`).
    """
    depends = {}  # (component, output) -> inputs it depends on directly (None: all)
    for component in plan.components.values():
        for var in component.model.variables.values():
            if var.causality == "output":
                depends[(component.name, var.name)] = var.depends_on
    feeders: dict[tuple[str, str], list[tuple[str, str]]] = {}  # (component, input) -> sources
    for link in plan.links:
        if link.source.component is not None and link.target.component is not None:
            feeders.setdefault((link.target.component, link.target.variable), []).append(
                (link.source.component, link.source.variable)
            )

    def inputs_of(node):  # the outputs an output depends on through one component's feedthrough
        component, output = node
        wanted = depends.get(node)
        for (target_component, target_input), sources in feeders.items():
            if target_component == component and (wanted is None or target_input in wanted):
                for source in sources:
                    yield source, target_input

    state: dict[tuple[str, str], int] = {}
    order: list[tuple[str, str]] = []

    def visit(node, trail):
        mark = state.get(node)
        if mark == 2:
            return
        if mark == 1:
            start = next(i for i, (n, _) in enumerate(trail) if n == node)
            raise CosimError(f"algebraic loop through direct feedthrough: {_loop_text(trail[start:], node)}")
        state[node] = 1
        for source, via in inputs_of(node):
            visit(source, trail + [(node, via)])
        state[node] = 2
        order.append(node)

    for node in depends:
        visit(node, [])
    components: list[str] = []
    for component, _ in order:  # the component of each output, in dependency order; keep the first
        if component not in components:
            components.append(component)
    for name in plan.components:
        if name not in components:
            components.append(name)
    read = {(lk.source.component, lk.source.variable) for lk in plan.links if lk.source.component is not None}
    _check_component_order(components, {k: d for k, d in depends.items() if k in read}, feeders)
    return components


def _loop_text(trail, node) -> str:
    parts = [f"{component}.{output} <- {component}.{via}" for (component, output), via in trail]
    return " <- ".join(parts) + f" <- {node[0]}.{node[1]}"


def _check_component_order(components, depends, feeders) -> None:
    """Component-level evaluation needs the feedthrough edges between components to be acyclic too, for the
    outputs that are read (`depends` holds only those)."""
    position = {name: i for i, name in enumerate(components)}
    for (target_component, target_input), sources in feeders.items():
        uses = any(d is None or target_input in d for (c, _), d in depends.items() if c == target_component)
        for source_component, _ in sources:
            if (uses and source_component != target_component
                    and position[source_component] > position[target_component]):
                raise CosimError(
                    f"units '{source_component}' and '{target_component}' feed each other through direct "
                    "feedthrough of different variables: use the jacobi algorithm"
                )


class Master:
    """Runs a plan: `initialize()`, then `run(stop_ns)`; `observers` and `manipulators` are called at
    their fixed points (module docstring)."""

    def __init__(
        self,
        plan: Plan,
        instances: dict[str, FmuInstance],
        algorithm: str = "gauss-seidel",
        observers: Iterable[Observer] = (),
        manipulators: Iterable[Manipulator] = (),
    ):
        if algorithm not in ALGORITHMS:
            raise CosimError(f"unknown algorithm '{algorithm}': choose one of {', '.join(ALGORITHMS)}")
        self.plan, self.algorithm = plan, algorithm
        self.observers, self.manipulators = list(observers), list(manipulators)
        self.gauss_seidel = algorithm == "gauss-seidel"
        order = feedthrough_order(plan) if algorithm == "gauss-seidel" else list(plan.components)
        extra_outputs: dict[str, list[str]] = {}
        for observer in self.observers:
            for component, variables in observer.observed().items():
                extra_outputs.setdefault(component, []).extend(variables)
        self.runtimes: dict[str, Runtime] = {}
        for name in order:
            component = plan.components[name]
            real_in = sorted(
                {lk.target.variable for lk in plan.links if lk.target.component == name and lk.type == "Real"}
            )
            real_out = sorted(
                {lk.source.variable for lk in plan.links if lk.source.component == name and lk.type == "Real"}
                | set(extra_outputs.get(name, []))
            )
            runtime = Runtime(component, instances[name], real_in, real_out)
            linked = {lk.source.variable for lk in plan.links if lk.source.component == name}
            for var in (component.model.variables[n] for n in set(extra_outputs.get(name, [])) - linked):
                feedthrough = var.causality == "output" and (
                    var.depends_on is None or bool(set(var.depends_on) & set(real_in))
                )
                runtime.reread |= var.causality == "input" or feedthrough
            self.runtimes[name] = runtime
        self.other_links = [
            lk for lk in plan.links if lk.type != "Real" and lk.source.component and lk.target.component
        ]
        self.system_outputs: list[Link] = [lk for lk in plan.links if lk.target.component is None]
        for link in plan.links:
            if link.type != "Real" or link.target.component is None:
                continue
            target = self.runtimes[link.target.component]
            index = target.inputs.index(link.target.variable)
            if link.source.component is not None:  # a system input's value comes from a manipulator
                source = self.runtimes[link.source.component]
                source.feeds.append(
                    Feed(target, source.outputs.index(link.source.variable), index, link.scale, link.offset)
                )
        self.order = list(self.runtimes.values())
        self.time_ns = plan.start_ns
        self.steps = 0
        steps = [c.step_ns // plan.base_ns for c in plan.components.values()]
        self.period = math.lcm(*steps) if steps else 1
        self._patterns: dict[int, list] = {}
        self._active: list = []

    # -- helpers ----------------------------------------------------------------------------------
    def _due(self, runtime: Runtime, t_ns: int) -> bool:
        return (t_ns - self.plan.start_ns) % runtime.plan.step_ns == 0

    def output(self, component: str, variable: str) -> float:
        """The last value got of an exchanged or observed Real output (after `initialize`)."""
        runtime = self.runtimes[component]
        return runtime.calls.output_values[runtime.outputs.index(variable)]

    def set_input(self, component: str, variable: str, value: float) -> None:
        """Write a connected Real input's value, set at the component's next communication point (what a
        manipulator does; after `initialize` has begun)."""
        runtime = self.runtimes[component]
        runtime.calls.input_values[runtime.inputs.index(variable)] = value
        runtime.dirty = True

    def _get(self, runtime: Runtime, t: float) -> None:
        if runtime.outputs:
            try:
                runtime.calls.get_outputs()
            except FmiCallError as exc:
                raise runtime.instance.failed(exc, t) from None

    def _set(self, runtime: Runtime, t: float) -> None:
        if runtime.inputs:
            calls = runtime.calls
            status = calls.set_call()
            if status > WARNING:
                raise runtime.instance.failed(FmiCallError(calls.instance, "fmi2SetReal", status), t)
        runtime.dirty = False

    @staticmethod
    def _feed(runtime: Runtime, active: set[str] | None) -> None:
        out = runtime.calls.output_values
        for feed in runtime.feeds:
            if active is None or feed.target.name in active:
                value = out[feed.source_index]
                if feed.scale != 1.0 or feed.offset != 0.0:
                    value = feed.scale * value + feed.offset
                feed.target.calls.input_values[feed.target_index] = value
                feed.target.dirty = True

    def _other_links(self, t: float, active: set[str] | None) -> None:
        for link in self.other_links:
            if active is None or (link.source.component in active and link.target.component in active):
                source = self.runtimes[link.source.component].instance
                value = source.get_values([link.source.variable], t)[0]
                self.runtimes[link.target.component].instance.set_values({link.target.variable: value}, t)

    # -- initialization ---------------------------------------------------------------------------
    def initialize(self, start_values: dict[str, dict[str, object]]) -> None:
        t0 = self.plan.start_ns / NS_PER_S
        stop = self.plan.stop_ns / NS_PER_S if self.plan.stop_ns is not None else None
        for runtime in self.order:
            inst = runtime.instance
            inst.call("setupExperiment", t0, None, t0, stop)
            values = dict(runtime.plan.start_values)
            values.update(start_values.get(runtime.name, {}))
            if values:
                inst.set_values(values, t0)
            inst.call("enterInitializationMode", t0)
            inst.initialized = True
            runtime.calls = inst.step_calls(runtime.inputs, runtime.outputs)
        for manipulator in self.manipulators:
            manipulator.simulation_initializing(self)
        previous = None
        for _ in range(MAX_INIT_ITERATIONS):
            for runtime in self.order:
                self._set(runtime, t0)
                self._get(runtime, t0)
                self._feed(runtime, None)
            self._other_links(t0, None)
            now = [tuple(r.calls.output_values) for r in self.order]
            if now == previous:
                break
            previous = now
        else:
            changing = [r.name for r, a, b in zip(self.order, previous, now, strict=True) if a != b]
            raise CosimError(
                f"initialization did not settle in {MAX_INIT_ITERATIONS} sweeps (still changing: "
                f"{', '.join(changing)})"
            )
        for runtime in self.order:
            self._set(runtime, t0)
            runtime.instance.call("exitInitializationMode", t0)
            runtime.dirty = True

    # -- running ----------------------------------------------------------------------------------
    def run(self, stop_ns: int) -> None:
        """From the start (after `initialize`) to `stop_ns`: the exchange at every base-step time, each
        preceded by the manipulators' `step_commencing` and followed by the observers'
        (`simulation_initialized` at the start, `step_complete` after each step)."""
        commencing = [m.step_commencing for m in self.manipulators]  # bound once: the loop is hot
        complete = [o.step_complete for o in self.observers]
        exchange, step = self.exchange, self.step
        for call in commencing:
            call(self.time_ns)
        exchange()
        for observer in self.observers:
            observer.simulation_initialized(self)
        while self.time_ns < stop_ns:
            step(stop_ns)
            t_ns = self.time_ns
            for call in commencing:
                call(t_ns)
            exchange()
            for call in complete:
                call(t_ns)

    # -- stepping ---------------------------------------------------------------------------------
    def _pattern(self, t_ns: int) -> list[tuple[Runtime, list[tuple]]]:
        """The components at a communication point at t_ns, in order, each with the feeds whose targets
        are at one too (value transfer only at common communication points). Cached per phase of
        the schedule's period."""
        phase = ((t_ns - self.plan.start_ns) // self.plan.base_ns) % self.period
        entries = self._patterns.get(phase)
        if entries is None:
            active = [r for r in self.order if self._due(r, t_ns)]
            names = {r.name for r in active}
            entries = [
                (
                    r,
                    [
                        (
                            f.target,
                            f.target.calls.input_values,
                            f.target_index,
                            f.source_index,
                            None if (f.scale, f.offset) == (1.0, 0.0) else f.scale,
                            f.offset,
                        )
                        for f in r.feeds
                        if f.target.name in names
                    ],
                )
                for r in active
            ]
            self._patterns[phase] = entries
        return entries

    def exchange(self) -> None:
        """Make the values at the current time consistent (the communication point's exchange)."""
        t = self.time_ns / NS_PER_S
        entries = self._patterns.get(0) if self.period == 1 else None  # one pattern: no phase to find
        if entries is None:
            entries = self._pattern(self.time_ns)
        gauss_seidel = self.gauss_seidel
        runtime = None
        try:
            if not gauss_seidel:
                for runtime, _ in entries:
                    if runtime.outputs:
                        runtime.calls.get_outputs()
            for runtime, feeds in entries:
                calls = runtime.calls
                if gauss_seidel:
                    if runtime.dirty:
                        self._set(runtime, t)
                    if runtime.outputs:
                        status = calls.get_call()
                        if status > WARNING:
                            raise FmiCallError(calls.instance, "fmi2GetReal", status)
                out = calls.output_values
                for target, values, target_index, source_index, scale, offset in feeds:
                    values[target_index] = (
                        out[source_index] if scale is None else scale * out[source_index] + offset
                    )
                    target.dirty = True
            if self.other_links:
                self._other_links(t, {r.name for r, _ in entries})
            for runtime, _ in entries:
                if runtime.dirty or not gauss_seidel:
                    self._set(runtime, t)
                    if runtime.reread and runtime.outputs:  # a recorded input or feedthrough output
                        runtime.calls.get_outputs()
        except FmiCallError as exc:  # from getReal (_set converts its own)
            raise runtime.instance.failed(exc, t) from None
        self._active = entries

    def step(self, stop_ns: int) -> None:
        """Step the components at a communication point now, then advance to the next base-step time."""
        t_ns = self.time_ns
        t = t_ns / NS_PER_S
        remaining = stop_ns - t_ns
        for runtime, _ in self._active:
            h_ns = runtime.plan.step_ns if runtime.plan.step_ns <= remaining else remaining
            calls = runtime.calls
            calls.time.value, calls.step.value = t, h_ns / NS_PER_S
            status = calls.step_call()
            if status > DISCARD:
                raise runtime.instance.failed(FmiCallError(calls.instance, "fmi2DoStep", status), t)
            if status > WARNING:
                raise SimulationError(
                    runtime.name, "fmi2DoStep", "fmi2Discard", t, runtime.instance.last_log()
                )
        self.time_ns = min(t_ns + self.plan.base_ns, stop_ns)
        self.steps += 1
