"""The master's Python API: `System.load(path)` and `.run(stop_time, inputs=..., record=...)`.

    with System.load("models/systems/clutch_loop.ssd") as system:
        result = system.run(1.25, inputs={"position_ref": signal}, record=["Plant.position"], out="r.csv")
    result.data["Plant.position"]

Loading reads and validates the system file, extracts every FMU safely into a private temporary
folder and checks the whole interface (all mismatches listed at once); nothing is instantiated
yet. `run` instantiates, initializes, steps and records; whatever happens, every instance is
terminated and freed and the CSV holds the rows computed so far. `close` removes the folder.

With `System.load(..., reuse_instances=True)` the instances outlive a run: after a successful run
each is terminated and kept, and the next `run` calls fmi2Reset on it and initializes it again
instead of instantiating (the FMU's start values are back after the reset, so a run gives what a
fresh instance gives). An instance whose call failed is freed (the next run instantiates a new one);
if the failure cannot be pinned on one component, all are. `close` frees the kept instances.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tempfile
import time as clock
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import CosimError, InterfaceError, SimulationError
from ..numbers import checked_time
from ..ssp.ssd import SystemStructure, read_ssd, read_ssv
from ..ssp.units import UnitError, conversion
from .algorithm import Master
from .fmu import FmuInstance, FmuModel
from .kernel import choose as choose_kernel
from .manipulators import Manipulator, SystemInputs
from .observers import Observer, TimeSeriesObserver
from .plan import NS_PER_S, Plan, _check_capabilities, _Collector, _lookup_unit, build_plan
from .recorder import Recorder
from .signals import Signal, as_signal

if TYPE_CHECKING:
    from ..ssp.units import Unit

RECORDABLE_TYPES = ("Real", "Integer", "Enumeration", "Boolean")
# an FMU path, or (path, {inner: outer}), or (path, {inner: outer}, input connectors it does not serve)
Replacement = (
    str | Path | tuple[str | Path, Mapping[str, str]] | tuple[str | Path, Mapping[str, str], Iterable[str]]
)


@dataclass
class Result:
    """Recorded values (`data`: structured array with `time` [s] and one field per recorded name; empty
    with those fields when run with `keep_data=False`), the CSV written (if any), wall seconds of the
    stepping, base steps taken, rows recorded and the time of the last one [s]."""

    data: np.ndarray
    path: Path | None
    wall_time: float
    steps: int
    rows: int = 0
    last_time: float = math.nan
    kernel: str = "python"  # the loop that stepped: "c" (cosim.master.kernel) or "python"


class System:
    """A loaded, checked system; `run` it once or many times, then `close` it (or use `with`)."""

    def __init__(
        self,
        structure: SystemStructure,
        plan: Plan,
        workdir: tempfile.TemporaryDirectory,
        reuse_instances: bool = False,
    ):
        self.structure, self.plan, self._workdir = structure, plan, workdir
        self.reuse_instances = reuse_instances
        # reuse: instances kept between runs by component, with the loggingOn they were instantiated with
        self._kept: dict[str, tuple[FmuInstance, bool]] = {}

    @classmethod
    def load(
        cls,
        path: str | Path,
        replace: Mapping[str, Replacement] | None = None,
        step: float | None = None,
        reuse_instances: bool = False,
    ) -> System:
        """Read and check a `.ssd`/`.ssp`. `replace` swaps components: {component: FMU path} or
        {component: (FMU path, {inner_name: outer_name})} or {component: (FMU path, {inner: outer}, dropped)}
        with `dropped` the component's input connectors the new FMU does not serve (their connections end
        there); `step` [s] is the step of components without a hint. `reuse_instances`: keep the instances
        between runs and fmi2Reset them instead of instantiating anew (module docstring)."""
        if step is not None:
            checked_time(step, "step", step=True)
        structure = read_ssd(path)
        workdir = tempfile.TemporaryDirectory(prefix="cosim_fmus_")
        try:
            replacements = {}
            for name, value in (replace or {}).items():
                fmu, mapping, *dropped = (value, {}) if isinstance(value, str | Path) else value
                replacements[name] = (Path(fmu).resolve(), dict(mapping), set(*dropped))
            plan = build_plan(structure, step, replacements, Path(workdir.name))
        except BaseException:
            workdir.cleanup()
            structure.close()
            raise
        return cls(structure, plan, workdir, reuse_instances)

    def close(self) -> None:
        """Free the instances kept for reuse and remove the extracted FMUs."""
        self._free_kept()
        if self._workdir is not None:
            self._workdir.cleanup()
            self._workdir = None
        self.structure.close()

    def __enter__(self) -> System:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- names ----------------------------------------------------------------------------------
    def recordable(self) -> list[str]:
        """Names `run(record=...)` accepts: system output connectors fed by a component and
        `Component.variable` (Real, Integer, Enumeration, Boolean)."""
        fed = {lk.target.variable for lk in self.plan.links if lk.target.component is None
               and lk.source.component is not None and lk.type in RECORDABLE_TYPES}
        names = [n for n in self.plan.outputs if n in fed]
        for component in self.plan.components.values():
            names += [f"{component.name}.{c}" for c in component.element.connectors
                      if component.variable(c) is not None and component.variable(c).type in RECORDABLE_TYPES]
            names += [
                f"{component.name}.{v.name}"
                for v in component.model.variables.values()
                if v.type in RECORDABLE_TYPES and v.causality in ("output", "local", "input")
            ]
        return list(dict.fromkeys(names))

    def _resolve_record(self, name: str) -> tuple[str | None, str, float, float]:
        """(component or None for a system output, FMU variable, scale, offset) of a record name."""
        if name in self.plan.outputs:
            feeds = [lk for lk in self.plan.links
                     if lk.target.component is None and lk.target.variable == name]
            if not feeds or feeds[0].source.component is None or feeds[0].type not in RECORDABLE_TYPES:
                raise CosimError(f"cannot record system output '{name}': no unit's output feeds it")
            return None, name, 1.0, 0.0
        component_name, var = self._split(name)
        component = self.plan.components.get(component_name)
        if (component is None or component.variable(var) is None
                or component.variable(var).type not in RECORDABLE_TYPES):
            raise CosimError(
                f"cannot record '{name}': no such system output or unit variable "
                f"(e.g. {', '.join(self.recordable()[:6])}, ...)"
            )
        info = component.variable(var)
        scale, offset = 1.0, 0.0
        decl = component.element.connectors.get(var)
        if info.type == "Real" and decl is not None and decl.unit and info.unit_name and \
                decl.unit != info.unit_name:
            from ..ssp.units import conversion
            from .plan import SI_UNITS, _lookup_unit

            target = _lookup_unit(decl.unit, self.structure, component.model) or SI_UNITS.get(decl.unit)
            scale, offset = conversion(info.unit, target, info.unit_name, decl.unit)
        return component.name, info.name, scale, offset

    def _record_column(self, name: str) -> tuple[str, Unit | None, str]:
        """(unit name or "", its definition or None, description) of a record name's values."""
        from .plan import _lookup_unit

        if name in self.plan.outputs:
            link = next(lk for lk in self.plan.links
                        if lk.target.component is None and lk.target.variable == name)
            component = self.plan.components[link.source.component]
            declared = self.plan.outputs[name].unit
            source = component.model.variables.get(link.source.variable)
            unit_name = declared or (source.unit_name if link.identity and source is not None else None)
            description = f"system output (from {component.name}.{link.source.variable})"
        else:
            component_name, var = self._split(name)
            component = self.plan.components[component_name]
            info = component.variable(var)
            decl = component.element.connectors.get(var)
            unit_name = decl.unit if decl is not None and decl.unit else info.unit_name
            description = _description(component.model, info.name)
        if not unit_name:
            return "", None, description
        return unit_name, _lookup_unit(unit_name, self.structure, component.model), description

    def _split(self, name: str) -> tuple[str, str]:
        """'Component.variable' -> (component, variable): the longest component path that prefixes the name
        (a variable name may hold dots: 'Plant.der(x)', 'Sub.Unit.a.b'); ('', name) if none does."""
        for component in sorted(self.plan.components, key=len, reverse=True):
            if name.startswith(component + "."):
                return component, name[len(component) + 1 :]
        return name.rpartition(".")[0], name.rpartition(".")[2]

    def start_values(self, values: Mapping[str, object], origin: str = "--start"
                     ) -> dict[str, dict[str, object]]:
        """{component: {FMU variable: value}} for `run(start_values=...)` from {'Component.variable': value}
        (a connector name or the FMU's variable name; or a system parameter connector's name, 'Sub.gain':
        the parameters it feeds get the value; a text is read strictly as the variable's type:
        a Real a finite number, an Integer or Enumeration a whole number, a Boolean true/false/1/0).
        Refuses an unknown name or a value of the wrong type, naming it."""
        out: dict[str, dict[str, object]] = {}
        for name, value in values.items():
            fed = [lk for lk in self.plan.links if lk.parameter and lk.source.component is None
                   and lk.source.variable == name]
            if fed:  # a system parameter connector: the value (in its unit) to every parameter it feeds
                for link in fed:
                    typed = _typed_value(link.type, value, f"{origin} {name}")
                    out.setdefault(link.target.component, {})[link.target.variable] = (
                        link.scale * typed + link.offset if link.type == "Real" else typed)
                continue
            component_name, variable = self._split(name)
            component = self.plan.components.get(component_name)
            info = component.variable(variable) if component is not None else None
            if info is None:
                raise CosimError(f"{origin} {name}: no unit variable of that name (units: "
                                 f"{', '.join(self.plan.components)})")
            if info.causality not in ("parameter", "input") and (info.start is None
                                                                 or info.variability == "constant"):
                raise CosimError(f"{origin} {name}: '{component_name}.{info.name}' is {info.causality} "
                                 "without a start value to set")
            out.setdefault(component_name, {})[info.name] = _typed_value(info.type, value, f"{origin} {name}")
        return out

    def parameters_file(self, path: str | Path) -> dict[str, dict[str, object]]:
        """{component: {FMU variable: value}} from a parameter values file (.ssv) for the top system: names
        'Component.variable' (SSP names), Real values converted from their unit to the variable's."""
        values: dict[str, object] = {}
        units: dict[str, str | None] = {}
        for p in read_ssv(Path(path)):
            values[p.name], units[p.name] = p.value, p.unit
        out = self.start_values(values, origin=str(path) + ":")
        connectors = {lk.source.variable for lk in self.plan.links
                      if lk.parameter and lk.source.component is None}
        for name, unit in units.items():
            if name in connectors:
                continue  # a system parameter connector's value: taken in its connector's unit
            component_name, variable = self._split(name)
            component = self.plan.components[component_name]
            info = component.variable(variable)
            if info.type == "Real" and unit and info.unit_name and unit != info.unit_name:
                try:
                    scale, offset = conversion(_lookup_unit(unit, self.structure, component.model), info.unit,
                                               unit, info.unit_name)
                except UnitError as exc:
                    raise CosimError(f"{path}: parameter '{name}': {exc}") from None
                out[component_name][info.name] = scale * out[component_name][info.name] + offset
        return out

    # -- running --------------------------------------------------------------------------------
    def run(
        self,
        stop_time: float | None = None,
        inputs: Mapping[str, float | Callable | Signal] | None = None,
        record: Sequence[str] | Mapping[str, str] | None = None,
        record_interval: float | None = None,
        out: str | Path | None = None,
        algorithm: str = "gauss-seidel",
        start_values: Mapping[str, Mapping[str, object]] | None = None,
        logging: bool = False,
        observers: Iterable[Observer] = (),
        manipulators: Iterable[Manipulator] = (),
        start_time: float | None = None,
        keep_data: bool = True,
        kernel: str | None = None,
    ) -> Result:
        """Simulate from the start time to `stop_time` [s] (default: the DefaultExperiment's).

        `inputs`: signals for the system's input connectors; `record`: names (default: the system's
        outputs), or {column: name} for columns (and `Result.data` fields) named otherwise;
        `record_interval` [s] (default: the base step); `out`: CSV path streamed while it runs (its
        JSON says "complete" at the end, "incomplete" with the error if the run fails);
        `start_values`: {component: {variable: value}} applied before initialization; `observers` and
        `manipulators`: called by the master after the recording and the inputs
        (`cosim.master.observers`, `cosim.master.manipulators`); `start_time` [s]: in place of the
        system's (DefaultExperiment startTime); `keep_data=False`: the rows only go to `out` (needed),
        none stay in memory (`Result.data` empty, `Result.rows` and `last_time` say what was written).
        `kernel`: "c" (the C stepping kernel, `cosim.master.kernel`; refused where it cannot run) or
        "python" (the Python loop, the reference); None: $COSIM_KERNEL if set, else "c" where it loads
        (a warning naming why not) and "python" for custom observers or manipulators. Both give the same
        values, rows and calls, bit for bit; `Result.kernel` says which ran.
        """
        plan = self.plan if start_time is None else self._started_at(start_time)
        stop_ns, interval_ns = self._run_times(plan, stop_time, record_interval)
        self._check_input_names(inputs)
        names = list(record) if record else list(plan.outputs)
        recorded = [record[n] for n in names] if isinstance(record, Mapping) else names
        sources = [self._resolve_record(n) for n in recorded]
        if self._workdir is None:
            raise CosimError("the system is closed")
        system_inputs = SystemInputs(plan, {k: as_signal(v) for k, v in (inputs or {}).items()})
        instances: dict[str, FmuInstance] = {}
        columns = [self._record_column(n) for n in recorded] if out is not None else None
        recorder = Recorder(names, Path(out) if out is not None else None,
                            units=[c[:2] for c in columns] if columns else None,
                            descriptions=[c[2] for c in columns] if columns else None, keep=keep_data)
        recording = TimeSeriesObserver(recorder.write, sources, plan.start_ns, interval_ns, stop_ns,
                                       write_rows=recorder.write_rows, streamed=recorder.path is not None)
        completed, failed_component, error = False, None, None
        try:
            for name, component in plan.components.items():
                instances[name] = self._instance(name, component.model, logging)
            master = Master(plan, instances, algorithm, observers=[recording, *observers],
                            manipulators=[system_inputs, *manipulators])
            chosen = choose_kernel(kernel, master, stop_ns)
            master.initialize({k: dict(v) for k, v in (start_values or {}).items()})
            start = clock.perf_counter()
            master.run(stop_ns, chosen)
            wall = clock.perf_counter() - start
            completed = True
        except SimulationError as exc:
            failed_component, error = exc.unit, str(exc)
            raise
        except BaseException as exc:
            error = " ".join(str(exc).split()) or type(exc).__name__
            raise
        finally:
            data = recorder.close(error)
            self._after_run(instances, completed, failed_component, logging)
        return Result(data, recorder.path, wall, master.steps, recorder.count, recorder.last_time, chosen)

    def _started_at(self, start_time: float) -> Plan:
        """The plan with another start time [s] (checked again: a shorter last step)."""
        checked_time(start_time, "start time")
        start_ns = round(start_time * NS_PER_S)
        if not math.isfinite(start_time) or abs(start_ns - start_time * NS_PER_S) > 1e-3:
            raise CosimError(f"start time {start_time!r} s is not a whole number of nanoseconds")
        plan = dataclasses.replace(self.plan, start_ns=start_ns)
        problems = _Collector()
        _check_capabilities(plan.components, start_ns, plan.stop_ns, problems)
        if problems.problems:
            raise InterfaceError(f"{self.structure.path}: start time {start_time:g} s", problems.problems)
        return plan

    def _run_times(self, plan: Plan, stop_time: float | None, record_interval: float | None
                   ) -> tuple[int, int]:
        """(stop time, record interval) [ns] of a run, checked against the plan's start and base step."""
        stop = stop_time if stop_time is not None else (plan.stop_ns / NS_PER_S if plan.stop_ns else None)
        if stop is None:
            raise CosimError("no stop time: give stop_time (the system has no DefaultExperiment stopTime)")
        checked_time(stop, "stop time")
        if record_interval is not None:
            checked_time(record_interval, "record interval", step=True)
        stop_ns = round(stop * NS_PER_S)
        if stop_ns <= plan.start_ns:
            raise CosimError(f"stop time {stop} s is not after the start time {plan.start_ns / NS_PER_S} s")
        interval_ns = round(record_interval * NS_PER_S) if record_interval is not None else plan.base_ns
        if interval_ns <= 0 or interval_ns % plan.base_ns:
            raise CosimError(
                f"record interval {record_interval} s is not a multiple of the base step "
                f"{plan.base_ns / NS_PER_S:g} s"
            )
        return stop_ns, interval_ns

    def _check_input_names(self, inputs: Mapping[str, object] | None) -> None:
        unknown_inputs = sorted(set(inputs or {}) - set(self.plan.inputs))
        if unknown_inputs:
            raise CosimError(
                f"unknown system input(s) {', '.join(unknown_inputs)}; the system has "
                f"{', '.join(self.plan.inputs) or 'none'}"
            )

    # -- instance reuse ---------------------------------------------------------------------------
    def _instance(self, name: str, model: FmuModel, logging: bool) -> FmuInstance:
        """A kept instance of component `name` after fmi2Reset, else a new one."""
        kept, kept_logging = self._kept.pop(name, (None, logging))
        if kept is not None and kept_logging == logging:
            try:
                kept.call("reset", self.plan.start_ns / NS_PER_S)
            except SimulationError:
                kept.free()
            else:
                kept.initialized = False
                kept.log.clear()  # error lines of this run name only this run's messages
                return kept
        elif kept is not None:
            kept.free()
        return FmuInstance(model, name, logging)

    def _after_run(
        self, instances: dict[str, FmuInstance], completed: bool, failed: str | None, logging: bool
    ) -> None:
        """Free the run's instances, or with reuse keep the healthy ones: after a successful run all
        (terminated), after a component's failure the others (reset at the next run)."""
        if not self.reuse_instances or (not completed and failed not in instances):
            for instance in instances.values():
                instance.free()
            return
        for name, instance in instances.items():
            if name == failed or instance.fatal or (completed and not _terminated(instance)):
                instance.free()
            else:
                self._kept[name] = (instance, logging)

    def _free_kept(self) -> None:
        kept, self._kept = self._kept, {}
        for instance, _ in kept.values():
            instance.free()


def _terminated(instance: FmuInstance) -> bool:
    """fmi2Terminate an instance after its successful run, to keep it; False if that failed."""
    try:
        instance.call("terminate", 0.0)
    except SimulationError:
        return False
    instance.initialized = False
    return True


def _description(model: FmuModel, variable: str) -> str:
    """The description of an FMU variable in its model description ("" if none)."""
    found = next((v for v in model.description.modelVariables if v.name == variable), None)
    return (found.description or "") if found is not None else ""


_WHOLE = re.compile(r"[+-]?[0-9]+")


def _typed_value(kind: str, value: object, what: str) -> object:
    """`value` (a number or a text) as a value of FMI type `kind`, strictly: 1.5 is no Integer, "1" and
    "true" are a true Boolean, "0" and "false" a false one."""
    if kind == "String":
        return str(value)
    if isinstance(value, str):
        text = value.strip()
        if kind == "Boolean":
            if text in ("true", "1"):
                return True
            if text in ("false", "0"):
                return False
            raise CosimError(f"{what}: '{value}' is not a Boolean (true, false, 1 or 0)")
        if kind in ("Integer", "Enumeration"):
            if not _WHOLE.fullmatch(text):
                raise CosimError(f"{what}: '{value}' is not an {kind} (a whole number)")
            return int(text)
        try:
            number = float(text)
        except ValueError:
            raise CosimError(f"{what}: '{value}' is not a number") from None
        if not math.isfinite(number):
            raise CosimError(f"{what}: '{value}' is not a finite number")
        return number
    if kind == "Boolean":
        if isinstance(value, bool) or value in (0, 1):
            return bool(value)
        raise CosimError(f"{what}: {value!r} is not a Boolean")
    if kind in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not float(value).is_integer():
            raise CosimError(f"{what}: {value!r} is not an {kind} (a whole number)")
        return int(value)
    number = float(value)
    if not math.isfinite(number):
        raise CosimError(f"{what}: {value!r} is not a finite number")
    return number
