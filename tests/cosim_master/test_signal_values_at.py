"""`Signal.values_at`, what the C kernel samples a block of steps with, is what calling the signal at each
time gives, bit for bit: held and linear, before the first and after the last sample, on the samples and
1e-12 s before them (the hold's tolerance)."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.master.signals import Signal


def times_around(knots: list[float], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    k = np.array(knots)
    return np.concatenate([rng.uniform(k[0] - 1.0, k[-1] + 1.0, 5000), k, k - 1e-12, k - 2e-12, k + 1e-12,
                           np.arange(k[0], k[-1], 1e-3)])


@pytest.mark.parametrize("interpolation", ["hold", "linear"])
@pytest.mark.parametrize("knots, values", [
    ([0.0, 0.5, 1.0, 2.0], [0.0, 3.0, -1.0, 2.5]),
    ([0.0, 0.02, 0.4, 0.41, 0.9], [0.001, 0.01, 0.011, 0.0, -0.0]),
    ([0.25], [7.0]),  # one sample: a constant
    ([0.0, 1.0], [1, 2]),  # integers in, floats out
])
def test_values_at_equals_the_calls_bit_for_bit(interpolation, knots, values):
    signal = Signal(knots, values, interpolation)
    t = times_around(knots, seed=len(knots))
    called = np.array([float(signal(x)) for x in t])
    assert signal.values_at(t).tobytes() == called.tobytes()


def test_linear_values_at_interpolates_and_holds_the_ends():
    signal = Signal([1.0, 3.0], [10.0, 20.0], "linear")
    assert signal.values_at(np.array([0.0, 1.0, 2.0, 2.5, 3.0, 9.0])).tolist() == [10.0, 10.0, 15.0, 17.5,
                                                                                    20.0, 20.0]
