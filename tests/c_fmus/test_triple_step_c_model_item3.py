"""TripleStepControllerC's plant model with the parameters of issue 19 item 3 (model_armature_resistance,
model_spring_scale) changed by the host: u equal to the Python controller's with the same model, to
1e-12 of u's full scale (test_triple_step_c_cases.py says why full scale), and refused alike when the
resistance makes the model's va(x3) decrease."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from triple_step_c_runs import run_c

from clutch_fmu.control.settings import VARIANTS, load_controller
from clutch_fmu.studies.closed_loop import run_closed_loop
from clutch_fmu.studies.scenarios import load_scenario

from fmi_host import Host

SETTINGS = load_controller()
FULL_SCALE_TOLERANCE = 1e-12


@pytest.fixture(scope="module")
def fmu(fmu_dir):
    return fmu_dir / "TripleStepControllerC.fmu"


@pytest.mark.parametrize("changes", [{"armature_resistance": 0.2025}, {"spring_scale": 1.1},
                                     {"armature_resistance": 0.0975, "spring_scale": 0.9}],
                         ids=lambda c: ",".join(f"{k}={v:g}" for k, v in c.items()))
def test_u_equals_the_python_controllers_with_the_changed_model(fmu, changes):
    model = SETTINGS.plant.replace(**changes)
    settings = dataclasses.replace(SETTINGS, plant=model)
    scenario = load_scenario("step-1-11")
    rec = run_closed_loop(scenario, "default", plant_params=SETTINGS.plant, settings=settings)
    nominal = run_closed_loop(scenario, "default")
    assert np.max(np.abs(rec["u"] - nominal["u"])) > 1e-3  # the model's change matters to the law
    got = run_c(fmu, VARIANTS.index("default"), rec, battery_voltage=model.battery_voltage,
                **{"model_" + k: v for k, v in changes.items()})
    assert float(np.max(np.abs(got - rec["u"]))) <= FULL_SCALE_TOLERANCE


def test_a_model_resistance_that_makes_va_decrease_is_refused(fmu, capsys):
    host = Host(fmu, "tsc")
    host.slave.setupExperiment(startTime=0.0)
    host.set(model_armature_resistance=1e-6)
    host.slave.enterInitializationMode()
    with pytest.raises(FMICallException):
        host.slave.exitInitializationMode()
    assert "[armature_resistance] 1e-06 Ohm makes va(x3) decrease" in capsys.readouterr().out
    host.slave.freeInstance()
