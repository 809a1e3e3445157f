"""The dynamic rules (cosim.conformance.dynamic) on C FMUs broken on purpose: a crash after 0.05 s, NaN
outputs after 0.2 s, a licence limit of 50 instances per process, no instance at all, a wrong GUID
accepted, a hang. Each fault is caught by its rule, once; the rules that cannot run without what failed
are "not run" with the reason, never failed."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from cfmu_build import patched_c_fmu
from fmu_edit import edited_copy

from cosim.conformance.check import check_fmu, check_fmus
from cosim.conformance.dynamic import DYNAMIC_RULES, STEPS, check_dynamic
from cosim.conformance.findings import RULES, errors
from cosim.conformance.probes import WRONG_GUID
from cosim.conformance.rules import RULES as RULE_TABLE
from cosim.conformance.target import MAX_STEPS, Plan, Target

SIGNAL = ("#include <math.h>\n", "#include <math.h>\n#include <signal.h>\n")
INTEGRATE = "    integrate(comp, communicationStepSize);\n"
INSTANTIATE_START = "    (void)fmuResourceLocation;\n    (void)visible;\n"
GUID_CHECK = "    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {\n"
ALLOCATE = "    comp = (Instance *)functions->allocateMemory(1, sizeof(Instance));\n"
NEED_INSTANCE = (  # every dynamic rule that needs an instance (fmu-state: not applicable to ActuatorMM)
    "step-sizes", "finite-outputs", "guid-checked", "wrong-state-doStep", "invalid-vr-getReal",
    "invalid-vr-setReal", "invalid-step-size", "repeated-instantiate", "no-leak",
)
VARIANTS = {
    # fmi2DoStep crashes once the communication point is past 0.05 s
    "ActuatorMMLateCrash": [SIGNAL, (INTEGRATE, "    if (currentCommunicationPoint > 0.05) raise(SIGSEGV);\n"
                                     + INTEGRATE)],
    # motor_current is NaN once the FMU's time is past 0.2 s
    "ActuatorMMNaN": [(
        "        case VR_MOTOR_CURRENT: value[k] = comp->i; break;\n",
        "        case VR_MOTOR_CURRENT: value[k] = comp->time > 0.2 ? NAN : comp->i; break;\n",
    )],
    # a licence limit: at most 50 instances per process (a static counter, never decremented)
    "ActuatorMMLicence": [(ALLOCATE, (
        "    {\n        static int instances = 0;\n        if (++instances > 50) {\n"
        "            logMessage(functions, instanceName, fmi2True, fmi2Error, \"logStatusError\",\n"
        "                       \"fmi2Instantiate: licence limit of 50 instances per process reached\");\n"
        "            return NULL;\n        }\n    }\n" + ALLOCATE))],
    # fmi2Instantiate always returns NULL
    "ActuatorMMNoInstance": [(INSTANTIATE_START, INSTANTIATE_START + (
        "    logMessage(functions, instanceName, fmi2True, fmi2Error, \"logStatusError\",\n"
        "               \"fmi2Instantiate: refused on purpose\");\n    return NULL;\n"))],
    # fmi2Instantiate accepts any GUID
    "ActuatorMMAnyGuid": [(GUID_CHECK, "    if (fmuGUID == NULL) {\n")],
    # fmi2DoStep never returns once the communication point is past 0.05 s
    "ActuatorMMHang": [(INTEGRATE, "    {\n        static volatile int spin = 0;\n"
                        "        while (currentCommunicationPoint > 0.05) spin++;\n    }\n" + INTEGRATE)],
}
CLOCK_CASE = "        case VR_SUPPLY_VOLTAGE: value[k] = comp->supplyVoltage; break;\n"
CLOCKS = {  # an independent variable "time" (value reference 6): right, and half a second ahead
    "ActuatorMMClock": "comp->time",
    "ActuatorMMClockAhead": "comp->time + 0.5",
}
for _name, _value in CLOCKS.items():
    VARIANTS[_name] = [(CLOCK_CASE, CLOCK_CASE + f"        case 6: value[k] = {_value}; break;\n")]
# fmi2DoStep answers fmi2Discard once the communication point is past 0.3 s
VARIANTS["ActuatorMMDiscard"] = [(INTEGRATE, (
    "    if (currentCommunicationPoint > 0.3) {\n"
    "        LOG_DISCARD(comp, \"fmi2DoStep: discarded on purpose after 0.3 s\");\n"
    "        return fmi2Discard;\n    }\n") + INTEGRATE)]
TIME_VARIABLE = ("  </ModelVariables>",
                 '    <ScalarVariable name="time" valueReference="6" causality="independent" '
                 'variability="continuous">\n      <Real/>\n    </ScalarVariable>\n  </ModelVariables>')
# the binary says it implements FMI 1.0
VARIANTS["ActuatorMMVersion"] = [("const char *fmi2GetVersion(void) { return fmi2Version; }",
                                  'const char *fmi2GetVersion(void) { return "1.0"; }')]
HANG_TIMEOUT = 5.0  # s: the child timeout the hanging FMU is checked with


@pytest.fixture(scope="module")
def variants(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("dynamic")
    fmus = {name: patched_c_fmu(out, name, replacements) for name, replacements in VARIANTS.items()}
    (out / "clock").mkdir()
    for name in CLOCKS:  # the variable "time" in the description too
        fmus[name] = edited_copy(fmus[name], out / "clock" / f"{name}.fmu", *TIME_VARIABLE)
    return fmus


@pytest.fixture(scope="module")
def checked(variants, actuator_mm_fmu) -> dict[str, list]:
    """Every rule on the original ActuatorMM and the variants (but the hang), each in its own processes."""
    paths = [actuator_mm_fmu, *(path for name, path in variants.items() if name != "ActuatorMMHang")]
    findings = check_fmus(paths, jobs=len(paths))
    return {path.stem: [f for f in findings if f.fmu == path] for path in paths}


def by_rule(findings, rule):
    return [f for f in findings if f.rule == rule]


def lines(findings) -> str:
    return "\n".join(f.line() for f in findings)


# -- the rule list ----------------------------------------------------------------------------------
def test_every_dynamic_rule_is_in_the_rule_table_in_the_order_the_steps_run():
    assert DYNAMIC_RULES == (
        "binary-interface", "lifecycle", "finite-outputs", "step-sizes", "guid-checked", "wrong-state-doStep",
        "invalid-vr-getReal", "invalid-vr-setReal", "invalid-step-size", "fmu-state-identity",
        "fmu-state-serialize", "repeated-instantiate", "no-leak", "clean-exit",
    )
    assert set(DYNAMIC_RULES) <= set(RULES) and all(RULE_TABLE[r].kind == "dynamic" for r in DYNAMIC_RULES)
    assert list(STEPS)[-1] == "instantiate-free"  # the cycles last: a licence limit costs only them


def test_a_run_computes_each_point_from_the_start_and_ends_at_the_stop():
    plan = Plan.over(0.1, 0.3, 0.1)
    assert plan.steps == 3 and [plan.point(k) for k in range(4)] == [0.1, 0.1 + 0.1, 0.1 + 2 * 0.1, 0.4]
    assert Plan.over(0.0, 1.0, 0.001).steps == 1000  # 1/0.001 = 1000.0000000000001 is 1000 steps
    ragged = Plan.over(0.0, 1.0, 0.3)  # 0.3, 0.6, 0.9, then the last step to the stop
    assert ragged.steps == 4 and ragged.point(4) == 1.0 and ragged.point(3) == pytest.approx(0.9)


@pytest.mark.parametrize(
    ("experiment", "start", "end", "h", "note"),
    [
        ('startTime="0" stopTime="0.5" stepSize="0.001"', 0.0, 0.5, 0.001, "the DefaultExperiment's span"),
        ('stepSize="0.001"', 0.0, 1.0, 0.001, "1 s: no DefaultExperiment stopTime"),
        ('startTime="0.5" stopTime="2.5"', 0.5, 2.5, 0.004, "h = span/500, fmpy's default output interval"),
        ('stopTime="100" stepSize="0.001"', 0.0, MAX_STEPS * 0.001, 0.001, f"shortened to {MAX_STEPS} steps"),
    ],
)
def test_the_default_run_follows_the_default_experiment(actuator_mm_fmu, tmp_path, experiment, start, end, h,
                                                        note):
    fmu = edited_copy(actuator_mm_fmu, tmp_path / "ActuatorMM.fmu",
                             '<DefaultExperiment startTime="0" stopTime="0.5" stepSize="0.001"/>',
                             f"<DefaultExperiment {experiment}/>")
    t = Target(fmu, tmp_path / "work")
    assert (t.plan.start, t.plan.h, t.step_size) == (start, h, h)
    assert t.plan.end == pytest.approx(end) and note in t.plan_note


# -- the original passes; each variant fails its rule once ---------------------------------------------
@pytest.mark.slow
def test_the_original_runs_its_default_experiment_at_three_step_sizes(checked):
    findings = checked["ActuatorMM"]
    assert {f.rule for f in findings} == set(RULES)
    assert [f for f in findings if not f.passed] == [], lines(f for f in findings if not f.passed)
    (lifecycle,) = by_rule(findings, "lifecycle")
    assert lifecycle.message.startswith("instantiate, setupExperiment (start 0 s, stop 0.5 s), initial")
    assert "500 steps of 0.001 s over 0..0.5 s (the DefaultExperiment's span; h = the DefaultExperiment's " \
        "stepSize)" in lifecycle.message
    # 10 ms: 50 steps; 100 ms would be 5 steps, too few
    assert [f.element for f in by_rule(findings, "step-sizes")] == ["fmi2DoStep (h = 0.01 s)"]
    assert [f.element for f in by_rule(findings, "finite-outputs")] == [
        "Real outputs (h = 0.001 s)", "Real outputs (h = 0.01 s)"]
    assert "3 Real outputs finite after initialization and each of the 500 steps" in \
        by_rule(findings, "finite-outputs")[0].message
    (guid,) = by_rule(findings, "guid-checked")  # actuator_mm.c compares the GUID: it refuses a wrong one
    assert guid.passed and WRONG_GUID in guid.message and "returned NULL" in guid.message
    assert "does not match the model's" in guid.message  # the FMU's own log line


@pytest.mark.slow
def test_a_crash_after_50_ms_fails_lifecycle_naming_the_time(checked):
    findings = checked["ActuatorMMLateCrash"]
    (lifecycle,) = errors(findings)
    assert (lifecycle.rule, lifecycle.element) == ("lifecycle", "fmi2Instantiate..fmi2FreeInstance")
    assert re.search(r"crashed \(SIGSEGV\) in fmi2DoStep at t = 0\.05(1)? s \(step 5[12] of 500, "
                     r"h = 0\.001 s\)", lifecycle.message), lifecycle.message
    # the default run's outputs and the coarser runs: not run (the crash is counted once, in lifecycle)
    assert all(f.not_run for rule in ("finite-outputs", "step-sizes") for f in by_rule(findings, rule))
    assert "(lifecycle, counted there)" in by_rule(findings, "finite-outputs")[0].message
    assert "the run at the default step ended in lifecycle" in by_rule(findings, "step-sizes")[0].message
    assert [f for f in findings if f.failed] == [lifecycle]  # the other rules ran, in a fresh process
    assert all(by_rule(findings, rule)[0].passed for rule in ("invalid-step-size", "no-leak", "clean-exit"))


@pytest.mark.slow
def test_nan_outputs_after_200_ms_are_an_error_naming_the_variable_and_the_time(checked):
    findings = checked["ActuatorMMNaN"]
    assert {f.rule for f in errors(findings)} == {"finite-outputs"}
    first = by_rule(findings, "finite-outputs")[0]
    assert first.element == "Real outputs (h = 0.001 s)" and first.failed
    assert re.fullmatch(r"motor_current = nan after the step to t = 0\.20?1? s \(step 20[01] of 500, "
                        r"h = 0\.001 s\)", first.message), first.message
    assert by_rule(findings, "lifecycle")[0].passed  # every call succeeded: only the values are wrong


@pytest.mark.slow
def test_a_licence_limit_costs_only_repeated_instantiate(checked):
    findings = checked["ActuatorMMLicence"]
    assert [f for f in findings if not f.passed and not f.not_run and f.rule != "repeated-instantiate"] == []
    (repeated,) = by_rule(findings, "repeated-instantiate")
    assert repeated.failed and repeated.counts_as() == "warning" and errors(findings) == []
    assert "licence limit of 50 instances per process reached" in repeated.message
    # the earlier steps took 6 instances (lifecycle, one coarser run, four probes): 44 cycles succeeded
    assert re.match(r"cycle 45 of 110: fmi2Instantiate returned NULL", repeated.message), repeated.message
    (leak,) = by_rule(findings, "no-leak")
    assert leak.not_run and leak.counts_as() == "not run"
    assert "(repeated-instantiate, counted there)" in leak.message
    ran = {f.rule for f in findings if f.passed}
    assert ran == set(RULES) - {"repeated-instantiate", "no-leak"}  # every other rule really ran and passed


@pytest.mark.slow
def test_no_instance_at_all_is_one_lifecycle_error_and_the_rest_not_run(checked):
    findings = checked["ActuatorMMNoInstance"]
    (error,) = errors(findings)
    assert (error.rule, error.element) == ("lifecycle", "fmi2Instantiate")
    assert error.message == (
        "fmi2Instantiate returned NULL (FMU log: [fmi2Error] fmi2Instantiate: refused on purpose)")
    assert [f for f in findings if f.failed] == [error]
    not_run = [f for f in findings if f.not_run]
    assert {f.rule for f in not_run} == set(NEED_INSTANCE)
    assert all(f.counts_as() == "not run" and f.message.startswith("not run: ") for f in not_run)
    assert all("fmi2Instantiate returned NULL in lifecycle (counted there)" in f.message for f in not_run)
    assert all(by_rule(findings, rule)[0].passed for rule in ("binary-interface", "clean-exit"))


@pytest.mark.slow
def test_an_fmu_that_accepts_a_wrong_guid_fails_guid_checked(checked):
    findings = checked["ActuatorMMAnyGuid"]
    assert [f.rule for f in findings if f.failed] == ["guid-checked"]
    (guid,) = by_rule(findings, "guid-checked")
    assert guid.counts_as() == "warning" and guid.counts_as("project") == "error"
    assert "it returned an instance" in guid.message and WRONG_GUID in guid.message


@pytest.mark.slow
def test_a_discarded_step_is_a_warning_naming_the_time_and_ends_the_run(checked):
    findings = checked["ActuatorMMDiscard"]
    assert errors(findings) == []
    (lifecycle,) = by_rule(findings, "lifecycle")
    assert lifecycle.failed and lifecycle.counts_as() == "warning" and lifecycle.element == "fmi2DoStep"
    assert re.match(r"fmi2DoStep returned fmi2Discard at t = 0\.30?1? s \(step 30[12] of 500, h = 0\.001 s\) "
                    r"\(FMU log: \[fmi2Discard\] fmi2DoStep: discarded on purpose after 0\.3 s\): "
                    "the run ends there", lifecycle.message), lifecycle.message
    finite = by_rule(findings, "finite-outputs")[0]
    assert finite.passed, finite.message
    assert re.search(r"each of the 30[01] steps \(the run ended at step 30[12]: lifecycle\)", finite.message)
    (coarse,) = by_rule(findings, "step-sizes")  # the 10 ms run is discarded too: a status, info there
    assert coarse.counts_as() == "info" and "fmi2Discard at t = 0.31 s (step 32 of 50" in coarse.message


@pytest.mark.slow
def test_the_independent_variable_is_checked_against_the_communication_point(checked):
    assert all(f.passed for f in checked["ActuatorMMClock"] if f.rule in DYNAMIC_RULES)
    findings = checked["ActuatorMMClockAhead"]
    (ahead,) = [f for f in findings if f.rule == "lifecycle"]
    assert ahead.failed and ahead.counts_as() == "warning" and ahead.element == 'ScalarVariable "time"'
    assert ahead.message == "time = 0.5 s after initialization (t = 0 s), not the communication point"
    assert [f.rule for f in findings if f.failed and f.rule in DYNAMIC_RULES] == ["lifecycle", "step-sizes"]


@pytest.mark.slow
def test_an_unusable_binary_is_one_error_and_the_other_dynamic_rules_not_run(checked):
    findings = checked["ActuatorMMVersion"]
    (error,) = errors(findings)
    assert error.rule == "binary-interface" and "fmi2GetVersion returns b'1.0', not '2.0'" in error.message
    not_run = {f.rule for f in findings if f.not_run}
    assert not_run == set(DYNAMIC_RULES) - {"binary-interface", "clean-exit"}
    assert all("binary-interface, counted there" in f.message for f in findings if f.not_run)


@pytest.mark.slow
def test_a_hang_is_a_lifecycle_finding_naming_the_step(variants):
    findings = check_fmu(variants["ActuatorMMHang"], timeout=HANG_TIMEOUT)
    (lifecycle,) = by_rule(findings, "lifecycle")
    assert lifecycle.failed and re.search(
        rf"hung: no result within {HANG_TIMEOUT:g} s in fmi2DoStep at t = 0\.05(1)? s \(step 5[12] of 500",
        lifecycle.message), lifecycle.message
    assert [f.rule for f in findings if f.failed] == ["lifecycle"]


def test_in_process_the_same_rules_are_not_run(variants):
    """Without a child process (isolate=False) the facts travel between the steps the same way."""
    findings = []

    def emit(element, rule, message, passed, values=None, *, severity="", not_run=False):
        findings.append((rule, passed, not_run, message))

    check_dynamic(variants["ActuatorMMNoInstance"], emit, isolate=False)
    assert [r for r, passed, not_run, _ in findings if not passed and not not_run] == ["lifecycle"]
    assert {r for r, _, not_run, _ in findings if not_run} == set(NEED_INSTANCE)
