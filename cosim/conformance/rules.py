"""Every rule of the conformance checker: the FMI 2.0.x clause it enforces, its severity and a remedy.

Severity follows the standard's wording (sections of the FMI 2.0.x document, modelica/fmi-standard):

    error    the FMU violates what the standard says it shall/must (or has to) do
    warning  the FMU departs from what the standard says it should do, or does not defend itself against
             a call the standard forbids the master to make (a robustness finding, not a violation)
    info     project policy, stricter than the standard (counted as an error under `--profile project`)

A rule may give one finding a lower severity than its own when the standard's wording for that case
is weaker (for instance a dependency on a fixed parameter: harmless, a warning). `policy` rules (the
info ones and the robustness warnings) are errors under `--profile project`: what our own FMUs must
pass.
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


def _rule(id: str, kind: str, severity: str, clause: str, summary: str, requirement: str, remedy: str,
          policy: bool = False) -> Rule:
    return Rule(id, kind, summary, clause, requirement, severity, remedy, policy)


_ALL = (
    # -- static: the archive and modelDescription.xml ---------------------------------------------------
    _rule("archive-safe", "static", ERROR, "2.3 (FMU distribution)",
          "a readable zip with modelDescription.xml at its root, no member outside it, no links",
          "An FMU is a zip file with modelDescription.xml at the root of its fixed directory structure; "
          "a member that escapes it (absolute, .., links) or a zip bomb is no FMU.",
          "pack the FMU with relative member paths under the documented folders only"),
    _rule("utf8-encoding", "static", ERROR, "2.2 (FMI Description Schema)",
          "modelDescription.xml is encoded in UTF-8",
          "The encoding scheme of modelDescription.xml is required to be UTF-8.",
          'write the file as UTF-8 with <?xml version="1.0" encoding="UTF-8"?>'),
    _rule("xml-safe", "static", ERROR, "2.2 (FMI Description Schema)",
          "modelDescription.xml: size bound, no DTD or entities (in any encoding), well-formed",
          "modelDescription.xml is a well-formed document of the FMI schema, which declares no DTD or "
          "entity; the checker refuses to expand one (untrusted input).",
          "remove the DOCTYPE and entity declarations; write the characters themselves"),
    _rule("xsd-schema", "static", ERROR, "2.2 (FMI Description Schema)",
          "valid against the FMI 2.0 schema fmi2ModelDescription.xsd",
          "modelDescription.xml has to conform to the FMI 2.0 XML schema.",
          "fix the elements and attributes the schema error names"),
    _rule("fmpy-validation", "static", INFO, "2.2 (as fmpy reads it)",
          "fmpy.validation.validate_fmu reports nothing (a second opinion beside our own rules)",
          "fmpy's validator agrees: its findings overlap ours and are shown for comparison.",
          "fix what fmpy reports", policy=True),
    _rule("fmi2-cosimulation", "static", ERROR, "2.2.1, 4.3.1",
          "fmiVersion 2.0 with a CoSimulation element and a modelIdentifier",
          'fmiVersion is "2.0"; a co-simulation FMU has a <CoSimulation> element whose modelIdentifier '
          "names its binaries.",
          'set fmiVersion="2.0" and add <CoSimulation modelIdentifier="...">'),
    _rule("linux64-binary", "static", INFO, "2.3 (binaries/linux64)",
          "binaries/linux64/<modelIdentifier>.so is in the archive (needed to run the dynamic rules here)",
          "The standard requires no particular platform; this machine can only run a linux64 binary.",
          "also build the FMU for linux64", policy=True),
    _rule("unique-value-references", "static", ERROR, "2.2.7 (valueReference, alias variables)",
          "one value per reference and base type, except alias sets the alias rules allow",
          "Variables of one base type sharing a valueReference are aliases: not two settable ones (input, "
          "parameter) nor a settable one with the independent variable, at most one start value among "
          "the non-constants, constants only with constants of the same start, one unit for the set.",
          "give each independent variable its own valueReference"),
    _rule("causality-variability-initial", "static", ERROR, "2.2.7 (causality, variability, initial)",
          "the combination of causality, variability and initial is one the tables allow",
          "Only the combinations of the tables in 2.2.7 are allowed; only a Real can be continuous.",
          "change causality, variability or initial to an allowed combination"),
    _rule("start-values", "static", ERROR, "2.2.7 (start)",
          "start given where required (initial exact/approx, inputs), not where forbidden",
          "A start value is required for initial exact or approx and for inputs; it is not allowed for "
          "initial calculated and for the independent variable.",
          "add or remove the start attribute as the message says"),
    _rule("real-unit-declared", "static", INFO, "2.2.7 (Real unit), project policy",
          "every Real has a unit, on the variable or its declaredType",
          "FMI 2.0 lets a Real leave out its unit; our own FMUs state one for every Real (\"1\" when "
          "dimensionless).",
          'add unit="..." to the Real or its declaredType', policy=True),
    _rule("unit-defined", "static", ERROR, "2.2.2, 2.2.3, 2.2.7 (unit, displayUnit)",
          "every unit and displayUnit used is defined in UnitDefinitions",
          "A unit named by a type or variable refers to a <Unit> of UnitDefinitions, a displayUnit to "
          "one of its <DisplayUnit>s.",
          "define the unit (and display unit) in <UnitDefinitions>"),
    _rule("outputs-listed", "static", ERROR, "2.2.8 (ModelStructure/Outputs)",
          "ModelStructure/Outputs lists exactly the outputs, once each",
          "<Outputs> is the ordered list of all variables with causality output, and of nothing else.",
          "list every output in <ModelStructure><Outputs>"),
    _rule("initial-unknowns-complete", "static", ERROR, "2.2.8 (ModelStructure/InitialUnknowns)",
          "InitialUnknowns holds exactly what 2.2.8 requires, in index order",
          "<InitialUnknowns> must list the outputs with initial approx or calculated, the "
          "calculatedParameters and the states and derivatives with initial approx or calculated.",
          "add the missing unknowns (or remove the extra ones), sorted by index"),
    _rule("dependencies-valid", "static", ERROR, "2.2.8 (dependencies, dependenciesKind)",
          "dependency indices exist, increase, and are knowns of their section",
          "dependencies are ordered indices of knowns: inputs, states and the independent variable for "
          "Outputs and Derivatives; inputs and exact start values for InitialUnknowns. A fixed "
          "parameter named there is outside the list but harmless (a warning).",
          "list only knowns, in increasing order, one dependenciesKind each"),
    _rule("capability-flags", "static", WARNING, "4.3.1 (canSerializeFMUstate)",
          "canSerializeFMUstate only with canGetAndSetFMUstate",
          "Serializing works on a state got with fmi2GetFMUstate, so the flag should not be set without "
          "canGetAndSetFMUstate.",
          "set canGetAndSetFMUstate too, or clear canSerializeFMUstate"),
    # -- dynamic: the binary, in a child process -----------------------------------------------------------
    _rule("binary-interface", "dynamic", ERROR, "2.1.1, 2.1.4",
          "the binary loads, exports every FMI 2.0 CS function, reports version 2.0 and platform default",
          "An FMU binary exports all functions of its interface (an unsupported one returns fmi2Error); "
          'fmi2GetVersion returns "2.0" and fmi2GetTypesPlatform "default".',
          "export every fmi2 co-simulation function with the standard names"),
    _rule("guid-checked", "dynamic", WARNING, "2.1.5 (fmi2Instantiate, fmuGUID)",
          "fmi2Instantiate with a GUID other than the description's returns NULL",
          "The master must pass the description's guid; the FMU compares it to check that its XML and "
          "binary belong together, and refuses a wrong one.",
          "compare fmuGUID with the GUID compiled into the binary and return NULL when they differ",
          policy=True),
    _rule("lifecycle", "dynamic", ERROR, "2.1.5, 2.1.6, 4.2.2, 4.2.4",
          "instantiate, setupExperiment, initialization, doSteps over the DefaultExperiment, terminate, "
          "free: no call fails",
          "A master that follows the calling sequence with the FMU's start values and its default "
          "experiment gets fmi2OK (or fmi2Warning) from every call.",
          "fix the call the message names, at the time it gives"),
    _rule("step-sizes", "dynamic", WARNING, "4.2.2 (fmi2DoStep)",
          "the same run at coarser communication step sizes (multiples of the default) succeeds",
          "The standard leaves the communication step to the master; an FMU should accept multiples of "
          "its default step (it may return fmi2Discard).",
          "support larger communication steps (sub-step internally)"),
    _rule("finite-outputs", "dynamic", ERROR, "2.2.7 (Real min, max)",
          "every Real output is finite after every step of every run",
          "A Real lies within min..max, and without them within the largest numbers the machine "
          "represents: NaN and infinity are outside.",
          "find the step the message names and why the output became NaN or infinite"),
    _rule("wrong-state-doStep", "dynamic", WARNING, "4.2.4 (calling sequence)",
          "doStep before initialization returns fmi2Error/fmi2Fatal",
          "The master must not call fmi2DoStep before initialization; a robust FMU refuses the call.",
          "track the instance's state and return fmi2Error for a call outside it", policy=True),
    _rule("invalid-vr-getReal", "dynamic", ERROR, "2.1.2 (wrong fmi2ValueReference)",
          "getReal of an unknown value reference returns fmi2Error/fmi2Fatal",
          "A function called with a wrong value reference has to return with an error (fmi2Error).",
          "check every value reference against the variables and return fmi2Error"),
    _rule("invalid-vr-setReal", "dynamic", ERROR, "2.1.2 (wrong fmi2ValueReference)",
          "setReal of an unknown value reference returns fmi2Error/fmi2Fatal",
          "A function called with a wrong value reference has to return with an error (fmi2Error).",
          "check every value reference against the variables and return fmi2Error"),
    _rule("invalid-step-size", "dynamic", WARNING, "4.2.2 (communicationStepSize > 0)",
          "doStep with a negative step returns fmi2Error/fmi2Fatal",
          "The master must pass a positive communication step; a robust FMU refuses a negative one.",
          "return fmi2Error when communicationStepSize <= 0", policy=True),
    _rule("fmu-state-identity", "dynamic", ERROR, "2.1.8 (fmi2GetFMUstate, fmi2SetFMUstate)",
          "save, step, restore, step: identical outputs (canGetAndSetFMUstate)",
          "fmi2SetFMUstate makes a saved state the actual state again: the same steps give the same "
          "outputs.",
          "copy the whole internal state in fmi2GetFMUstate and back in fmi2SetFMUstate"),
    _rule("fmu-state-serialize", "dynamic", ERROR, "2.1.8 (serialization)",
          "the same through serialize/deserialize into a second instance (canSerializeFMUstate)",
          "A serialized state deserialized (in another instance) is the same state.",
          "serialize every part of the state"),
    _rule("repeated-instantiate", "dynamic", WARNING, "2.1.5, 4.3.1 (canBeInstantiatedOnlyOncePerProcess)",
          "110 instantiate/free cycles succeed",
          "Unless canBeInstantiatedOnlyOncePerProcess, an FMU can be instantiated again after free (a "
          "licence limit shows here).",
          "release everything in fmi2FreeInstance; or declare canBeInstantiatedOnlyOncePerProcess"),
    _rule("no-leak", "dynamic", ERROR, "2.1.5 (fmi2FreeInstance)",
          "instantiate/free cycles leak no file descriptors, memory or Python objects",
          "fmi2FreeInstance frees all memory and other resources allocated by the FMU's functions.",
          "free in fmi2FreeInstance what fmi2Instantiate allocated"),
    _rule("clean-exit", "dynamic", ERROR, "2.1.5 (fmi2FreeInstance)",
          "the process that ran the FMU exits without crashing",
          "After fmi2FreeInstance the FMU holds nothing: the library can be unloaded and the process "
          "can end cleanly.",
          "stop threads and release handlers in fmi2FreeInstance"),
    # -- option --------------------------------------------------------------------------------------------
    _rule("cross-check-reference", "option", ERROR, "FMI cross-check rules (fmi-cross-check)",
          "--reference DIR: each output of a run on DIR/<Model>/<Model>_in.csv within the band of _ref.csv",
          "The FMU reproduces its own published reference result within fmpy's cross-check tolerance.",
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
        lines.append(f"{r.id}  [{r.kind}, {r.severity}{policy}]  FMI 2.0.x {r.clause}")
        lines.append(f"    checks:      {r.summary}")
        lines.append(f"    requirement: {r.requirement}")
        lines.append(f"    remedy:      {r.remedy}")
    return "\n".join(lines)
