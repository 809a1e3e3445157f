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
all components exit initialization mode. So no input sees a made-up 0 at t0. Parameter connections
(`Link.parameter`) act only then: a system parameter connector's bound value is set with the start
values, a unit's parameter or calculatedParameter is read in initialization mode and set into the
parameter it feeds at every sweep.

Real values go through `StepCalls` (fmi2SetReal/GetReal of fixed arrays); Integer, Enumeration and
Boolean ones through `TypedCalls` (fmi2Set/GetInteger, fmi2Set/GetBoolean), built only for components
that exchange such values, so a Real-only system runs the same loop as before.

`Master.run` calls, as libcosim does, manipulators (`cosim.master.manipulators`: the system's inputs)
and observers (`cosim.master.observers`: the recording) at fixed points: manipulators once the components
are in initialization mode and before the exchange at every base-step time; observers once the values
at the start are exchanged and after every step once the values at the new time are. The master
itself knows no signal and no recording.

Non-finite outputs: FMI 2.0 section 2.2.7 bounds every Real by its min and max, which default to the
largest finite numbers, and asks fmi2GetReal for values in that range, so NaN and +-inf are never a
valid output. The master checks every Real it gets, where it gets them (`check_finite`: one
`isfinite(sum(values))` per component and exchange, the values looked at one by one only when the sum
is not finite), and stops with `NonFiniteOutput` naming the unit, the variable and the time. Checking
there, not in the recorder, catches an output no one records (a NaN current fed to the controller would
otherwise be blamed on the controller that refuses it, or pass silently into one that does not), costs
one sum of a few doubles per component and step (about 0.1 us through `StepCalls.output_view`,
under 1 % of a step of the clutch loop), and covers the recorded values too: they are these outputs, scaled.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from ..errors import CosimError, SimulationError
from ..fmi.status import DISCARD, WARNING
from . import progress
from .fmu import FmuInstance
from .kernel import KernelLoop
from .kernel import load as load_kernel
from .manipulators import Manipulator
from .observers import Observer
from .plan import NS_PER_S, ComponentPlan, Link, Plan
from .step_calls import FmiCallError, StepCalls, TypedCalls, check_finite

ALGORITHMS = ("gauss-seidel", "jacobi")
MAX_INIT_ITERATIONS = 20
EXCHANGE_CALLS = "fmi2SetReal/fmi2GetReal"  # the progress record's name of a unit's exchange


@dataclass
class Feed:
    """Copy out_values[source_index] of a component into in_values[target_index] of `target`."""

    target: Runtime
    source_index: int
    target_index: int
    scale: float
    offset: float


@dataclass(frozen=True)
class TypedFeed:
    """Copy an Integer, Enumeration or Boolean output `source` of a component into input `target` of
    `runtime` (no unit conversion, no transformation)."""

    runtime: Runtime
    source: str
    target: str


@dataclass
class Runtime:
    """A component while it runs: its instance, its exchanged variables (Real, and Integer, Enumeration and
    Boolean only if it has such) and where its outputs go."""

    plan: ComponentPlan
    instance: FmuInstance
    inputs: list[str]  # Real
    outputs: list[str]  # Real
    calls: StepCalls | None = None
    feeds: list[Feed] = field(default_factory=list)
    dirty: bool = True  # an input value changed since the last fmi2SetReal
    reread: bool = False  # an observed variable changes when the inputs are set: read it again then
    typed_inputs: list[str] = field(default_factory=list)  # Integer, Enumeration, Boolean
    typed_outputs: list[str] = field(default_factory=list)
    typed_feeds: list[TypedFeed] = field(default_factory=list)
    typed: TypedCalls | None = None  # their calls (None: the component exchanges Real values only)
    set_typed: TypedCalls | None = None  # `typed` if it has typed inputs
    in_slots: dict[str, tuple] = field(default_factory=dict)  # variable -> (ctypes array, index)
    out_slots: dict[str, tuple] = field(default_factory=dict)
    at_exchange: int = -1  # progress codes (`cosim.master.progress`) of its exchange and its fmi2DoStep
    at_step: int = -1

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
        if link.source.component is not None and link.target.component is not None and not link.parameter:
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
    read = {(lk.source.component, lk.source.variable) for lk in plan.links
            if lk.source.component is not None and not lk.parameter}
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
        links = [lk for lk in plan.links if not lk.parameter]  # exchanged at every communication point
        self.parameter_links = [lk for lk in plan.links if lk.parameter]  # at initialization only
        self.runtimes: dict[str, Runtime] = {}
        for name in order:
            component = plan.components[name]
            extra = set(extra_outputs.get(name, []))
            real_extra = {n for n in extra if component.model.variables[n].type == "Real"}
            real_in = sorted({lk.target.variable for lk in links if lk.target.component == name
                              and lk.type == "Real"})
            real_out = sorted({lk.source.variable for lk in links if lk.source.component == name
                               and lk.type == "Real"} | real_extra)
            runtime = Runtime(component, instances[name], real_in, real_out)
            runtime.typed_inputs = sorted({lk.target.variable for lk in links if lk.target.component == name
                                           and lk.type != "Real"})
            runtime.typed_outputs = sorted({lk.source.variable for lk in links if lk.source.component == name
                                            and lk.type != "Real"} | (extra - real_extra))
            linked = {lk.source.variable for lk in links if lk.source.component == name}
            all_in = set(real_in) | set(runtime.typed_inputs)
            for var in (component.model.variables[n] for n in extra - linked):
                feedthrough = var.causality == "output" and (
                    var.depends_on is None or bool(set(var.depends_on) & all_in)
                )
                runtime.reread |= var.causality == "input" or feedthrough
            self.runtimes[name] = runtime
        self.system_outputs: list[Link] = [lk for lk in links if lk.target.component is None]
        for link in links:
            if link.target.component is None or link.source.component is None:
                continue  # a system output is read by observers; a system input written by a manipulator
            target = self.runtimes[link.target.component]
            source = self.runtimes[link.source.component]
            if link.type == "Real":
                source.feeds.append(Feed(target, source.outputs.index(link.source.variable),
                                         target.inputs.index(link.target.variable), link.scale, link.offset))
            else:
                source.typed_feeds.append(TypedFeed(target, link.source.variable, link.target.variable))
        self.order = list(self.runtimes.values())
        record = progress.current()
        self.where = record.words  # [code, time_ns]: stored before each exchange and step (hot loop)
        for runtime in self.order:
            runtime.at_exchange = record.code(runtime.name, EXCHANGE_CALLS)
            runtime.at_step = record.code(runtime.name, "fmi2DoStep")
        self.time_ns = plan.start_ns
        self.steps = 0
        steps = [c.step_ns // plan.base_ns for c in plan.components.values()]
        self.period = math.lcm(*steps) if steps else 1
        self._patterns: dict[int, list] = {}
        self._active: list = []

    # -- helpers ----------------------------------------------------------------------------------
    def _due(self, runtime: Runtime, t_ns: int) -> bool:
        return (t_ns - self.plan.start_ns) % runtime.plan.step_ns == 0

    def output(self, component: str, variable: str) -> float | int:
        """The last value got of an exchanged or observed output (after `initialize`; a Boolean as 0 or 1)."""
        values, index = self.runtimes[component].out_slots[variable]
        return values[index]

    def set_input(self, component: str, variable: str, value: float | int) -> None:
        """Write a connected input's value, set at the component's next communication point (what a
        manipulator does; after `initialize` has begun). An Integer, Enumeration or Boolean input takes
        an int (a Boolean 0 or 1)."""
        runtime = self.runtimes[component]
        values, index = runtime.in_slots[variable]
        values[index] = value
        runtime.dirty = True

    def _get(self, runtime: Runtime, t: float) -> None:
        try:
            if runtime.outputs:
                runtime.calls.get_outputs()
                if not math.isfinite(sum(runtime.calls.output_view)):
                    check_finite(runtime, t)
            if runtime.typed_outputs:
                runtime.typed.get_outputs()
        except FmiCallError as exc:
            raise runtime.instance.failed(exc, t) from None

    def _set(self, runtime: Runtime, t: float) -> None:
        if runtime.inputs:
            calls = runtime.calls
            status = calls.set_call()
            if status > WARNING:
                raise runtime.instance.failed(FmiCallError(calls.instance, "fmi2SetReal", status), t)
        if runtime.set_typed is not None:
            try:
                runtime.set_typed.set_inputs()
            except FmiCallError as exc:
                raise runtime.instance.failed(exc, t) from None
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
        for feed in runtime.typed_feeds:
            if active is None or feed.runtime.name in active:
                source, i = runtime.out_slots[feed.source]
                target, j = feed.runtime.in_slots[feed.target]
                target[j] = source[i]
                feed.runtime.dirty = True

    @staticmethod
    def _bind(runtime: Runtime) -> None:
        """The calls and value slots of a component in initialization mode."""
        inst = runtime.instance
        calls = runtime.calls = inst.step_calls(runtime.inputs, runtime.outputs)
        runtime.in_slots = {n: (calls.input_values, i) for i, n in enumerate(runtime.inputs)}
        runtime.out_slots = {n: (calls.output_values, i) for i, n in enumerate(runtime.outputs)}
        if runtime.typed_inputs or runtime.typed_outputs:
            typed = runtime.typed = inst.typed_calls(runtime.typed_inputs, runtime.typed_outputs)
            runtime.set_typed = typed if runtime.typed_inputs else None
            for direction, names, slots in (("inputs", runtime.typed_inputs, runtime.in_slots),
                                            ("outputs", runtime.typed_outputs, runtime.out_slots)):
                count: dict[str, int] = {}
                for n in names:
                    kind = "Boolean" if inst.model.variables[n].type == "Boolean" else "Integer"
                    slots[n] = (typed.values[(kind, direction)], count.get(kind, 0))
                    count[kind] = count.get(kind, 0) + 1

    def _parameter_values(self, t0: float) -> list:
        """Parameter connections between components: the source's value (read in initialization mode)
        into the target parameter; the values set."""
        values = []
        for link in self.parameter_links:
            if link.source.component is None:
                continue  # a system parameter's bound value: set with the start values
            value = self.runtimes[link.source.component].instance.get_values([link.source.variable], t0)[0]
            if link.type == "Real":
                value = link.scale * value + link.offset
            self.runtimes[link.target.component].instance.set_values({link.target.variable: value}, t0)
            values.append(value)
        return values

    def _bound_values(self, name: str) -> dict[str, object]:
        """The values system parameter connectors give to parameters of component `name`."""
        out: dict[str, object] = {}
        for link in self.parameter_links:
            if link.source.component is None and link.target.component == name and link.value is not None:
                value = link.value
                out[link.target.variable] = link.scale * float(value) + link.offset if link.type == "Real" \
                    else value
        return out

    # -- initialization ---------------------------------------------------------------------------
    def initialize(self, start_values: dict[str, dict[str, object]]) -> None:
        t0 = self.plan.start_ns / NS_PER_S
        stop = self.plan.stop_ns / NS_PER_S if self.plan.stop_ns is not None else None
        for runtime in self.order:
            inst = runtime.instance
            inst.call("setupExperiment", t0, inst.model.default_tolerance, t0, stop)
            values = dict(runtime.plan.start_values)
            values.update(self._bound_values(runtime.name))
            values.update(start_values.get(runtime.name, {}))
            if values:
                inst.set_values(values, t0)
            inst.call("enterInitializationMode", t0)
            inst.initialized = True
            self._bind(runtime)
        for manipulator in self.manipulators:
            manipulator.simulation_initializing(self)
        previous = None
        self.where[1] = self.plan.start_ns
        for _ in range(MAX_INIT_ITERATIONS):
            parameters = self._parameter_values(t0)
            for runtime in self.order:
                self.where[0] = runtime.at_exchange
                self._set(runtime, t0)
                self._get(runtime, t0)
                self._feed(runtime, None)
            now = [tuple(r.calls.output_values) + tuple(v[i] for v, i in r.out_slots.values())
                   for r in self.order] + [tuple(parameters)]
            if now == previous:
                break
            previous = now
        else:
            changing = [r.name for r, a, b in zip(self.order, previous, now, strict=False) if a != b]
            raise CosimError(
                f"initialization did not settle in {MAX_INIT_ITERATIONS} sweeps (still changing: "
                f"{', '.join(changing)})"
            )
        for runtime in self.order:
            self.where[0] = runtime.at_exchange
            self._set(runtime, t0)
            runtime.instance.call("exitInitializationMode", t0)
            runtime.dirty = True

    # -- running ----------------------------------------------------------------------------------
    def run(self, stop_ns: int, kernel: str = "python") -> None:
        """From the start (after `initialize`) to `stop_ns`: the exchange at every base-step time, each
        preceded by the manipulators' `step_commencing` and followed by the observers'
        (`simulation_initialized` at the start, `step_complete` after each step). `kernel` "c" runs the
        steps after the first exchange in the C kernel (`cosim.master.kernel`: the same calls and values,
        no Python between steps), "python" in the loop below (the reference)."""
        commencing = [m.step_commencing for m in self.manipulators]  # bound once: the loop is hot
        complete = [o.step_complete for o in self.observers]
        exchange, step = self.exchange, self.step
        for call in commencing:
            call(self.time_ns)
        exchange()
        for observer in self.observers:
            observer.simulation_initialized(self)
        if kernel == "c":
            KernelLoop(self, load_kernel()).run(stop_ns)
            return
        while self.time_ns < stop_ns:
            step(stop_ns)
            t_ns = self.time_ns
            for call in commencing:
                call(t_ns)
            exchange()
            for call in complete:
                call(t_ns)

    # -- stepping ---------------------------------------------------------------------------------
    def _pattern(self, t_ns: int) -> list[tuple[Runtime, list[tuple], tuple | None]]:
        """The components at a communication point at t_ns, in order, each with the feeds whose targets
        are at one too (value transfer only at common communication points), and for a component with
        Integer, Enumeration or Boolean outputs (else None) its calls and such feeds. Cached per phase
        of the schedule's period."""
        steps = (t_ns - self.plan.start_ns) // self.plan.base_ns
        phase = steps % self.period
        entries = self._patterns.get(phase)
        if entries is None:
            # due at the base-step time of t_ns (a shorter last step ends off the grid: the units that
            # stepped to it are those due at the grid time it started from)
            grid_ns = self.plan.start_ns + steps * self.plan.base_ns
            active = [r for r in self.order if self._due(r, grid_ns)]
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
                    None if not r.typed_outputs else (
                        r.typed,
                        [(f.runtime, *f.runtime.in_slots[f.target], *r.out_slots[f.source])
                         for f in r.typed_feeds if f.runtime.name in names],
                    ),
                )
                for r in active
            ]
            self._patterns[phase] = entries
        return entries

    def pattern_at(self, t_ns: int) -> list[tuple[Runtime, list[tuple], tuple | None]]:
        """The exchange pattern at t_ns (`_pattern`): what the C kernel is given for each phase."""
        return self._pattern(t_ns)

    def set_active(self) -> None:
        """The components at a communication point now are those `step` steps next (after the C kernel)."""
        self._active = self._pattern(self.time_ns)

    def exchange(self) -> None:
        """Make the values at the current time consistent (the communication point's exchange)."""
        t = self.time_ns / NS_PER_S
        entries = self._patterns.get(0) if self.period == 1 else None  # one pattern: no phase to find
        if entries is None:
            entries = self._pattern(self.time_ns)
        gauss_seidel = self.gauss_seidel
        isfinite = math.isfinite
        where = self.where
        where[1] = self.time_ns
        runtime = None
        try:
            if not gauss_seidel:
                for runtime, _, typed in entries:
                    where[0] = runtime.at_exchange
                    if runtime.outputs:
                        runtime.calls.get_outputs()
                    if typed is not None:
                        typed[0].get_outputs()
            for runtime, feeds, typed in entries:
                calls = runtime.calls
                if gauss_seidel:
                    where[0] = runtime.at_exchange
                    if runtime.dirty:
                        self._set(runtime, t)
                    if runtime.outputs:
                        status = calls.get_call()
                        if status > WARNING:
                            raise FmiCallError(calls.instance, "fmi2GetReal", status)
                out = calls.output_values
                if not isfinite(sum(calls.output_view)):  # a NaN or inf among them, or a sum that overflowed
                    check_finite(runtime, t)
                for target, values, target_index, source_index, scale, offset in feeds:
                    values[target_index] = (
                        out[source_index] if scale is None else scale * out[source_index] + offset
                    )
                    target.dirty = True
                if typed is not None:  # Integer, Enumeration, Boolean outputs
                    if gauss_seidel:
                        typed[0].get_outputs()
                    for target, values, target_index, source, source_index in typed[1]:
                        values[target_index] = source[source_index]
                        target.dirty = True
            for runtime, _, _ in entries:
                if runtime.dirty or not gauss_seidel:
                    where[0] = runtime.at_exchange
                    self._set(runtime, t)
                    if runtime.reread:  # a recorded input or feedthrough output
                        if runtime.outputs:
                            runtime.calls.get_outputs()
                            if not isfinite(sum(runtime.calls.output_view)):
                                check_finite(runtime, t)
                        if runtime.typed_outputs:
                            runtime.typed.get_outputs()
        except FmiCallError as exc:  # from a get call (_set converts its own)
            raise runtime.instance.failed(exc, t) from None
        self._active = entries

    def step(self, stop_ns: int) -> None:
        """Step the components at a communication point now, then advance to the next base-step time."""
        t_ns = self.time_ns
        t = t_ns / NS_PER_S
        remaining = stop_ns - t_ns
        where = self.where
        for runtime, _, _ in self._active:
            h_ns = runtime.plan.step_ns if runtime.plan.step_ns <= remaining else remaining
            calls = runtime.calls
            where[0] = runtime.at_step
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
