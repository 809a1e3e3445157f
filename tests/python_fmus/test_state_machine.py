"""The pythonfmu FMUs defend the FMI state machine (issue 17, item 6): a non-finite or wrong
communication point is fmi2Error and the time check stays armed; initialization calls in step mode
are fmi2Error with the state unchanged."""

from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

from fmi_host import Host

ERROR = r"status 3 \(error\)"
FMUS = ("ClutchActuator", "TripleStepController", "PIDController")


def stepping(fmu_dir, name: str) -> Host:
    host = Host(fmu_dir / f"{name}.fmu", "inst")
    host.initialize()
    return host


@pytest.mark.parametrize("name", FMUS)
@pytest.mark.parametrize(("t", "h", "reason"), [
    (math.nan, 1e-3, "communication point nan s is not finite"),
    (math.inf, 1e-3, "communication point inf s is not finite"),
    (0.0, math.nan, "communication step size nan s is not finite"),
    (0.0, math.inf, "communication step size inf s is not finite"),
    (123.0, 1e-3, "doStep from t = 123.0 s, but the model is at t = 0.0 s"),
])
def test_a_bad_communication_point_is_refused_and_the_check_stays_armed(fmu_dir, capsys, name, t, h, reason):
    host = stepping(fmu_dir, name)
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.doStep(t, h)
    assert f"inst: {'doStep: ' if 'finite' in reason else ''}{reason}" in capsys.readouterr().out
    host.slave.doStep(0.0, 1e-3)  # the correct next step works
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.doStep(123.0, 1e-3)  # and a wrong one after it is refused again
    assert "doStep from t = 123.0 s, but the model is at t = 0.001 s" in capsys.readouterr().out
    host.slave.doStep(1e-3, 1e-3)
    host.close()


def test_the_plant_time_is_untouched_by_a_refused_step(actuator_fmu):
    host = Host(actuator_fmu, "plant")
    host.initialize()
    host.set(u=0.5)
    for k in range(3):
        host.slave.doStep(k * 1e-3, 1e-3)
    before = host.get("position", "velocity", "current")
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.doStep(math.nan, 1e-3)
    assert host.get("position", "velocity", "current") == before
    host.slave.doStep(3e-3, 1e-3)
    assert host.slave.getRealStatus(2) == pytest.approx(4e-3)  # fmi2LastSuccessfulTime
    assert host.get("position")[0] > before[0]
    host.close()


@pytest.mark.parametrize("name", FMUS)
@pytest.mark.parametrize("call", ["setupExperiment", "enterInitializationMode", "exitInitializationMode"])
def test_initialization_calls_in_step_mode_are_refused(fmu_dir, capsys, name, call):
    host = stepping(fmu_dir, name)
    host.slave.doStep(0.0, 1e-3)
    host.slave.doStep(1e-3, 1e-3)
    with pytest.raises(FMICallException, match=ERROR):
        getattr(host.slave, call)()
    function = f"fmi2{call[0].upper()}{call[1:]}"
    assert f"inst: {function}: not allowed in phase 'stepping'" in capsys.readouterr().out
    host.slave.doStep(2e-3, 1e-3)  # not reset to t = 0: the model is still at 2 ms
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.doStep(0.0, 1e-3)
    host.close()


def test_initialization_calls_out_of_order_are_refused(actuator_fmu, capsys):
    host = Host(actuator_fmu, "plant")
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.exitInitializationMode()  # not entered
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.setupExperiment(startTime=math.nan)
    assert "plant: fmi2SetupExperiment: start time nan s is not finite" in capsys.readouterr().out
    host.slave.setupExperiment(startTime=0.5)
    host.slave.enterInitializationMode()
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.setupExperiment(startTime=1.0)
    with pytest.raises(FMICallException, match=ERROR):
        host.slave.enterInitializationMode()
    host.slave.exitInitializationMode()
    host.slave.doStep(0.5, 1e-3)  # the start time of the accepted setupExperiment
    host.close()
