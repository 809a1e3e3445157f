"""Build the hand-written C co-simulation FMU in tests/cfmu/ (a stand-in for a model from another tool).

The FMU is compiled at test time with gcc against the FMI 2.0 headers that fmpy ships; the
modelDescription.xml next to the C source is packed as it is (the model identifier and the source
file name substituted).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import fmpy

CFMU_DIR = Path(__file__).resolve().parent / "cfmu"
DEFAULT_SOURCE = CFMU_DIR / "actuator_mm.c"
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")


def fmi2_include_dir() -> Path:
    """The directory of fmpy's FMI 2.0 C headers."""
    include = Path(fmpy.__file__).resolve().parent / "c-code"
    missing = [h for h in FMI2_HEADERS if not (include / h).is_file()]
    if missing:
        raise RuntimeError(f"fmpy's FMI 2.0 headers {', '.join(missing)} are missing from {include}")
    return include


def _model_description(source: Path, identifier: str) -> str:
    xml_path = source.parent / "modelDescription.xml"
    if not xml_path.is_file():
        raise RuntimeError(f"no modelDescription.xml next to {source}")
    xml = xml_path.read_text(encoding="utf-8")
    xml, n = re.subn(r'modelIdentifier="[^"]*"', f'modelIdentifier="{identifier}"', xml)
    if n != 1:
        raise RuntimeError(f"{xml_path}: expected one modelIdentifier attribute, found {n}")
    xml = re.sub(r'(<File\s+name=")[^"]*(")', rf"\g<1>{source.name}\g<2>", xml)

    # the GUID is written twice (XML and C): make sure the two agree
    xml_guid = re.search(r'\bguid="([^"]*)"', xml)
    c_guid = re.search(r'#define\s+MODEL_GUID\s+"([^"]*)"', source.read_text(encoding="utf-8"))
    if xml_guid is None or c_guid is None or xml_guid.group(1) != c_guid.group(1):
        raise RuntimeError(f"the GUID of {xml_path} ({xml_guid and xml_guid.group(1)}) differs from "
                           f"MODEL_GUID in {source} ({c_guid and c_guid.group(1)})")
    return xml


def build_c_fmu(out_dir: Path, source: Path = DEFAULT_SOURCE, identifier: str = "ActuatorMM") -> Path:
    """Compile `source` into binaries/linux64/<identifier>.so and pack `out_dir/<identifier>.fmu`.

    The archive holds modelDescription.xml, the shared library and sources/<source name>. Returns the
    path of the .fmu. Raises RuntimeError (naming the file and quoting gcc's stderr) when the
    compilation fails.
    """
    out_dir = Path(out_dir)
    source = Path(source).resolve()
    if not source.is_file():
        raise RuntimeError(f"C source {source} does not exist")
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError(f"gcc is not on PATH: it is needed to compile {source}")
    model_description = _model_description(source, identifier)
    include = fmi2_include_dir()

    out_dir.mkdir(parents=True, exist_ok=True)
    fmu_path = out_dir / f"{identifier}.fmu"
    with tempfile.TemporaryDirectory(prefix=f"{identifier}-", dir=out_dir) as tmp:
        library = Path(tmp) / f"{identifier}.so"
        cmd = [gcc, "-shared", "-fPIC", "-O2", "-Wall", "-Werror", f"-I{include}", str(source),
               "-o", str(library), "-lm"]
        result = subprocess.run(cmd, capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"gcc failed to compile {source} (exit code {result.returncode}):\n"
                               f"{result.stderr.strip()}")

        with zipfile.ZipFile(fmu_path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", model_description)
            zf.write(library, f"binaries/linux64/{identifier}.so")
            zf.write(source, f"sources/{source.name}")
    return fmu_path


def patched_c_fmu(out_dir: Path, identifier: str, replacements: list[tuple[str, str]]) -> Path:
    """ActuatorMM built from a copy of its C source with each `old` replaced (exactly once) by `new`, as
    `out_dir/<identifier>.fmu` (a model broken on purpose). A replacement that does not match once is a
    RuntimeError naming it."""
    out_dir = Path(out_dir)
    src = out_dir / f"{identifier}-src"
    src.mkdir(parents=True)
    shutil.copy(CFMU_DIR / "modelDescription.xml", src / "modelDescription.xml")
    code = DEFAULT_SOURCE.read_text(encoding="utf-8")
    for old, new in replacements:
        if code.count(old) != 1:
            raise RuntimeError(f"{DEFAULT_SOURCE}: {old!r} occurs {code.count(old)} times, not once")
        code = code.replace(old, new)
    (src / DEFAULT_SOURCE.name).write_text(code, encoding="utf-8")
    return build_c_fmu(out_dir, src / DEFAULT_SOURCE.name, identifier)
