"""Drive the TripleStepControllerC FMU (or its Python twin: the same interface) open loop on a
recorded closed loop (studies.closed_loop.run_closed_loop's rows), for the tests that compare the two."""

from __future__ import annotations

import ctypes
import functools
import tempfile
import zipfile

import numpy as np

from clutch_fmu.control.settings import load_controller

from fmi_host import Host

TS = load_controller().sample_time


def run_c(fmu, variant: int, rec: np.ndarray, **parameters) -> np.ndarray:
    """The C FMU's u [1] on the recorded inputs of `rec`, one 1 ms step per row."""
    host = Host(fmu, "tsc")
    try:
        host.slave.setupExperiment(startTime=0.0)
        host.set(variant=variant, position_ref=rec["reference"][0], position=rec["position"][0],
                 current=rec["current"][0], **parameters)
        host.slave.enterInitializationMode()
        host.slave.exitInitializationMode()
        out = np.empty(len(rec))
        for k in range(len(rec)):
            host.set(position_ref=rec["reference"][k], position=rec["position"][k], current=rec["current"][k])
            out[k] = host.get("u")[0]
            host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
        return out
    finally:
        host.close()


def replay(host: Host, rec: np.ndarray, first: int, last: int, *outputs: str) -> np.ndarray:
    """Rows first..last-1 of `rec` through an initialized controller `host` (set the inputs, read
    `outputs` (default u), step 1 ms): the values read, one row per sample."""
    names = outputs or ("u",)
    out = np.empty((last - first, len(names)))
    for k in range(first, last):
        host.set(position_ref=rec["reference"][k], position=rec["position"][k], current=rec["current"][k])
        out[k - first] = host.get(*names)
        host.slave.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
    return out


def state_replay(host: Host, rec: np.ndarray, mid: int, *outputs: str) -> tuple[np.ndarray, ...]:
    """`replay` rows 0..mid-1, getFMUstate (and serialize it), rows mid.. (first), setFMUstate and
    again (again), the deserialized copy and again (copied): (head, first, again, copied)."""
    head = replay(host, rec, 0, mid, *outputs)
    state = host.slave.getFMUstate()
    serialized = host.slave.serializeFMUstate(state)
    first = replay(host, rec, mid, len(rec), *outputs)
    host.slave.setFMUstate(state)
    again = replay(host, rec, mid, len(rec), *outputs)
    host.slave.setFMUstate(host.slave.deSerializeFMUstate(serialized))
    copied = replay(host, rec, mid, len(rec), *outputs)
    return head, first, again, copied


@functools.cache
def c_library(fmu):
    """The FMU's linux64 binary, loaded through ctypes (for its exported test hooks)."""
    folder = tempfile.mkdtemp(prefix="tsc-lib-")
    with zipfile.ZipFile(fmu) as z:
        z.extract("binaries/linux64/TripleStepControllerC.so", folder)
    return ctypes.CDLL(f"{folder}/binaries/linux64/TripleStepControllerC.so")
