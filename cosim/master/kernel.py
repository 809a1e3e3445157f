"""The C stepping kernel: `Master.run`'s loop without Python between steps (`kernel.c`).

What stays in Python: loading, instantiation, initialization and the first exchange (the row at the
start included), building the kernel's plan once (`KernelLoop`), sampling the system inputs for a block
of steps, streaming a block's rows to the recorder, and turning a failure into the error the Python
loop raises. What runs in C: for every base step, fmi2DoStep of the units due, the inputs of the new
time, the exchange (Gauss-Seidel or Jacobi, feeds with their unit factor and offset, the finite check,
Integer/Boolean calls), the progress record's two words before each call, and the recorded row.

The library is compiled from `kernel.c` with the system's C compiler (gcc or cc) on first use into a
cache folder ($COSIM_CACHE, else $XDG_CACHE_HOME/cosim, else ~/.cache/cosim; a temporary folder if that
is not writable), named by the hash of its source and flags, and loaded with ctypes (which releases the
GIL for the call: a pythonfmu unit takes it back inside its own calls). `available()` says why it
cannot load (no compiler, a compile error, a struct layout that differs from this module's).

Buffer layout: rows are float64, `1 + len(slots)` a row (time [s], then each recorded value as
`TimeSeriesObserver` computes it); input samples are float64 (Real inputs) and C int (Integer,
Enumeration, Boolean inputs), `len(inputs)` a step, step k of the block at [k * len(inputs)].
A block is at most `BLOCK_STEPS` steps, and no more than fill its rows (`ROWS_STREAMED` rows when a CSV
is streamed, as often as the Python loop flushes it, else `ROWS_KEPT`), so each input is sampled once
per step; it ends early at the first failure, or before the step whose input callable raised. Times
beyond 2**53 ns, custom observers or manipulators and huge schedules run the Python loop (`unsupported`).
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from ctypes import POINTER, Structure, c_double, c_int, c_int32, c_int64, c_size_t, c_uint, c_void_p
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import CosimError, NonFiniteOutput, SimulationError
from ..results import FLUSH_ROWS
from .manipulators import SystemInputs
from .observers import TimeSeriesObserver
from .plan import NS_PER_S
from .step_calls import FmiCallError, check_finite

if TYPE_CHECKING:
    from .algorithm import Master

KERNELS = ("c", "python")
ENVIRONMENT = "COSIM_KERNEL"  # c|python: the default kernel of System.run
SOURCE = Path(__file__).with_name("kernel.c")
FLAGS = ("-shared", "-fPIC", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror")
BLOCK_STEPS = 4096
ROWS_STREAMED = FLUSH_ROWS
ROWS_KEPT = 4096
MAX_PHASES = 100_000  # a schedule whose period has more phases runs the Python loop
FUNCTIONS = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep", "fmi2SetInteger", "fmi2SetBoolean", "fmi2GetInteger",
             "fmi2GetBoolean")
K_CALL, K_NON_FINITE, K_DISCARD = 1, 2, 3


class KernelUnavailable(CosimError):
    """The C kernel cannot be built or loaded here (the reason in the message)."""


class KTyped(Structure):
    _fields_ = [("function", c_void_p), ("refs", POINTER(c_uint)), ("count", c_size_t),
                ("values", POINTER(c_int)), ("name", c_int32), ("pad", c_int32)]


class KUnit(Structure):
    _fields_ = [("component", c_void_p), ("set_real", c_void_p), ("get_real", c_void_p),
                ("do_step", c_void_p),
                ("in_refs", POINTER(c_uint)), ("n_in", c_size_t), ("in_values", POINTER(c_double)),
                ("out_refs", POINTER(c_uint)), ("n_out", c_size_t), ("out_values", POINTER(c_double)),
                ("typed_sets", POINTER(KTyped)), ("typed_gets", POINTER(KTyped)),
                ("n_typed_sets", c_int32), ("n_typed_gets", c_int32), ("step_ns", c_int64),
                ("at_exchange", c_int64), ("at_step", c_int64), ("dirty", c_int32), ("reread", c_int32)]


class KFeed(Structure):
    _fields_ = [("target", c_void_p), ("target_unit", c_int32), ("source", c_int32), ("identity", c_int32),
                ("pad", c_int32), ("scale", c_double), ("offset", c_double)]


class KTypedFeed(Structure):
    _fields_ = [("target", c_void_p), ("source", c_void_p), ("target_unit", c_int32), ("pad", c_int32)]


class KEntry(Structure):
    _fields_ = [("unit", c_int32), ("feed_begin", c_int32), ("feed_end", c_int32),
                ("typed_feed_begin", c_int32), ("typed_feed_end", c_int32), ("pad", c_int32)]


class KSlot(Structure):
    _fields_ = [("real", c_void_p), ("integer", c_void_p), ("scale", c_double), ("offset", c_double),
                ("identity", c_int32), ("pad", c_int32)]


class KInput(Structure):
    _fields_ = [("real", c_void_p), ("integer", c_void_p), ("unit", c_int32), ("pad", c_int32)]


class KPlan(Structure):
    _fields_ = [("units", POINTER(KUnit)), ("n_units", c_int32), ("gauss_seidel", c_int32),
                ("entries", POINTER(KEntry)), ("phase_begin", POINTER(c_int32)), ("period", c_int64),
                ("feeds", POINTER(KFeed)), ("typed_feeds", POINTER(KTypedFeed)), ("slots", POINTER(KSlot)),
                ("n_slots", c_int32), ("n_inputs", c_int32), ("inputs", POINTER(KInput)),
                ("start_ns", c_int64), ("base_ns", c_int64), ("stop_ns", c_int64),
                ("rec_start_ns", c_int64), ("rec_interval_ns", c_int64), ("rec_stop_ns", c_int64),
                ("where", POINTER(c_int64))]


class KFailure(Structure):
    _fields_ = [("kind", c_int32), ("unit", c_int32), ("function", c_int32), ("status", c_int32),
                ("time_ns", c_int64)]


class KState(Structure):
    _fields_ = [("time_ns", c_int64), ("steps", c_int64), ("rows", c_int64), ("failure", KFailure)]


LAYOUT = (KTyped, KUnit, KFeed, KTypedFeed, KEntry, KSlot, KInput, KPlan, KFailure, KState)

_library: ctypes.CDLL | None = None
_reason: str | None = None


def cache_dir() -> Path:
    """Where the compiled kernel is kept (module docstring)."""
    if os.environ.get("COSIM_CACHE"):
        return Path(os.environ["COSIM_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "cosim"


def _compile(dest: Path) -> None:
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise KernelUnavailable("no C compiler (gcc or cc) on PATH to build the C kernel "
                                "(Debian: apt-get install gcc)")
    flags = [f for f in FLAGS if not (f == "-fPIC" and sys.platform == "win32")]
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(prefix=dest.stem, suffix=dest.suffix, dir=dest.parent)
    os.close(fd)
    try:
        result = subprocess.run([compiler, *flags, "-o", partial, str(SOURCE)], capture_output=True,
                                text=True)
        if result.returncode != 0:
            raise KernelUnavailable(f"{SOURCE}: compiling the C kernel failed: "
                                    f"{' '.join(result.stderr.split())[:300]}")
        os.replace(partial, dest)  # atomic: a concurrent process loads either no file or a whole one
    finally:
        if os.path.exists(partial):
            os.unlink(partial)


def _build() -> ctypes.CDLL:
    digest = hashlib.sha256(SOURCE.read_bytes() + " ".join(FLAGS).encode()).hexdigest()[:16]
    suffix = ".dll" if sys.platform == "win32" else ".so"
    name = f"kernel-{digest}{suffix}"
    path = cache_dir() / name
    if not path.is_file():
        try:
            _compile(path)
        except OSError:  # the cache folder is not writable: a private one
            path = Path(tempfile.mkdtemp(prefix="cosim-kernel-")) / name
            _compile(path)
    library = ctypes.CDLL(str(path))
    library.cosim_kernel_layout.restype = c_int64
    library.cosim_kernel_layout.argtypes = [c_int]
    for i, struct in enumerate(LAYOUT):
        size = library.cosim_kernel_layout(i)
        if size != ctypes.sizeof(struct):
            raise KernelUnavailable(f"{path}: struct {struct.__name__} is {size} bytes in C, "
                                    f"{ctypes.sizeof(struct)} in kernel.py")
    run = library.cosim_kernel_run
    run.restype = c_int
    run.argtypes = [POINTER(KPlan), POINTER(KState), c_int64, c_int64, c_void_p, c_void_p, c_void_p, c_int64]
    return library


def load() -> ctypes.CDLL:
    """The kernel's library (built once per process), or KernelUnavailable with the reason."""
    global _library, _reason
    if _library is None and _reason is None:
        try:
            _library = _build()
        except KernelUnavailable as exc:
            _reason = str(exc)
        except OSError as exc:
            _reason = f"loading the C kernel failed: {exc}"
    if _library is None:
        raise KernelUnavailable(_reason)
    return _library


def available() -> str | None:
    """None if the C kernel loads, else why not."""
    try:
        load()
    except KernelUnavailable as exc:
        return str(exc)
    return None


EXACT_NS = 2**53  # |t_ns| up to this is exact as a double: t_ns / 1e9 rounds once, as Python's int / int


def unsupported(master: Master, stop_ns: int | None = None) -> str | None:
    """Why the C kernel cannot run this master's hooks, schedule or times up to `stop_ns` (None: it can)."""
    if max(abs(master.plan.start_ns), abs(stop_ns if stop_ns is not None else 0)) > EXACT_NS:
        return ("times beyond 2**53 ns (104 days), where the C kernel's t_ns / 1e9 would round twice and "
                "Python's once")
    extra = [type(o).__name__ for o in master.observers if type(o) is not TimeSeriesObserver]
    extra += [type(m).__name__ for m in master.manipulators if type(m) is not SystemInputs]
    if extra:
        return f"custom observers or manipulators ({', '.join(extra)}) are called by the Python loop only"
    if sum(type(o) is TimeSeriesObserver for o in master.observers) > 1:
        return "more than one TimeSeriesObserver"
    if sum(type(m) is SystemInputs for m in master.manipulators) > 1:
        return "more than one SystemInputs"
    if master.period > MAX_PHASES:
        return f"a schedule of {master.period} phases (more than {MAX_PHASES})"
    return None


def _address(array, index: int, size: int) -> int:
    return ctypes.addressof(array) + index * size


def _array(struct, items: list):
    return (struct * max(1, len(items)))(*items)


class KernelLoop:
    """The kernel's plan for one run of `master` (after its first exchange), and the block loop."""

    def __init__(self, master: Master, library: ctypes.CDLL):
        self.master, self.library = master, library
        order = master.order
        index = {r.name: i for i, r in enumerate(order)}
        units = []
        for r in order:
            calls = r.calls
            sets, gets = self._typed(r)
            units.append(KUnit(
                component=calls._component.value,
                set_real=ctypes.cast(calls._set_real, c_void_p).value,
                get_real=ctypes.cast(calls._get_real, c_void_p).value,
                do_step=ctypes.cast(calls._do_step, c_void_p).value,
                in_refs=calls._input_refs, n_in=len(r.inputs), in_values=calls.input_values,
                out_refs=calls._output_refs, n_out=len(r.outputs), out_values=calls.output_values,
                typed_sets=sets, typed_gets=gets, n_typed_sets=len(sets) if r.set_typed else 0,
                n_typed_gets=len(gets) if r.typed_outputs else 0, step_ns=r.plan.step_ns,
                at_exchange=r.at_exchange, at_step=r.at_step, dirty=int(r.dirty), reread=int(r.reread)))
        self.units = _array(KUnit, units)
        entries, feeds, typed_feeds, phase_begin = [], [], [], [0]
        plan = master.plan
        for phase in range(master.period):
            for runtime, real, typed in master.pattern_at(plan.start_ns + phase * plan.base_ns):
                f0, t0 = len(feeds), len(typed_feeds)
                for target, values, target_index, source_index, scale, offset in real:
                    feeds.append(KFeed(target=_address(values, target_index, 8),
                                       target_unit=index[target.name], source=source_index,
                                       identity=int(scale is None),
                                       scale=1.0 if scale is None else scale, offset=offset))
                for target, values, target_index, source, source_index in (typed[1] if typed else ()):
                    typed_feeds.append(KTypedFeed(target=_address(values, target_index, 4),
                                                  source=_address(source, source_index, 4),
                                                  target_unit=index[target.name]))
                entries.append(KEntry(unit=index[runtime.name], feed_begin=f0, feed_end=len(feeds),
                                      typed_feed_begin=t0, typed_feed_end=len(typed_feeds)))
            phase_begin.append(len(entries))
        self.entries, self.feeds = _array(KEntry, entries), _array(KFeed, feeds)
        self.typed_feeds = _array(KTypedFeed, typed_feeds)
        self.phase_begin = (c_int32 * len(phase_begin))(*phase_begin)
        recorder = next((o for o in master.observers if type(o) is TimeSeriesObserver), None)
        self.recorder = recorder
        slots = []
        for values, i, scale, offset, same in (recorder._slots if recorder else ()):
            real = values._type_ is c_double
            slots.append(KSlot(real=_address(values, i, 8) if real else None,
                               integer=None if real else _address(values, i, 4),
                               scale=scale, offset=offset, identity=int(same)))
        self.slots = _array(KSlot, slots)
        inputs = next((m for m in master.manipulators if type(m) is SystemInputs), None)
        self.real_inputs = inputs._targets if inputs else []
        self.typed_inputs = inputs._typed if inputs else []
        kinputs = [KInput(real=_address(values, i, 8), integer=None, unit=index[runtime.name])
                   for _, runtime, values, i, _, _ in self.real_inputs]
        kinputs += [KInput(real=None, integer=_address(values, i, 4), unit=index[runtime.name])
                    for _, runtime, values, i, _ in self.typed_inputs]
        self.inputs = _array(KInput, kinputs)
        self.n_inputs = len(kinputs)
        self.plan = KPlan(units=self.units, n_units=len(units), gauss_seidel=int(master.gauss_seidel),
                          entries=self.entries, phase_begin=self.phase_begin, period=master.period,
                          feeds=self.feeds, typed_feeds=self.typed_feeds, slots=self.slots,
                          n_slots=len(slots),
                          n_inputs=self.n_inputs, inputs=self.inputs, start_ns=plan.start_ns,
                          base_ns=plan.base_ns, stop_ns=0,
                          rec_start_ns=recorder.start_ns if recorder else 0,
                          rec_interval_ns=recorder.interval_ns if recorder else 0,
                          rec_stop_ns=recorder.stop_ns if recorder else 0,
                          where=ctypes.cast(master.where, POINTER(c_int64)))
        self.state = KState(time_ns=master.time_ns, steps=master.steps)
        streamed = recorder is not None and getattr(recorder, "streamed", False)
        self.max_rows = ROWS_STREAMED if streamed else ROWS_KEPT
        self.width = 1 + len(slots)
        self.rows = np.empty((self.max_rows, self.width))

    def _typed(self, runtime) -> tuple:
        """The unit's Integer/Boolean set and get calls as KTyped arrays (TypedCalls' order)."""
        typed = runtime.typed
        if typed is None:
            return _array(KTyped, []), _array(KTyped, [])
        out = []
        for calls in (typed._sets, typed._gets):
            items = []
            for name, call in calls:
                function, _component, refs, count, values = call.func, *call.args
                items.append(KTyped(function=ctypes.cast(function, c_void_p).value, refs=refs,
                                    count=count.value, values=values, name=FUNCTIONS.index(name)))
            out.append(_array(KTyped, items))
        return tuple(out)

    # -- the block loop -------------------------------------------------------------------------------
    def run(self, stop_ns: int) -> None:
        """Step from the master's time to `stop_ns`, as `Master.run`'s Python loop does."""
        master, plan, state = self.master, self.plan, self.state
        plan.stop_ns = stop_ns
        base = master.plan.base_ns
        interval_steps = max(1, self.recorder.interval_ns // base) if self.recorder else BLOCK_STEPS
        # rows never fill before the block's steps are done (the stop's row included), so each input is
        # sampled once per step, as the Python loop samples it
        block = max(1, min(BLOCK_STEPS, (self.max_rows - 1) * interval_steps))
        run = self.library.cosim_kernel_run
        rows_address = self.rows.ctypes.data
        write_rows = getattr(self.recorder, "write_rows", None) if self.recorder else None
        while state.time_ns < stop_ns:
            steps = min(block, -(-(stop_ns - state.time_ns) // base))  # no more than are left
            reals, integers, steps, error = self._sample(state.time_ns, steps, stop_ns)
            failed = run(ctypes.byref(plan), ctypes.byref(state), steps, stop_ns,
                         reals.ctypes.data if reals is not None else None,
                         ctypes.addressof(integers) if integers is not None else None,
                         rows_address, self.max_rows)
            self._sync()
            if state.rows:
                rows = self.rows[: state.rows]
                if write_rows is not None:
                    write_rows(rows)
                else:
                    for row in rows.tolist():
                        self.recorder.write(row[0], row[1:])
            if failed:
                self._raise(state.failure)
            if error is not None:  # an input signal raised at the next step: the Python loop has stepped
                master.step(stop_ns)  # its units to that time when its manipulator raises
                raise error

    def _sync(self) -> None:
        """The master's time, step count and dirty flags as the kernel left them."""
        master, state = self.master, self.state
        master.time_ns, master.steps = state.time_ns, state.steps
        for runtime, unit in zip(master.order, self.units, strict=False):
            runtime.dirty = bool(unit.dirty)
        master.set_active()

    def _sample(self, time_ns: int, block: int, stop_ns: int):
        """The system inputs of the block's steps, each value as `SystemInputs.step_commencing` computes it
        at the step's new time: (float64 array, C int array; None where there are none, the steps sampled,
        the exception an input signal raised at the step after them or None). A signal with `values_at`
        is sampled for all steps at once; any other callable step by step, the inputs in their order
        within a step (the calls the Python loop makes, up to the one that raises)."""
        if not self.n_inputs:
            return None, None, block, None
        base = self.master.plan.base_ns
        # each step's new time [s], as t_ns / NS_PER_S gives it (int64 exact in float64, one division)
        times = np.minimum(time_ns + base * np.arange(1, block + 1, dtype=np.int64), stop_ns) / NS_PER_S
        n = self.n_inputs
        reals = np.zeros((block, n))
        called = []
        for j, (signal, _, _, _, scale, offset) in enumerate(self.real_inputs):
            if hasattr(signal, "values_at"):
                reals[:, j] = scale * np.asarray(signal.values_at(times), dtype=float) + offset
            else:
                called.append((j, signal, scale, offset))
        integers = (c_int * (block * n))() if self.typed_inputs else None
        if not called and not self.typed_inputs:
            return reals, integers, block, None
        start = len(self.real_inputs)
        k = 0
        try:
            for k, t in enumerate(times.tolist()):
                for j, signal, scale, offset in called:
                    reals[k, j] = scale * signal(t) + offset
                for j, (signal, _, _, _, boolean) in enumerate(self.typed_inputs):
                    value = signal(t)
                    integers[k * n + start + j] = int(value != 0) if boolean else round(value)
        except Exception as exc:  # noqa: BLE001 - raised again once the steps before it are done
            return reals, integers, k, exc
        return reals, integers, block, None

    def _raise(self, failure: KFailure) -> None:
        """The error the Python loop raises for this failure."""
        runtime = self.master.order[failure.unit]
        t = failure.time_ns / NS_PER_S
        if failure.kind == K_NON_FINITE:
            check_finite(runtime, t)
            raise NonFiniteOutput(runtime.name, "?", math.nan, t)  # not reached: check_finite names it
        if failure.kind == K_DISCARD:
            raise SimulationError(runtime.name, "fmi2DoStep", "fmi2Discard", t, runtime.instance.last_log())
        error = FmiCallError(runtime.calls.instance, FUNCTIONS[failure.function], failure.status)
        raise runtime.instance.failed(error, t) from None


def choose(kernel: str | None, master: Master, stop_ns: int | None = None) -> str:
    """The loop `System.run` runs (its `kernel` argument; the module docstring of `System.run`): an explicit
    "c" that cannot run here is an error naming why; $COSIM_KERNEL=c prefers the C kernel (an error if it
    does not load, the Python loop for custom hooks); the default warns when the kernel does not load."""
    if kernel is not None and kernel not in KERNELS:
        raise CosimError(f"unknown kernel '{kernel}': choose one of {', '.join(KERNELS)}")
    if kernel == "python":
        return kernel
    preferred = os.environ.get(ENVIRONMENT, "") if kernel is None else kernel
    if preferred and preferred not in KERNELS:
        raise CosimError(f"${ENVIRONMENT}='{preferred}': choose one of {', '.join(KERNELS)}")
    if preferred == "python":
        return preferred
    reason = unsupported(master, stop_ns)
    if reason is not None:
        if kernel == "c":
            raise CosimError(f"kernel 'c' cannot run this system: {reason} (use kernel 'python')")
        return "python"
    why = available()
    if why is None:
        return "c"
    if preferred == "c":
        raise KernelUnavailable(why)
    warnings.warn(f"the C stepping kernel is not available, the Python loop runs: {why}", stacklevel=3)
    return "python"
