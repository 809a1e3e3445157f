"""The C FMUs' win64 binaries: `clutch-fmu build` cross-builds binaries/win64/<id>.dll with mingw-w64
beside the linux64 .so (a PE32+ DLL exporting the same fmi2 functions); without the cross compiler it
says so once on stderr and builds linux64 only, with the same modelDescription."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from clutch_fmu.build import build_all
from clutch_fmu.c_fmus import c_fmus
from clutch_fmu.fmi_export import toolchain
from clutch_fmu.fmi_export.toolchain import FMI2_HEADERS
from cosim.conformance.check import check_fmu
from cosim.conformance.exports import IMAGE_FILE_MACHINE_AMD64, PE32_PLUS, read_pe

C_FMUS = list(c_fmus())
# the Model Exchange functions (FMI 2.0 section 3.2): a co-simulation FMU need not export them
MODEL_EXCHANGE = {"fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
                  "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
                  "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
                  "fmi2GetNominalsOfContinuousStates"}


def fmi2_functions() -> set[str]:
    """Every function fmi2Functions.h declares."""
    header = (FMI2_HEADERS / "fmi2Functions.h").read_text()
    return set(re.findall(r"FMI2_Export\s+\w+TYPE\s+(fmi2\w+)\s*;", header))


def linux_exports(data: bytes, tmp_path) -> set[str]:
    """The fmi2* symbols the linux64 shared library `data` defines (nm -D)."""
    so = tmp_path / "lib.so"
    so.write_bytes(data)
    done = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True)
    return {line.split()[-1] for line in done.stdout.splitlines() if line.split()[-1].startswith("fmi2")}


@pytest.mark.hosts("mingw")
@pytest.mark.parametrize("name", C_FMUS)
def test_archive_holds_a_win64_dll_exporting_the_fmi2_functions(fmu_dir, name, tmp_path):
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as archive:
        names = set(archive.namelist())
        assert f"binaries/linux64/{name}.so" in names
        assert f"binaries/win64/{name}.dll" in names
        dll = read_pe(archive.read(f"binaries/win64/{name}.dll"))
        so = archive.read(f"binaries/linux64/{name}.so")
    assert (dll.machine, dll.magic, dll.is_dll) == (IMAGE_FILE_MACHINE_AMD64, PE32_PLUS, True)
    exports = set(dll.exports)
    assert fmi2_functions() - MODEL_EXCHANGE <= exports
    if shutil.which("nm"):
        assert {e for e in exports if e.startswith("fmi2")} == linux_exports(so, tmp_path)


@pytest.mark.hosts("mingw")
def test_win64_build_is_reproducible(fmu_dir, tmp_path):
    """No link time stamp: the same sources give the same DLL bytes."""
    name = "PIDControllerC"
    (again,) = build_all(tmp_path, [name])
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as a, zipfile.ZipFile(again) as b:
        assert a.read(f"binaries/win64/{name}.dll") == b.read(f"binaries/win64/{name}.dll")


def test_without_mingw_linux64_only_said_once(fmu_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(toolchain, "MINGW_GCC", "x86_64-w64-mingw32-gcc-not-installed")
    toolchain._say_no_win64.cache_clear()
    try:
        built = build_all(tmp_path, C_FMUS)
    finally:
        toolchain._say_no_win64.cache_clear()
    err = capsys.readouterr().err
    said = [line for line in err.splitlines() if "x86_64-w64-mingw32-gcc-not-installed" in line]
    assert len(said) == 1, err
    assert "linux64 only" in said[0] and "apt-get install gcc-mingw-w64-x86-64" in said[0]
    for fmu in built:
        with zipfile.ZipFile(fmu) as archive, zipfile.ZipFile(fmu_dir / fmu.name) as full:
            names = archive.namelist()
            assert f"binaries/linux64/{fmu.stem}.so" in names
            assert not [n for n in names if n.startswith("binaries/win64/")]
            # one modelDescription serves both platforms: the same with and without the win64 binary
            assert archive.read("modelDescription.xml") == full.read("modelDescription.xml")
        read_model_description(str(fmu), validate=True)


def with_member_edited(fmu: Path, out: Path, member: str, old: bytes, new: bytes) -> Path:
    """A copy of `fmu` whose archive member `member` has every `old` (at least one) replaced by `new`."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as target:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == member:
                assert old in data, old
                data = data.replace(old, new)
            target.writestr(info, data)
    return out


@pytest.mark.hosts("mingw")
@pytest.mark.parametrize("name", C_FMUS)
def test_check_reads_the_win64_dll_and_names_a_missing_export(fmu_dir, name, tmp_path):
    """The checker's win64-binary rule on the real DLL: passed; the same DLL with one export name
    edited (fmi2CancelStep -> fmi2CancelStop, in the export and symbol tables): an error naming it."""
    def win64_finding(fmu: Path):
        (finding,) = [f for f in check_fmu(fmu, dynamic=False) if f.rule == "win64-binary"]
        return finding

    dll = f"binaries/win64/{name}.dll"
    ok = win64_finding(fmu_dir / f"{name}.fmu")
    assert ok.passed and ok.message == (f"{dll}: a PE32+ x86-64 DLL exporting all 34 FMI 2.0 co-simulation "
                                        "functions")
    edited = with_member_edited(fmu_dir / f"{name}.fmu", tmp_path / f"{name}.fmu", dll,
                                b"fmi2CancelStep\0", b"fmi2CancelStop\0")
    bad = win64_finding(edited)
    assert not bad.passed and bad.counts_as() == "error"
    assert (bad.element, bad.message) == (dll, "does not export fmi2CancelStep")
