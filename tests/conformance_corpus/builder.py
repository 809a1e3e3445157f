"""Build a corpus FMU: a model's C file on the cfmu layer plus a hand-written modelDescription.xml.

Each model folder (tests/conformance_corpus/models/<folder>/) holds `model.c` (cfmu_model_setup, _step,
_outputs, values in c->v[] by value reference) and `modelDescription.xml`, written the way the tool it
imitates writes it. `variables_header` derives cfmu's `model_variables.h` from that XML (CFMU_GUID, the
VR_* defines, the CFMU_VARIABLES table by value reference: alias variables share one entry, an
Enumeration is a CFMU_INTEGER). The sources are compiled with the project's own helper
(`clutch_fmu.c_fmus.build.compile_c_fmu`: its gcc flags) and packed with `fmi_export.archive`.

A defect FMU is a model built with exact-once text replacements in its XML or C sources (a replacement
that does not match exactly once fails the build, naming it), optionally with its XML bytes re-encoded
or extra archive members. The header always comes from the model's own XML, before the replacements:
a defect in the description does not change the binary, as when a tool writes a wrong description.
"""

from __future__ import annotations

import math
import re
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from clutch_fmu.c_fmus.build import CAUSALITY, CFMU_DIR, COMMON, TYPES, CFmuSpec, c_number, compile_c_fmu
from clutch_fmu.errors import BuildError
from clutch_fmu.fmi_export.archive import write_archive

MODELS = Path(__file__).resolve().parent / "models"
# a base type of FMI 2.0 -> cfmu's type (cfmu has no String: a String variable is refused at build time)
CFMU_TYPE = {"Real": TYPES["Real"], "Integer": TYPES["Integer"], "Enumeration": TYPES["Integer"],
             "Boolean": TYPES["Boolean"]}
SETTABLE = ("parameter", "input")


@dataclass(frozen=True)
class Replace:
    """Replace `old` by `new` in `file` (modelDescription.xml, cfmu.c or model.c), exactly once."""

    file: str
    old: str
    new: str


@dataclass(frozen=True)
class Case:
    """One corpus FMU: its model folder, the tool whose habits it reproduces and the real file it is
    modelled on (repo/path), and for a defect what is changed. `expected`: rule -> severity of every
    failed finding under the default profile (for a well-made FMU only warnings and info)."""

    name: str
    folder: str
    tool: str
    modelled_on: str
    what: str
    expected: dict[str, str]
    replace: tuple[Replace, ...] = ()
    encode: Callable[[bytes], bytes] | None = None  # the final modelDescription.xml bytes -> the packed ones
    extra_members: dict[str, bytes] = field(default_factory=dict)
    binary: bool = True  # False: no binaries/linux64/<id>.so in the archive
    linux_as_win64: bool = False  # True: the linux64 .so also packed as binaries/win64/<id>.dll
    libraries: tuple[str, ...] = ("m",)


def c_name(name: str) -> str:
    """A variable name as a C identifier: der(h) -> der_h, lag.y -> lag_y."""
    text = re.sub(r"[^0-9A-Za-z_]+", "_", name).strip("_")
    return text if text and not text[0].isdigit() else f"v_{text}"


def _number(kind: str, text: str | None) -> float | None:
    if text is None:
        return None
    if kind == "Boolean":
        return 1.0 if text in ("true", "1") else 0.0
    return float(text)


def variables_header(xml: bytes, origin: str) -> str:
    """model_variables.h of a hand-written modelDescription.xml: identifier, GUID, a VR_<name> per
    variable (aliases get the same value reference) and cfmu's table, one entry per value reference
    (0..N-1 without gaps: cfmu indexes its table by value reference)."""
    root = etree.fromstring(xml)
    cs = root.find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        raise BuildError(f"{origin}: no CoSimulation element with a modelIdentifier")
    enums = {s.get("name"): [int(i.get("value")) for i in s.iterfind("Enumeration/Item")]
             for s in root.iterfind("TypeDefinitions/SimpleType")}
    reals = {s.get("name"): s.find("Real") for s in root.iterfind("TypeDefinitions/SimpleType")}
    by_vr: dict[int, list[tuple[etree._Element, etree._Element]]] = {}
    defines: dict[str, int] = {}
    for sv in root.iterfind("ModelVariables/ScalarVariable"):
        kind = next(c for c in sv if isinstance(c.tag, str))
        name = sv.get("name")
        if kind.tag not in CFMU_TYPE:
            raise BuildError(f"{origin}: {name} is a {kind.tag}: cfmu has no {kind.tag} variables")
        vr = int(sv.get("valueReference"))
        identifier = c_name(name)
        if identifier in defines:
            raise BuildError(f"{origin}: {name} and another variable are both VR_{identifier} in C")
        defines[identifier] = vr
        by_vr.setdefault(vr, []).append((sv, kind))
    if sorted(by_vr) != list(range(len(by_vr))):
        raise BuildError(f"{origin}: value references {sorted(by_vr)} are not 0..{len(by_vr) - 1} (cfmu's "
                         "table is indexed by value reference)")
    rows = []
    for vr in range(len(by_vr)):
        members = by_vr[vr]
        bases = {CFMU_TYPE[k.tag] for _, k in members}
        if len(bases) > 1:
            raise BuildError(f"{origin}: value reference {vr} has variables of different base types")
        settable = [m for m in members if m[0].get("causality", "local") in SETTABLE]
        owner_sv, owner = (settable or [m for m in members if m[1].get("start") is not None] or members)[0]
        start = next((_number(k.tag, k.get("start")) for _, k in members if k.get("start") is not None), 0.0)
        low, high = _number(owner.tag, owner.get("min")), _number(owner.tag, owner.get("max"))
        declared = owner.get("declaredType")
        if owner.tag == "Enumeration" and enums.get(declared):
            low = min(enums[declared]) if low is None else low
            high = max(enums[declared]) if high is None else high
        elif owner.tag == "Real" and reals.get(declared) is not None:
            low = _number("Real", reals[declared].get("min")) if low is None else low
            high = _number("Real", reals[declared].get("max")) if high is None else high
        causality = owner_sv.get("causality", "local")
        rows.append(
            f'    {{"{owner_sv.get("name")}", {CFMU_TYPE[owner.tag]}, '
            f'{CAUSALITY.get(causality, "CFMU_LOCAL")}, {int(owner_sv.get("variability") == "tunable")}, '
            f"{c_number(start)}, {c_number(-math.inf if low is None else low)}, "
            f"{c_number(math.inf if high is None else high)}, 0}},"  # above_min: min itself allowed
        )
    lines = [
        f"/* model_variables.h, generated from {origin} (tests/conformance_corpus/builder.py) */",
        "#ifndef MODEL_VARIABLES_H", "#define MODEL_VARIABLES_H", "", "#include <math.h>", "",
        f'#define CFMU_MODEL_IDENTIFIER "{cs.get("modelIdentifier")}"',
        f'#define CFMU_GUID "{root.get("guid")}"',
        f"#define CFMU_N_VARIABLES {len(by_vr)}", "",
        *(f"#define VR_{name} {vr}" for name, vr in defines.items()), "",
        "static const CfmuVariable CFMU_VARIABLES[CFMU_N_VARIABLES] = {", *rows, "};", "", "#endif", "",
    ]
    return "\n".join(lines)


def _replaced(texts: dict[str, str], replacements: tuple[Replace, ...], case: str) -> dict[str, str]:
    texts = dict(texts)
    for r in replacements:
        if r.file not in texts:
            raise BuildError(f"{case}: no file {r.file} to patch (one of {', '.join(texts)})")
        count = texts[r.file].count(r.old)
        if count != 1:
            raise BuildError(f"{case}: {r.file}: {r.old!r} occurs {count} times, not once")
        texts[r.file] = texts[r.file].replace(r.old, r.new)
    return texts


def build_case(case: Case, out_dir: Path) -> Path:
    """Build `case` as out_dir/<case.name>.fmu; its path."""
    folder = MODELS / case.folder
    xml_path = folder / "modelDescription.xml"
    base_xml = xml_path.read_bytes()
    header = variables_header(base_xml, str(xml_path.relative_to(MODELS.parent)))
    identifier = etree.fromstring(base_xml).find("CoSimulation").get("modelIdentifier")
    texts = {"modelDescription.xml": base_xml.decode("utf-8"), "model.c": (folder / "model.c").read_text(),
             **{name: (CFMU_DIR / "common" / name).read_text() for name in COMMON}}
    texts = _replaced(texts, case.replace, case.name)
    xml = texts.pop("modelDescription.xml").encode("utf-8")
    files = {"modelDescription.xml": case.encode(xml) if case.encode else xml,
             **{f"sources/{name}": text.encode() for name, text in texts.items()},
             "sources/model_variables.h": header.encode(), **case.extra_members}
    spec = CFmuSpec(identifier, case.what, ("model.c",), lambda: [], libraries=case.libraries,
                    source_dir=folder)
    if case.binary:
        with tempfile.TemporaryDirectory(prefix=f"corpus_{case.name}_") as tmp:
            sources = Path(tmp) / "sources"
            sources.mkdir()
            for name, data in files.items():
                if name.startswith("sources/"):
                    (sources / name.split("/", 1)[1]).write_bytes(data)
            binary = Path(tmp) / f"{identifier}.so"
            compile_c_fmu(spec, sources, binary)
            files[f"binaries/linux64/{identifier}.so"] = binary.read_bytes()
            if case.linux_as_win64:
                files[f"binaries/win64/{identifier}.dll"] = binary.read_bytes()
    out_dir.mkdir(parents=True, exist_ok=True)
    return write_archive(out_dir / f"{case.name}.fmu", files)
