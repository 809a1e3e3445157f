"""The per-step FMI 2 calls of one co-simulation instance, with their ctypes arguments built once.

fmpy's `FMU2Slave.fmi2SetReal` and friends declare `argtypes`, so ctypes converts every argument
on every call (about 2.5 us per call, more than the FMU's own setReal). A master that exchanges the
same variables at every step can build the value-reference arrays, counts and component pointer
once and call fresh function pointers of the same loaded library without `argtypes`: the FMU does
the same work, the host's share shrinks. fmpy still loads, instantiates, initializes and frees the
FMU; this class only takes over setReal/doStep/getReal between those calls.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from ctypes import c_double, c_int, c_size_t, c_uint, c_void_p
from functools import partial

from fmpy.fmi2 import FMU2Slave

from ..errors import NonFiniteOutput
from ..fmi.status import DISCARD, WARNING, status_name


class FmiCallError(RuntimeError):
    """An FMI function returned a status worse than fmi2Warning."""

    def __init__(self, instance: str, function: str, status: int):
        super().__init__(f"{instance}: {function} returned {status_name(status)}")
        self.instance, self.function, self.status = instance, function, status


def check_finite(runtime, t: float) -> None:
    """NonFiniteOutput for the first of a `Runtime`'s Real outputs (as last got into its StepCalls) that
    is NaN or infinite; nothing if all are finite (a sum of finite values that overflowed included).
    Both loops call it: `algorithm.Master.exchange` and the C kernel's failure (`kernel.KernelLoop`)."""
    for name, value in zip(runtime.outputs, runtime.calls.output_values, strict=True):
        if not math.isfinite(value):
            raise NonFiniteOutput(runtime.name, name, value, t)


def _fresh_function(slave: FMU2Slave, name: str):
    """A new function pointer into the slave's library (indexing, unlike attribute access, is not
    cached by ctypes, so fmpy's own pointer keeps its argtypes)."""
    function = slave.dll[name]
    function.restype = c_int
    function.argtypes = None
    return function


class StepCalls:
    """setReal of fixed inputs, doStep, getReal of fixed outputs for one instantiated FMU.

    `inputs` and `outputs` are Real value references; `input_values` and `output_values` are the
    ctypes arrays the calls read and fill (index order as given).
    """

    def __init__(self, slave: FMU2Slave, inputs: Sequence[int], outputs: Sequence[int]):
        self.instance = slave.instanceName
        self._component = c_void_p(slave.component)
        self._set_real = _fresh_function(slave, "fmi2SetReal")
        self._get_real = _fresh_function(slave, "fmi2GetReal")
        self._do_step = _fresh_function(slave, "fmi2DoStep")
        self._input_refs = (c_uint * len(inputs))(*inputs)
        self._n_inputs = c_size_t(len(inputs))
        self._output_refs = (c_uint * len(outputs))(*outputs)
        self._n_outputs = c_size_t(len(outputs))
        self.input_values = (c_double * len(inputs))()
        self.output_values = (c_double * len(outputs))()
        # the same memory as a memoryview of doubles: summed at every exchange (the master's check of
        # non-finite outputs), 5x faster than summing the ctypes array (no IndexError at its end)
        self.output_view = memoryview(self.output_values).cast("B").cast("d")
        self.time, self.step = c_double(), c_double()  # doStep's arguments, reused (passed by value)
        # The three calls as C-level callables of no arguments that return the status: what the
        # master calls at every step (no Python frame of ours around the ctypes call).
        self.set_call = partial(self._set_real, self._component, self._input_refs, self._n_inputs,
                                self.input_values)
        self.get_call = partial(self._get_real, self._component, self._output_refs, self._n_outputs,
                                self.output_values)
        self.step_call = partial(self._do_step, self._component, self.time, self.step, 1)

    def set_inputs(self) -> None:
        """fmi2SetReal of all inputs from `input_values`."""
        status = self.set_call()
        if status > WARNING:
            raise FmiCallError(self.instance, "fmi2SetReal", status)

    def do_step(self, current_time: float, step_size: float) -> int:
        """fmi2DoStep; returns the status (OK, Warning or Discard), raises on Error and worse."""
        self.time.value, self.step.value = current_time, step_size
        status = self.step_call()
        if status > DISCARD:
            raise FmiCallError(self.instance, "fmi2DoStep", status)
        return status

    def get_outputs(self) -> None:
        """fmi2GetReal of all outputs into `output_values`."""
        status = self.get_call()
        if status > WARNING:
            raise FmiCallError(self.instance, "fmi2GetReal", status)


class TypedCalls:
    """setInteger/setBoolean of fixed inputs and getInteger/getBoolean of fixed outputs for one instantiated
    FMU (Enumeration values go as Integer), with their arguments built once as `StepCalls` does.

    `values[(kind, direction)]` is the ctypes int array of "Integer" or "Boolean" "inputs" or "outputs"
    (index order as given); fmi2Boolean is an int (0 false, 1 true).
    """

    def __init__(self, slave: FMU2Slave, inputs: dict[str, Sequence[int]], outputs: dict[str, Sequence[int]]):
        self.instance = slave.instanceName
        component = c_void_p(slave.component)
        self.values: dict[tuple[str, str], object] = {}
        self._sets: list[tuple[str, object]] = []
        self._gets: list[tuple[str, object]] = []
        for direction, refs_by_kind, calls, verb in (("inputs", inputs, self._sets, "Set"),
                                                     ("outputs", outputs, self._gets, "Get")):
            for kind in ("Integer", "Boolean"):
                refs = list(refs_by_kind.get(kind, ()))
                values = (c_int * len(refs))()
                self.values[(kind, direction)] = values
                if refs:
                    name = f"fmi2{verb}{kind}"
                    function = _fresh_function(slave, name)
                    calls.append((name, partial(function, component, (c_uint * len(refs))(*refs),
                                                c_size_t(len(refs)), values)))

    def set_inputs(self) -> None:
        """fmi2SetInteger and fmi2SetBoolean of all inputs from their arrays."""
        for name, call in self._sets:
            status = call()
            if status > WARNING:
                raise FmiCallError(self.instance, name, status)

    def get_outputs(self) -> None:
        """fmi2GetInteger and fmi2GetBoolean of all outputs into their arrays."""
        for name, call in self._gets:
            status = call()
            if status > WARNING:
                raise FmiCallError(self.instance, name, status)
