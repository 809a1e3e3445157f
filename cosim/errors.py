"""The master's errors: each a single line that names the file or unit, the element and the reason."""

from __future__ import annotations


class CosimError(RuntimeError):
    """Base class of everything the master refuses or reports."""


class SystemFileError(CosimError):
    """A malformed or unsafe system, parameter or FMU file: `file:line: <element>: reason`."""

    def __init__(self, path: object, reason: str, element: str | None = None, line: int | None = None):
        where = f"{path}:{line}" if line else f"{path}"
        super().__init__(f"{where}: {'<' + element + '>: ' if element else ''}{reason}")
        self.path, self.element, self.line, self.reason = path, element, line, reason


class InterfaceError(CosimError):
    """The units of a system do not fit together; `problems` lists every mismatch, not only the first."""

    def __init__(self, summary: str, problems: list[str]):
        super().__init__(f"{summary}: " + "; ".join(problems))
        self.problems = problems


class SimulationError(CosimError):
    """An FMU failed during the run: which unit, which call, at what time, and what it logged."""

    def __init__(self, unit: str, function: str, status: str, time: float, log: str = ""):
        detail = f" ({log})" if log else ""
        super().__init__(f"unit '{unit}': {function} returned {status} at t = {time:.9g} s{detail}")
        self.unit, self.function, self.status, self.time = unit, function, status, time


class NonFiniteOutput(SimulationError):
    """An FMU gave a Real output that is NaN or infinite (`cosim.master.step_calls.check_finite`): the
    unit, the variable, its value and the time, as `unit 'U': fmi2GetReal at t = T s: REASON`."""

    def __init__(self, unit: str, variable: str, value: float, time: float):
        CosimError.__init__(
            self, f"unit '{unit}': fmi2GetReal at t = {time:.9g} s: output '{variable}' is {value!r}, not a "
            "finite number (FMI 2.0 section 2.2.7: a Real lies within its min and max, by default the "
            "largest finite numbers)")
        self.unit, self.function, self.status, self.time = unit, "fmi2GetReal", "fmi2OK", time
        self.variable, self.value = variable, value
