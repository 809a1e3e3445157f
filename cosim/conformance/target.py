"""The FMU under check in the dynamic rules (`cosim.conformance.dynamic`): `Target` (the extracted FMU,
its interface, its default run `Plan` and one loaded library), `CheckedInstance` (an instance whose
calls return their status), the `Progress` a child process keeps for its parent, and the names the
findings use (`ELEMENTS`) and the facts one step passes to the next (`NO_INSTANCE`, `NO_INIT`,
`RUN_FAILED`)."""

from __future__ import annotations

import json
import math
import mmap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2Integer,
    fmi2Real,
    fmi2ValueReference,
)

from ..fmi.description import binary_member, model_description
from ..fmi.instance import Instance, new_slave
from ..fmi.status import OK, WARNING, status_name
from ..ssp.archive import safe_extract

DEFAULT_SPAN = 1.0  # s: the run's span when the DefaultExperiment has no stopTime
DEFAULT_INTERVALS = 500  # without a stepSize the step is span/500 (fmpy's default output interval)
MAX_STEPS = 20000  # steps of one run at most (a longer DefaultExperiment is shortened)

CYCLE = "fmi2Instantiate/fmi2FreeInstance"
ELEMENTS = {  # the element a finding of the rule names when no single call is to blame
    "lifecycle": "fmi2Instantiate..fmi2FreeInstance",
    "finite-outputs": "Real outputs",
    "step-sizes": "fmi2DoStep",
    "guid-checked": "fmi2Instantiate",
    "repeated-instantiate": CYCLE,
    "no-leak": CYCLE,
    "wrong-state-doStep": "fmi2DoStep",
    "invalid-vr-getReal": "fmi2GetReal",
    "invalid-vr-setReal": "fmi2SetReal",
    "invalid-step-size": "fmi2DoStep",
    "fmu-state-identity": "fmi2GetFMUstate/fmi2SetFMUstate",
    "fmu-state-serialize": "fmi2SerializeFMUstate/fmi2DeSerializeFMUstate",
}
# what a step learns that the later ones need (fact -> the reason a rule that needs it gives for not
# running): lifecycle's fmi2Instantiate returned NULL, its initialization failed, its run failed
NO_INSTANCE, NO_INIT, RUN_FAILED = "no-instance", "no-init", "run-failed"

# emit(element, rule, message, passed, values=None, *, severity="", not_run=False): values, for a rule
# that measures, by quantity name; severity, a finding's own (lower) severity; not_run, the rule could not
# run (the message says why)
Emit = Callable[..., None]


class FatalStatus(Exception):
    """An FMU call returned fmi2Fatal: nothing more may be called in this process."""


class Progress:
    """Where the child is, for the parent when the child crashes or hangs: a small file mapped in memory
    (what is written survives a kill), holding the step, its pending (rule, element) pairs and the call
    in progress. Without a file, a no-op (the steps run in this process)."""

    SIZE, AT = 4096, 2048  # the file's size; where the call in progress starts

    def __init__(self, path: Path | None = None):
        self.map: mmap.mmap | None = None
        if path is not None:
            with open(path, "wb+") as f:
                f.write(b"\n" * self.SIZE)
                f.flush()
                self.map = mmap.mmap(f.fileno(), self.SIZE)

    def context(self, step: str, pending: list[tuple[str, str]]) -> None:
        """The step now running and the (rule, element) pairs it has yet to report."""
        if self.map is not None:
            data = json.dumps({"step": step, "pending": pending}).encode()[: self.AT - 1]
            self.map[: len(data) + 1] = data + b"\n"
            self.at("")

    def at(self, call: str) -> None:
        """The call in progress, in words (`fmi2DoStep at t = 0.05 s (step 51 of 500, h = 0.001 s)`)."""
        if self.map is not None:
            data = call.encode()[: self.SIZE - self.AT - 1]
            self.map[self.AT : self.AT + len(data) + 1] = data + b"\n"

    @classmethod
    def read(cls, path: Path) -> dict:
        """What the child last wrote: {"step", "pending", "at"}, or {} if it wrote nothing readable."""
        try:
            data = path.read_bytes()
            record = json.loads(data[: cls.AT].split(b"\n", 1)[0])
            record["at"] = data[cls.AT :].split(b"\n", 1)[0].decode("utf-8", "replace")
            return record
        except (OSError, ValueError):
            return {}


class CheckedInstance(Instance):
    """An instance of the target under check: `call` returns the status, never raises."""

    def __init__(self, target: Target, slave: FMU2Slave, name: str):
        self.target = target
        try:
            super().__init__(slave, name, owns_library=slave is not target.anchor)
        except RuntimeError:
            raise RuntimeError(f"fmi2Instantiate returned NULL{self.detail()}") from None

    def detail(self) -> str:
        return f" (FMU log: {' | '.join(self.log_lines()[-2:])})" if self.log else ""

    def call(self, function: str, *args) -> int:
        return self.status(function, *args)

    def init(self, inputs: bool = True) -> tuple[str, int]:
        """setupExperiment, enter, (inputs), exit: the first call not OK/Warning and its status, or
        ("", OK)."""
        t = self.target
        for function, args in (
            ("fmi2SetupExperiment", (0, 0.0, t.start_time, 0, 0.0)),
            ("fmi2EnterInitializationMode", ()),
        ):
            status = self.call(function, *args)
            if status > WARNING:
                return function, status
        if inputs and t.excitation:
            status = self.set_reals(list(t.excitation), list(t.excitation.values()))
            if status > WARNING:
                return "fmi2SetReal", status
        status = self.call("fmi2ExitInitializationMode")
        return ("fmi2ExitInitializationMode", status) if status > WARNING else ("", OK)

    def init_or_report(self, emit, rule: str, context: str = "") -> bool:
        """`init()`; if a call fails, report the rule not run: `not run: CONTEXT<call> returned <status>`
        (with the FMU's last log lines, and where lifecycle already counted it, so) and return False."""
        function, status = self.init()
        if function:
            message = f"not run: {context}{function} returned {status_name(status)}{self.detail()}"
            if NO_INIT in self.target.facts:
                message += "; as in lifecycle (counted there)"
            emit(function, rule, message, False, not_run=True)
            return False
        return True

    def get_reals(self, refs: list[int]) -> tuple[int, list[float]]:
        vr, value = (fmi2ValueReference * len(refs))(*refs), (fmi2Real * len(refs))()
        return self.call("fmi2GetReal", vr, len(refs), value), list(value)

    def set_reals(self, refs: list[int], values: list[float]) -> int:
        vr, value = (fmi2ValueReference * len(refs))(*refs), (fmi2Real * len(refs))(*values)
        return self.call("fmi2SetReal", vr, len(refs), value)

    def get_typed(self, kind: str, refs: list[int]) -> int:
        ctype = {"Integer": fmi2Integer, "Boolean": fmi2Boolean}[kind]
        vr, value = (fmi2ValueReference * len(refs))(*refs), (ctype * len(refs))()
        return self.call(f"fmi2Get{kind}", vr, len(refs), value)

    def step(self, time: float, size: float) -> int:
        return self.call("fmi2DoStep", time, size, 1)


@dataclass(frozen=True)
class Plan:
    """One run: `steps` communication steps of `h` s from `start`, the last one ending at `end` (s).
    The k-th communication point is start + k*h (no accumulated rounding)."""

    start: float
    end: float
    h: float
    steps: int

    @classmethod
    def over(cls, start: float, span: float, h: float) -> Plan:
        return cls(start, start + span, h, max(1, math.ceil(span / h - 1e-9)))

    def point(self, k: int) -> float:
        return self.end if k >= self.steps else self.start + k * self.h


class Target:
    """The extracted FMU: its interface from the model description, its default run and one loaded
    library; `facts` what earlier steps learnt (fact -> reason), `progress` where the child is."""

    def __init__(self, fmu: Path, workdir: Path, facts: dict[str, str] | None = None,
                 progress: Progress | None = None):
        self.fmu = Path(fmu)
        self.facts: dict[str, str] = dict(facts or {})
        self.progress = progress or Progress()
        self.directory = safe_extract(self.fmu, Path(workdir) / "fmu")
        md = model_description(self.directory, origin=self.fmu)
        self.md = md
        self.cs = md.coSimulation
        self.identifier = self.cs.modelIdentifier
        self.library = self.directory / binary_member(self.identifier)
        self._plan_run(md.defaultExperiment)
        variables = md.modelVariables
        outputs = [v for v in variables if v.causality == "output" and v.type == "Real"]
        self.real_outputs = [v.valueReference for v in outputs]
        self.real_output_names = [v.name for v in outputs]
        self.typed_outputs = {
            kind: [v.valueReference for v in variables if v.causality == "output" and v.type in kinds]
            for kind, kinds in (("Integer", ("Integer", "Enumeration")), ("Boolean", ("Boolean",)))
        }
        self.excitation = {
            v.valueReference: _excitation(v)
            for v in variables
            if v.causality == "input" and v.type == "Real" and v.start is not None
        }
        self.independent = next(
            ((v.name, v.valueReference) for v in variables
             if v.causality == "independent" and v.type == "Real"),
            None,
        )
        used = {v.valueReference for v in variables}
        self.unused_reference = max(used, default=-1) + 1
        if self.unused_reference >= 2**32:  # fmi2ValueReference is 32 bits: take the first gap
            self.unused_reference = next(vr for vr in range(2**32) if vr not in used)
        self.anchor: FMU2Slave | None = None
        self.on_fact: Callable[[str, str], None] = lambda fact, reason: None  # the child passes them on

    def learn(self, fact: str, reason: str) -> None:
        """Record what a step learnt for the later steps (and the later child processes)."""
        if fact not in self.facts:
            self.facts[fact] = reason
            self.on_fact(fact, reason)

    def _plan_run(self, experiment) -> None:
        """The default run (`plan`, `tolerance`, and `plan_note`, how they follow from the
        DefaultExperiment) and the default step `step_size` the probes use too."""

        def number(name: str) -> float | None:
            value = getattr(experiment, name, None) if experiment is not None else None
            return float(value) if value not in (None, "") else None

        start, stop, step = number("startTime") or 0.0, number("stopTime"), number("stepSize")
        self.tolerance = number("tolerance")
        self.stop_time = stop if stop is not None and stop > start else None  # for fmi2SetupExperiment
        if self.stop_time is not None:
            span, spanned = stop - start, "the DefaultExperiment's span"
        else:
            span, spanned = DEFAULT_SPAN, f"{DEFAULT_SPAN:g} s: no DefaultExperiment stopTime"
        if step is not None and step > 0:
            h, stepped = step, "h = the DefaultExperiment's stepSize"
        else:
            h = span / DEFAULT_INTERVALS
            stepped = (f"no DefaultExperiment stepSize: h = span/{DEFAULT_INTERVALS}, fmpy's default output "
                       "interval")
        if span / h > MAX_STEPS:
            spanned += f", shortened to {MAX_STEPS} steps (of {span:g} s)"
            span = MAX_STEPS * h
        self.start_time, self.step_size = start, h
        self.plan = Plan.over(start, span, h)
        self.plan_note = f"{spanned}; {stepped}"

    def load(self) -> None:
        if self.anchor is None:
            self.anchor = self.slave()

    def slave(self, guid: str | None = None) -> FMU2Slave:
        """A new FMU2Slave on the library (`guid`: the GUID it passes to fmi2Instantiate, default the
        description's)."""
        slave = new_slave(self.md, self.directory, "conformance")
        if guid is not None:
            slave.guid = guid
        return slave

    def instance(self, name: str, own_library: bool = False) -> CheckedInstance:
        """An instance on the anchor library (one at a time) or, `own_library`, on its own FMU2Slave."""
        self.load()
        return CheckedInstance(self, self.slave() if own_library else self.anchor, name)

    def no_instance(self, exc: Exception) -> str:
        """Why a rule is not run when its fmi2Instantiate returned NULL (`exc`)."""
        if NO_INSTANCE in self.facts:
            return f"not run: {self.facts[NO_INSTANCE]}"
        return f"not run: {exc}"

    def close(self) -> None:
        if self.anchor is not None:
            self.anchor.freeLibrary()
            self.anchor = None


def _excitation(v) -> float:
    """A value for a Real input that moves the model: a quarter of the way from its start towards its
    max (or min); its start value if it is unbounded (its meaning is unknown)."""
    start = float(v.start)
    high = float(v.max) if v.max is not None else None
    low = float(v.min) if v.min is not None else None
    if high is not None and high > start:
        return start + 0.25 * (high - start)
    if low is not None and low < start:
        return start - 0.25 * (start - low)
    return start


