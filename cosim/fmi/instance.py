"""One FMI 2.0 co-simulation instance on fmpy's `FMU2Slave`: the master's, the checker's and the hosts'.

`Instance` instantiates at construction with log callbacks routed to it (`cosim.fmi.fmilog`: many
instances in one process), keeps the FMU's last `LOG_LINES` messages as (status, message) pairs,
marks itself `fatal` after an fmi2Fatal (FMI 2.0: nothing may be called then) and `free()`s exactly
once: fmi2Terminate if it was initialized, fmi2FreeInstance, then its library if it owns it (an
instance on a library kept loaded for several instances does not).
"""

from __future__ import annotations

import collections
import os
import platform
import struct
from pathlib import Path

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.model_description import ModelDescription

from .description import binary_member
from .fmilog import release, routed_callbacks
from .status import FATAL, OK, status_label, status_name

LOG_LINES = 20
ELF_MACHINES = {"x86_64": 62, "amd64": 62, "aarch64": 183, "arm64": 183}  # e_machine of the host's libraries
ELF_HEADER, PROGRAM_HEADER, SECTION_HEADER = 64, 56, 64  # [bytes] ELF64
PT_LOAD, PT_DYNAMIC, ET_DYN = 1, 2, 3


def library_problem(library: Path) -> str | None:
    """Why the linux64 shared library `library` cannot be given to dlopen safely, or None: it must be a
    64-bit little-endian ELF shared object for this machine whose program headers, loaded segments and
    section headers lie inside the file (a truncated library would be mapped past its end: SIGBUS)."""
    try:
        size = library.stat().st_size
        with open(library, "rb") as f:
            head = f.read(ELF_HEADER)
            if len(head) < ELF_HEADER or head[:4] != b"\x7fELF":
                return "is not an ELF shared library (no ELF header)"
            if head[4] != 2 or head[5] != 1:
                return "is not a 64-bit little-endian ELF library (not linux64)"
            e_type, e_machine = struct.unpack_from("<HH", head, 16)
            phoff, shoff = struct.unpack_from("<QQ", head, 32)
            phentsize, phnum, shentsize, shnum = struct.unpack_from("<HHHH", head, 54)
            if e_type != ET_DYN:
                return f"is not a shared library (ELF type {e_type})"
            machine = ELF_MACHINES.get(platform.machine().lower())
            if machine is not None and e_machine != machine:
                return f"is built for another machine (ELF machine {e_machine}, this one is {machine})"
            if phentsize != PROGRAM_HEADER or phnum == 0:
                return "has no ELF program headers"
            if phoff + phnum * PROGRAM_HEADER > size:
                return f"is truncated: its program headers end at byte {phoff + phnum * PROGRAM_HEADER}, " \
                       f"the file has {size} bytes"
            if shoff and (shentsize != SECTION_HEADER or shoff + shnum * SECTION_HEADER > size):
                return f"is truncated: its section headers end at byte {shoff + shnum * shentsize}, " \
                       f"the file has {size} bytes"
            f.seek(phoff)
            table = f.read(phnum * PROGRAM_HEADER)
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    for k in range(phnum):
        p_type, _, p_offset, _, _, p_filesz = struct.unpack_from("<IIQQQQ", table, k * PROGRAM_HEADER)
        if p_type in (PT_LOAD, PT_DYNAMIC) and p_offset + p_filesz > size:
            end = p_offset + p_filesz
            return f"is truncated: its segment {k} ends at byte {end}, the file has {size} bytes"
    return None


class LibraryError(OSError):
    """A library `library_problem` refuses before dlopen: `problem` says why (`str()`: path: problem)."""

    def __init__(self, library: Path, problem: str):
        super().__init__(f"{library}: {problem}")
        self.library, self.problem = library, problem


def new_slave(description: ModelDescription, directory: Path, name: str) -> FMU2Slave:
    """fmpy's FMU2Slave of the extracted FMU in `directory` (loads its library; nothing instantiated).
    A library that cannot be loaded safely (`library_problem`) is a `LibraryError` (an OSError, as
    dlopen's own refusals are) before dlopen."""
    identifier = description.coSimulation.modelIdentifier
    library = Path(directory) / binary_member(identifier)
    problem = library_problem(library) if library.is_file() else None
    if problem:
        raise LibraryError(library, problem)
    cwd = os.getcwd()  # fmpy changes into the library's folder and, when dlopen fails, stays there
    try:
        return FMU2Slave(
            guid=description.guid,
            unzipDirectory=str(directory),
            modelIdentifier=identifier,
            instanceName=name,
        )
    except OSError:
        raise
    except Exception as exc:  # fmpy wraps dlopen's OSError in an Exception: the OSError, its reason
        if isinstance(exc.__context__, OSError):
            raise OSError(str(exc.__context__)) from exc
        raise
    finally:
        os.chdir(cwd)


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
