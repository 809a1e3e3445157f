"""What an FMI 2.0 co-simulation binary exports (`FMI2_CS_FUNCTIONS`), and the header facts and export
names of a win64 binary, a PE32+ image (`read_pe`), read without loading it (the win64-binary rule)."""

from __future__ import annotations

import struct
from dataclasses import dataclass

# Every function an FMI 2.0 co-simulation binary exports (also those it does not support: they return
# fmi2Error).
FMI2_CS_FUNCTIONS = tuple(
    f"fmi2{name}"
    for name in (
        "GetTypesPlatform", "GetVersion", "SetDebugLogging", "Instantiate", "FreeInstance",
        "SetupExperiment", "EnterInitializationMode", "ExitInitializationMode", "Terminate", "Reset",
        "GetReal", "GetInteger", "GetBoolean", "GetString", "SetReal", "SetInteger", "SetBoolean",
        "SetString", "GetFMUstate", "SetFMUstate", "FreeFMUstate", "SerializedFMUstateSize",
        "SerializeFMUstate", "DeSerializeFMUstate", "GetDirectionalDerivative",
        "SetRealInputDerivatives", "GetRealOutputDerivatives", "DoStep", "CancelStep", "GetStatus",
        "GetRealStatus", "GetIntegerStatus", "GetBooleanStatus", "GetStringStatus",
    )
)

IMAGE_FILE_MACHINE_AMD64 = 0x8664
IMAGE_FILE_DLL = 0x2000
PE32_PLUS = 0x20B


@dataclass(frozen=True)
class PeFile:
    machine: int
    is_dll: bool
    magic: int
    exports: tuple[str, ...]


def read_pe(data: bytes) -> PeFile:
    """The machine, DLL flag, optional-header magic and exported names of the PE image `data`;
    ValueError naming what is not PE."""
    try:
        return _read_pe(data)
    except (struct.error, IndexError, UnicodeDecodeError) as exc:  # a header pointing past the end
        raise ValueError(f"a truncated or corrupt PE image ({exc})") from None


def _read_pe(data: bytes) -> PeFile:
    if data[:2] != b"MZ":
        raise ValueError("no MZ header")
    pe = struct.unpack_from("<I", data, 0x3C)[0]
    if data[pe:pe + 4] != b"PE\0\0":
        raise ValueError("no PE signature")
    machine, n_sections = struct.unpack_from("<HH", data, pe + 4)
    optional_size, characteristics = struct.unpack_from("<HH", data, pe + 20)
    optional = pe + 24
    magic = struct.unpack_from("<H", data, optional)[0]
    if magic != PE32_PLUS:
        return PeFile(machine, bool(characteristics & IMAGE_FILE_DLL), magic, ())
    export_rva, _ = struct.unpack_from("<II", data, optional + 112)  # data directory 0: exports
    sections = [struct.unpack_from("<IIII", data, optional + optional_size + 40 * i + 8)
                for i in range(n_sections)]  # virtual size, virtual address, raw size, raw pointer

    def offset(rva: int) -> int:
        for vsize, vaddr, rsize, raw in sections:
            if vaddr <= rva < vaddr + max(vsize, rsize):
                return rva - vaddr + raw
        raise ValueError(f"RVA {rva:#x} is in no section")

    names: list[str] = []
    if export_rva:
        directory = offset(export_rva)
        n_names, names_rva = struct.unpack_from("<I", data, directory + 24)[0], \
            struct.unpack_from("<I", data, directory + 32)[0]
        table = offset(names_rva)
        for i in range(n_names):
            start = offset(struct.unpack_from("<I", data, table + 4 * i)[0])
            names.append(data[start:data.index(b"\0", start)].decode("ascii"))
    return PeFile(machine, bool(characteristics & IMAGE_FILE_DLL), magic, tuple(names))
