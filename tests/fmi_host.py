"""A minimal fmpy host for tests: instantiate an FMU with FMU2Slave and address variables by name."""

from __future__ import annotations

from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


class Host:
    """One FMU instance driven by fmpy's FMU2Slave (no project code in the FMI path)."""

    def __init__(self, fmu: Path, name: str = "instance", unzip_dir: str | None = None, logging: bool = True):
        self.md = read_model_description(str(fmu))
        self.unzip_dir = unzip_dir or extract(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate(loggingOn=logging)

    def set(self, **values) -> None:
        for name, value in values.items():
            if self.types[name] == "Integer":
                self.slave.setInteger([self.vr[name]], [int(value)])
            else:
                self.slave.setReal([self.vr[name]], [float(value)])

    def get(self, *names: str) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def get_int(self, *names: str) -> list[int]:
        return self.slave.getInteger([self.vr[n] for n in names])

    def initialize(self, start_time: float = 0.0, **parameters) -> None:
        self.slave.setupExperiment(startTime=start_time)
        self.set(**parameters)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()
