"""numpy's seeded standard normals in C (c_fmus/common/numpy_normal.h: SeedSequence, PCG64, the
ziggurat) against numpy itself: the draws of TripleStepControllerC's exported test hook equal
np.random.Generator(np.random.PCG64(seed)).standard_normal(n) bit for bit, every branch of the
ziggurat taken (rectangle, wedge accepted and rejected, tail); the win64 DLL's draws under wine.

Measured under wine (mingw-w64's C runtime): of 10^6 draws per seed, 0 to 3 differ from numpy's, each
a tail draw (|x| > r) off by one ulp: log1p of that runtime is not glibc's; no accept/reject decision
changes (the path counts are the same). numpy's own Windows builds use yet another log1p."""

from __future__ import annotations

import ctypes
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from clutch_fmu.c_fmus.triple_step_c import triple_step_c_spec

N = 10**6
SEEDS = (0, 1, 2, 12345, 2**31 - 1)  # FMI Integer seeds: 0 .. 2^31 - 1
K0 = 0x000EF33D8025EF6A  # numpy's ki_double[0]: the base strip's rectangle, 2^52 r f(r) / v


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory) -> Path:
    """The built TripleStepControllerC, unzipped."""
    folder = tmp_path_factory.mktemp("numpy_normal")
    with zipfile.ZipFile(triple_step_c_spec().build(folder)) as z:
        z.extractall(folder / "fmu")
    return folder / "fmu"


@pytest.fixture(scope="module")
def hook(unzipped):
    """triple_step_c_standard_normal(seed, n, out, paths) of the FMU's linux64 binary."""
    lib = ctypes.CDLL(str(unzipped / "binaries/linux64/TripleStepControllerC.so"))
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


@pytest.mark.slow
@pytest.mark.hosts("mingw", "wine")
def test_win64_draws_under_wine_are_numpys_but_for_an_ulp_in_the_tail(hook, unzipped, tmp_path):
    """The win64 DLL's hook, called by tests/c_fmus/normal_draws.c cross-built with mingw-w64, under
    wine: the same branch counts as linux64, every rectangle and wedge draw bit for bit numpy's, a tail
    draw at most one ulp off (the C runtime's log1p)."""
    from win64_tools import MINGW_GCC, windows_path, wine_command, wine_environment

    exe = tmp_path / "normal_draws.exe"
    source = Path(__file__).with_name("normal_draws.c")
    done = subprocess.run([MINGW_GCC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-o",
                           str(exe), str(source)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    dll = unzipped / "binaries/win64/TripleStepControllerC.dll"
    exact = 0
    for seed in SEEDS:
        out = tmp_path / f"draws-{seed}.bin"
        command = [wine_command(), str(exe), windows_path(dll), str(seed), str(N), windows_path(out)]
        done = subprocess.run(command, capture_output=True, text=True, env=wine_environment(), timeout=300)
        assert done.returncode == 0, done.stderr
        data = np.fromfile(out, dtype=np.uint8)
        got, paths = data[: 8 * N].view(np.float64), data[8 * N :].view(np.int64)
        linux, linux_paths = c_draws(hook, seed, N)
        want = np.random.Generator(np.random.PCG64(seed)).standard_normal(N)
        assert np.array_equal(linux, want)
        assert paths.tolist() == list(linux_paths.values())
        body = np.abs(want) < 3.6541528853610088  # rectangles and wedges: no log1p
        assert np.array_equal(got[body], want[body])
        assert np.all(np.abs(got - want) <= np.spacing(np.abs(want)))
        exact += int(np.sum(got == want))
    print(f"win64 under wine: {exact} of {len(SEEDS) * N} draws bit for bit numpy's")
