"""The shared C layer of our C FMUs (clutch_fmu/c_fmus/common/cfmu.c) on its smallest model, the Lag
of tests/cfmu_lag (y' = (u - y) / tau, exact over each step): the checks every call gets, the
outputs hook, the error phase, and the source FMU built from it."""

from __future__ import annotations

import math
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from clutch_fmu.c_fmus.build import build_c_fmu
from cosim.conformance.check import check_fmu, failures
from cosim.master import fmilog

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cfmu_lag"))
from lag_spec import LAG  # noqa: E402


@pytest.fixture(scope="module")
def lag(tmp_path_factory) -> Path:
    return build_c_fmu(LAG, tmp_path_factory.mktemp("lag"))


class Lag:
    """One Lag instance through fmpy, its log kept."""

    def __init__(self, fmu: Path):
        md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.log: list[str] = []
        callbacks, self._key = fmilog.routed_callbacks(lambda status, category, text: self.log.append(text))
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName="lag")
        self.slave.instantiate(callbacks=callbacks)

    def start(self, **parameters: float) -> None:
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        for name, value in parameters.items():
            self.set(name, value)
        self.slave.exitInitializationMode()

    def set(self, name: str, value: float) -> None:
        self.slave.setReal([self.vr[name]], [value])

    def get(self, name: str) -> float:
        return self.slave.getReal([self.vr[name]])[0]

    def refused(self, call, *args) -> str:
        """The call returns fmi2Error; the line it logged."""
        self.log.clear()
        with pytest.raises(FMICallException) as info:
            call(*args)
        assert info.value.status == 3
        assert len(self.log) == 1
        return self.log[0]

    def close(self) -> None:
        self.slave.freeInstance()
        fmilog.release(self._key)


def test_the_lag_is_exact_and_its_feedthrough_follows_the_input(lag):
    m = Lag(lag)
    m.start(tau=0.1, y0=0.5)
    assert m.get("y") == 0.5 and m.slave.getInteger([m.vr["steps"]]) == [0]
    m.set("u", 2.0)
    assert m.get("u_twice") == 4.0  # the outputs hook ran on the read after the set
    for k in range(10):
        m.slave.doStep(k * 0.01, 0.01)
    assert m.get("y") == pytest.approx(2.0 + (0.5 - 2.0) * math.exp(-1.0), rel=1e-12)
    assert m.slave.getInteger([m.vr["steps"]]) == [10]
    m.close()


def test_every_set_is_checked_and_a_refused_call_changes_nothing(lag):
    m = Lag(lag)
    m.start()
    s, vr = m.slave, m.vr
    assert "u = 11 is outside [-10, 10]" in m.refused(s.setReal, [vr["u"], vr["u"]], [3.0, 11.0])
    assert m.get("u") == 0.0  # the first value of the refused call was not applied either
    assert "u = nan is not finite" in m.refused(s.setReal, [vr["u"]], [float("nan")])
    assert "y is not an input or a parameter" in m.refused(s.setReal, [vr["y"]], [1.0])
    assert "parameter tau is fixed after initialization" in m.refused(s.setReal, [vr["tau"]], [0.2])
    assert "value reference 99 is not a variable of Lag" in m.refused(s.getReal, [99])
    assert "(steps) is not a Real variable but Integer" in m.refused(s.getReal, [vr["steps"]])
    m.set("fail_above", 1.0)  # tunable: allowed in step mode
    assert "the step starts at t = 0.5 s but the FMU is at t = 0 s" in m.refused(s.doStep, 0.5, 0.01)
    assert "communication step size must be > 0 s" in m.refused(s.doStep, 0.0, 0.0)
    m.close()


def test_a_failed_step_puts_the_instance_in_the_error_phase(lag):
    m = Lag(lag)
    m.start(fail_above=1.0)
    m.set("u", 2.0)
    m.log.clear()
    with pytest.raises(FMICallException):
        m.slave.doStep(0.0, 0.01)
    assert "u = 2 is above fail_above = 1" in m.log[0] and "the step from t = 0" in m.log[1]
    assert "not allowed in phase error" in m.refused(m.slave.doStep, 0.0, 0.01)
    assert m.get("y") == 0.0  # reading what it holds is still allowed
    m.slave.reset()  # and reset brings it back
    m.start()
    m.slave.doStep(0.0, 0.01)
    m.close()


def test_a_bad_parameter_fails_initialization_with_its_reason(lag):
    m = Lag(lag)
    m.slave.setupExperiment(startTime=0.0)
    m.slave.enterInitializationMode()
    m.set("tau", -1.0)
    m.log.clear()
    with pytest.raises(FMICallException):
        m.slave.exitInitializationMode()
    assert "tau = -1 s must be > 0" in m.log[0]
    m.close()


def test_an_integer_set_with_one_bad_value_changes_nothing(fmu_dir):
    """Integers (the driveline's gear, 0..5) go through the same checks, all before any is applied."""
    md = read_model_description(str(fmu_dir / "VehicleDriveline.fmu"))
    gear = next(v.valueReference for v in md.modelVariables if v.name == "gear")
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_dir / "VehicleDriveline.fmu")),
                  modelIdentifier="VehicleDriveline", instanceName="drv")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setInteger([gear], [2])
    with pytest.raises(FMICallException):
        s.setInteger([gear, gear], [3, 9])
    assert s.getInteger([gear]) == [2]
    s.freeInstance()


def test_the_source_fmu_passes_check_and_carries_its_sources(lag):
    assert failures(check_fmu(lag)) == []
    with zipfile.ZipFile(lag) as z:
        names = set(z.namelist())
        header = z.read("sources/model_variables.h").decode()
    assert {"sources/cfmu.c", "sources/cfmu.h", "sources/lag.c", "sources/model_variables.h",
            "sources/buildDescription.xml", "binaries/linux64/Lag.so"} <= names
    assert "#define VR_tau 4" in header and 'CFMU_MODEL_IDENTIFIER "Lag"' in header
