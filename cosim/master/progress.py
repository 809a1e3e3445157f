"""Where a run is: the unit, the FMI call and the simulated time, for a parent that supervises it.

The master writes two 64-bit words before each FMI call: `code` (the unit and the call, unit index
times CALL_RADIX plus the call's index) and `time_ns` (the communication point [ns]). In a supervised
child (`cosim.supervisor`) they live in a small file mapped in memory, so what the child last wrote
survives its crash, exit or kill and the parent reads it (`Progress.read`); elsewhere in a private
buffer (the same two stores, nobody reads them). The names behind the indices go into the file's
header as JSON when a unit or a call is first seen (rare: at instantiation and at the first calls).

The hot loop (`cosim.master.algorithm.Master`) stores precomputed codes (`code(unit, call)`): two
ctypes stores per unit and step, about 0.05 us each.
"""

from __future__ import annotations

import ctypes
import json
import mmap
import sys
from dataclasses import dataclass
from pathlib import Path

CALL_RADIX = 64  # code = unit index * CALL_RADIX + call index
NO_TIME = -(2**63)  # time_ns before any time is known (instantiation)
SIZE, HEADER_AT = 4096, 64  # the file's size; where the JSON names start (after the two words)


@dataclass(frozen=True)
class Where:
    """What a run was doing: the unit ("" none yet), the FMI call ("" none) and the time [s] (None:
    before the first communication point)."""

    unit: str = ""
    call: str = ""
    time: float | None = None


class Progress:
    """The record one process writes: over `path` (a file mapped in memory) or a private buffer."""

    def __init__(self, path: Path | None = None):
        self.path = path
        if path is not None:
            with open(path, "wb+") as f:
                f.write(b"\0" * SIZE)
                f.flush()
                self._buffer: mmap.mmap | bytearray = mmap.mmap(f.fileno(), SIZE)
        else:
            self._buffer = bytearray(SIZE)
        self.words = (ctypes.c_int64 * 2).from_buffer(self._buffer)  # [code, time_ns]
        self.words[0], self.words[1] = -1, NO_TIME
        self.units: dict[str, int] = {}
        self.calls: dict[str, int] = {}

    def code(self, unit: str, call: str) -> int:
        """The code of `call` on `unit` (names registered in the header when new)."""
        new = unit not in self.units or call not in self.calls
        unit_index = self.units.setdefault(unit, len(self.units))
        call_index = self.calls.setdefault(call, len(self.calls))
        if call_index >= CALL_RADIX:
            raise ValueError(f"more than {CALL_RADIX} FMI call names in one progress record")
        if new:
            self._write_header()
        return unit_index * CALL_RADIX + call_index

    def at(self, unit: str, call: str, time: float | None) -> None:
        """About to make `call` on `unit` at `time` [s] (None: no time yet); outside the hot loop."""
        self.words[0] = self.code(unit, call)
        if time is not None:
            self.words[1] = round(time * 1e9)

    def _write_header(self) -> None:
        data = json.dumps({"units": list(self.units), "calls": list(self.calls)}).encode()
        if len(data) + 1 > SIZE - HEADER_AT:
            data = json.dumps({"units": [], "calls": []}).encode()  # too many names: indices only
        self._buffer[HEADER_AT : HEADER_AT + len(data) + 1] = data + b"\n"

    def close(self) -> None:
        del self.words
        if isinstance(self._buffer, mmap.mmap):
            self._buffer.close()

    @staticmethod
    def read(path: Path) -> Where:
        """What the record at `path` last said (an empty `Where` if nothing readable)."""
        try:
            data = Path(path).read_bytes()
            code, time_ns = (int.from_bytes(data[i : i + 8], sys.byteorder, signed=True) for i in (0, 8))
            names = json.loads(data[HEADER_AT:].split(b"\n", 1)[0] or b"{}")
        except (OSError, ValueError):
            return Where()
        if code < 0:
            return Where()
        units, calls = names.get("units", []), names.get("calls", [])
        unit_index, call_index = divmod(code, CALL_RADIX)
        unit = units[unit_index] if unit_index < len(units) else f"unit #{unit_index}"
        call = calls[call_index] if call_index < len(calls) else f"call #{call_index}"
        return Where(unit, call, None if time_ns == NO_TIME else time_ns / 1e9)


_current = Progress()


def current() -> Progress:
    """This process's record (a private one unless `install` gave another)."""
    return _current


def install(progress: Progress) -> None:
    """Make `progress` this process's record (the supervised child does, at its start)."""
    global _current
    _current = progress
