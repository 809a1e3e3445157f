"""small_matrix: exp and the Kalman prior in a fixed order of operations, against scipy, and the same
bits whichever OpenBLAS kernel the process loaded (the reason it exists)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg import expm as scipy_expm
from scipy.linalg import solve_discrete_are

from clutch_fmu.control import small_matrix
from clutch_fmu.control.model import ControllerModel
from clutch_fmu.control.observer import observer_gain
from clutch_fmu.control.sensors import Sensors
from clutch_fmu.control.settings import load_controller


def nominal_gain():
    settings = load_controller()
    sensors = Sensors(settings.adc)
    return observer_gain(ControllerModel(settings.plant), settings.observer, settings.sample_time,
                         (sensors.position_adc.noise_variance, sensors.current_adc.noise_variance))


@pytest.mark.parametrize("scale", (0.01, 0.1, 1.0, 3.0, 10.0))  # the controller's: below 1
def test_expm_equals_scipys(scale):
    a = np.random.default_rng(7).standard_normal((4, 4)) * scale
    want = scipy_expm(a)
    assert np.max(np.abs(small_matrix.expm(a) - want)) <= 1e-13 * np.max(np.abs(want))


def test_kalman_prior_solves_the_riccati_equation():
    """The fixed point P satisfies the DARE that scipy solves, to scipy's accuracy."""
    _k, ad = nominal_gain()
    rng = np.random.default_rng(1)
    f = rng.standard_normal((4, 2)) * 1e-3
    q = f @ f.T + np.diag([1e-12, 1e-8, 1e-6, 1e-2])
    r = (1e-12, 1e-4)
    p = small_matrix.kalman_prior(ad, q, r)
    c = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    s = c @ p @ c.T + np.diag(r)
    residual = ad @ p @ ad.T - ad @ p @ c.T @ np.linalg.solve(s, c @ p @ ad.T) + q - p
    assert np.max(np.abs(residual)) <= 1e-14 * np.max(np.abs(p))
    want = solve_discrete_are(ad.T, c.T, q, np.diag(r))
    assert np.max(np.abs(p - want)) <= 1e-8 * np.max(np.abs(want))
    k = small_matrix.kalman_gain(p, r)
    want_k = p @ c.T @ np.linalg.inv(s)
    np.testing.assert_allclose(k, want_k, rtol=1e-12, atol=1e-12 * np.max(np.abs(want_k)))


def test_a_riccati_recursion_that_diverges_gives_none():
    """x2 and d unobserved (C picks x1 and x3) and unstable: P overflows."""
    assert small_matrix.kalman_prior(np.diag([1.0, 3.0, 1.0, 3.0]), np.eye(4), (1.0, 1.0)) is None


CHILD = """
import hashlib, sys
import numpy as np
from clutch_fmu.control.settings import load_controller
from clutch_fmu.studies.closed_loop import run_closed_loop
from clutch_fmu.studies.scenarios import load_scenario
from test_small_matrix import nominal_gain
k, ad = nominal_gain()
rec = run_closed_loop(load_scenario("step-0-10-11-0"), "default", stop_time=0.05)
print(hashlib.sha256(k.tobytes() + ad.tobytes() + rec["u"].tobytes()).hexdigest())
"""


def test_the_same_bits_whichever_blas_kernel_the_process_loaded():
    """OpenBLAS picks its kernel per process (OPENBLAS_CORETYPE forces one; on an AMD EPYC a shell's
    Python took Haswell, a C host's embedded one SkylakeX): the gain and the u sequence do not move."""
    digests = {}
    for core in ("Prescott", "Haswell", "SkylakeX", None):
        env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
        if core:
            env["OPENBLAS_CORETYPE"] = core
        env["PYTHONPATH"] = os.pathsep.join([os.path.dirname(__file__), *sys.path])
        done = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
        digests[core] = done.stdout.strip()
    assert len(set(digests.values())) == 1, digests
