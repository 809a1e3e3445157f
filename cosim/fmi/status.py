"""FMI 2.0 status codes (fmi2Status, FMI 2.0 section 2.1.3) and their names, for every message here."""

from __future__ import annotations

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")


def status_name(status: int) -> str:
    """`fmi2Error` for 3; `status 7` for a value FMI 2.0 does not define."""
    return NAMES[status] if 0 <= status < len(NAMES) else f"status {status}"


def status_label(status: int) -> str:
    """The short form a log line starts with: `Error` for 3 (`status 7` for an undefined value)."""
    return status_name(status).removeprefix("fmi2")
