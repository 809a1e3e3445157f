"""Exceptions of the clutch domain, each with a one-line message that names where and why."""


class ClutchFmuError(Exception):
    """Base class. Inside an FMU the slave turns it into a logged fmi2Error (`python_fmus/slave_base.py`)."""


class ParameterError(ClutchFmuError, ValueError):
    """A parameter file or value is invalid: the message names the file (or FMU) and the key."""
