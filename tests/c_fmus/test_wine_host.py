"""Each C FMU's win64 binary run by the win64 build of the plain C host (tests/chost/fmu_host.c,
LoadLibrary/GetProcAddress, cross-built with mingw-w64) under wine: its outputs equal those of the
linux64 host running the linux64 binary of the same FMU, to 1e-12 relative; the test reports how
many values agree bit for bit. Skipped with the reason and the install command when mingw-w64 or wine
is missing or wine cannot start (failed instead with CLUTCH_FMU_REQUIRE_HOSTS=1, as in CI)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from win64_tools import MINGW_GCC, windows_path, wine_command, wine_environment

from clutch_fmu.fmi_export.toolchain import FMI2_HEADERS

HOST_SOURCE = Path(__file__).resolve().parents[1] / "chost" / "fmu_host.c"
STEP, STEPS = 1e-3, 1000
# inputs (Real) that make each FMU move: PID error off saturation, plant half duty, driveline slipping
INPUTS = {"PIDControllerC": {"ref_mm": 10.0, "pos_mm": 9.7},
          "ClutchActuatorC": {"duty_percent": 20.0, "load_force_N": 0.0},
          "VehicleDriveline": {"clutch_position_mm": 6.0, "throttle": 0.3},
          "TripleStepControllerC": {"position_ref": 8e-3, "position": 7.6e-3, "current": 3.0,
                                    "battery_voltage": 12.0}}
RELATIVE = 1e-12
C99 = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", f"-I{FMI2_HEADERS}"]

pytestmark = [pytest.mark.hosts("mingw", "wine"), pytest.mark.slow]


@pytest.fixture(scope="module")
def hosts(tmp_path_factory) -> tuple[Path, Path]:
    """(the linux64 host, the win64 host .exe), both from tests/chost/fmu_host.c."""
    folder = tmp_path_factory.mktemp("chost")
    linux, windows = folder / "fmu_host", folder / "fmu_host.exe"
    for cmd in (["gcc", *C99, "-o", str(linux), str(HOST_SOURCE), "-ldl"],
                [MINGW_GCC, *C99, "-o", str(windows), str(HOST_SOURCE)]):
        done = subprocess.run(cmd, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
    return linux, windows


def rows(stdout: str) -> list[list[float]]:
    return [[float(x) for x in line.split(",")] for line in stdout.splitlines() if line.strip()]


@pytest.mark.parametrize("name", list(INPUTS))
def test_win64_fmu_under_wine_gives_the_linux64_outputs(fmu_dir, hosts, name, tmp_path):
    fmu = fmu_dir / f"{name}.fmu"
    md = read_model_description(str(fmu))
    unzipped = Path(extract(str(fmu), unzipdir=str(tmp_path / name)))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    tail = [md.coSimulation.modelIdentifier, md.guid, repr(STEP), str(STEPS),
            *(f"{vr[n]}={value!r}" for n, value in INPUTS[name].items()),
            "--out", ",".join(map(str, outputs))]
    linux, windows = hosts
    on_linux = subprocess.run([str(linux), str(unzipped), *tail], capture_output=True, text=True, timeout=120)
    assert on_linux.returncode == 0, on_linux.stderr
    on_wine = subprocess.run([wine_command(), str(windows), windows_path(unzipped), *tail],
                             capture_output=True, text=True, env=wine_environment(), timeout=300)
    assert on_wine.returncode == 0, on_wine.stderr
    expected, got = rows(on_linux.stdout), rows(on_wine.stdout)
    assert len(expected) == len(got) == STEPS
    assert len({tuple(r[1:]) for r in expected}) > STEPS // 2, "the outputs hardly move: a weak comparison"
    exact = total = 0
    for k, (want, have) in enumerate(zip(expected, got, strict=True)):
        assert have[0] == want[0]
        for j, (a, b) in enumerate(zip(want[1:], have[1:], strict=True)):
            assert abs(b - a) <= RELATIVE * max(abs(a), 1e-300) or a == b, (
                f"{name} step {k + 1}, output vr {outputs[j]}: linux64 {a!r}, win64 under wine {b!r}")
            exact += a == b
            total += 1
    print(f"{name}: {exact} of {total} outputs bit for bit equal between win64 (wine) and linux64")
