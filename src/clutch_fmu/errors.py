"""Exceptions of the clutch domain, each with a one-line message that names where and why."""


class ClutchFmuError(Exception):
    """Base class. Raised inside an FMU it becomes fmi2Error (see `clutch_fmu.fmu.shim`), not fatal."""


class ParameterError(ClutchFmuError, ValueError):
    """A parameter file or value is invalid: the message names the file (or FMU) and the key."""
