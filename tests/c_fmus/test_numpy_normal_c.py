"""numpy's seeded standard normals in C (c_fmus/common/numpy_normal.h: SeedSequence, PCG64, the
ziggurat) against numpy itself: the draws of TripleStepControllerC's exported test hook equal
np.random.Generator(np.random.PCG64(seed)).standard_normal(n) bit for bit, every branch of the
ziggurat taken (rectangle, wedge accepted and rejected, tail)."""

from __future__ import annotations

import ctypes
import zipfile

import numpy as np
import pytest

from clutch_fmu.c_fmus.triple_step_c import triple_step_c_spec

N = 10**6
SEEDS = (0, 1, 2, 12345, 2**31 - 1)  # FMI Integer seeds: 0 .. 2^31 - 1
K0 = 0x000EF33D8025EF6A  # numpy's ki_double[0]: the base strip's rectangle, 2^52 r f(r) / v


@pytest.fixture(scope="module")
def hook(tmp_path_factory):
    """triple_step_c_standard_normal(seed, n, out, paths) of the built FMU's linux64 binary."""
    folder = tmp_path_factory.mktemp("numpy_normal")
    fmu = triple_step_c_spec().build(folder)
    with zipfile.ZipFile(fmu) as z:
        z.extract("binaries/linux64/TripleStepControllerC.so", folder)
    lib = ctypes.CDLL(str(folder / "binaries/linux64/TripleStepControllerC.so"))
    fn = lib.triple_step_c_standard_normal
    fn.argtypes = [ctypes.c_uint64, ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p]
    fn.restype = None
    return fn


def c_draws(hook, seed: int, n: int) -> tuple[np.ndarray, dict[str, int]]:
    out, paths = np.empty(n), np.zeros(4, np.int64)
    hook(seed, n, out.ctypes.data, paths.ctypes.data)
    return out, dict(zip(("rectangle", "wedge", "wedge_rejected", "tail"), paths.tolist(), strict=True))


@pytest.mark.parametrize("seed", SEEDS)
def test_draws_equal_numpys_bit_for_bit(hook, seed):
    got, paths = c_draws(hook, seed, N)
    want = np.random.Generator(np.random.PCG64(seed)).standard_normal(N)
    assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
    # every draw ends in one accepting branch; a rejected wedge draws again
    assert paths["rectangle"] + paths["wedge"] + paths["tail"] == N
    assert paths["wedge"] > 1000 and paths["wedge_rejected"] > 1000 and paths["tail"] > 100
    # the tail is entered with probability (1 - K0 / 2^52) / 256 per try: within 5 sigma
    tries = N + paths["wedge_rejected"]
    p = (1.0 - K0 / 2.0**52) / 256.0
    assert abs(paths["tail"] - tries * p) <= 5.0 * np.sqrt(tries * p)
    assert np.sum(np.abs(got) > 3.6541528853610088) == paths["tail"]  # beyond r: the tail's draws only


def test_a_seed_of_two_words_and_the_stream_continue_as_numpys(hook):
    """The seed's 32-bit words are hashed as SeedSequence's entropy list (here two words); a short
    run is the start of a long one (the generator's state is only advanced by the draws)."""
    seed = 2**40 + 7
    got, _ = c_draws(hook, seed, 50_000)
    want = np.random.Generator(np.random.PCG64(seed)).standard_normal(50_000)
    assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
    short, _ = c_draws(hook, seed, 10)
    assert np.array_equal(short, got[:10])
    assert not np.array_equal(c_draws(hook, 2**32 + 7, 10)[0], c_draws(hook, 7, 10)[0])
