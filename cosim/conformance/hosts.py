"""Third-party hosts judge one FMU: the same recorded inputs through fmpy, libcosim and Ecos.

    comparison = compare_hosts(fmu, {"u": [(0.0, 0.0), (0.05, 0.3)]}, ["position"], 1e-3, 0.2)
    comparison.unavailable   # host -> why it could not run ({} if all ran)
    comparison.differences   # host -> output -> max |host - fmpy| over the time grid
    comparison.agree()       # fmpy and every other host ran and agree to `TOLERANCE` (1e-9)

A library module, without a command of its own: a comparison needs what only a study of the FMU has,
the recorded inputs that excite it, the outputs worth comparing and the experiment, while the
conformance check (`cosim.conformance.check`) judges an FMU alone, from its files. Its caller is such
a study: tests/cosim_conformance/test_hosts.py runs the clutch loop's FMUs on the loop's recorded
signals through it.

Hosts (each in its own child Python, `python -m cosim.conformance.hosts --child HOST RESULT`, that
leaves with os._exit: a crash, an abort or a hang of one host is reported as the reason it could
not run, and the checker and the other hosts carry on):

- `fmpy`: a plain FMU2Slave loop, the reference;
- `libcosim` (libcosimpy, the Open Simulation Platform's library): a fixed-step execution of the one
  FMU, inputs through an override manipulator, outputs through a time-series observer;
- `ecos` (ecospy): an EcosSimulationStructure with the one model, an EcosSimulation of the step,
  inputs by `set_real`/`set_integer`/`set_bool`, outputs by `get_*` after each `step(1)`.

How every host drives the FMU (the same in all three):

- time grid: ``step_ns = round(step * 1e9)``, ``t_k = k * step_ns`` ns for k = 0..n, ``n = stop / step``
  (a whole number of steps, or ValueError);
- inputs are piecewise constant (sample and hold): the value of input x at t_k is that of the last
  recorded ``(t, value)`` with ``round(t * 1e9) <= t_k`` (before the first record: the first value). The
  table of these values is computed once, here, and handed to every host;
- `start_values` (parameters, or inputs that are not driven) and the inputs' values at t_0 are set
  before the FMU leaves initialization mode (fmpy: in initialization mode; libcosim: as initial values,
  which it sets in initialization mode, the non-input ones also right after instantiation; Ecos: queued
  by `set_*` before `init`, which applies them in initialization mode);
- before the step from t_k every input is set to its value at t_k, and held over [t_k, t_{k+1});
- outputs are sampled at t_0 (after initialization) and after every step, at t_1..t_n.

The results are aligned on the integer-nanosecond grid: each host reports its time points (fmpy and
libcosim count integer nanoseconds; Ecos keeps a float sum of steps, rounded here to the nanosecond),
and a grid point a host did not report is counted in `missing`. Ecos also passes that float sum to
fmi2DoStep as the communication point, so it may differ from ``k * step`` by rounding (far below 1 ns).

Known limits of the hosts: Ecos 0.7.2 does not check the status fmi2DoStep returns (it steps on after an
fmi2Error); its child logs at debug level and a logged fmi2Error/fmi2Discard/fmi2Fatal message of the
FMU marks Ecos as unable to run, but an error the FMU does not log goes unseen. libcosimpy 0.0.6's
time-series observer records Real and Integer variables only (a Boolean output: libcosim cannot run).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..fmi.description import model_description
from .child import exit_reason, run_module, stderr_summary

HOSTS = ("fmpy", "libcosim", "ecos")
REFERENCE = "fmpy"
TOLERANCE = 1e-9
CHILD_TIMEOUT = 300.0
PACKAGES = {"fmpy": "fmpy", "libcosim": "libcosimpy", "ecos": "ecospy"}
KINDS = ("Real", "Integer", "Boolean")
# Ecos 0.7.2 does not check the status of fmi2DoStep (nor fail on an error): it only logs the FMU's
# messages, at debug level, as "[<fmu path>] fmi2Error <message>". Its child logs at debug level and
# the parent looks for these lines.
ECOS_FMU_ERROR = re.compile(r"\] (fmi2Error|fmi2Fatal|fmi2Discard) ([^\n]*)")

Value = float | int | bool


@dataclass
class HostComparison:
    """What each host computed for the outputs on the grid `time` [s], and how far it is from fmpy's.

    `results[host][output]`: values on the grid (NaN where the host did not report the point);
    `differences[host][output]`: max |host - fmpy| over the points both reported (inf if one is NaN
    where the other is not), for every host but fmpy that ran; `missing[host]`: grid points it did not
    report; `unavailable[host]`: why a host could not run (not installed, failed, crashed, timed out).
    """

    fmu: Path
    outputs: list[str]
    time: np.ndarray
    results: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    differences: dict[str, dict[str, float]] = field(default_factory=dict)
    missing: dict[str, int] = field(default_factory=dict)
    unavailable: dict[str, str] = field(default_factory=dict)
    tolerance: float = TOLERANCE

    def max_difference(self, host: str) -> float:
        return max(self.differences.get(host, {}).values(), default=math.inf)

    def disagreeing(self, tolerance: float | None = None) -> dict[str, list[str]]:
        """host -> outputs it differs on by more than the tolerance (or with missing points)."""
        limit = self.tolerance if tolerance is None else tolerance
        bad: dict[str, list[str]] = {}
        for host, diffs in self.differences.items():
            outs = [o for o, d in diffs.items() if not d <= limit]
            if self.missing.get(host):
                outs = outs or list(diffs)
            if outs:
                bad[host] = outs
        return bad

    def agree(self, tolerance: float | None = None) -> bool:
        """fmpy and at least one other host ran, and every host that ran agrees with fmpy."""
        return REFERENCE in self.results and bool(self.differences) and not self.disagreeing(tolerance)

    def lines(self) -> list[str]:
        """One line per host: its maximum differences, or why it could not run."""
        out = []
        for host in HOSTS:
            if host in self.unavailable:
                out.append(f"{host}: could not run: {self.unavailable[host]}")
            elif host == REFERENCE and host in self.results:
                out.append(f"{host}: reference, {len(self.time)} time points")
            elif host in self.results and REFERENCE not in self.results:
                out.append(f"{host}: ran, but there is nothing to compare with ({REFERENCE} could not run)")
            elif host in self.differences:
                diffs = ", ".join(f"{o} {d:.3g}" for o, d in self.differences[host].items())
                verdict = "agrees" if host not in self.disagreeing() else "DIFFERS"
                gap = f", {self.missing[host]} time points missing" if self.missing.get(host) else ""
                out.append(f"{host}: max |{host} - fmpy|: {diffs}{gap}: {verdict} "
                           f"(tolerance {self.tolerance:g})")
        return out


# -- the parent: prepare, run the children, compare -------------------------------------------------

def _grid(step: float, stop: float) -> tuple[int, int]:
    step_ns = round(step * 1e9)
    n = round(stop / step) if step > 0 else 0
    if step_ns <= 0 or n < 1 or abs(n * step_ns - stop * 1e9) > 1.0:
        raise ValueError(f"stop = {stop} s is not a positive whole number of {step} s steps")
    return step_ns, n


def input_table(inputs: Mapping[str, Sequence[tuple[float, Value]]], step_ns: int, n: int
                ) -> list[dict[str, Value]]:
    """The value of every input at t_0 .. t_{n-1} (sample and hold on the integer-ns grid)."""
    table: list[dict[str, Value]] = [{} for _ in range(n)]
    for name, samples in inputs.items():
        samples = list(samples)
        if not samples:
            raise ValueError(f"input '{name}': no (time, value) samples")
        times = [round(float(t) * 1e9) for t, _ in samples]
        if any(b < a for a, b in zip(times, times[1:], strict=False)):
            raise ValueError(f"input '{name}': sample times are not non-decreasing")
        i = 0
        for k in range(n):
            while i + 1 < len(samples) and times[i + 1] <= k * step_ns:
                i += 1
            table[k][name] = samples[i][1]
    return table


def _kinds(fmu: Path, names: Iterable[str], inputs: Iterable[str]) -> dict[str, str]:
    md = model_description(fmu)
    if md.coSimulation is None:
        raise ValueError(f"{fmu}: not a co-simulation FMU")
    variables = {v.name: v for v in md.modelVariables}
    kinds = {}
    for name in names:
        v = variables.get(name)
        if v is None:
            raise ValueError(f"{fmu}: no variable '{name}'")
        kind = "Integer" if v.type == "Enumeration" else v.type
        if kind not in KINDS:
            raise ValueError(f"{fmu}: variable '{name}' is a {v.type}: only {', '.join(KINDS)} are compared")
        kinds[name] = kind
    for name in inputs:
        if variables[name].causality != "input":
            raise ValueError(f"{fmu}: '{name}' is not an input (causality {variables[name].causality})")
    return kinds


def _run_child(host: str, job: dict, timeout: float) -> tuple[dict | None, str]:
    """(result, "") or (None, why the host could not run)."""
    with tempfile.TemporaryDirectory(prefix=f"cosim-host-{host}-") as tmp:
        out = Path(tmp) / "result.json"
        child = run_module("cosim.conformance.hosts", ["--child", host, str(out)], timeout,
                           stdin=json.dumps(job).encode(), cwd=Path(tmp))
        if not out.is_file():
            tail = stderr_summary(child.stderr)
            return None, exit_reason(child.returncode, timeout) + (f" (stderr: {tail})" if tail else "")
        outcome = json.loads(out.read_text())
    if not outcome["ok"]:
        return None, outcome["error"]
    if host == "ecos":
        reported = ECOS_FMU_ERROR.search(child.stdout + "\n" + child.stderr)
        if reported:
            return None, (f"the FMU reported {reported[1]}: {reported[2].strip()} (Ecos logs an FMU's error "
                          "message and steps on: its results after it are not the FMU's)")
    return outcome["value"], ""


def compare_hosts(fmu: str | Path, inputs: Mapping[str, Sequence[tuple[float, Value]]] | None,
                  outputs: Sequence[str], step: float, stop: float, *,
                  start_values: Mapping[str, Value] | None = None, hosts: Sequence[str] = HOSTS,
                  timeout: float = CHILD_TIMEOUT, tolerance: float = TOLERANCE) -> HostComparison:
    """Run `fmu` on `inputs` (name -> recorded ``(t, value)`` pairs, piecewise constant) in each of
    `hosts` from 0 to `stop` at `step`, recording `outputs`; compare each host with fmpy (module doc).

    A host that cannot run (package missing, an error, a crash, no result within `timeout` seconds)
    is listed in `unavailable` with the reason; wrong arguments raise ValueError.
    """
    fmu = Path(fmu).resolve()
    if not fmu.is_file():
        raise ValueError(f"{fmu}: no such FMU")
    unknown = [h for h in hosts if h not in HOSTS]
    if unknown:
        raise ValueError(f"unknown host(s) {', '.join(unknown)}; known: {', '.join(HOSTS)}")
    if REFERENCE not in hosts:
        raise ValueError(f"the reference host '{REFERENCE}' must be among the hosts")
    inputs, start_values, outputs = dict(inputs or {}), dict(start_values or {}), list(outputs)
    if not outputs:
        raise ValueError("no outputs to compare")
    step_ns, n = _grid(step, stop)
    kinds = _kinds(fmu, [*inputs, *outputs, *start_values], inputs)
    job = {"fmu": str(fmu), "start": start_values, "table": input_table(inputs, step_ns, n),
           "outputs": outputs, "kinds": kinds, "step_ns": step_ns, "steps": n}
    with ThreadPoolExecutor(max_workers=len(hosts)) as pool:
        runs = dict(zip(hosts, pool.map(lambda h: _run_child(h, job, timeout), hosts), strict=True))

    grid = np.arange(n + 1, dtype=np.int64) * step_ns
    comparison = HostComparison(fmu, outputs, grid / 1e9, tolerance=tolerance)
    reported: dict[str, np.ndarray] = {}  # host -> which grid points it reported
    for host, (value, why) in runs.items():
        if value is None:
            comparison.unavailable[host] = why
            continue
        index = {int(t): i for i, t in enumerate(value["time_ns"])}
        rows = [index.get(int(t)) for t in grid]
        reported[host] = np.array([r is not None for r in rows])
        comparison.missing[host] = int((~reported[host]).sum())
        comparison.results[host] = {
            o: np.array([math.nan if r is None else value["values"][o][r] for r in rows], dtype=float)
            for o in outputs
        }
    reference = comparison.results.get(REFERENCE)
    if reference is None:
        return comparison
    for host, values in comparison.results.items():
        if host != REFERENCE:
            both = reported[host] & reported[REFERENCE]
            comparison.differences[host] = {o: _max_abs(values[o][both], reference[o][both]) for o in outputs}
    return comparison


def _max_abs(a: np.ndarray, b: np.ndarray) -> float:
    if a.size == 0:
        return math.inf
    both_nan = np.isnan(a) & np.isnan(b)
    diff = np.abs(a - b)
    diff[both_nan] = 0.0
    diff[np.isnan(diff)] = math.inf
    return float(diff.max())


# -- the children: one host each ------------------------------------------------------------------

def _cast(kind: str, value: Value) -> Value:
    return {"Real": float, "Integer": int, "Boolean": bool}[kind](value)


def host_fmpy(job: dict) -> dict:
    """fmpy's FMU2Slave: setupExperiment(0), enter initialization, start values and inputs at t_0,
    exit; then set inputs, doStep(t_k, t_{k+1} - t_k), get outputs."""
    from ..fmi.instance import Instance, InstantiateError, new_slave
    from ..ssp.archive import safe_extract

    fmu, kinds, step_ns = job["fmu"], job["kinds"], job["step_ns"]
    md = model_description(Path(fmu))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = safe_extract(Path(fmu), Path(tempfile.mkdtemp(prefix="cosim-host-fmpy-")))
    slave = new_slave(md, unzipdir, "fmu")
    setters = {"Real": slave.setReal, "Integer": slave.setInteger, "Boolean": slave.setBoolean}
    getters = {"Real": slave.getReal, "Integer": slave.getInteger, "Boolean": slave.getBoolean}

    def put(values: Mapping[str, Value]) -> None:
        for kind in KINDS:
            chosen = [(refs[k], _cast(kind, v)) for k, v in values.items() if kinds[k] == kind]
            if chosen:
                setters[kind]([r for r, _ in chosen], [v for _, v in chosen])

    def sample() -> list[float]:
        values = {}
        for kind in KINDS:
            names = [o for o in job["outputs"] if kinds[o] == kind]
            if names:
                values.update(zip(names, getters[kind]([refs[o] for o in names]), strict=True))
        return [float(values[o]) for o in job["outputs"]]

    rows = []
    instance = None
    try:
        instance = Instance(slave, "fmu")
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        put({**job["start"], **job["table"][0]})
        slave.exitInitializationMode()
        rows.append(sample())
        for k, values in enumerate(job["table"]):
            put(values)
            t, t_next = k * step_ns / 1e9, (k + 1) * step_ns / 1e9
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=t_next - t)
            rows.append(sample())
        slave.terminate()
        slave.freeInstance()
    except Exception as exc:
        when = (f"in the step from t = {(len(rows) - 1) * step_ns / 1e9:.9g} s" if rows
                else "in initialization")
        text = str(exc).rstrip(". ")
        log = (exc.instance if isinstance(exc, InstantiateError) else instance).log
        raise RuntimeError(f"{when}: {text}" + (f" (FMU log: {log[-1][1].strip()})" if log else "")) from None
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    return _result([k * step_ns for k in range(len(rows))], job["outputs"], rows)


def host_libcosim(job: dict) -> dict:
    """libcosim's fixed-step execution (CosimExecution.from_step_size) of the one FMU: start values and
    inputs at t_0 as initial values, the inputs at t_k through an override manipulator before step k,
    the outputs from a time-series observer (step 0 is the state after initialization)."""
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    kinds, n = job["kinds"], job["steps"]
    bad = [o for o in job["outputs"] if kinds[o] == "Boolean"]
    if bad:
        raise RuntimeError(f"libcosimpy's time-series observer records no Boolean ({', '.join(bad)})")

    def check(ok: object, what: str) -> None:
        if ok is False or (not isinstance(ok, bool) and ok != 0):
            raise RuntimeError(f"libcosim: {what}: {get_last_error_message().strip()}")

    execution = CosimExecution.from_step_size(job["step_ns"])
    slave = CosimLocalSlave(fmu_path=job["fmu"], instance_name="fmu")
    index = execution.add_local_slave(slave)
    check(index >= 0, f"cannot load {job['fmu']}")
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    initial = {"Real": execution.real_initial_value, "Integer": execution.integer_initial_value,
               "Boolean": execution.boolean_initial_value}
    for name, value in {**job["start"], **job["table"][0]}.items():
        check(initial[kinds[name]](index, refs[name], _cast(kinds[name], value)), f"initial value of {name}")
    observer = CosimObserver.create_time_series()
    check(execution.add_observer(observer), "cannot add the time-series observer")
    for name in job["outputs"]:
        kind = CosimVariableType.REAL if kinds[name] == "Real" else CosimVariableType.INTEGER
        check(observer.start_time_series(index, refs[name], kind), f"cannot record {name}")
    override = CosimManipulator.create_override()
    check(execution.add_manipulator(override), "cannot add the override manipulator")
    setters = {"Real": override.slave_real_values, "Integer": override.slave_integer_values,
               "Boolean": override.slave_boolean_values}
    for k, values in enumerate(job["table"]):
        for kind in KINDS:
            chosen = [(refs[x], _cast(kind, v)) for x, v in values.items() if kinds[x] == kind]
            if chosen:
                check(setters[kind](index, [r for r, _ in chosen], [v for _, v in chosen]),
                      f"cannot override the inputs at step {k}")
        if not execution.step(1):
            raise RuntimeError(f"libcosim: the step from t = {k * job['step_ns'] / 1e9:.9g} s failed: "
                               f"{get_last_error_message().strip()}")
    columns, times = [], None
    for name in job["outputs"]:
        read = (observer.time_series_real_samples if kinds[name] == "Real"
                else observer.time_series_integer_samples)
        # libcosimpy 0.0.6 trims a sample list by counting step numbers equal to 0: read step 0 alone
        t0, s0, v0 = read(index, refs[name], 0, 2)
        t1, s1, v1 = read(index, refs[name], 1, n)
        steps = [s0[0], *s1] if s0 else list(s1)
        if steps != list(range(n + 1)):
            raise RuntimeError(f"libcosim: {name}: recorded steps {steps[:3]}... are not 0..{n}")
        times = [int(t) for t in (*t0[:1], *t1)]
        columns.append([float(v) for v in (*v0[:1], *v1)])
    return _result(times, job["outputs"], [list(row) for row in zip(*columns, strict=True)])


def host_ecos(job: dict) -> dict:
    """Ecos (ecospy): one model in an EcosSimulationStructure, EcosSimulation(step); start values and
    inputs at t_0 queued by set_* before init(0), the inputs at t_k by set_* before step(1) number k,
    outputs by get_* after init and after each step (time from step's return value)."""
    try:
        from ecospy import EcosLib, EcosSimulation, EcosSimulationStructure
    except OSError as exc:  # ecospy is there, its native library (libecosc.so) cannot be loaded
        raise RuntimeError(f"ecospy's native library cannot be loaded: {exc} "
                           "(it needs Intel TBB: on Debian/Ubuntu apt-get install libtbb12)") from None

    EcosLib.set_log_level("debug")  # the only way the FMU's errors show (see ECOS_FMU_ERROR)
    kinds = job["kinds"]
    structure = EcosSimulationStructure()
    structure.add_model("fmu", job["fmu"])
    sim = EcosSimulation(structure=structure, step_size=job["step_ns"] / 1e9)
    setters = {"Real": sim.set_real, "Integer": sim.set_integer, "Boolean": sim.set_bool}
    getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool}

    def put(values: Mapping[str, Value]) -> None:
        for name, value in values.items():
            setters[kinds[name]](f"fmu::{name}", _cast(kinds[name], value))

    def sample() -> list[float]:
        return [float(getters[kinds[o]](f"fmu::{o}")) for o in job["outputs"]]

    put({**job["start"], **job["table"][0]})
    if not sim.init(0.0):
        raise RuntimeError(f"ecos: init failed: {EcosLib.get_last_error()}")
    times, rows = [0.0], [sample()]
    for values in job["table"]:
        put(values)
        t = sim.step(1)
        if not t > times[-1]:
            raise RuntimeError(f"ecos: the step from t = {times[-1]:.9g} s did not advance the time "
                               f"(returned {t}): {EcosLib.get_last_error()}")
        times.append(t)
        rows.append(sample())
    sim.terminate()
    sim.free()
    structure.free()
    return _result([round(t * 1e9) for t in times], job["outputs"], rows)


def _result(time_ns: list[int], outputs: list[str], rows: list[list[float]]) -> dict:
    return {"time_ns": time_ns, "values": {o: [row[i] for row in rows] for i, o in enumerate(outputs)}}


CHILDREN = {"fmpy": host_fmpy, "libcosim": host_libcosim, "ecos": host_ecos}


def _child(argv: list[str]) -> None:
    """Run one host on the job read from stdin; write {"ok", "value"|"error"} to the result file and
    leave with os._exit (no exit handlers of the FMU's or the host's libraries run)."""
    parser = argparse.ArgumentParser(prog="python -m cosim.conformance.hosts")
    parser.add_argument("--child", choices=HOSTS, required=True)
    parser.add_argument("result", type=Path)
    args = parser.parse_args(argv)
    try:
        job = json.loads(sys.stdin.buffer.read())
        outcome = {"ok": True, "value": CHILDREN[args.child](job)}
    except ImportError as exc:
        package = PACKAGES[args.child]
        outcome = {"ok": False, "error": f"{package} is not installed ({exc}); pip install {package}"}
    except Exception as exc:  # reported by the parent as the reason the host could not run
        text = str(exc) if type(exc) is RuntimeError else f"{type(exc).__name__}: {exc}"
        outcome = {"ok": False, "error": text}
    args.result.write_text(json.dumps(outcome))
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    _child(sys.argv[1:])
