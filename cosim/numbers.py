"""One check for the numbers a user gives (flags, system files, FMU DefaultExperiments, parameter values):
finite, within the master's clock, positive where a step is meant. Each caller turns the reason into
its own one-line error (argparse's, `SystemFileError`, `CosimError`) naming the flag or element."""

from __future__ import annotations

import argparse
import math

from .errors import CosimError

# The master counts time in whole nanoseconds (64-bit in FMI hosts): |t| beyond 2**63 ns cannot be stepped.
MAX_SECONDS = 9.2e9  # [s], about 292 years: 2**63 ns is 9.22e9 s


def time_problem(value: object, step: bool = False) -> str | None:
    """Why `value` is not a usable time [s] (a step if `step`: also > 0), or None if it is."""
    problem = value_problem(value)
    if problem:
        return problem
    number = float(value)  # type: ignore[arg-type]
    if abs(number) > MAX_SECONDS:
        return f"is beyond the master's nanosecond clock (at most {MAX_SECONDS:g} s)"
    if step and not number > 0.0:
        return "is not a positive step"
    return None


def value_problem(value: object) -> str | None:
    """Why `value` is not a usable Real value (a parameter or start value): NaN or infinite; or None."""
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        return "is not a number"
    if not math.isfinite(number):
        return "is not a finite number"
    return None


def checked_time(value: float, what: str, step: bool = False) -> float:
    """`value` [s] if usable (`time_problem`), else CosimError `WHAT VALUE s REASON`."""
    problem = time_problem(value, step)
    if problem:
        raise CosimError(f"{what} {value!r} s {problem}")
    return float(value)


def seconds_flag(text: str) -> float:
    """An argparse `type=` for a time flag [s]: argparse names the flag in its one-line error."""
    return _flag(text, step=False)


def step_flag(text: str) -> float:
    """An argparse `type=` for a step flag [s] (> 0)."""
    return _flag(text, step=True)


def _flag(text: str, step: bool) -> float:
    problem = time_problem(text, step)
    if problem == "is not a number":
        raise argparse.ArgumentTypeError(f"invalid float value: '{text}'")  # argparse's own words
    if problem:
        raise argparse.ArgumentTypeError(f"'{text}' {problem}")
    return float(text)


def number_flag(text: str) -> float:
    """An argparse `type=` for a finite number flag (a duty, a position)."""
    problem = value_problem(text)
    if problem == "is not a number":
        raise argparse.ArgumentTypeError(f"invalid float value: '{text}'")
    if problem:
        raise argparse.ArgumentTypeError(f"'{text}' {problem}")
    return float(text)
