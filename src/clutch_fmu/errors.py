"""Exceptions of the clutch domain, each with a one-line message that names where and why.

Every exception clutch_fmu defines derives from `ClutchFmuError`; BuildError and IntegrationError are
RuntimeErrors too, as they were before they moved here."""


class ClutchFmuError(Exception):
    """Base class. Inside an FMU the slave turns it into a logged fmi2Error (`python_fmus/slave_base.py`)."""


class ParameterError(ClutchFmuError, ValueError):
    """A parameter file or value is invalid: the message names the file (or FMU) and the key."""


class BuildError(ClutchFmuError, RuntimeError):
    """An FMU could not be built (no compiler, a source missing, the compiler failed): which and why."""


class IntegrationError(ClutchFmuError, RuntimeError):
    """The plant's solver could not meet its tolerance (step size underflow, non-finite state, too many
    stick/slip switches)."""
