"""The FMUs in a plain C host: `tests/chost/fmu_host.c` (C99, libc and libdl) compiled here with gcc.

The host process is started with a bare environment plus exactly what README ("Using the FMUs in another
host") tells a user to set, so these tests check that recipe:

- ``LD_PRELOAD`` = this Python's shared libpython (sysconfig LIBDIR/LDLIBRARY). The FMU's inner library,
  pythonfmu-export.so, uses ~45 Py* symbols but has no DT_NEEDED entry for libpython: without it the
  status shim's dlopen fails ("undefined symbol: _Py_NoneStruct") and fmi2Instantiate returns NULL.
- ``PYTHONHOME`` = ``sys.base_prefix``. pythonfmu 0.7.0 calls Py_Initialize without a program name, so
  the embedded interpreter looks for "python3" on PATH and takes the stdlib beside the first one it
  finds; with /usr/bin before the pyenv Python that is Debian's /usr/lib/python3.11 (no math module).
- ``PYTHONPATH`` = the venv's site-packages (numpy, scipy: the ones this process uses).
- ``PYTHONMALLOC=malloc`` is *not* part of it: the host dlcloses the FMU before exit. A host that exits
  with the FMU loaded (``--keep-loaded``) is tested with it; see README for why.

Results are compared with the same run under fmpy's FMU2Slave in this process: the same code on the
same numpy and scipy, so the printed %.17g values must agree bit for bit.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import fmpy
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

if shutil.which("gcc") is None:
    pytest.skip("gcc not found on PATH: the C host (and the FMUs' status shim) cannot be compiled",
                allow_module_level=True)

HOST_SOURCE = Path(__file__).resolve().parents[1] / "chost" / "fmu_host.c"
FMI_HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"
STEP, STEPS = 1e-3, 200
BARE_PATH = "/usr/bin:/bin"  # a plain tool PATH; on this machine it holds Debian's own python3


def libpython() -> Path:
    path = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    assert sysconfig.get_config_var("Py_ENABLE_SHARED") and path.suffix == ".so" and path.is_file(), (
        f"{sys.base_prefix} has no shared libpython ({path}): a C host would have to link "
        "libpython statically with -Wl,--export-dynamic; this test covers the shared case only")
    return path


def host_environment(**changes: str | None) -> dict[str, str]:
    """The complete environment of the host process: the README recipe, with `changes` applied
    (a value of None removes that variable)."""
    env = {
        "PATH": BARE_PATH,
        "LD_PRELOAD": str(libpython()),
        "PYTHONHOME": sys.base_prefix,
        "PYTHONPATH": sysconfig.get_paths()["purelib"],
    }
    for name, value in changes.items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = value
    return env


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("chost") / "fmu_host"
    cmd = ["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", f"-I{FMI_HEADERS}",
           "-o", str(exe), str(HOST_SOURCE), "-ldl"]
    result = subprocess.run(cmd, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return exe


class Unzipped:
    def __init__(self, fmu: Path, where: Path):
        self.fmu = fmu
        self.md = read_model_description(str(fmu))
        self.dir = Path(extract(str(fmu), unzipdir=str(where / fmu.stem)))
        self.identifier = self.md.coSimulation.modelIdentifier
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}

    def args(self, starts: dict[str, float], outputs: list[str], steps: int, step: float = STEP) -> list[str]:
        return ([str(self.dir), self.identifier, self.md.guid, repr(step), str(steps)]
                + [f"{self.vr[name]}={value!r}" for name, value in starts.items()]
                + ["--out", ",".join(str(self.vr[name]) for name in outputs)])

    def fmpy_rows(self, starts: dict[str, float], outputs: list[str], steps: int,
                  step: float = STEP) -> list[list[float]]:
        """What the C host does, call for call, under fmpy's FMU2Slave in this process."""
        slave = FMU2Slave(guid=self.md.guid, unzipDirectory=str(self.dir), modelIdentifier=self.identifier,
                          instanceName="instance")
        slave.instantiate(loggingOn=False)
        try:
            slave.setReal([self.vr[n] for n in starts], list(starts.values()))
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            rows = []
            for k in range(steps):
                slave.doStep(k * step, step)
                rows.append([(k + 1) * step, *slave.getReal([self.vr[n] for n in outputs])])
            slave.terminate()
        finally:
            slave.freeInstance()
        return rows


@pytest.fixture(scope="module")
def plant(fmu_dir, tmp_path_factory) -> Unzipped:
    return Unzipped(fmu_dir / "ClutchActuator.fmu", tmp_path_factory.mktemp("unzipped"))


@pytest.fixture(scope="module")
def controller(fmu_dir, tmp_path_factory) -> Unzipped:
    return Unzipped(fmu_dir / "TripleStepController.fmu", tmp_path_factory.mktemp("unzipped"))


def run(host: Path, args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([str(host), *args], env=env, capture_output=True, text=True, timeout=300)


def rows_of(stdout: str) -> list[list[float]]:
    return [[float(x) for x in line.split(",")] for line in stdout.splitlines()]


def test_plant_in_c_host_matches_fmpy_bit_for_bit(host, plant):
    outputs = ["position", "current"]
    result = run(host, plant.args({"u": 0.2}, outputs, STEPS), host_environment())
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    rows = rows_of(result.stdout)
    assert len(rows) == STEPS and all(len(r) == 3 for r in rows)
    assert [r[0] for r in rows] == [(k + 1) * STEP for k in range(STEPS)]
    assert rows[-1][1] > 1e-3  # u = 0.2 has moved the actuator by more than a millimetre
    assert rows == plant.fmpy_rows({"u": 0.2}, outputs, STEPS)


def test_embedded_python_uses_the_venv_packages(host, plant):
    """PYTHONPATH puts the venv first: numpy and scipy come from there (this machine's pyenv base
    interpreter has its own copies, which the FMU would use without PYTHONPATH)."""
    env = host_environment(PYTHONVERBOSE="1")
    result = run(host, plant.args({"u": 0.2}, ["position"], 1), env)
    assert result.returncode == 0, result.stderr[-2000:]
    site = sysconfig.get_paths()["purelib"]
    for package in ("numpy", "scipy"):
        assert f"{site}/{package}/__init__.py" in result.stderr, package


@pytest.mark.slow
def test_an_activated_venv_replaces_pythonhome_and_pythonpath(host, plant):
    """With this Python's bin directory first on PATH the interpreter finds itself there (and the
    venv's pyvenv.cfg): LD_PRELOAD alone is then enough."""
    args = plant.args({"u": 0.2}, ["position", "current"], 20)
    expected = run(host, args, host_environment())
    activated = f"{Path(sys.executable).parent}:{BARE_PATH}"
    result = run(host, args, host_environment(PATH=activated, PYTHONHOME=None, PYTHONPATH=None))
    assert result.returncode == 0, result.stderr
    assert expected.returncode == 0 and result.stdout == expected.stdout


@pytest.mark.slow
def test_exit_with_the_fmu_still_loaded(host, plant):
    """A host that never dlcloses the FMU: the shim re-registers its exit handler after each
    instantiation and free, so Python is finalized before the extension modules' (numpy, scipy) static
    destructors run. Without that, 24 of 30 such exits crashed; now they exit cleanly, with the default
    allocator and with PYTHONMALLOC=malloc."""
    args = [*plant.args({"u": 0.2}, ["position"], 20), "--keep-loaded"]
    expected = run(host, plant.args({"u": 0.2}, ["position"], 20), host_environment()).stdout
    for environment in [host_environment()] * 8 + [host_environment(PYTHONMALLOC="malloc")] * 2:
        result = run(host, args, environment)
        assert result.returncode == 0, (result.returncode, result.stderr)
        assert result.stdout == expected


def test_controller_in_c_host(host, controller):
    """A second FMU: the triple-step controller on constant inputs (position_ref 5 mm, at rest)."""
    starts = {"position_ref": 0.005, "position": 0.0, "current": 0.0, "battery_voltage": 12.0}
    outputs = ["u", "velocity_estimate", "force_estimate"]
    result = run(host, controller.args(starts, outputs, 20), host_environment())
    assert result.returncode == 0, result.stderr
    rows = rows_of(result.stdout)
    assert len(rows) == 20
    assert all(0.0 < r[1] <= 1.0 for r in rows)  # drives towards the reference, saturated at most
    assert rows == controller.fmpy_rows(starts, outputs, 20)


def test_bad_start_value_gives_exit_status_1_with_the_fmus_message(host, plant):
    result = run(host, plant.args({"u": float("nan")}, ["position"], 5), host_environment())
    assert result.returncode == 1
    assert result.stdout == ""
    assert "[fmi2Error] instance (logStatusError): instance: u = nan is not a finite number" in result.stderr
    assert "fmu_host: fmi2SetReal (start values) returned fmi2Error" in result.stderr


def test_without_ld_preload_the_fmu_cannot_load(host, plant):
    result = run(host, plant.args({"u": 0.2}, ["position"], 1), host_environment(LD_PRELOAD=None))
    assert result.returncode == 1
    assert "pythonfmu-export.so: undefined symbol: _Py" in result.stderr
    assert "fmu_host: fmi2Instantiate returned NULL" in result.stderr


def test_without_pythonhome_the_stdlib_of_the_first_python3_on_path_is_taken(host, plant):
    other = shutil.which("python3", path=BARE_PATH)
    if other is None:
        pytest.skip(f"no python3 on {BARE_PATH}: without PYTHONHOME the compiled-in prefix is used")
    other_prefix = Path(other).resolve().parent.parent
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    if other_prefix == Path(sys.base_prefix) or not (other_prefix / "lib" / version / "os.py").is_file():
        pytest.skip(f"{other} brings no other {version} stdlib: PYTHONHOME makes no difference here")
    result = run(host, plant.args({"u": 0.2}, ["position"], 1), host_environment(PYTHONHOME=None))
    assert result.returncode == 1
    assert "ModuleNotFoundError" in result.stderr
    assert "fmu_host: fmi2Instantiate returned NULL" in result.stderr
