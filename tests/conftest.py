"""Shared fixtures: the plant parameters and the FMUs, built once per test session; the rule for the
optional third-party hosts.

Third-party hosts (libcosim through libcosimpy, Ecos through ecospy) are pip packages of the test extra
whose native libraries need system libraries (ecospy: Intel TBB, libtbb.so.12). A test that needs one
carries ``@pytest.mark.hosts("libcosim", "ecos")``. When a host's native library cannot load because a
system library is missing, the test is skipped with the reason and the install command (pytest's
``-ra`` summary lists it); with ``CLUTCH_FMU_REQUIRE_HOSTS=1`` (set by .ci/run) it fails instead. A host
that loads and then fails, crashes or disagrees is never skipped: the test runs and fails.
The same rule holds for the tools of the win64 tests, ``@pytest.mark.hosts("mingw", "wine")``: the
mingw-w64 cross compiler, and wine able to start (tests/win64_tools.py); and for fmpy's source build,
``@pytest.mark.hosts("cmake")``: cmake, make and a C++ compiler (tests/fmpy_build.py).

The master's two stepping loops (issue 20): every test in a folder of ``BOTH_KERNELS`` runs twice, once
with ``COSIM_KERNEL=c`` and once with ``COSIM_KERNEL=python`` in the environment (the default kernel of
``System.run``, also in the child processes a test starts: ``cosim run``, ``clutch-fmu run``, a
supervised child), ids ``[c-kernel]`` and ``[python-kernel]``; a test that picks its kernel itself
(``kernel=``) or checks the Python loop's own behaviour carries ``@pytest.mark.one_kernel`` and runs
once, in the environment as it is.
"""

from __future__ import annotations

import functools
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from conformance_corpus.fixtures import conformance_corpus  # noqa: F401  (the conformance corpus' fixture)
from fault_corpus.fixtures import fault_corpus  # noqa: F401  (the fault corpus' fixture)
from fmpy_build import source_build_problem
from ssp_corpus.fixtures import blocks, corpus  # noqa: F401  (the SSP corpus' fixtures)
from win64_tools import mingw_problem, wine_problem

from clutch_fmu.plant.parameters import load_actuator

ROOT = Path(__file__).resolve().parents[1]
KERNEL_VARIABLE = "COSIM_KERNEL"
KERNELS = ("c", "python")
# the folders (under tests/) whose tests run the master: each test once per kernel
BOTH_KERNELS = ("cosim_master", "cosim_ssp", "ssp_corpus", "fault_corpus")

REQUIRE_HOSTS = "CLUTCH_FMU_REQUIRE_HOSTS"
# host -> (pip package, the module whose import loads the host's native library)
HOST_MODULES = {"libcosim": ("libcosimpy", "libcosimpy.CosimExecution"), "ecos": ("ecospy", "ecospy")}
# a shared library the hosts' native libraries link -> its Debian/Ubuntu package
SYSTEM_PACKAGES = {"libtbb.so.12": "libtbb12", "libatomic.so.1": "libatomic1", "libstdc++.so.6": "libstdc++6"}
# tool "hosts" of the win64 tests and of fmpy's source build -> why they cannot run here (None: they can)
TOOL_HOSTS = {"mingw": mingw_problem, "wine": wine_problem, "cmake": source_build_problem}
MISSING_LIBRARY = re.compile(r"([\w.+-]+\.so[\w.]*): cannot open shared object file")


def missing_library_reason(package: str, error: str) -> str | None:
    """'<package> cannot load <library>: apt-get install <deb>' if `error` (an import's traceback) is a
    missing shared library, else None."""
    found = MISSING_LIBRARY.search(error)
    if found is None:
        return None
    library = found[1]
    deb = SYSTEM_PACKAGES.get(library)
    install = f"apt-get install {deb}" if deb else f"install the system package that provides {library}"
    return f"{package} cannot load {library}: {install}"


@functools.cache
def host_load_problem(host: str) -> str | None:
    """Why `host`'s native library cannot load on this machine (a missing system library), or None.

    Imported in a child Python (the hosts' libraries start threads; the test process stays clean). Any
    other import failure (the package not installed, a crash) is not a reason to skip: None, and the
    test that needs the host fails on it. For a tool of TOOL_HOSTS: its own check."""
    if host in TOOL_HOSTS:
        return TOOL_HOSTS[host]()
    package, module = HOST_MODULES[host]
    done = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True,
                          timeout=300, check=False)
    return None if done.returncode == 0 else missing_library_reason(package, done.stderr)


def _host_problems(item: pytest.Item) -> list[str]:
    names = [name for mark in item.iter_markers("hosts") for name in mark.args]
    unknown = [n for n in names if n not in HOST_MODULES and n not in TOOL_HOSTS]
    if unknown:
        raise pytest.UsageError(f"{item.nodeid}: unknown host(s) {unknown} in @pytest.mark.hosts; known: "
                                f"{', '.join([*HOST_MODULES, *TOOL_HOSTS])}")
    return [p for p in dict.fromkeys(host_load_problem(n) for n in names) if p]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip (by a mark: the summary names each test) what needs a host that cannot load."""
    if os.environ.get(REQUIRE_HOSTS) == "1":
        return  # pytest_runtest_setup fails them
    for item in items:
        problems = _host_problems(item)
        if problems:
            item.add_marker(pytest.mark.skip(reason="; ".join(problems) + f" (or {REQUIRE_HOSTS}=1 to fail)"))


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    """With CLUTCH_FMU_REQUIRE_HOSTS=1, a host that cannot load fails the test (before its fixtures)."""
    if os.environ.get(REQUIRE_HOSTS) == "1":
        problems = _host_problems(item)
        if problems:
            pytest.fail("; ".join(problems) + f" ({REQUIRE_HOSTS}=1: every host must load)", pytrace=False)


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """A test in a folder of BOTH_KERNELS, not marked one_kernel: once per kernel."""
    if "master_kernel" not in metafunc.fixturenames:
        return
    path = Path(metafunc.definition.path)
    folder = path.parent.relative_to(ROOT / "tests").parts[:1] if path.is_relative_to(ROOT / "tests") else ()
    if folder and folder[0] in BOTH_KERNELS and metafunc.definition.get_closest_marker("one_kernel") is None:
        metafunc.parametrize("master_kernel", KERNELS, indirect=True, ids=[f"{k}-kernel" for k in KERNELS])


@pytest.fixture(autouse=True)
def master_kernel(request: pytest.FixtureRequest) -> Iterator[str | None]:
    """The kernel this test's master runs with (COSIM_KERNEL set for the test), None: the environment's."""
    kernel = getattr(request, "param", None)
    if kernel is None:
        yield None
        return
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(KERNEL_VARIABLE, kernel)
        yield kernel


@pytest.fixture(scope="session")
def params():
    return load_actuator(ROOT / "models" / "actuator.toml")


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """Every FMU `clutch-fmu build` builds (Python and C), built once; tests read them, never write."""
    from clutch_fmu.build import build_all

    out = tmp_path_factory.mktemp("fmus")
    build_all(out)
    return out


@pytest.fixture(scope="session")
def pid_c_fmu(fmu_dir) -> Path:
    """The C PID controller PIDControllerC: Real, Integer and Boolean parameters (the SSP binding tests)."""
    return fmu_dir / "PIDControllerC.fmu"


@pytest.fixture(scope="session")
def actuator_fmu(fmu_dir) -> Path:
    return fmu_dir / "ClutchActuator.fmu"


@pytest.fixture(scope="session")
def actuator_mm_fmu(tmp_path_factory) -> Path:
    """The hand-written C FMU of tests/cfmu (another tool's model: mm, duty cycle), built once."""
    from cfmu_build import build_c_fmu

    return build_c_fmu(tmp_path_factory.mktemp("actuator_mm"))
