"""Several of our C FMUs in one program (FMI 2.0 section 2.1.1, as the Modelica Reference FMUs do it):
the sources of PIDControllerC, ClutchActuatorC and VehicleDriveline, each compiled as its
buildDescription.xml says with its FMI2_FUNCTION_PREFIX, link into ONE shared library (no symbol of one
collides with the other's: the link would fail), which exports every FMU's functions under its prefix
and none unprefixed; each set, called through that library, gives exactly the outputs of the FMU's own
binary (no prefix, as it always was)."""

from __future__ import annotations

import ctypes
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

from clutch_fmu.fmi_export.toolchain import FMI2_HEADERS, c_compiler

# FMU: (Real inputs, Integer inputs, Real outputs read after every step)
CASES = {
    "PIDControllerC": ({"ref_mm": 1.02, "pos_mm": 1.0}, {}, ("duty_percent",)),  # below saturation
    "ClutchActuatorC": ({"duty_percent": 40.0}, {},
                        ("pos_mm", "speed_mm_s", "current_A", "friction_force_N")),
    "VehicleDriveline": ({"throttle": 0.3, "clutch_position_mm": 4.0}, {"gear": 1},
                         ("engine_speed", "vehicle_speed", "clutch_torque")),
}
STEPS, STEP = 20, 1e-3  # s


def _compile_together(fmus: list[Path], folder: Path) -> Path:
    """Every FMU's sources (sources/ of the archive) compiled as its buildDescription.xml says, the
    optional FMI2_FUNCTION_PREFIX defined, into one shared library."""
    gcc = c_compiler("the prefix test")
    objects, libraries = [], set()
    for fmu in fmus:
        sources = folder / fmu.stem
        with zipfile.ZipFile(fmu) as archive:
            for name in archive.namelist():
                if name.startswith("sources/"):
                    (sources / Path(name).name).parent.mkdir(parents=True, exist_ok=True)
                    (sources / Path(name).name).write_bytes(archive.read(name))
        config = ET.parse(sources / "buildDescription.xml").getroot().find("BuildConfiguration")
        assert config.get("modelIdentifier") == fmu.stem
        file_set = config.find("SourceFileSet")
        (prefix,) = [d for d in file_set.findall("PreprocessorDefinition")
                     if d.get("name") == "FMI2_FUNCTION_PREFIX"]
        assert prefix.get("value") == f"{fmu.stem}_" and prefix.get("optional") == "true"
        libraries |= {lib.get("name") for lib in config.findall("Library")}
        for source in file_set.findall("SourceFile"):
            obj = folder / f"{fmu.stem}-{source.get('name')}.o"
            subprocess.run([gcc, "-std=gnu11", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror", "-c",
                            f"-DFMI2_FUNCTION_PREFIX={prefix.get('value')}", f"-I{sources}",
                            f"-I{FMI2_HEADERS}", "-o", str(obj), str(sources / source.get("name"))],
                           check=True, capture_output=True)
            objects.append(str(obj))
    library = folder / "together.so"
    result = subprocess.run([gcc, "-shared", "-o", str(library), *objects,
                             *(f"-l{lib}" for lib in libraries)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr  # a symbol defined twice would stop the link here
    return library


def _exported(library: Path) -> set[str]:
    out = subprocess.run(["nm", "-D", "--defined-only", str(library)], capture_output=True, text=True,
                         check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.split()[1:2] == ["T"]}


def _drive(lib: ctypes.CDLL, prefix: str, fmu: Path, log: list[str]) -> list[tuple[float, ...]]:
    """Instantiate, initialize with the case's inputs, take STEPS steps; the outputs after each."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    reals, integers, outputs = CASES[fmu.stem]

    def fn(name, restype, *argtypes):
        f = getattr(lib, prefix + name)
        f.restype, f.argtypes = restype, list(argtypes)
        return f

    c_int, c_double, c_void_p, c_char_p = ctypes.c_int, ctypes.c_double, ctypes.c_void_p, ctypes.c_char_p
    refs = ctypes.POINTER(ctypes.c_uint)
    instantiate = fn("fmi2Instantiate", c_void_p, c_char_p, c_int, c_char_p, c_char_p,
                     ctypes.POINTER(fmi2CallbackFunctions), c_int, c_int)
    setup = fn("fmi2SetupExperiment", c_int, c_void_p, c_int, c_double, c_double, c_int, c_double)
    enter, exit_ = fn("fmi2EnterInitializationMode", c_int, c_void_p), fn("fmi2ExitInitializationMode", c_int,
                                                                           c_void_p)
    set_real = fn("fmi2SetReal", c_int, c_void_p, refs, ctypes.c_size_t, ctypes.POINTER(c_double))
    set_integer = fn("fmi2SetInteger", c_int, c_void_p, refs, ctypes.c_size_t, ctypes.POINTER(c_int))
    get_real = fn("fmi2GetReal", c_int, c_void_p, refs, ctypes.c_size_t, ctypes.POINTER(c_double))
    do_step = fn("fmi2DoStep", c_int, c_void_p, c_double, c_double, c_int)
    free = fn("fmi2FreeInstance", None, c_void_p)

    logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, text: log.append(text.decode()))
    callbacks = fmi2CallbackFunctions(logger=logger)
    c = instantiate(fmu.stem.encode(), 1, md.guid.encode(), b"", ctypes.byref(callbacks), 0, 0)
    assert c, log
    ok = [setup(c, 0, 0.0, 0.0, 0, 0.0), enter(c)]
    for name, value in reals.items():
        ok.append(set_real(c, (ctypes.c_uint * 1)(vr[name]), 1, (c_double * 1)(value)))
    for name, value in integers.items():
        ok.append(set_integer(c, (ctypes.c_uint * 1)(vr[name]), 1, (c_int * 1)(value)))
    ok.append(exit_(c))
    out_refs = (ctypes.c_uint * len(outputs))(*(vr[name] for name in outputs))
    values = (c_double * len(outputs))()
    rows = []
    for k in range(STEPS):
        ok.append(do_step(c, k * STEP, STEP, 1))
        ok.append(get_real(c, out_refs, len(outputs), values))
        rows.append(tuple(values))
    free(c)
    assert ok == [0] * len(ok), log  # every call fmi2OK
    return rows


@pytest.fixture(scope="module")
def together(fmu_dir, tmp_path_factory) -> Path:
    return _compile_together([fmu_dir / f"{name}.fmu" for name in CASES], tmp_path_factory.mktemp("together"))


def test_the_prefixed_library_exports_every_fmu_under_its_prefix_only(together, fmu_dir):
    symbols = _exported(together)
    for name in CASES:
        assert {f"{name}_fmi2Instantiate", f"{name}_fmi2DoStep", f"{name}_fmi2GetReal",
                f"{name}_cfmu_model_step", f"{name}_cfmu_error"} <= symbols
    assert "ClutchActuatorC_clutch_actuator_c_va" in symbols
    unprefixed = sorted(s for s in symbols if not s.startswith(tuple(f"{name}_" for name in CASES)))
    assert unprefixed == []
    # the FMU's own binary: the standard names, as before
    own = fmu_dir / "PIDControllerC.fmu"
    with zipfile.ZipFile(own) as archive:
        binary = together.parent / "PIDControllerC-own.so"
        binary.write_bytes(archive.read("binaries/linux64/PIDControllerC.so"))
    assert {"fmi2Instantiate", "fmi2DoStep", "cfmu_model_step"} <= _exported(binary)


@pytest.mark.parametrize("name", sorted(CASES))
def test_each_fmu_in_the_shared_library_gives_its_own_binarys_outputs(together, fmu_dir, tmp_path, name):
    fmu = fmu_dir / f"{name}.fmu"
    own = tmp_path / f"{name}.so"
    with zipfile.ZipFile(fmu) as archive:
        own.write_bytes(archive.read(f"binaries/linux64/{name}.so"))
    log: list[str] = []
    theirs = _drive(ctypes.CDLL(str(together)), f"{name}_", fmu, log)
    ours = _drive(ctypes.CDLL(str(own)), "", fmu, log)
    assert theirs == ours and len(ours) == STEPS
    assert len({row for row in ours}) > 1  # the outputs move: the steps did something
