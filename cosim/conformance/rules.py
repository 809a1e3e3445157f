"""Every rule of the conformance checker: the FMI 2.0.x clause it enforces, its severity and a remedy.

Clauses are sections of the FMI 2.0.x document (the 2.0 maintenance line of modelica/fmi-standard),
numbered as it numbers them: 2.1.x the common C API, 2.2.x modelDescription.xml, 2.3 the FMU
distribution, 4.2.x the co-simulation API, 4.3.1 the co-simulation attributes and capability flags.
Each requirement is the clause in our own words (a quoted phrase is the standard's). Severity follows
the standard's wording:

    error    the FMU violates what the standard says it shall/must (or has to) do
    warning  the FMU departs from what the standard says it should (or can) do, or does not defend
             itself against a call the standard forbids the master to make (a robustness finding)
    info     project policy, stricter than the standard (counted as an error under `--profile project`)

A rule may give one finding a lower severity than its own when the standard's wording for that case
is weaker (a dependency on a fixed parameter: harmless, a warning; a displayUnit the standard ignores:
a warning; a step size the FMU refuses with a status, as 4.2.2 allows: info, a fact to see).
`policy` rules (the info ones and the robustness warnings) are errors under `--profile project`: what
our own FMUs must pass. docs/conformance.md sets the rules beside fmpy's validator and the FMI
Compliance Checker.
"""

from __future__ import annotations

from dataclasses import dataclass

ERROR, WARNING, INFO = "error", "warning", "info"
SEVERITIES = (ERROR, WARNING, INFO)
PROFILES = ("fmi", "project")  # fmi: the standard's severities; project: policy rules are errors


@dataclass(frozen=True)
class Rule:
    """One rule: `kind` static (the archive and XML), dynamic (the binary, in a child process) or
    option (run only when asked); `clause` the FMI 2.0.x section; `requirement` what it demands, in our
    own words; `remedy` what the FMU's author changes to pass."""

    id: str
    kind: str
    summary: str
    clause: str
    requirement: str
    severity: str
    remedy: str
    policy: bool = False

    @property
    def citation(self) -> str:
        """The clause as printed: "FMI 2.0.x 2.2.7 (...)", or the clause alone for a rule no FMI clause
        grounds (written in parentheses)."""
        return self.clause if self.clause.startswith("(") else f"FMI 2.0.x {self.clause}"


def _rule(id: str, kind: str, severity: str, clause: str, summary: str, requirement: str, remedy: str,
          policy: bool = False) -> Rule:
    return Rule(id, kind, summary, clause, requirement, severity, remedy, policy)


_ALL = (
    # -- static: the archive and modelDescription.xml ---------------------------------------------------
    _rule("archive-safe", "static", ERROR, "2.3 (FMU distribution: the ZIP file and its structure)",
          "a readable zip with modelDescription.xml at its root, no member outside it, no links",
          "An FMU is one ZIP file whose root holds modelDescription.xml (its one required file) beside "
          "the documented folders; links must not be used inside it. The checker also refuses, as "
          "untrusted input, a member that would land outside the extraction folder (an absolute path, "
          "..) and an archive beyond its size bounds (a zip bomb).",
          "pack the FMU with relative member paths, modelDescription.xml at the root, no links"),
    _rule("utf8-encoding", "static", ERROR, "2.2 (the first line of modelDescription.xml: its encoding)",
          "modelDescription.xml is encoded in UTF-8",
          "The first line of modelDescription.xml states its encoding, and that encoding is required to "
          "be UTF-8: a file in UTF-16 or UTF-32 (with or without a byte-order mark) is no FMI 2.0 "
          "model description.",
          'write the file as UTF-8 with <?xml version="1.0" encoding="UTF-8"?>'),
    _rule("xml-safe", "static", ERROR, "2.2 (modelDescription.xml: an XML file of the FMI schema)",
          "modelDescription.xml: size bound, no DTD or entities (in any encoding), well-formed",
          "modelDescription.xml is an XML document of the FMI schema, so well-formed at least; the "
          "schema declares no DTD or entity. The checker does not expand a DOCTYPE or an entity "
          "declaration (in any encoding) nor read a file beyond its size bound: untrusted input is "
          "refused, and nothing further of the description is checked.",
          "remove the DOCTYPE and entity declarations; write the characters themselves"),
    _rule("xsd-schema", "static", ERROR, "2.2 (the schema files are the normative definition)",
          "valid against the FMI 2.0 schema fmi2ModelDescription.xsd",
          "The normative definition of modelDescription.xml is fmi2ModelDescription.xsd with its helper "
          "schemas: the document is valid against them (elements, their order and number, attributes "
          "and their types).",
          "fix the elements and attributes the schema error names"),
    _rule("fmpy-validation", "static", INFO, "2.2 (as fmpy's validator reads it), project policy",
          "fmpy.validation.validate_fmu reports nothing (a second opinion beside our own rules)",
          "fmpy's validate_fmu (the schema, unique and well-formed variable names, ModelStructure, start "
          "values, causality/variability/initial, units, backslashes in member paths) reports "
          "nothing. Its ground overlaps our rules; shown for comparison, an error only for our own FMUs.",
          "fix what fmpy reports", policy=True),
    _rule("fmi2-cosimulation", "static", ERROR,
          "2.2.1 (fmiVersion; ModelExchange or CoSimulation), 4.3.1 (modelIdentifier)",
          "fmiVersion 2.0 with a CoSimulation element and a modelIdentifier",
          'fmiVersion is "2.0" (also for an FMU of FMI 2.0.1 and later); an FMU for co-simulation has a '
          "<CoSimulation> element, whose one required attribute, modelIdentifier, names its binaries "
          "and prefixes its functions.",
          'set fmiVersion="2.0" and add <CoSimulation modelIdentifier="...">'),
    _rule("linux64-binary", "static", INFO, "2.3 (binaries/linux64/<modelIdentifier>.so), project policy",
          "binaries/linux64/<modelIdentifier>.so is in the archive (needed to run the dynamic rules here)",
          "An FMU ships at least one implementation, its sources or the binaries of one platform; "
          "linux64 is one of the standard platform folders, not a required one. The dynamic rules run "
          "the linux64 shared library named after modelIdentifier, the only kind this machine loads.",
          "also build the FMU for linux64", policy=True),
    _rule("win64-binary", "static", ERROR,
          "2.3 (binaries/win64/<modelIdentifier>.dll), 2.1.1 (function names)",
          "binaries/win64/<modelIdentifier>.dll, if present, is a PE32+ x86-64 DLL exporting every CS "
          "function",
          "A binary in the platform folder win64 is a 64-bit Windows DLL named after modelIdentifier, and "
          "an FMU's binary provides every function of its interface (also those it does not support). "
          "Read from the archive, not loaded (no Windows here): the PE header's machine, optional "
          "header and DLL flag, and the export table against the FMI 2.0 co-simulation functions.",
          "build the win64 binary as an x86-64 DLL that exports the fmi2 functions (e.g. mingw-w64 gcc "
          "-shared, or MSVC with FMI2_Export __declspec(dllexport))"),
    _rule("unique-names", "static", ERROR, "2.2.7 (ScalarVariable name)",
          "no two ScalarVariables have the same name",
          "The name of a variable is its full, unique name: every variable of an FMU is identified by it "
          "(or by its index).",
          "rename one of the variables"),
    _rule("independent-variable", "static", ERROR, "2.2.7 (causality, independent)",
          "at most one independent variable, a Real",
          "At most one variable of an FMU can be independent (usually time); one that is must be a Real "
          "(without a start, which start-values checks).",
          "keep one independent variable, of type Real"),
    _rule("unique-value-references", "static", ERROR, "2.2.7 (valueReference; alias variables)",
          "one value per reference and base type, except alias sets the alias rules allow",
          "A valueReference identifies one value per base type (Real, Integer/Enumeration, Boolean, "
          "String); variables sharing one are aliases. An alias set holds at most one variable the "
          "environment can set (an input, or a non-constant variable with initial exact or approx: a "
          "parameter, say) and none of those with the independent variable; at most one non-constant "
          "member has a start; constants alias only constants, with one start value; the Real members "
          "share one unit or have none. Differing variabilities are allowed.",
          "give each independently set variable its own valueReference"),
    _rule("causality-variability-initial", "static", ERROR,
          "2.2.7 (causality, variability, initial: the tables of combinations)",
          "the combination of causality, variability and initial is one the tables allow",
          "causality and variability form one of the 15 pairs the table of 2.2.7 allows (no constant, "
          "discrete or continuous parameter; no fixed or tunable input or output; the independent "
          "variable continuous); initial, when given, is one of the values the pair allows and is "
          "absent for inputs and the independent variable; only a Real can be continuous.",
          "change causality, variability or initial to an allowed combination"),
    _rule("start-values", "static", ERROR, "2.2.7 (start; initial)",
          "start given where required (initial exact/approx, inputs), not where forbidden",
          "A start value must be given when initial (as written, or from the table when absent) is "
          "exact or approx, so for every parameter and constant, and for every input; it is not allowed "
          "when initial is calculated and on the independent variable.",
          "add or remove the start attribute as the message says"),
    _rule("real-unit-declared", "static", INFO, "2.2.3 (unit), project policy",
          "every Real has a unit, on the variable or its declaredType",
          "FMI 2.0 makes the unit optional: a variable without a unit should leave the attribute out "
          "(2.2.3). Our own FMUs state one for every Real, on the variable or its declaredType "
          '("1" when dimensionless), so that a master can check the units of a connection.',
          'add unit="..." to the Real or its declaredType', policy=True),
    _rule("unit-defined", "static", ERROR, "2.2.2, 2.2.3 (unit, displayUnit), 2.2.7",
          "every unit used is defined in UnitDefinitions; a displayUnit belongs to its unit",
          "A unit named by a Real type or variable is the name of a <Unit> of UnitDefinitions (an empty "
          "unit attribute too); a displayUnit without a unit, or whose unit is not defined, is an "
          "error. A displayUnit that is not one of its unit's <DisplayUnit>s is ignored by the "
          "standard: that finding is a warning.",
          "define the unit (and display unit) in <UnitDefinitions>"),
    _rule("outputs-listed", "static", ERROR, "2.2.8 (ModelStructure/Outputs)",
          "ModelStructure/Outputs lists exactly the outputs, once each",
          "<Outputs> is the ordered list of all variables with causality output: every index in it "
          "names an output, and every output is listed, once.",
          "list every output in <ModelStructure><Outputs>"),
    _rule("initial-unknowns-complete", "static", ERROR, "2.2.8 (ModelStructure/InitialUnknowns)",
          "InitialUnknowns holds exactly what 2.2.8 requires, in index order",
          "<InitialUnknowns> consists of the outputs with initial approx or calculated, the "
          "calculatedParameters, and the continuous-time states and state derivatives (of "
          "<Derivatives>) with initial approx or calculated; no duplicates, ordered by ScalarVariable "
          "index. A missing unknown is an error; one listed in excess breaks the definition but only "
          "costs the importer one more value: a warning.",
          "add the missing unknowns (or remove the extra ones), sorted by index"),
    _rule("dependencies-valid", "static", ERROR, "2.2.8 (Unknown: dependencies, dependenciesKind)",
          "dependency indices exist, increase, and are knowns of their section",
          "dependencies are ScalarVariable indices ordered by magnitude that name knowns: inputs, "
          "continuous-time states and the independent variable for Outputs and Derivatives; inputs, "
          "variables with initial exact and the independent variable for InitialUnknowns. "
          "dependenciesKind needs dependencies, one entry each (only dependent or constant in "
          "InitialUnknowns). A constant, fixed or tunable variable named for an output or a derivative "
          "is no known there (2.2.8 does not show what is fixed at communication points) but hides no "
          "dependency: a warning.",
          "list only knowns, in increasing order, one dependenciesKind each"),
    _rule("capability-flags", "static", ERROR, "4.3.1 (canSerializeFMUstate)",
          "canSerializeFMUstate only with canGetAndSetFMUstate",
          'With canSerializeFMUstate="true", canGetAndSetFMUstate "must be true as well": a state is '
          "serialized after fmi2GetFMUstate made it.",
          "set canGetAndSetFMUstate too, or clear canSerializeFMUstate"),
    # -- dynamic: the binary, in a child process -----------------------------------------------------------
    _rule("binary-interface", "dynamic", ERROR,
          "2.3 (all functions present), 2.1.1 (function names), 2.1.4 (version, types platform)",
          "the binary loads, exports every FMI 2.0 CS function, reports version 2.0 and platform default",
          "The shared library loads and exports, under the plain fmi2 names, every common and "
          "co-simulation function, also those only needed for a capability the FMU does not offer "
          "(their behaviour is then unspecified). fmi2GetVersion returns \"2.0\" and "
          'fmi2GetTypesPlatform "default": built on other type definitions, the binary would have to '
          "be compiled again for a master that uses the standard headers (2.1.1).",
          "export every fmi2 co-simulation function with the standard names"),
    _rule("guid-checked", "dynamic", WARNING, "2.1.5 (fmi2Instantiate: argument fmuGUID)",
          "fmi2Instantiate with a GUID other than the description's returns NULL",
          "The master has to pass the guid of modelDescription.xml, by which the FMU checks that its XML "
          "and its binary belong together. Returning NULL for a wrong one is how the FMU defends itself "
          "against a master that breaks this: a robustness finding, required of our own FMUs.",
          "compare fmuGUID with the GUID compiled into the binary and return NULL when they differ",
          policy=True),
    _rule("lifecycle", "dynamic", ERROR, "2.1.5, 2.1.6, 4.2.2 (fmi2DoStep), 4.2.4 (calling sequence)",
          "instantiate, setupExperiment, initialization, doSteps over the DefaultExperiment, terminate, "
          "free: no call fails",
          "Called in the sequence of 4.2.4 (instantiate, setup experiment, enter and exit "
          "initialization, steps from the start time over the DefaultExperiment, or 1 s without one, "
          "terminate, free) with "
          "its start values, every call returns fmi2OK or fmi2Warning, and each fmi2DoStep computes the "
          "whole step: the slave integrates to tc + h (4.2.2), fmi2Discard means it managed only part. "
          "A crash, a hang or a worse status fails.",
          "fix the call the message names, at the time it gives"),
    _rule("step-sizes", "dynamic", ERROR, "4.2.2 (fmi2DoStep), 2.2.5 (stepSize)",
          "the same run at coarser communication step sizes (multiples of the default): no crash or hang",
          "DefaultExperiment/stepSize is only the preferred communication step (2.2.5); the master "
          "defines the communication points and the slave integrates exactly to tc + h, or returns "
          "fmi2Discard (a part done) or fmi2Error (not done: the master may retry with another step "
          "size) (4.2.2). A refused size is such a status: info, shown; a crash or hang is no status: "
          "an error.",
          "return fmi2Error (with a message) for a step size the FMU cannot take, never crash"),
    _rule("finite-outputs", "dynamic", ERROR, "2.2.3 (min, max), 2.2.7",
          "every Real output is finite after every step of every run",
          "A Real's value lies within min..max, which default to the most negative and the most "
          "positive number the machine represents (2.2.3): NaN and infinity are outside. Every Real "
          "output read after a step is finite.",
          "find the step the message names and why the output became NaN or infinite"),
    _rule("wrong-state-doStep", "dynamic", WARNING, "4.2.4 (the state machine: fmi2DoStep)",
          "doStep before initialization returns fmi2Error/fmi2Fatal",
          "The state machine allows fmi2DoStep only after initialization: the master must not call it "
          "before. Refusing such a call (fmi2Error or fmi2Fatal) is the FMU defending itself: a "
          "robustness finding, required of our own FMUs.",
          "track the instance's state and return fmi2Error for a call outside it", policy=True),
    _rule("invalid-vr-getReal", "dynamic", ERROR, "2.1.2 (fmi2ValueReference: a wrong value reference)",
          "getReal of an unknown value reference returns fmi2Error/fmi2Fatal",
          "Called with a value reference no variable has, fmi2GetReal \"has to return with an error\" "
          "(fmi2Error; fmi2Fatal is accepted too).",
          "check every value reference against the variables and return fmi2Error"),
    _rule("invalid-vr-setReal", "dynamic", ERROR, "2.1.2 (fmi2ValueReference: a wrong value reference)",
          "setReal of an unknown value reference returns fmi2Error/fmi2Fatal",
          "Called with a value reference no variable has, fmi2SetReal \"has to return with an error\" "
          "(fmi2Error; fmi2Fatal is accepted too).",
          "check every value reference against the variables and return fmi2Error"),
    _rule("invalid-step-size", "dynamic", WARNING, "4.2.2 (communicationStepSize > 0)",
          "doStep with a negative step returns fmi2Error/fmi2Fatal",
          "The communication step size must be > 0: a negative one is a call the master must not make. "
          "Refusing it (fmi2Error or fmi2Fatal) is the FMU defending itself: a robustness finding, "
          "required of our own FMUs.",
          "return fmi2Error when communicationStepSize <= 0", policy=True),
    _rule("fmu-state-identity", "dynamic", ERROR,
          "2.1.8 (fmi2GetFMUstate, fmi2SetFMUstate), 4.3.1 (canGetAndSetFMUstate)",
          "save, step, restore, step: identical outputs (canGetAndSetFMUstate)",
          "With canGetAndSetFMUstate, fmi2GetFMUstate copies the whole internal state and "
          "fmi2SetFMUstate makes the copy the actual state again: the same steps from it give the same "
          "outputs, bit for bit.",
          "copy the whole internal state in fmi2GetFMUstate and back in fmi2SetFMUstate"),
    _rule("fmu-state-serialize", "dynamic", ERROR,
          "2.1.8 (fmi2SerializeFMUstate, fmi2DeSerializeFMUstate), 4.3.1 (canSerializeFMUstate)",
          "the same through serialize/deserialize into a second instance (canSerializeFMUstate)",
          "With canSerializeFMUstate, a state serialized into bytes and deserialized (here: by a second "
          "instance of the same FMU) is the same state: the same steps from it give the same outputs.",
          "serialize every part of the state"),
    _rule("repeated-instantiate", "dynamic", WARNING,
          "2.1.5 (fmi2Instantiate), 4.3.1 (canBeInstantiatedOnlyOncePerProcess)",
          "110 instantiate/free cycles succeed",
          "An FMU can be instantiated many times unless it declares "
          "canBeInstantiatedOnlyOncePerProcess; a failure after some cycles (a licence limit, say) "
          "breaks that capability, which the standard states without a must: a warning.",
          "release everything in fmi2FreeInstance; or declare canBeInstantiatedOnlyOncePerProcess"),
    _rule("no-leak", "dynamic", ERROR, "2.1.5 (fmi2FreeInstance)",
          "instantiate/free cycles leak no file descriptors, memory or Python objects",
          "fmi2FreeInstance disposes of the instance and frees all memory and other resources the "
          "FMU's functions allocated: repeated instantiate/free cycles leave nothing behind.",
          "free in fmi2FreeInstance what fmi2Instantiate allocated"),
    _rule("clean-exit", "dynamic", ERROR, "2.1 (general properties), 2.1.5 (fmi2FreeInstance)",
          "the process that ran the FMU exits without crashing",
          "fmi2FreeInstance frees all the FMU's resources and FMI functions leave no global change "
          "behind them, so after the last free the process ends cleanly (no thread or handler of the "
          "FMU left to crash it).",
          "stop threads and release handlers in fmi2FreeInstance"),
    # -- option --------------------------------------------------------------------------------------------
    _rule("cross-check-reference", "option", ERROR,
          "(none: the FMI cross-check rules of modelica/fmi-cross-check)",
          "--reference DIR: each output of a run on DIR/<Model>/<Model>_in.csv within the band of _ref.csv",
          "Asked for with --reference: the FMU reproduces its own published reference result "
          "(<Model>_ref.csv, run on <Model>_in.csv with <Model>_ref.opt) within the band of the FMI "
          "cross-check validator (fmpy's validate_result).",
          "compare the run with the reference and fix the model or the reference"),
)

RULES: dict[str, Rule] = {rule.id: rule for rule in _ALL}


def severity(rule: str, profile: str = "fmi", own: str = "") -> str:
    """The severity a failed finding of `rule` counts with under `profile` (`own`: the finding's own,
    when the rule gave it a lower one)."""
    r = RULES[rule]
    if profile == "project" and r.policy:
        return ERROR
    return own or r.severity


def rules_table() -> str:
    """Every rule, for `check --list-rules`: id, kind, severity (policy marked), clause, summary,
    the requirement and the remedy."""
    lines = []
    for r in _ALL:
        policy = ", policy" if r.policy else ""
        lines.append(f"{r.id}  [{r.kind}, {r.severity}{policy}]  {r.citation}")
        lines.append(f"    checks:      {r.summary}")
        lines.append(f"    requirement: {r.requirement}")
        lines.append(f"    remedy:      {r.remedy}")
    return "\n".join(lines)
