"""Each C FMU compiled by a third-party tool: fmpy's source build (`fmpy.build.build_platform_binary`,
what `fmpy compile` runs) builds binaries/linux64 from the FMU's sources/ alone, and that binary gives
our binary's outputs bit for bit on the FMU's cross-check inputs (both run in fmpy).

fmpy's build is CMake (the `cmake` pip package, a dependency of fmpy: the venv's bin/) over the FMU's
sources with fmpy's own FMI headers: for FMI 2.0 it reads the source files from modelDescription.xml's
<SourceFiles> (not sources/buildDescription.xml, whose FMI 3.0 schema is checked here all the same),
compiles them with `-O3 -DNDEBUG -fPIC` (ours: -O2) and links no <Library> (so no libm: a host must
have libm loaded, as Python has; `cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"}` links it).
Built here with fmpy's all-warnings option and warnings as errors (-Wall -Wextra -Wpedantic -Werror).
It needs make and a C++ compiler (tests/fmpy_build.py): skipped with the reason without them, failed
with CLUTCH_FMU_REQUIRE_HOSTS=1.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.model_description import read_build_description
from fmpy_build import fmpy_source_build

from clutch_fmu.c_fmus import c_fmus
from clutch_fmu.fmi_export.toolchain import FMI2_HEADERS
from clutch_fmu.studies.crosscheck_inputs import CASES

HOST_SOURCE = Path(__file__).resolve().parents[1] / "chost" / "fmu_host.c"

pytestmark = [pytest.mark.slow, pytest.mark.hosts("cmake")]


@pytest.mark.parametrize("name", list(c_fmus()))
def test_fmpy_source_build_gives_our_outputs_bit_for_bit(fmu_dir, name, tmp_path, capfd):
    assert name in CASES, f"{name}: no cross-check case in clutch_fmu/studies/crosscheck_inputs.py"
    fmu = fmu_dir / f"{name}.fmu"
    assert read_build_description(str(fmu), validate=True)[0].modelIdentifier == name
    folder = fmpy_source_build(fmu, tmp_path / name)
    assert (folder / "binaries" / "linux64" / f"{name}.so").is_file(), capfd.readouterr().out[-2000:]
    assert sorted(p.name for p in (folder / "binaries").iterdir()) == ["linux64"]

    md = read_model_description(str(fmu))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    case = CASES[name]
    run = {"start_time": case.experiment.start_time, "stop_time": case.experiment.stop_time,
           "output_interval": case.experiment.step_size, "input": case.inputs(), "output": outputs,
           "fmi_type": "CoSimulation"}
    ours, theirs = simulate_fmu(str(fmu), **run), simulate_fmu(str(folder), **run)
    assert len(ours) == len(theirs) > 100
    moving = [o for o in outputs if len(np.unique(ours[o])) > 1]
    assert len(moving) >= max(1, len(outputs) // 2), f"{name}: hardly any output moves: a weak comparison"
    for o in outputs:
        same = ours[o] == theirs[o]
        k = int(np.argmin(same)) if not same.all() else -1
        assert same.all(), (f"{name}.{o} at t = {ours['time'][k]!r} s: our binary {ours[o][k]!r}, "
                            f"fmpy's source build {theirs[o][k]!r}")
    with capfd.disabled():
        print(f"\n{name}: fmpy's source build, {len(outputs)} outputs x {len(ours)} points bit for bit "
              f"equal to ours")


def test_fmpy_builds_without_libm_and_the_cmake_option_links_it(fmu_dir, tmp_path):
    """The plain C host (tests/chost/fmu_host.c, libc and libdl only) cannot load fmpy's default build
    of VehicleDriveline (sincos, tanh from libm unresolved: fmpy links no <Library>); built with
    CMAKE_C_STANDARD_LIBRARIES=-lm it loads and prints our binary's rows bit for bit."""
    name = "VehicleDriveline"
    fmu = fmu_dir / f"{name}.fmu"
    host = tmp_path / "fmu_host"
    done = subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", f"-I{FMI2_HEADERS}",
                           "-o", str(host), str(HOST_SOURCE), "-ldl"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    args = [name, md.guid, "0.001", "500", f"{vr['clutch_position_mm']}=6.0", f"{vr['throttle']}=0.3",
            "--out", ",".join(map(str, outputs))]

    def run(folder: Path) -> subprocess.CompletedProcess:
        return subprocess.run([str(host), str(folder), *args], capture_output=True, text=True, timeout=120)

    ours = run(Path(extract(str(fmu), unzipdir=str(tmp_path / "ours"))))
    assert ours.returncode == 0 and len(ours.stdout.splitlines()) == 500, ours.stderr
    default = fmpy_source_build(fmu, tmp_path / "default")
    refused = run(default)
    assert refused.returncode == 2 and "undefined symbol" in refused.stderr, refused.stderr
    linked = fmpy_source_build(fmu, tmp_path / "linked", {"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
    again = run(linked)
    assert again.returncode == 0, again.stderr
    assert again.stdout == ours.stdout
