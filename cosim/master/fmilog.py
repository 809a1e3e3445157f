"""The process-wide FMU log router moved to `cosim.fmi.fmilog` (the master and the checker share it);
this name stays for callers outside cosim."""

from ..fmi.fmilog import Sink, release, routed_callbacks

__all__ = ["Sink", "release", "routed_callbacks"]
