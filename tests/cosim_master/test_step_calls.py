"""cosim.master.step_calls.StepCalls against fmpy's own FMU2Slave calls on the same FMU."""

from __future__ import annotations

import math

import pytest

from cosim.master.step_calls import FmiCallError, StepCalls

from fmi_host import Host

pytestmark = pytest.mark.one_kernel  # StepCalls alone (the Python loop's calls): no master runs here

OUTPUTS = ("position", "velocity", "current", "spring_force", "friction_force")


def test_step_calls_match_fmpy_wrappers(actuator_fmu):
    reference, fast = Host(actuator_fmu, "reference"), Host(actuator_fmu, "fast")
    try:
        reference.initialize()
        fast.initialize()
        calls = StepCalls(fast.slave, [fast.vr["u"], fast.vr["load_force"]], [fast.vr[n] for n in OUTPUTS])
        for k in range(80):
            u, load = (0.4 if k < 40 else -0.2), 15.0 * math.sin(0.1 * k)
            reference.set(u=u, load_force=load)
            reference.slave.doStep(k * 1e-3, 1e-3)
            calls.input_values[0], calls.input_values[1] = u, load
            calls.set_inputs()
            assert calls.do_step(k * 1e-3, 1e-3) == 0
            calls.get_outputs()
            assert list(calls.output_values) == reference.get(*OUTPUTS)  # bit for bit
    finally:
        reference.close()
        fast.close()


def test_step_calls_raise_with_instance_and_function(actuator_fmu):
    host = Host(actuator_fmu, "plant7", logging=False)
    try:
        host.initialize()
        calls = StepCalls(host.slave, [host.vr["u"]], [host.vr["position"]])
        calls.input_values[0] = math.nan
        with pytest.raises(FmiCallError, match=r"^plant7: fmi2SetReal returned fmi2Error$"):
            calls.set_inputs()
        calls.input_values[0] = 0.1
        with pytest.raises(FmiCallError, match="fmi2DoStep returned fmi2Error"):
            calls.do_step(0.5, 1e-3)  # the model is at t = 0
    finally:
        host.close()
