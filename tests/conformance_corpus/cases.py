"""The conformance corpus: well-made C FMUs in the habits of the Reference FMUs and the common exporters,
and one defect FMU per real defect of issue 16 and per rule of `cosim.conformance.rules.RULES` a C FMU
can show. Each case names what it expects of the checker: rule -> the severity its failed findings
count with under the default profile ("fmi"). A well-made FMU expects no error (only the warnings and
info its habits give: a Real without a unit is project policy, info); a defect FMU expects exactly its
own error or warning on top of the info its model gives anyway.
"""

from __future__ import annotations

from conformance_corpus.builder import Case, Replace

ERROR, WARNING, INFO = "error", "warning", "info"
REF = "modelica/Reference-FMUs"

# what each model's own habits give (every one of them has Reals without a unit: info)
UNITLESS = {"real-unit-declared": INFO}
MODEL_FINDINGS = {
    "reference_bouncing_ball": UNITLESS,  # time and e
    "reference_dahlquist": UNITLESS,
    "reference_stair": UNITLESS,  # time
    "reference_vanderpol": UNITLESS,
    # a fixed parameter in an Outputs dependency: outside the knowns of 2.2.8, harmless (a warning)
    "reference_feedthrough": {**UNITLESS, "dependencies-valid": WARNING},
    "openmodelica_first_order": UNITLESS,
    "dymola_mass_spring": UNITLESS,  # the force input
    "simulink_discrete_integrator": UNITLESS,
}

GOOD = (
    Case("BouncingBall", "reference_bouncing_ball", "Modelica Reference FMUs (v0.0.2x, FMI 2.0)",
         f"{REF}: BouncingBall/FMI2.xml, BouncingBall/model.c",
         "time as the independent variable (vr 0), units through declaredTypes, e and time without a "
         "unit, impacts located inside a step (events inside a step), FMU state and serialization, "
         "a fixed parameter named in InitialUnknowns",
         MODEL_FINDINGS["reference_bouncing_ball"]),
    Case("Dahlquist", "reference_dahlquist", "Modelica Reference FMUs (v0.0.14, FMI 2.0)",
         f"{REF}: Dahlquist/FMI2.xml",
         "no unit on any Real, DefaultExperiment without stepSize, no FMU state support "
         "(canGetAndSetFMUstate absent), dependenciesKind on Derivatives and InitialUnknowns",
         MODEL_FINDINGS["reference_dahlquist"]),
    Case("Stair", "reference_stair", "Modelica Reference FMUs (FMI 2.0)", f"{REF}: Stair/FMI2.xml",
         "an Integer output counting time events inside the steps, no Real but time, no FMU state",
         MODEL_FINDINGS["reference_stair"]),
    Case("VanDerPol", "reference_vanderpol", "Modelica Reference FMUs (v0.0.2x, FMI 2.0)",
         f"{REF}: VanDerPol/FMI2.xml",
         "no units, a fixed parameter (mu) named in InitialUnknowns, internal Runge-Kutta sub-steps, "
         "FMU state and serialization", MODEL_FINDINGS["reference_vanderpol"]),
    Case("Feedthrough", "reference_feedthrough", "Modelica Reference FMUs (v0.0.2x, FMI 2.0)",
         f"{REF}: Feedthrough/FMI2.xml",
         "Real (continuous and discrete), Integer, Boolean and Enumeration inputs fed through, fixed and "
         "tunable parameters, a fixed parameter in an Outputs dependency, DefaultExperiment with "
         "stopTime only (the String parameter left out: cfmu has no String type)",
         MODEL_FINDINGS["reference_feedthrough"]),
    Case("FirstOrderLag", "openmodelica_first_order", "OpenModelica 1.22 (FMI 2.0 CS export)",
         "OpenModelica/OpenModelica: OMCompiler/Compiler/Template/CodegenFMUCommon.tpl (ScalarVariable "
         "attributes, aliases given the aliased variable's valueReference and no start)",
         "aliases sharing a value reference (output y = state lag.y, input u = local lag.u, tunable "
         "parameter k = calculatedParameter lag.k = continuous local lag.gain), variableNamingConvention "
         "structured, the defaults left out (no causality on locals, no variability on continuous "
         "ones), every capability flag written out (needsExecutionTool false, canGetAndSetFMUstate "
         "false), index comments, a unit only where the model declares one",
         MODEL_FINDINGS["openmodelica_first_order"]),
    Case("MassSpring", "dymola_mass_spring", "Dymola 2023x (FMI 2.0 CS export)",
         "(no Dymola-exported file in the search index: written from Dymola's documented FMI 2.0 "
         "export layout)",
         "Modelica.Units.SI declaredTypes, a displayUnit (mm), derivative aliases (der(mass.s) = mass.v "
         "= v share a value reference), needsExecutionTool false, canGetAndSetFMUstate and "
         "canSerializeFMUstate, DefaultExperiment with a tolerance and no stepSize, 'Index for next "
         "variable' comments",
         MODEL_FINDINGS["dymola_mass_spring"]),
    Case("DiscreteIntegrator", "simulink_discrete_integrator", "Simulink R2023b (FMU export, fixed step)",
         "(no Simulink-exported file in the search index: written from the Simulink FMU export layout)",
         "a fixed-step discrete model (stepSize = the sample time, steps must be multiples of it), "
         "Reals without units, canHandleVariableCommunicationStepSize false",
         MODEL_FINDINGS["simulink_discrete_integrator"]),
)

# -- patches of cfmu.c (src/clutch_fmu/c_fmus/common/cfmu.c) and of the models ----------------------------
GET_CHECK = "        if (variable(c, function, vr[k], type) == NULL) return fmi2Error;\n"
GET_COPY = "    for (size_t k = 0; k < nvr; k++) out[k] = c->v[vr[k]];\n"
SET_CHECK = ("        const CfmuVariable *var = variable(c, function, vr[k], type);\n"
             "        if (var == NULL) return fmi2Error;\n")
SET_COPY = "    for (size_t k = 0; k < nvr; k++) c->v[vr[k]] = in[k];\n"
INSTANTIATED = "    strcpy(c->name, instanceName);\n"
GUID_CHECK = "    if (fmuGUID == NULL || strcmp(fmuGUID, CFMU_GUID) != 0) {\n"
FILE_SCOPE = "const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }\n"
DAHLQUIST_STEP = "    c->v[VR_x] *= exp(-c->v[VR_k] * h);\n"
DAHLQUIST_INCLUDE = '#include "cfmu.h"\n'


def cfmu(old: str, new: str) -> Replace:
    return Replace("cfmu.c", old, new)


def model(old: str, new: str) -> Replace:
    return Replace("model.c", old, new)


def xml(old: str, new: str) -> Replace:
    return Replace("modelDescription.xml", old, new)


def utf16(data: bytes) -> bytes:
    """The description re-encoded as UTF-16 (with a byte order mark), its declaration saying so."""
    return data.replace(b'encoding="UTF-8"', b'encoding="UTF-16"', 1).decode("utf-8").encode("utf-16")


DTD = xml('<?xml version="1.0" encoding="UTF-8"?>\n',
          '<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE fmiModelDescription [\n'
          '  <!ENTITY vendor "Dahlquist &amp; Co">\n]>\n')


def defect(name: str, base: str, what: str, expected: dict[str, str], *replace: Replace, unread: bool = False,
           **options) -> Case:
    """A defect FMU: the model of `base` (a GOOD case's name) with `replace`; it expects `expected` on top
    of its model's own findings (`unread`: the checker refuses the archive or its XML before reading the
    variables, so the model's own findings do not show)."""
    good = next(c for c in GOOD if c.name == base)
    own = {} if unread else MODEL_FINDINGS[good.folder]
    return Case(name, good.folder, good.tool, good.modelled_on, what, {**own, **expected}, tuple(replace),
                **options)


# Simulink Coder's habit (generated code on static data): one instance at a time, declared so
ONCE_PER_PROCESS = Case(
    "DiscreteIntegratorOnce", "simulink_discrete_integrator", "Simulink Coder (grt-based FMU export)",
    "(as DiscreteIntegrator)",
    "canBeInstantiatedOnlyOncePerProcess true, and fmi2Instantiate refuses a second instance while one "
    "exists: the checker must never hold two at once", MODEL_FINDINGS["simulink_discrete_integrator"],
    (xml('canBeInstantiatedOnlyOncePerProcess="false"', 'canBeInstantiatedOnlyOncePerProcess="true"'),
     cfmu(FILE_SCOPE, "static int live_instances; /* generated code on static data: one at a time */\n"
          + FILE_SCOPE),
     cfmu("    c = (CfmuInstance *)calloc(1, sizeof *c);\n",
          "    if (live_instances > 0) {\n"
          '        fail(&probe, "fmi2Instantiate", "one instance per process");\n'
          "        return NULL;\n    }\n    c = (CfmuInstance *)calloc(1, sizeof *c);\n"),
     cfmu(INSTANTIATED, INSTANTIATED + "    live_instances++;\n"),
     cfmu("    free(c->name);\n    free(c);\n}\n",
          "    free(c->name);\n    free(c);\n    live_instances--;\n}\n")),
)
# the Reference FMUs up to v0.0.14 declare ISO-8859-1 over pure ASCII (bytes that are UTF-8 anyway)
LATIN1_DECLARED = Case(
    "DahlquistLatin1", "reference_dahlquist", "Modelica Reference FMUs (up to v0.0.14)",
    f"{REF}: Dahlquist/FMI2.xml (commit 00bd2dd)",
    'encoding="ISO-8859-1" declared over ASCII bytes: not the UTF-8 declaration 2.2 asks for, but read '
    "the same (a warning)", {**MODEL_FINDINGS["reference_dahlquist"], "utf8-encoding": WARNING},
    (xml('<?xml version="1.0" encoding="UTF-8"?>', '<?xml version="1.0" encoding="ISO-8859-1"?>'),),
)
GOOD = (*GOOD, ONCE_PER_PROCESS, LATIN1_DECLARED)

DEFECTS = (
    # -- the real defects issue 16 found in third-party FMUs ------------------------------------------------
    defect("GetRealUnknownVR", "Dahlquist", "fmi2GetReal of a value reference no variable has returns fmi2OK",
           {"invalid-vr-getReal": ERROR},
           cfmu(GET_CHECK, "        if (vr[k] < CFMU_N_VARIABLES\n"
                           "            && variable(c, function, vr[k], type) == NULL) return fmi2Error;\n"),
           cfmu(GET_COPY, "    for (size_t k = 0; k < nvr; k++)\n"
                          "        out[k] = vr[k] < CFMU_N_VARIABLES ? c->v[vr[k]] : 0.0;\n")),
    defect("SetRealUnknownVR", "Dahlquist", "fmi2SetReal of a value reference no variable has returns fmi2OK",
           {"invalid-vr-setReal": ERROR},
           cfmu(SET_CHECK, "        const CfmuVariable *var;\n"
                           "        if (vr[k] >= CFMU_N_VARIABLES) continue;\n"
                           "        var = variable(c, function, vr[k], type);\n"
                           "        if (var == NULL) return fmi2Error;\n"),
           cfmu(SET_COPY, "    for (size_t k = 0; k < nvr; k++)\n"
                          "        if (vr[k] < CFMU_N_VARIABLES) c->v[vr[k]] = in[k];\n")),
    defect("Leak77KiB", "Dahlquist", "every instance leaks 77 KiB of touched memory", {"no-leak": ERROR},
           cfmu(FILE_SCOPE, "static char *volatile leaked; /* the defect */\n" + FILE_SCOPE),
           cfmu(INSTANTIATED, INSTANTIATED + "    leaked = (char *)malloc(77 * 1024);\n"
                              "    if (leaked != NULL) memset(leaked, 1, 77 * 1024);\n")),
    defect("EnumerationContinuous", "Feedthrough", 'an Enumeration output with variability="continuous"',
           {"causality-variability-initial": ERROR, "fmpy-validation": INFO},
           xml('name="Enumeration_output" valueReference="12" causality="output" variability="discrete"',
               'name="Enumeration_output" valueReference="12" causality="output" variability="continuous"')),
    defect("IntegerDefaultContinuous", "Stair", "the counter without a variability, as the Reference FMUs' "
           "Stair/FMI2.xml of commit 56ff93f writes it: an Integer defaulting to continuous",
           {"causality-variability-initial": ERROR, "fmpy-validation": INFO},
           xml('causality="output" variability="discrete" initial="exact"',
               'causality="output" initial="exact"')),
    defect("OutputNotInitialUnknown", "MassSpring", "the output v (initial calculated) is missing from "
           "InitialUnknowns", {"initial-unknowns-complete": ERROR, "fmpy-validation": INFO},
           xml('      <Unknown index="3"\n        dependencies="7"\n'
               '        dependenciesKind="dependent"/>\n', "")),
    defect("ParameterDependency", "BouncingBall", "Derivatives: der(v) depends on the fixed parameter g (as "
           "the Reference FMUs' BouncingBall writes it): outside the knowns, harmless",
           {"dependencies-valid": WARNING},
           xml('      <Unknown index="5" dependencies=""/>', '      <Unknown index="5" dependencies="6"/>')),
    # -- one per rule ------------------------------------------------------------------------------------
    defect("MemberOutsideArchive", "Dahlquist", "an archive member ../escape.txt", {"archive-safe": ERROR},
           unread=True, extra_members={"../escape.txt": b"outside the FMU\n"}),
    defect("Utf16Description", "Dahlquist", "modelDescription.xml in UTF-16 (with a BOM)",
           {"utf8-encoding": ERROR}, encode=utf16),
    defect("DoctypeDescription", "Dahlquist", "modelDescription.xml declares a DTD with an entity",
           {"xml-safe": ERROR}, DTD, unread=True),
    defect("Utf16Doctype", "Dahlquist", "a DTD with an entity, in UTF-16",
           {"xml-safe": ERROR, "utf8-encoding": ERROR}, DTD, encode=utf16, unread=True),
    defect("SchemaInvalid", "Dahlquist", "a unit attribute on ScalarVariable (it belongs on Real)",
           {"xsd-schema": ERROR, "fmpy-validation": INFO},
           xml('<ScalarVariable name="k" valueReference="3" causality="parameter"',
               '<ScalarVariable name="k" valueReference="3" unit="1/s" causality="parameter"')),
    defect("ModelExchangeOnly", "Dahlquist", "the CoSimulation element is a ModelExchange one",
           {"fmi2-cosimulation": ERROR, "linux64-binary": INFO},
           xml('<CoSimulation modelIdentifier="Dahlquist" canHandleVariableCommunicationStepSize="true">',
               '<ModelExchange modelIdentifier="Dahlquist">'),
           xml("</CoSimulation>", "</ModelExchange>")),
    defect("NoLinuxBinary", "Dahlquist", "no binaries/linux64 (sources only)", {"linux64-binary": INFO},
           binary=False),
    defect("LinuxBinaryAsWin64", "Dahlquist", "the linux64 .so (an ELF file) packed as "
           "binaries/win64/Dahlquist.dll too, as a careless packer does", {"win64-binary": ERROR},
           linux_as_win64=True),
    defect("DuplicateName", "Dahlquist", 'der(x) renamed "x": two variables of one name',
           {"unique-names": ERROR, "fmpy-validation": INFO},
           xml('name="der(x)" valueReference="2"', 'name="x" valueReference="2"')),
    defect("SecondIndependentVariable", "Stair", "a second independent variable t (vr 2)",
           {"independent-variable": ERROR},
           xml("  </ModelVariables>",
               '    <ScalarVariable name="t" valueReference="2" causality="independent" '
               'variability="continuous">\n      <Real/>\n    </ScalarVariable>\n  </ModelVariables>')),
    defect("DuplicateValueReference", "BouncingBall", "the parameters g and e share value reference 5",
           {"unique-value-references": ERROR},
           xml('name="e" valueReference="6"', 'name="e" valueReference="5"')),
    defect("ContinuousParameter", "Dahlquist", 'a parameter with variability="continuous"',
           {"causality-variability-initial": ERROR, "fmpy-validation": INFO},
           xml('name="k" valueReference="3" causality="parameter" variability="fixed"',
               'name="k" valueReference="3" causality="parameter" variability="continuous"')),
    defect("InputWithoutStart", "DiscreteIntegrator", "the input In1 has no start value",
           {"start-values": ERROR, "fmpy-validation": INFO},
           xml('      <Real start="1"/>\n', "      <Real/>\n")),
    defect("UndefinedUnit", "BouncingBall", "the unit m/s2 (of the Acceleration type) is not defined",
           {"unit-defined": ERROR, "fmpy-validation": INFO},
           xml('    <Unit name="m/s2">\n      <BaseUnit m="1" s="-2"/>\n    </Unit>\n', "")),
    defect("UnknownDisplayUnit", "MassSpring", 'mass.s shown in displayUnit="cm", which the unit m does '
           "not define (2.2.3: ignored, a warning)", {"unit-defined": WARNING, "fmpy-validation": INFO},
           xml('displayUnit="mm"', 'displayUnit="cm"')),
    defect("OutputNotListed", "VanDerPol", "the output x1 is missing from ModelStructure/Outputs",
           {"outputs-listed": ERROR, "fmpy-validation": INFO},
           xml('      <Unknown index="4" dependencies=""/>\n', "")),
    defect("DependenciesUnordered", "VanDerPol", 'Derivatives: dependencies="4 2" (not increasing)',
           {"dependencies-valid": ERROR},
           xml('<Unknown index="5" dependencies="2 4" dependenciesKind="dependent dependent"/>',
               '<Unknown index="5" dependencies="4 2" dependenciesKind="dependent dependent"/>')),
    defect("SerializeWithoutState", "Dahlquist", "canSerializeFMUstate without canGetAndSetFMUstate",
           {"capability-flags": ERROR},
           xml('canHandleVariableCommunicationStepSize="true">',
               'canHandleVariableCommunicationStepSize="true" canSerializeFMUstate="true">')),
    defect("MissingFunction", "Dahlquist", "the binary does not export fmi2CancelStep",
           {"binary-interface": ERROR},
           cfmu("fmi2Status fmi2CancelStep(fmi2Component component)\n",
                "static __attribute__((unused)) fmi2Status not_exported(fmi2Component component)\n")),
    defect("WrongVersion", "Dahlquist", 'fmi2GetVersion returns "1.0"', {"binary-interface": ERROR},
           cfmu("const char *fmi2GetVersion(void) { return fmi2Version; }",
                'const char *fmi2GetVersion(void) { return "1.0"; }')),
    defect("GuidNotChecked", "Dahlquist", "fmi2Instantiate accepts any GUID", {"guid-checked": WARNING},
           cfmu(GUID_CHECK, "    if (fmuGUID == NULL) {\n")),
    defect("FailsAfterHalfSecond", "Dahlquist", "fmi2DoStep returns fmi2Error from t = 0.5 s on (its "
           "DefaultExperiment runs to 10 s)", {"lifecycle": ERROR},
           model(DAHLQUIST_STEP, "    if (t + h > 0.5) {\n"
                                 '        cfmu_error(c, "the solver failed at t = %g s", t + h);\n'
                                 "        return 1;\n    }\n" + DAHLQUIST_STEP)),
    defect("CrashAfter50ms", "Dahlquist", "fmi2DoStep crashes (SIGSEGV) once t > 0.05 s",
           {"lifecycle": ERROR},
           model(DAHLQUIST_INCLUDE, "#include <signal.h>\n\n" + DAHLQUIST_INCLUDE),
           model(DAHLQUIST_STEP, "    if (t + h > 0.05) raise(SIGSEGV);\n" + DAHLQUIST_STEP)),
    defect("NaNAfterHalfSecond", "Dahlquist", "the output x is NaN from t = 0.5 s on",
           {"finite-outputs": ERROR},
           model(DAHLQUIST_STEP, DAHLQUIST_STEP + "    if (t + h > 0.5) c->v[VR_x] = NAN;\n")),
    defect("OnlyDefaultStep", "DiscreteIntegrator", "fmi2DoStep refuses (fmi2Error) every step but the "
           "sample time: the master may retry with another (4.2.2), info",
           {"step-sizes": INFO},
           model("    if (samples < 1.0 || fabs(samples * TS - h) > 1e-9 * h) {\n",
                 "    if (fabs(h - TS) > 1e-12) {\n")),
    defect("CrashOnCoarseStep", "Dahlquist", "fmi2DoStep crashes (SIGSEGV) on a step over 0.05 s (its "
           "default step is 0.02 s)", {"step-sizes": ERROR},
           model(DAHLQUIST_INCLUDE, "#include <signal.h>\n\n" + DAHLQUIST_INCLUDE),
           model(DAHLQUIST_STEP, "    if (h > 0.05) raise(SIGSEGV);\n" + DAHLQUIST_STEP)),
    defect("StepBeforeInitialization", "Dahlquist", "fmi2DoStep is accepted right after fmi2Instantiate",
           {"wrong-state-doStep": WARNING},
           cfmu('if (!allowed(c, "fmi2DoStep", IN(CFMU_STEP_MODE))) return fmi2Error;',
                'if (!allowed(c, "fmi2DoStep", IN(CFMU_STEP_MODE) | IN(CFMU_INSTANTIATED)))\n'
                "        return fmi2Error;")),
    defect("NegativeStepAccepted", "Dahlquist", "fmi2DoStep accepts a negative communication step",
           {"invalid-step-size": WARNING},
           cfmu("    if (!(h > 0.0) || !isfinite(h)) return fail(", "    if (!isfinite(h)) return fail(")),
    defect("StateNotRestored", "BouncingBall", "fmi2SetFMUstate does not restore the variables (and the FMU "
           "does not claim serialization)", {"fmu-state-identity": ERROR},
           cfmu("    memcpy(c->v, s->v, sizeof c->v);\n", ""),
           xml('    canSerializeFMUstate="true">', '    canSerializeFMUstate="false">')),
    defect("SerializedStateCorrupt", "BouncingBall", "fmi2DeSerializeFMUstate halves the height it restores",
           {"fmu-state-serialize": ERROR},
           cfmu("    memcpy(copy, bytes, size);\n",
                "    memcpy(copy, bytes, size);\n    ((Saved *)copy)->v[VR_h] *= 0.5;\n")),
    defect("LicenceLimit50", "Dahlquist", "a licence of 50 instances per process: the 51st fmi2Instantiate "
           "returns NULL", {"repeated-instantiate": WARNING},
           cfmu(FILE_SCOPE, "static int instances_made; /* the licence counts them */\n" + FILE_SCOPE),
           cfmu(GUID_CHECK, "    if (++instances_made > 50) {\n"
                            '        fail(&probe, "fmi2Instantiate", "licence: 50 instances per process");\n'
                            "        return NULL;\n    }\n" + GUID_CHECK)),
    defect("CrashAtExit", "Dahlquist", "a destructor of the (never unloaded) library crashes the process at "
           "exit", {"clean-exit": ERROR},
           model(DAHLQUIST_INCLUDE, "#define _GNU_SOURCE\n#include <dlfcn.h>\n#include <signal.h>\n\n"
                 + DAHLQUIST_INCLUDE),
           model("int cfmu_model_outputs(CfmuInstance *c)\n",
                 "/* pinned (RTLD_NODELETE): the destructor runs at process exit, not at dlclose */\n"
                 "static void __attribute__((constructor)) pin(void)\n{\n    Dl_info info;\n"
                 "    if (dladdr((void *)pin, &info) && info.dli_fname != NULL)\n"
                 "        (void)dlopen(info.dli_fname, RTLD_NOW | RTLD_NODELETE);\n}\n\n"
                 "static void __attribute__((destructor)) crash_at_exit(void) { raise(SIGSEGV); }\n\n"
                 "int cfmu_model_outputs(CfmuInstance *c)\n"),
           libraries=("m", "dl")),
)

CASES = {case.name: case for case in (*GOOD, *DEFECTS)}
EXPECTED: dict[str, dict[str, str]] = {name: case.expected for name, case in CASES.items()}
