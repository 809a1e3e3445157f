"""Drive the TripleStepControllerC FMU (or its Python twin: the same interface) open loop on a
recorded closed loop (studies.closed_loop.run_closed_loop's rows), for the tests that compare the two."""

from __future__ import annotations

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
