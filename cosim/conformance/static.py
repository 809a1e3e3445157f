"""Static conformance rules of an FMI 2.0 co-simulation FMU: the archive and its modelDescription.xml.

Each rule returns the problems it found as `(element, message)` pairs; `check_static` turns them into
findings (one passed finding per rule without problems). The rules fmpy's validator already covers
are run through `fmpy.validation.validate_fmu`; the rules below re-check some of its ground on our
own reading of the XML (with line numbers and the spec's wording) and add what it skips.

FMI 2.0 section 2.2.7, the tables after the definition of `initial`: which causality/variability pairs
are allowed, and per pair which values of `initial` may be given and which is the default. The letters
are the spec's cases:

    variability \\ causality  parameter  calculatedParameter  input  output  local  independent
    constant                 --(a)      --(a)                --(a)  A       A      --(c)
    fixed                    A          B                    --(d)  --(e)   B      --(c)
    tunable                  A          B                    --(d)  --(e)   B      --(c)
    discrete                 --(b)      --(b)                D      C       C      --(c)
    continuous               --(b)      --(b)                D      C       C      E

    A: initial = exact only (default exact)
    B: initial = calculated or approx (default calculated)
    C: initial = calculated, exact or approx (default calculated)
    D, E: initial must not be given (inputs take their start value; the independent variable has none)

Only a Real may be continuous (the default variability is continuous, the default causality local).
"""

from __future__ import annotations

import threading
import zipfile
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from ..errors import SystemFileError
from ..fmi.description import NAME, binary_member, description_bytes, description_root
from ..ssp.archive import check_members
from ..ssp.xmlsafe import declared_encoding, document_encoding
from .exports import FMI2_CS_FUNCTIONS, IMAGE_FILE_MACHINE_AMD64, PE32_PLUS, read_pe
from .rules import WARNING

FMI2_SCHEMA = (
    Path(__import__("fmpy").__file__).resolve().parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"
)
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
BASE_TYPE = {
    "Real": "Real",
    "Integer": "Integer",
    "Enumeration": "Integer",
    "Boolean": "Boolean",
    "String": "String",
}

_A = (("exact",), "exact")
_B = (("calculated", "approx"), "calculated")
_C = (("calculated", "exact", "approx"), "calculated")
_NONE: tuple[tuple[str, ...], None] = ((), None)
# (causality, variability) -> (values `initial` may take, default); pairs not listed are not allowed
INITIAL_TABLE: dict[tuple[str, str], tuple[tuple[str, ...], str | None]] = {
    ("parameter", "fixed"): _A,
    ("parameter", "tunable"): _A,
    ("calculatedParameter", "fixed"): _B,
    ("calculatedParameter", "tunable"): _B,
    ("input", "discrete"): _NONE,
    ("input", "continuous"): _NONE,
    ("output", "constant"): _A,
    ("output", "discrete"): _C,
    ("output", "continuous"): _C,
    ("local", "constant"): _A,
    ("local", "fixed"): _B,
    ("local", "tunable"): _B,
    ("local", "discrete"): _C,
    ("local", "continuous"): _C,
    ("independent", "continuous"): _NONE,
}
# why the other pairs are not allowed (the spec's footnotes a-e)
NOT_ALLOWED = {
    "a": "parameters and inputs are set by the environment, a constant always has its value",
    "b": "a parameter is fixed or tunable, it cannot change between communication points",
    "c": "the independent variable must be continuous",
    "d": "an input is set at communication points; a value fixed or tunable is a parameter",
    "e": "an output fixed or tunable is a calculatedParameter",
}


def _not_allowed_reason(causality: str, variability: str) -> str:
    if causality == "independent":
        return NOT_ALLOWED["c"]
    if variability == "constant":
        return NOT_ALLOWED["a"]
    if causality in ("parameter", "calculatedParameter"):
        return NOT_ALLOWED["b"]
    return NOT_ALLOWED["d"] if causality == "input" else NOT_ALLOWED["e"]


@dataclass
class Variable:
    """One ScalarVariable as written (`initial` None when absent) and its effective `initial`."""

    index: int  # 1-based, as ModelStructure refers to it
    name: str
    value_reference: int | None
    type: str | None
    causality: str
    variability: str
    initial: str | None
    effective_initial: str | None
    start: str | None
    unit: str | None  # the Real's own unit attribute (None if absent)
    display_unit: str | None
    declared_type: str | None
    derivative: int | None
    line: int | None

    @property
    def label(self) -> str:
        return f'ScalarVariable "{self.name}"'


@dataclass
class Unknown:
    section: str  # Outputs | Derivatives | InitialUnknowns
    index: int | None
    dependencies: list[str] | None  # raw tokens; None = attribute absent (depends on all knowns)
    kinds: list[str] | None
    line: int | None

    @property
    def label(self) -> str:
        return f"ModelStructure/{self.section}/Unknown[index={self.index}]"


@dataclass
class Description:
    """What the rules read from modelDescription.xml."""

    root: etree._Element
    variables: list[Variable] = field(default_factory=list)
    units: dict[str, set[str]] = field(default_factory=dict)  # unit name -> its display units
    simple_types: dict[str, etree._Element] = field(default_factory=dict)  # name -> the Real/... element
    unknowns: dict[str, list[Unknown] | None] = field(default_factory=dict)  # None: section absent

    def at(self, index: int | None) -> Variable | None:
        if index is None or not 1 <= index <= len(self.variables):
            return None
        return self.variables[index - 1]


def _int(text: str | None) -> int | None:
    try:
        return int(text) if text is not None else None
    except ValueError:
        return None


def read_description(root: etree._Element) -> Description:
    md = Description(root)
    for unit in root.iterfind("UnitDefinitions/Unit"):
        md.units[unit.get("name", "")] = {d.get("name", "") for d in unit.iterfind("DisplayUnit")}
    for simple in root.iterfind("TypeDefinitions/SimpleType"):
        kind = next((c for c in simple if c.tag in TYPES), None)
        if kind is not None:
            md.simple_types[simple.get("name", "")] = kind
    for i, sv in enumerate(root.iterfind("ModelVariables/ScalarVariable"), start=1):
        kind = next((c for c in sv if c.tag in TYPES), None)
        causality = sv.get("causality", "local")
        variability = sv.get("variability", "continuous")
        initial = sv.get("initial")
        allowed = INITIAL_TABLE.get((causality, variability))
        effective = initial if initial is not None else (allowed[1] if allowed else None)
        md.variables.append(
            Variable(
                index=i,
                name=sv.get("name", f"#{i}"),
                value_reference=_int(sv.get("valueReference")),
                type=kind.tag if kind is not None else None,
                causality=causality,
                variability=variability,
                initial=initial,
                effective_initial=effective,
                start=kind.get("start") if kind is not None else None,
                unit=kind.get("unit") if kind is not None else None,
                display_unit=kind.get("displayUnit") if kind is not None else None,
                declared_type=kind.get("declaredType") if kind is not None else None,
                derivative=_int(kind.get("derivative")) if kind is not None else None,
                line=sv.sourceline,
            )
        )
    structure = root.find("ModelStructure")
    for section in ("Outputs", "Derivatives", "InitialUnknowns"):
        node = structure.find(section) if structure is not None else None
        if node is None:
            md.unknowns[section] = None
            continue
        md.unknowns[section] = [
            Unknown(
                section,
                _int(u.get("index")),
                u.get("dependencies").split() if u.get("dependencies") is not None else None,
                u.get("dependenciesKind").split() if u.get("dependenciesKind") is not None else None,
                u.sourceline,
            )
            for u in node.iterfind("Unknown")
        ]
    return md


def _at_line(line: int | None) -> str:
    return f" (line {line})" if line else ""


# (element, message) for an error of the rule, (element, message, severity) for a lower severity
Problems = list[tuple[str, ...]]


# -- rules on the archive and the document ---------------------------------------------------------
def archive_problems(path: Path) -> Problems:
    try:
        with zipfile.ZipFile(path) as archive:
            check_members(archive, path)
            names = set(archive.namelist())
    except SystemFileError as exc:
        return [("archive", exc.reason)]
    except (OSError, zipfile.BadZipFile) as exc:
        return [("archive", f"not a readable zip archive: {exc}")]
    if NAME not in names:
        return [("archive", "no modelDescription.xml at the archive's root")]
    return []


def encoding_problems(path: Path) -> Problems:
    """FMI 2.0 2.2: modelDescription.xml is UTF-8. A document declared in another encoding whose bytes
    are the same in UTF-8 (all ASCII) is a warning: only its declaration is wrong."""
    try:
        data = description_bytes(path, origin=path.name)
    except SystemFileError as exc:
        return [("modelDescription.xml", exc.reason)]
    try:
        encoding = document_encoding(data)
    except ValueError as exc:
        return [("modelDescription.xml", f"its encoding cannot be told: {exc}")]
    if encoding == "utf-8":
        return []
    declared = declared_encoding(data)
    message = f"encoded in {declared or encoding.upper()}, not UTF-8"
    if data.decode(encoding, "replace").encode("utf-8") == data:
        return [("modelDescription.xml", f"{message}; every byte is ASCII, which reads the same in UTF-8: "
                 'declare encoding="UTF-8"', WARNING)]
    return [("modelDescription.xml", message)]


_SCHEMAS = threading.local()  # lxml validators are not shared between threads (check_fmus runs several)


def schema_problems(root: etree._Element) -> Problems:
    schema = getattr(_SCHEMAS, "fmi2", None)
    if schema is None:
        schema = _SCHEMAS.fmi2 = etree.XMLSchema(file=str(FMI2_SCHEMA))
    if schema.validate(root):
        return []
    return [("modelDescription.xml", f"line {e.line}: {e.message}") for e in schema.error_log]


_FMPY_LOCK = threading.Lock()  # fmpy's validator keeps module-level state: one FMU at a time


def fmpy_problems(path: Path) -> Problems:
    from fmpy.validation import validate_fmu

    with _FMPY_LOCK:
        return [("modelDescription.xml", problem) for problem in validate_fmu(str(path))]


def cosimulation_problems(md: Description, path: Path) -> Problems:
    root = md.root
    problems: Problems = []
    if root.get("fmiVersion") != "2.0":
        problems.append(("fmiModelDescription", f'fmiVersion is "{root.get("fmiVersion")}", not "2.0"'))
    cs = root.find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        problems.append(("CoSimulation", "no CoSimulation element with a modelIdentifier"))
    return problems


def binary_problems(md: Description, path: Path) -> Problems:
    cs = md.root.find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        return [("binaries/linux64", "no modelIdentifier, so no binary name")]
    name = binary_member(cs.get("modelIdentifier"))
    with zipfile.ZipFile(path) as archive:
        if name not in archive.namelist():
            return [(name, "the archive has no linux64 binary of the modelIdentifier")]
    return []


def win64_problems(md: Description, path: Path) -> Problems:
    """FMI 2.0 2.3 (binaries/win64), 2.1.1: binaries/win64/<modelIdentifier>.dll, if the archive has one,
    is a PE32+ x86-64 DLL that exports every co-simulation function (read, not loaded: no Windows here)."""
    cs = md.root.find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        return []  # fmi2-cosimulation says so
    name = f"binaries/win64/{cs.get('modelIdentifier')}.dll"
    with zipfile.ZipFile(path) as archive:
        if name not in archive.namelist():
            return []  # no win64 binary: nothing to check
        data = archive.read(name)
    try:
        pe = read_pe(data)
    except ValueError as exc:
        return [(name, f"not a Windows DLL: {exc}")]
    problems = []
    if pe.machine != IMAGE_FILE_MACHINE_AMD64 or pe.magic != PE32_PLUS:
        problems.append(f"machine {pe.machine:#x}, optional header {pe.magic:#x}: not x86-64 (PE32+)")
    if not pe.is_dll:
        problems.append("a PE image without the DLL flag (an executable?)")
    missing = [f for f in FMI2_CS_FUNCTIONS if f not in pe.exports]
    if pe.magic == PE32_PLUS and missing:
        problems.append(f"does not export {', '.join(missing)}")
    return [(name, "; ".join(problems))] if problems else []


def win64_checked(md: Description, path: Path) -> str:
    """What win64-binary found when it passed."""
    cs = md.root.find("CoSimulation")
    name = f"binaries/win64/{cs.get('modelIdentifier') if cs is not None else ''}.dll"
    with zipfile.ZipFile(path) as archive:
        if name not in archive.namelist():
            return "no win64 binary (nothing to check)"
    return (f"{name}: a PE32+ x86-64 DLL exporting all {len(FMI2_CS_FUNCTIONS)} FMI 2.0 co-simulation "
            "functions")


# -- rules on ModelVariables -------------------------------------------------------------------------
def name_problems(md: Description) -> Problems:
    """FMI 2.0 2.2.7 (name): every variable is uniquely identified by its name."""
    first: dict[str, Variable] = {}
    problems: Problems = []
    for v in md.variables:
        if v.name in first:
            problems.append((v.label, f"the name is also that of ScalarVariable {first[v.name].index}"
                             f"{_at_line(first[v.name].line)}: names must be unique{_at_line(v.line)}"))
        else:
            first[v.name] = v
    return problems


def independent_problems(md: Description) -> Problems:
    """FMI 2.0 2.2.7 (causality independent): at most one independent variable, and it is a Real (its
    start and variability are the rules start-values' and causality-variability-initial's)."""
    independent = [v for v in md.variables if v.causality == "independent"]
    problems: Problems = [(v.label, f"a second independent variable (the first: \"{independent[0].name}\"): "
                           f"at most one is allowed{_at_line(v.line)}") for v in independent[1:]]
    problems += [(v.label, f"the independent variable is a {v.type}, not a Real{_at_line(v.line)}")
                 for v in independent if v.type not in (None, "Real")]
    return problems


def _unit_of(md: Description, v: Variable) -> str | None:
    return _declared(md, v, "unit") if v.type == "Real" else None


def _alias_set_problem(md: Description, members: list[Variable]) -> str:
    """Why `members` (one base type, one value reference) cannot be an alias set under FMI 2.0 2.2.7's
    restrictions, or "" if they can: (1) not two variables the environment sets (inputs, parameters,
    and non-constants with a start value: (2) at most one of them has a start), nor a settable one with
    the independent variable; (3) constants only with constants, all of the same start; (4) one unit."""
    constants = [m for m in members if m.variability == "constant"]
    if constants and len(constants) < len(members):
        return "a constant can only be aliased to constants"
    if constants:
        starts = {m.start for m in constants}
        return f"aliased constants must have identical start values ({', '.join(sorted(map(str, starts)))})" \
            if len(starts) > 1 else ""
    settable = [m for m in members if m.causality in ("input", "parameter") or m.start is not None]
    if len(settable) > 1:
        names = ", ".join(f'"{m.name}"' for m in settable)
        return f"{names} can each be set (inputs, parameters or start values): at most one may be"
    if settable and any(m.causality == "independent" for m in members):
        return f'"{settable[0].name}" can be set and is aliased to the independent variable'
    units = {_unit_of(md, m) for m in members}
    if len(units) > 1:
        return f"their units differ ({', '.join(sorted(u or 'none' for u in units))})"
    return ""


def value_reference_problems(md: Description) -> Problems:
    """A value reference identifies one value per base type (Real, Integer/Enumeration, Boolean, String).
    Variables sharing one are aliases, allowed within FMI 2.0 2.2.7's restrictions (`_alias_set_problem`);
    their variabilities may differ (a tunable parameter and a continuous alias of it, say)."""
    groups: dict[tuple[str, int], list[Variable]] = defaultdict(list)
    for v in md.variables:
        if v.type is not None and v.value_reference is not None:
            groups[(BASE_TYPE[v.type], v.value_reference)].append(v)
    problems: Problems = []
    for (base, vr), members in groups.items():
        if len(members) < 2:
            continue
        why = _alias_set_problem(md, members)
        if not why:
            continue
        names = ", ".join(f'"{m.name}"{_at_line(m.line)}' for m in members)
        for m in members[1:]:
            problems.append(
                (m.label, f"{base} value reference {vr} is shared by {names}: not an alias set, {why}")
            )
    return problems


def combination_problems(md: Description) -> Problems:
    problems: Problems = []
    for v in md.variables:
        where = _at_line(v.line)
        allowed = INITIAL_TABLE.get((v.causality, v.variability))
        if allowed is None:
            problems.append(
                (
                    v.label,
                    f'causality="{v.causality}" with variability="{v.variability}" is not '
                    f"allowed (FMI 2.0 2.2.7: "
                    f"{_not_allowed_reason(v.causality, v.variability)}){where}",
                )
            )
            continue
        if v.variability == "continuous" and v.type not in (None, "Real"):
            problems.append(
                (v.label, f'a {v.type} cannot be variability="continuous" (only a Real can){where}')
            )
        values, default = allowed
        if v.initial is not None and v.initial not in values:
            if not values:
                reason = f'initial must not be given for causality="{v.causality}"'
            else:
                reason = f"allowed: {', '.join(values)} (default {default})"
            problems.append(
                (
                    v.label,
                    f'initial="{v.initial}" with causality="{v.causality}", '
                    f'variability="{v.variability}": {reason}{where}',
                )
            )
    return problems


def start_problems(md: Description) -> Problems:
    """FMI 2.0 2.2.7 (start): required if initial is exact or approx or the causality is input; not
    allowed if initial is calculated or the causality is independent."""
    problems: Problems = []
    for v in md.variables:
        needs = v.effective_initial in ("exact", "approx") or v.causality == "input"
        forbidden = v.effective_initial == "calculated" or v.causality == "independent"
        if needs and v.start is None:
            problems.append(
                (
                    v.label,
                    f"no start value, required with causality={v.causality}, "
                    f"initial={v.effective_initial}{_at_line(v.line)}",
                )
            )
        elif forbidden and v.start is not None:
            problems.append(
                (
                    v.label,
                    f'start="{v.start}" not allowed with causality={v.causality}, '
                    f"initial={v.effective_initial}{_at_line(v.line)}",
                )
            )
    return problems


def _declared(md: Description, v: Variable, attribute: str) -> str | None:
    own = v.unit if attribute == "unit" else v.display_unit
    if own is not None:
        return own
    declared = md.simple_types.get(v.declared_type or "")
    return declared.get(attribute) if declared is not None else None


def real_unit_problems(md: Description) -> Problems:
    """Project policy, stricter than FMI (which allows unitless Reals): every Real states its unit,
    on the variable or its declaredType ("1" for a dimensionless quantity)."""
    return [
        (v.label, f"Real without a unit (none on the variable or its declaredType){_at_line(v.line)}")
        for v in md.variables
        if v.type == "Real" and _declared(md, v, "unit") is None
    ]


def unit_definition_problems(md: Description) -> Problems:
    problems: Problems = []
    for name, kind in md.simple_types.items():
        unit = kind.get("unit")
        if unit is not None and unit not in md.units:
            problems.append(
                (
                    f'SimpleType "{name}"',
                    f'unit "{unit}" is not defined in UnitDefinitions{_at_line(kind.sourceline)}',
                )
            )
    for v in md.variables:
        if v.type != "Real":
            continue
        unit, display = _declared(md, v, "unit"), _declared(md, v, "displayUnit")
        if unit is not None and unit not in md.units:
            problems.append((v.label, f'unit "{unit}" is not defined in UnitDefinitions{_at_line(v.line)}'))
        elif display is not None and unit is None:
            problems.append((v.label, f'displayUnit "{display}" without a unit{_at_line(v.line)}'))
        elif display is not None and display not in md.units.get(unit, ()):
            # 2.2.3: a displayUnit its unit does not define is ignored
            problems.append((v.label, f'displayUnit "{display}" is not a DisplayUnit of unit "{unit}": '
                             f"ignored{_at_line(v.line)}", WARNING))
    return problems


# -- rules on ModelStructure -------------------------------------------------------------------------
def outputs_problems(md: Description) -> Problems:
    """ModelStructure/Outputs lists every variable with causality output, once, and nothing else."""
    outputs = [v for v in md.variables if v.causality == "output"]
    listed = md.unknowns.get("Outputs")
    if listed is None:
        return (
            [("ModelStructure/Outputs", f"missing, but the FMU has {len(outputs)} outputs")]
            if outputs
            else []
        )
    problems: Problems = []
    seen: set[int] = set()
    for u in listed:
        v = md.at(u.index)
        if v is None:
            problems.append(
                (u.label, f"index {u.index} is no ScalarVariable (1..{len(md.variables)}){_at_line(u.line)}")
            )
        elif v.causality != "output":
            problems.append(
                (u.label, f'"{v.name}" has causality {v.causality}, not output{_at_line(u.line)}')
            )
        elif v.index in seen:
            problems.append((u.label, f'"{v.name}" is listed twice{_at_line(u.line)}'))
        if v is not None:
            seen.add(v.index)
    for v in outputs:
        if v.index not in seen:
            problems.append((v.label, f"output (index {v.index}) is missing from ModelStructure/Outputs"))
    return problems


def _states(md: Description) -> tuple[set[int], set[int]]:
    """(continuous-time states, their derivatives): indices from ModelStructure/Derivatives."""
    states, derivatives = set(), set()
    for u in md.unknowns.get("Derivatives") or []:
        v = md.at(u.index)
        if v is not None and v.derivative is not None:
            derivatives.add(v.index)
            states.add(v.derivative)
    return states, derivatives


def initial_unknowns_problems(md: Description) -> Problems:
    """FMI 2.0 2.2.8: InitialUnknowns holds exactly the outputs with initial approx or calculated, the
    calculatedParameters, and the states and state derivatives (of <Derivatives>) with initial approx or
    calculated; no duplicates, ordered by ScalarVariable index."""
    states, derivatives = _states(md)
    expected = {
        v.index
        for v in md.variables
        if (v.causality == "output" and v.effective_initial in ("approx", "calculated"))
        or v.causality == "calculatedParameter"
        or (v.index in states | derivatives and v.effective_initial in ("approx", "calculated"))
    }
    listed = md.unknowns.get("InitialUnknowns")
    if listed is None:
        if not expected:
            return []
        names = ", ".join(f'"{md.at(i).name}"' for i in sorted(expected))
        return [("ModelStructure/InitialUnknowns", f"missing; it must list {names}")]
    problems: Problems = []
    indices = [u.index for u in listed]
    for u in listed:
        v = md.at(u.index)
        if v is None:
            problems.append((u.label, f"index {u.index} is no ScalarVariable{_at_line(u.line)}"))
        elif v.index not in expected:
            problems.append(
                (
                    u.label,
                    f'"{v.name}" (causality {v.causality}, initial {v.effective_initial}) is '
                    f"not an initial unknown: listed in excess (harmless: the importer asks for one "
                    f"more value){_at_line(u.line)}",
                    WARNING,
                )
            )
    for i in sorted(expected - set(indices)):
        v = md.at(i)
        problems.append(
            (
                v.label,
                f"{v.causality} with initial {v.effective_initial} (index {i}) is missing "
                f"from ModelStructure/InitialUnknowns",
            )
        )
    valid = [i for i in indices if i is not None]
    if len(set(valid)) != len(valid):
        problems.append(("ModelStructure/InitialUnknowns", "an index is listed twice"))
    elif valid != sorted(valid):
        problems.append(("ModelStructure/InitialUnknowns", f"not ordered by ScalarVariable index: {valid}"))
    return problems


def dependency_problems(md: Description) -> Problems:
    """Dependencies name existing variables, in increasing order, that are knowns: for Outputs and
    Derivatives inputs, continuous-time states and the independent variable; for InitialUnknowns
    inputs, the independent variable and variables with initial exact (parameters, exact start values).
    dependenciesKind has one entry per dependency; InitialUnknowns allow only dependent and constant."""
    states, _ = _states(md)
    problems: Problems = []
    for section in ("Outputs", "Derivatives", "InitialUnknowns"):
        for u in md.unknowns.get(section) or []:
            where = _at_line(u.line)
            if u.kinds is not None and (u.dependencies is None or len(u.kinds) != len(u.dependencies)):
                problems.append(
                    (
                        u.label,
                        f"dependenciesKind has {len(u.kinds)} entries for "
                        f"{'no' if u.dependencies is None else len(u.dependencies)} "
                        f"dependencies{where}",
                    )
                )
            if section == "InitialUnknowns" and u.kinds:
                bad = sorted(set(u.kinds) - {"dependent", "constant"})
                if bad:
                    problems.append(
                        (
                            u.label,
                            f"dependenciesKind {', '.join(bad)} not allowed in "
                            f"InitialUnknowns (only dependent, constant){where}",
                        )
                    )
            if not u.dependencies:
                continue
            numbers = [_int(d) for d in u.dependencies]
            if None in numbers:
                problems.append(
                    (u.label, f'dependencies "{" ".join(u.dependencies)}" are not indices{where}')
                )
                continue
            if numbers != sorted(set(numbers)):
                problems.append((u.label, f"dependencies {numbers} are not strictly increasing{where}"))
            for n in numbers:
                v = md.at(n)
                if v is None:
                    problems.append(
                        (u.label, f"dependency {n} is no ScalarVariable (1..{len(md.variables)}){where}")
                    )
                    continue
                if section == "InitialUnknowns":
                    known = v.causality in ("input", "independent") or v.effective_initial == "exact"
                    what = "an input, the independent variable or a variable with initial exact"
                else:
                    known = v.causality in ("input", "independent") or v.index in states
                    what = "an input, a continuous-time state or the independent variable"
                if known:
                    continue
                message = (f'dependency {n} ("{v.name}", causality {v.causality}, variability '
                           f"{v.variability}, initial {v.effective_initial}) is not {what}")
                if section != "InitialUnknowns" and v.variability in ("constant", "fixed", "tunable"):
                    # 2.2.8: dependencies on what is fixed at communication points "are not shown";
                    # listing one over-states the dependency, which no importer is hurt by
                    harmless = f"{message}: harmless, parameters are not shown{where}"
                    problems.append((u.label, harmless, WARNING))
                else:
                    problems.append((u.label, f"{message}{where}"))
    return problems


def capability_problems(md: Description) -> Problems:
    cs = md.root.find("CoSimulation")
    if cs is None:
        return []
    if cs.get("canSerializeFMUstate") == "true" and cs.get("canGetAndSetFMUstate") != "true":
        return [
            (
                "CoSimulation",
                "canSerializeFMUstate is true but canGetAndSetFMUstate is not: a state must "
                "be got before it is serialized",
            )
        ]
    return []


# rule -> (the element a passed finding names, function of the parsed description)
DESCRIPTION_RULES = {
    "fmi2-cosimulation": ("fmiModelDescription", cosimulation_problems),
    "linux64-binary": ("binaries/linux64", binary_problems),
    "win64-binary": ("binaries/win64", win64_problems),
    "unique-names": ("ModelVariables", lambda md, _: name_problems(md)),
    "independent-variable": ("ModelVariables", lambda md, _: independent_problems(md)),
    "unique-value-references": ("ModelVariables", lambda md, _: value_reference_problems(md)),
    "causality-variability-initial": ("ModelVariables", lambda md, _: combination_problems(md)),
    "start-values": ("ModelVariables", lambda md, _: start_problems(md)),
    "real-unit-declared": ("ModelVariables", lambda md, _: real_unit_problems(md)),
    "unit-defined": ("UnitDefinitions", lambda md, _: unit_definition_problems(md)),
    "outputs-listed": ("ModelStructure/Outputs", lambda md, _: outputs_problems(md)),
    "initial-unknowns-complete": (
        "ModelStructure/InitialUnknowns",
        lambda md, _: initial_unknowns_problems(md),
    ),
    "dependencies-valid": ("ModelStructure", lambda md, _: dependency_problems(md)),
    "capability-flags": ("CoSimulation", lambda md, _: capability_problems(md)),
}
# rule -> what its passed finding says (the others say nothing but ok)
PASSED_MESSAGES = {"win64-binary": win64_checked}
STATIC_RULES = (
    "archive-safe", "utf8-encoding", "xml-safe", "xsd-schema", "fmpy-validation", *DESCRIPTION_RULES
)


def check_static(path: Path, emit) -> Description | None:
    """Run every static rule; `emit(element, rule, message, passed)` per finding. Returns the parsed
    description (None if the archive or its XML cannot be read safely: later rules are then not run)."""

    def run(rule: str, element: str, problems: Problems, ok: str = "") -> bool:
        for where, message, *lower in problems:
            emit(where, rule, message, False, severity=lower[0] if lower else "")
        if not problems:
            emit(element, rule, ok, True)
        return not problems

    if not run("archive-safe", "archive", archive_problems(path)):
        return None
    run("utf8-encoding", "modelDescription.xml", encoding_problems(path))
    try:
        root = description_root(path, origin=path.name)
    except SystemFileError as exc:
        run("xml-safe", "modelDescription.xml", [("modelDescription.xml", exc.reason)])
        return None
    run("xml-safe", "modelDescription.xml", [])
    run("xsd-schema", "modelDescription.xml", schema_problems(root))
    run("fmpy-validation", "modelDescription.xml", fmpy_problems(path))
    md = read_description(root)
    for rule, (element, function) in DESCRIPTION_RULES.items():
        try:
            problems = function(md, path)
        except Exception as exc:  # a malformed description (the schema rule says why): report, go on
            problems = [(element, f"could not be checked: {type(exc).__name__}: {exc}")]
        said = PASSED_MESSAGES.get(rule)
        run(rule, element, problems, said(md, path) if said and not problems else "")
    return md
