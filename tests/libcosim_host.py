"""libcosim (Open Simulation Platform, through libcosimpy) as a third-party judge of a co-simulation,
and a plain fmpy FMU2Slave loop that reproduces libcosim's fixed-step (Jacobi) ordering exactly.

Both runners take the same arguments and return the same thing:

- ``fmus``: instance name -> FMU path (the instances are created in this order);
- ``connections``: ``(src_instance, src_output, dst_instance, dst_input)``;
- ``start_values``: ``(instance, variable) -> value`` (parameters and unconnected inputs alike);
- ``step``, ``stop``: communication step and stop time in seconds (libcosim's clock is integer
  nanoseconds: ``stop`` must be a whole number of steps);
- ``record``: ``(instance, variable)`` pairs to sample at t = 0 (after initialization) and after every step.

The result maps ``"time"`` (seconds, from integer nanoseconds) and ``"instance.variable"`` to arrays of
``round(stop / step) + 1`` samples. `run_libcosim` and `time_libcosim(_run)` run libcosim in a child Python
(see `_isolated`); `run_fmpy_jacobi` runs in this process. libcosimpy is imported only in the child
(its native library may not load on this machine: tests/conftest.py's `hosts` mark).

libcosim's ordering (libcosim 0.11 behind libcosimc 0.11.2 in libcosimpy 0.0.6; read in its
``fixed_step_algorithm.cpp`` and ``slave_simulator.cpp`` and confirmed by tracing our slaves' calls):

1. instantiated: each instance gets its non-input start values (``setReal``...);
2. each: ``setupExperiment(0)``, ``enterInitializationMode``, ``getReal(outputs)``; no transfer;
3. N times, N = number of instances: each sets its pending values (all start values again in the first
   pass, then the transferred inputs) and gets its outputs; then every connection is transferred;
4. each: set pending inputs, ``exitInitializationMode``, get outputs; transfer (sample at step 0);
5. step k: each sets pending inputs, ``doStep(t_k, t_{k+1} - t_k)`` with ``t_k = k * step_ns / 1e9``,
   gets outputs; only after all instances stepped is every connection transferred (Jacobi).

Instances never see each other's values within a phase, so the order of instances in a phase does not
matter (libcosim's is an unordered map's). Connected inputs are set at every exchange even if unchanged.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from child_process import run_isolated, serve_child
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

Var = tuple[str, str]
Connection = tuple[str, str, str, str]
Value = float | int | bool
Result = dict[str, np.ndarray]


def _grid(step: float, stop: float) -> tuple[int, int]:
    """(step in integer nanoseconds, number of steps); refuse a stop time off the step grid."""
    step_ns = round(step * 1e9)
    n = round(stop / step)
    if step_ns <= 0 or n < 1 or abs(n * step_ns - stop * 1e9) > 1.0:
        raise ValueError(f"stop = {stop} s is not a positive whole number of {step} s steps")
    return step_ns, n


def _key(var: Var) -> str:
    return f"{var[0]}.{var[1]}"


# -- libcosim ------------------------------------------------------------------------------------

@dataclass
class _Execution:
    """A libcosim execution, loaded and wired, not yet initialized."""

    execution: Any  # CosimExecution
    slaves: list  # CosimLocalSlave, kept alive with the execution
    observer: Any  # CosimObserver or None
    index: dict[str, int]
    refs: dict[str, dict[str, tuple[int, Any]]]  # variable -> (reference, CosimVariableType)
    step_ns: int
    steps: int

    def simulate(self) -> None:
        if not self.execution.simulate_until(self.steps * self.step_ns):
            raise RuntimeError(f"libcosim: simulation failed: {self.execution.status()}")


def _check(ok: bool | int, what: str) -> None:
    from libcosimpy._internal import get_last_error_message

    if ok is False or (not isinstance(ok, bool) and ok != 0):
        raise RuntimeError(f"libcosim: {what}: {get_last_error_message()}")


def _variables(execution: Any, index: int) -> dict[str, tuple[int, Any]]:
    from libcosimpy.CosimEnums import CosimVariableType

    return {v.name.decode(): (v.reference, CosimVariableType(v.type))
            for v in execution.slave_variables(index)}


def _load(fmus: Mapping[str, Path], connections: Iterable[Connection], start_values: Mapping[Var, Value],
          step: float, stop: float, record: Iterable[Var]) -> _Execution:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    step_ns, steps = _grid(step, stop)
    execution = CosimExecution.from_step_size(step_ns)
    slaves, index, refs = [], {}, {}
    for name, path in fmus.items():
        slaves.append(CosimLocalSlave(fmu_path=str(path), instance_name=name))
        index[name] = execution.add_local_slave(slaves[-1])
        _check(index[name] >= 0, f"cannot load {path}")
        refs[name] = _variables(execution, index[name])
    connect = {CosimVariableType.REAL: execution.connect_real_variables,
               CosimVariableType.INTEGER: execution.connect_integer_variables,
               CosimVariableType.BOOLEAN: execution.connect_boolean_variables}
    for src, src_var, dst, dst_var in connections:
        ref, kind = refs[src][src_var]
        _check(connect[kind](index[src], ref, index[dst], refs[dst][dst_var][0]),
               f"cannot connect {src}.{src_var} -> {dst}.{dst_var}")
    return _observe(_Execution(execution, slaves, None, index, refs, step_ns, steps), start_values, record)


def _load_ssp(directory: Path, start_values: Mapping[Var, Value], step: float, stop: float,
              record: Iterable[Var]) -> _Execution:
    """libcosim's own SSP reader on a folder holding SystemStructure.ssd (and its FMUs)."""
    from libcosimpy.CosimExecution import CosimExecution

    step_ns, steps = _grid(step, stop)
    execution = CosimExecution.from_ssp_file(str(directory), step_size=step_ns)
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    refs = {name: _variables(execution, i) for name, i in index.items()}
    return _observe(_Execution(execution, [], None, index, refs, step_ns, steps), start_values, record)


def _observe(run: _Execution, start_values: Mapping[Var, Value], record: Iterable[Var]) -> _Execution:
    """Set the initial values and record the variables (time series) of a loaded execution."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    execution, index, refs = run.execution, run.index, run.refs
    initial = {CosimVariableType.REAL: execution.real_initial_value,
               CosimVariableType.INTEGER: execution.integer_initial_value,
               CosimVariableType.BOOLEAN: execution.boolean_initial_value}
    for (name, var), value in start_values.items():
        ref, kind = refs[name][var]
        _check(initial[kind](index[name], ref, value), f"cannot set {name}.{var} = {value}")
    run.observer = CosimObserver.create_time_series()
    _check(execution.add_observer(run.observer), "cannot add the time-series observer")
    for name, var in record:
        ref, kind = refs[name][var]
        _check(run.observer.start_time_series(index[name], ref, kind), f"cannot record {name}.{var}")
    return run


def _samples(run: _Execution, name: str, var: str) -> tuple[np.ndarray, np.ndarray]:
    """(time points in ns, values) of steps 0..n from the time-series observer.

    libcosimpy 0.0.6 trims a sample list by counting step numbers equal to 0, so a list that starts at
    step 0 loses its last sample: step 0 is read alone (a list of 2 trimmed to 1), the rest from step 1.
    """
    from libcosimpy.CosimEnums import CosimVariableType

    ref, kind = run.refs[name][var]
    read = (run.observer.time_series_real_samples if kind is CosimVariableType.REAL
            else run.observer.time_series_integer_samples)
    t0, s0, v0 = read(run.index[name], ref, 0, 2)
    t1, s1, v1 = read(run.index[name], ref, 1, run.steps)
    steps = [s0[0], *s1]
    if steps != list(range(run.steps + 1)):
        raise RuntimeError(f"libcosim: {name}.{var}: recorded steps {steps[:3]}... are not 0..{run.steps}")
    return np.array([t0[0], *t1], dtype=np.int64), np.array([v0[0], *v1], dtype=float)


def _run_here(fmus: Mapping[str, Path], connections: Sequence[Connection],
              start_values: Mapping[Var, Value], step: float, stop: float, record: Sequence[Var]) -> Result:
    return _results(_load(fmus, connections, start_values, step, stop, record), record)


def _run_ssp_here(directory: Path, start_values: Mapping[Var, Value], step: float, stop: float,
                  record: Sequence[Var]) -> Result:
    return _results(_load_ssp(directory, start_values, step, stop, record), record)


def _results(run: _Execution, record: Sequence[Var]) -> Result:
    run.simulate()
    result: Result = {"time": np.arange(run.steps + 1) * run.step_ns / 1e9}
    for var in record:
        times, result[_key(var)] = _samples(run, *var)
        result["time"] = times / 1e9
    return result


def _time_here(fmus: Mapping[str, Path], connections: Sequence[Connection],
               start_values: Mapping[Var, Value], step: float, stop: float,
               record: Sequence[Var]) -> tuple[float, Result]:
    run = _load(fmus, connections, start_values, step, stop, record)
    begin = time.perf_counter()
    run.simulate()
    seconds = time.perf_counter() - begin
    result: Result = {"time": np.arange(run.steps + 1) * run.step_ns / 1e9}
    for var in record:
        times, result[_key(var)] = _samples(run, *var)
        result["time"] = times / 1e9
    return seconds, result


def _isolated(function: str, *args: object) -> Any:
    """`function(*args)` of this module in a child Python (`child_process.run_isolated`): a crash or an
    abort of libcosim or an FMU, even at exit, cannot end the test process."""
    return run_isolated(__file__, "libcosim", function, *args)


def run_libcosim(fmus: Mapping[str, Path], connections: Sequence[Connection],
                 start_values: Mapping[Var, Value], step: float, stop: float,
                 record: Sequence[Var]) -> Result:
    """Run the system in libcosim's fixed-step algorithm (CosimExecution.from_step_size) to `stop`."""
    return _isolated("_run_here", dict(fmus), list(connections), dict(start_values), step, stop, list(record))


def run_libcosim_ssp(directory: Path, start_values: Mapping[Var, Value], step: float, stop: float,
                     record: Sequence[Var]) -> Result:
    """Run a system from an SSD in libcosim's own SSP reader (CosimExecution.from_ssp_file)."""
    return _isolated("_run_ssp_here", Path(directory), dict(start_values), step, stop, list(record))


def time_libcosim_run(fmus: Mapping[str, Path], connections: Sequence[Connection],
                      start_values: Mapping[Var, Value], step: float, stop: float,
                      record: Sequence[Var]) -> tuple[float, Result]:
    """(wall seconds of libcosim's `simulate_until(stop)`, the recorded samples of that timed run, as
    `run_libcosim` returns them): initialization and stepping are timed, not the FMU loading."""
    return _isolated("_time_here", dict(fmus), list(connections), dict(start_values), step, stop,
                     list(record))


def time_libcosim(fmus: Mapping[str, Path], connections: Sequence[Connection],
                  start_values: Mapping[Var, Value], step: float, stop: float,
                  record: Sequence[Var] = ()) -> float:
    """Wall seconds of libcosim's `simulate_until(stop)`: initialization and stepping, not the FMU loading."""
    return time_libcosim_run(fmus, connections, start_values, step, stop, record)[0]


# -- fmpy ----------------------------------------------------------------------------------------

class _Instance:
    """One FMU2Slave, addressed by variable name; values are set grouped by type, in the given order."""

    def __init__(self, path: Path, name: str):
        md = read_model_description(str(path))
        self.variables = {v.name: v for v in md.modelVariables}
        self.unzip_dir = extract(str(path))
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip_dir,
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate()

    def set(self, values: Mapping[str, Value]) -> None:
        for kind, setter, cast in (("Real", self.slave.setReal, float),
                                   ("Integer", self.slave.setInteger, int),
                                   ("Boolean", self.slave.setBoolean, bool)):
            chosen = [(self.variables[n].valueReference, cast(v)) for n, v in values.items()
                      if self.variables[n].type == kind]
            if chosen:
                setter([vr for vr, _ in chosen], [v for _, v in chosen])

    def get(self, names: Sequence[str]) -> dict[str, Value]:
        values: dict[str, Value] = {}
        for kind, getter in (("Real", self.slave.getReal), ("Integer", self.slave.getInteger),
                             ("Boolean", self.slave.getBoolean)):
            chosen = [n for n in names if self.variables[n].type == kind]
            if chosen:
                refs = [self.variables[n].valueReference for n in chosen]
                values.update(zip(chosen, getter(refs), strict=True))
        return values


def run_fmpy_jacobi(fmus: Mapping[str, Path], connections: Sequence[Connection],
                    start_values: Mapping[Var, Value], step: float, stop: float,
                    record: Sequence[Var]) -> Result:
    """The same run as `run_libcosim`, by hand on fmpy's FMU2Slave, in libcosim's ordering (module doc)."""
    step_ns, steps = _grid(step, stop)
    instances: dict[str, _Instance] = {}
    try:
        for name, path in fmus.items():
            instances[name] = _Instance(path, name)
        exposed: dict[str, list[str]] = {name: [] for name in fmus}  # what libcosim reads back
        for name, var in [(c[0], c[1]) for c in connections] + list(record):
            if var not in exposed[name]:
                exposed[name].append(var)
        pending: dict[str, dict[str, Value]] = {name: {} for name in fmus}  # set at the next exchange
        for (name, var), value in start_values.items():
            pending[name][var] = value
        outputs: dict[str, dict[str, Value]] = {}

        def exchange(call: Callable[[FMU2Slave], object]) -> None:
            for name, inst in instances.items():
                inst.set(pending[name])
                pending[name] = {}
                call(inst.slave)
                outputs[name] = inst.get(exposed[name])
            for src, src_var, dst, dst_var in connections:
                pending[dst][dst_var] = outputs[src][src_var]

        for name, inst in instances.items():  # 1. instantiated: non-input start values
            inst.set({v: x for v, x in pending[name].items() if inst.variables[v].causality != "input"
                      and inst.variables[v].variability != "constant"})
        for name, inst in instances.items():  # 2. setup, no transfer
            inst.slave.setupExperiment(startTime=0.0)
            inst.slave.enterInitializationMode()
            outputs[name] = inst.get(exposed[name])
        for _ in range(len(instances)):  # 3. N initialization iterations
            exchange(lambda slave: None)
        exchange(lambda slave: slave.exitInitializationMode())  # 4.
        rows = [[outputs[name][var] for name, var in record]]
        for k in range(steps):  # 5. Jacobi steps on libcosim's time grid
            t, t_next = k * step_ns / 1e9, (k + 1) * step_ns / 1e9
            exchange(lambda slave, t=t, h=t_next - t: slave.doStep(currentCommunicationPoint=t,
                                                                   communicationStepSize=h))
            rows.append([outputs[name][var] for name, var in record])
        for inst in instances.values():
            inst.slave.terminate()
    finally:
        for inst in instances.values():
            inst.slave.freeInstance()
            shutil.rmtree(inst.unzip_dir, ignore_errors=True)
    data = np.array(rows, dtype=float).reshape(steps + 1, len(record))
    result: Result = {"time": np.arange(steps + 1) * step_ns / 1e9}
    result.update({_key(var): data[:, i] for i, var in enumerate(record)})
    return result


def run_c_loop_libcosim(fmu_dir: Path) -> Result:
    """`clutch-fmu bench`'s way g (the all-C clutch loop in libcosim, every base step recorded:
    `clutch_fmu.studies.bench_c.libcosim_trajectory`) in a child Python."""
    return _isolated("_c_loop_here", Path(fmu_dir))


def _c_loop_here(fmu_dir: Path) -> Result:
    from clutch_fmu.studies.bench_c import libcosim_trajectory

    return libcosim_trajectory(fmu_dir)


if __name__ == "__main__":  # the child of `_isolated`
    serve_child(globals())
