"""Ecos (ecospy 0.7.2, the "easy co-simulation" engine) as a third-party judge of a co-simulation.

`run_ecos` takes the same arguments as `libcosim_host.run_libcosim` and returns the same thing:

- ``fmus``: instance name -> FMU path (the models are added in this order);
- ``connections``: ``(src_instance, src_output, dst_instance, dst_input)`` (Real, Integer or Boolean);
- ``start_values``: ``(instance, variable) -> value`` (parameters and unconnected inputs alike);
- ``step``, ``stop``: the fixed step and the stop time in seconds (a whole number of steps);
- ``record``: ``(instance, variable)`` pairs sampled at t = 0 (after initialization) and after every step.

The result maps ``"time"`` (seconds: Ecos's clock, a float sum of steps) and ``"instance.variable"`` to
arrays of ``round(stop / step) + 1`` samples. Ecos runs in a child Python that leaves with os._exit (see
`_isolated`), so a crash in it cannot end the test process.

The ecospy API used: ``EcosSimulationStructure()`` with ``add_model(name, path)`` and
``make_real_connection("a::y", "b::x")`` (``make_int_connection``, ``make_bool_connection``; variables
are named ``instance::variable``); ``EcosSimulation(structure=..., step_size=...)`` (it instantiates the
FMUs); ``set_real``/``set_integer``/``set_bool`` (queued, applied at the next exchange), ``init(0.0)``,
``step(1)`` (returns the new time), ``get_real``/``get_integer``/``get_bool``, ``terminate``, ``free``.
(``add_parameter_set(name, {"instance::variable": value})`` on the structure plus ``init(0.0, name)``
is the other way to give start values: set right after enterInitializationMode; ``set_*`` before
``init`` is applied in the first sweep, also in initialization mode.)

Ecos's ordering (ecos 0.7.2; traced with a pythonfmu FMU that logs every FMI call, and the same as the
``simulation.cpp``/``fixed_step_algorithm.cpp`` of ecos on GitHub):

1. ``EcosSimulation(...)``: each model is instantiated (with its FMU path as the instanceName);
2. ``init``: each: ``setupExperiment``, ``enterInitializationMode``; then N sweeps, N = number of
   instances: each sets its pending values (the start values in the first sweep) and gets its
   outputs, then every connection is transferred; then each: ``exitInitializationMode``, get
   outputs; transfer; each: set pending inputs, get outputs (the state sampled at t = 0);
3. ``step``: each (in parallel, on TBB threads): set pending inputs, ``doStep(t, h)``, get outputs;
   only after all instances stepped is every connection transferred (Jacobi), and each sets its
   inputs and gets its outputs again (so a direct-feedthrough output read after a step already
   reflects the new inputs). t is the float sum of the steps, not ``k * h``.

So Ecos's fixed-step algorithm is Jacobi with libcosim's initialization: on the clutch loop it equals
libcosim and our master's ``algorithm="jacobi"`` (tests/cosim_conformance/test_hosts.py). Ecos 0.7.2
does not check the
status fmi2DoStep returns: an FMU's fmi2Error only shows as its log message (at debug level), and the
simulation steps on (cosim.conformance.hosts looks for these messages).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from child_process import run_isolated, serve_child

Var = tuple[str, str]
Connection = tuple[str, str, str, str]
Value = float | int | bool
Result = dict[str, np.ndarray]


def _kinds(fmus: Mapping[str, Path]) -> dict[str, dict[str, str]]:
    from fmpy import read_model_description

    kinds = {}
    for name, path in fmus.items():
        md = read_model_description(str(path), validate=False)
        kinds[name] = {v.name: "Integer" if v.type == "Enumeration" else v.type for v in md.modelVariables}
    return kinds


def _run_here(fmus: Mapping[str, Path], connections: Sequence[Connection],
              start_values: Mapping[Var, Value], step: float, stop: float, record: Sequence[Var]) -> Result:
    from ecospy import EcosSimulation, EcosSimulationStructure

    steps = round(stop / step)
    if steps < 1 or abs(steps * step - stop) > 1e-9 * step:
        raise ValueError(f"stop = {stop} s is not a positive whole number of {step} s steps")
    kinds = _kinds(fmus)
    structure = EcosSimulationStructure()
    for name, path in fmus.items():
        structure.add_model(name, str(path))
    for src, src_var, dst, dst_var in connections:
        connect = {"Real": structure.make_real_connection, "Integer": structure.make_int_connection,
                   "Boolean": structure.make_bool_connection}[kinds[src][src_var]]
        connect(f"{src}::{src_var}", f"{dst}::{dst_var}")
    sim = EcosSimulation(structure=structure, step_size=step)
    try:
        return _simulate(sim, kinds, start_values, steps, record)
    finally:
        structure.free()


def _simulate(sim, kinds: Mapping[str, Mapping[str, str]], start_values: Mapping[Var, Value], steps: int,
              record: Sequence[Var]) -> Result:
    """Set start values, initialize, step `steps` times recording `record` after each; free."""
    from ecospy import EcosLib

    for (name, var), value in start_values.items():
        {"Real": sim.set_real, "Integer": sim.set_integer, "Boolean": sim.set_bool}[kinds[name][var]](
            f"{name}::{var}", value)
    getters = [({"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool}[kinds[n][v]],
                f"{n}::{v}") for n, v in record]
    if not sim.init(0.0):
        raise RuntimeError(f"ecos: init failed: {EcosLib.get_last_error()}")
    times, rows = [sim.get_time()], [[get(key) for get, key in getters]]
    for _ in range(steps):
        times.append(sim.step(1))
        rows.append([get(key) for get, key in getters])
    sim.terminate()
    sim.free()
    data = np.array(rows, dtype=float).reshape(steps + 1, len(record))
    result: Result = {"time": np.array(times)}
    result.update({f"{n}.{v}": data[:, i] for i, (n, v) in enumerate(record)})
    return result


def _run_ssp_here(ssd: Path, fmus: Mapping[str, Path], start_values: Mapping[Var, Value], step: float,
                  stop: float, record: Sequence[Var]) -> Result:
    from ecospy import EcosSimulation

    sim = EcosSimulation(step_size=step, ssp_path=str(ssd))
    return _simulate(sim, _kinds(fmus), start_values, round(stop / step), record)


def run_ecos_ssp(ssd: Path, fmus: Mapping[str, Path], start_values: Mapping[Var, Value], step: float,
                 stop: float, record: Sequence[Var]) -> Result:
    """Run a system from an SSD (or .ssp) in Ecos's own SSP reader; `fmus` names the instances' FMUs
    (for the variables' types), in a child process."""
    return _isolated("_run_ssp_here", Path(ssd), {k: Path(v) for k, v in fmus.items()}, dict(start_values),
                     step, stop, list(record))


def _isolated(function: str, *args: object) -> Any:
    """`function(*args)` of this module in a child Python (`child_process.run_isolated`): a crash or an
    abort of ecos or an FMU, even at exit, cannot end the test process."""
    return run_isolated(__file__, "ecos", function, *args)


def run_ecos(fmus: Mapping[str, Path], connections: Sequence[Connection],
             start_values: Mapping[Var, Value], step: float, stop: float, record: Sequence[Var]) -> Result:
    """Run the system in Ecos's fixed-step algorithm to `stop` (in a child process)."""
    return _isolated("_run_here", {k: Path(v) for k, v in fmus.items()}, list(connections),
                     dict(start_values), step, stop, list(record))


if __name__ == "__main__":  # the child of `_isolated`
    serve_child(globals())
