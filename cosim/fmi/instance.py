"""One FMI 2.0 co-simulation instance on fmpy's `FMU2Slave`: the master's, the checker's and the hosts'.

`Instance` instantiates at construction with log callbacks routed to it (`cosim.fmi.fmilog`: many
instances in one process), keeps the FMU's last `LOG_LINES` messages as (status, message) pairs,
marks itself `fatal` after an fmi2Fatal (FMI 2.0: nothing may be called then) and `free()`s exactly
once: fmi2Terminate if it was initialized, fmi2FreeInstance, then its library if it owns it (an
instance on a library kept loaded for several instances does not).
"""

from __future__ import annotations

import collections
from pathlib import Path

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.model_description import ModelDescription

from .fmilog import release, routed_callbacks
from .status import FATAL, OK, status_label, status_name

LOG_LINES = 20


def new_slave(description: ModelDescription, directory: Path, name: str) -> FMU2Slave:
    """fmpy's FMU2Slave of the extracted FMU in `directory` (loads its library; nothing instantiated)."""
    return FMU2Slave(
        guid=description.guid,
        unzipDirectory=str(directory),
        modelIdentifier=description.coSimulation.modelIdentifier,
        instanceName=name,
    )


class InstantiateError(RuntimeError):
    """fmi2Instantiate returned NULL; `instance` is the (freed) instance, whose `log` may say why."""

    def __init__(self, instance: Instance):
        super().__init__("fmi2Instantiate returned NULL")
        self.instance = instance


class Instance:
    """One instance on `slave` (instantiated here; `free()` always). `initialized` is the caller's to
    set once fmi2EnterInitializationMode succeeded (free then terminates first)."""

    def __init__(self, slave: FMU2Slave, name: str, logging: bool = False, owns_library: bool = True):
        self.slave, self.name, self.owns_library = slave, name, owns_library
        self.log: collections.deque[tuple[int, str]] = collections.deque(maxlen=LOG_LINES)
        self.callbacks, self._log_key = routed_callbacks(self._on_log)
        self.freed = self.fatal = self.initialized = False
        slave.instanceName = name
        try:
            slave.instantiate(callbacks=self.callbacks, loggingOn=logging)
        except Exception:
            self.freed = True
            self._release()
            raise InstantiateError(self) from None

    def _on_log(self, status: int, _category: str, message: str) -> None:
        self.log.append((status, message))

    def log_lines(self, label=status_name) -> list[str]:
        """The kept messages as `[<label of the status>] message`."""
        return [f"[{label(status)}] {message}" for status, message in self.log]

    def last_log(self) -> str:
        """The two most recent warning-or-worse messages (else the last message), one line, with the
        short status labels (`[Error] ...`)."""
        bad = [f"[{status_label(s)}] {m}" for s, m in self.log if s != OK]
        return " | ".join(bad[-2:] or self.log_lines(status_label)[-1:])

    def status(self, function: str, *args) -> int:
        """fmpy's raw `fmi2...` function on this instance's component: its status (never raises)."""
        try:
            status = getattr(self.slave, function)(self.slave.component, *args)
        except FMICallException as exc:
            status = exc.status
        if status == FATAL:
            self.fatal = True
        return int(status)

    def free(self) -> None:
        """Terminate (if initialized and not broken) and free; never raises on a failing terminate."""
        if self.freed:
            return
        self.freed = True
        try:
            if self.initialized and not self.fatal:
                self.slave.fmi2Terminate(self.slave.component)
        except Exception:  # noqa: S110 - a failing terminate must not keep the instance alive
            pass
        try:
            if not self.fatal:
                self.slave.fmi2FreeInstance(self.slave.component)
        finally:
            self._release()

    def _release(self) -> None:
        if self.owns_library:
            self.slave.freeLibrary()
        release(self._log_key)
