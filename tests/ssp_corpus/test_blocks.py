"""The corpus' block FMUs (tests/cfmu_blocks), each alone in fmpy, against their closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

H, STOP = 0.1, 1.0  # s


def run(fmu, start: dict, output: list[str]) -> np.ndarray:
    return simulate_fmu(str(fmu), stop_time=STOP, step_size=H, output_interval=H, start_values=start,
                        output=output)


@pytest.mark.parametrize(("negate", "sign"), [(False, 1.0), (True, -1.0)])
def test_gain(blocks, negate, sign):
    r = run(blocks["Gain"], {"u": 3.0, "k": -0.25, "negate": negate}, ["y"])
    np.testing.assert_allclose(r["y"], sign * -0.75, rtol=0, atol=1e-15)


def test_speed_gain_declares_m_per_s(blocks):
    units = {v.name: v.unit for v in read_model_description(str(blocks["SpeedGain"])).modelVariables}
    assert units["u"] == units["y"] == "m/s"
    np.testing.assert_allclose(run(blocks["SpeedGain"], {"u": 2.0, "k": 4.0}, ["y"])["y"], 8.0)


def test_adder(blocks):
    r = run(blocks["Adder"], {"u1": 1.5, "u2": -4.0, "w1": 2.0, "w2": 0.5}, ["y"])
    np.testing.assert_allclose(r["y"], 1.0, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ["Integrator", "IntegratorMM"])
def test_integrator_is_exact_for_a_held_input(blocks, name):
    r = run(blocks[name], {"u": 2.5, "y0": -1.0}, ["y"])
    np.testing.assert_allclose(r["y"], -1.0 + 2.5 * r["time"], rtol=0, atol=1e-12)
    assert len(r) == 11


def test_integrator_mm_declares_mm(blocks):
    units = {v.name: v.unit for v in read_model_description(str(blocks["IntegratorMM"])).modelVariables}
    assert (units["u"], units["y"], units["y0"]) == ("mm/s", "mm", "mm")


def test_counter(blocks):
    r = run(blocks["Counter"], {"n0": 2, "increment": 3, "offset": 10},
            ["n", "total", "n_real", "total_real"])
    k = np.arange(len(r))
    np.testing.assert_array_equal(r["n"], 2 + 3 * k)
    np.testing.assert_array_equal(r["total"], 12 + 3 * k)
    np.testing.assert_array_equal(r["n_real"], 2 + 3 * k)
    np.testing.assert_array_equal(r["total_real"], 12 + 3 * k)
    assert r["n"].dtype.kind == "i"


@pytest.mark.parametrize(("u", "invert", "active_low", "above"), [
    (0.7, False, False, True), (0.3, False, False, False), (0.7, True, False, False),
    (0.7, False, True, False), (0.3, True, True, False), (0.3, True, False, True),
])
def test_threshold(blocks, u, invert, active_low, above):
    r = run(blocks["Threshold"], {"u": u, "invert": invert, "active_low": active_low, "threshold": 0.5},
            ["above", "level"])
    assert r["above"].dtype == np.bool_
    assert list(r["above"]) == [above] * len(r)
    np.testing.assert_array_equal(r["level"], float(above))
