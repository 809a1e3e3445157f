"""The FMI 2.0 conformance checker (cosim.conformance.check): our FMUs and the C FMU pass, and FMUs broken on
purpose (an edited modelDescription.xml, C binaries that fail, crash or leak) are caught by the rule
that names the fault."""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from xml.etree import ElementTree

import pytest
from cfmu_build import patched_c_fmu
from fmu_edit import edited_copy

from clutch_fmu.plant.parameters import load_actuator
from clutch_fmu.python_fmus.actuator_slave import actuator_variables
from cosim.conformance.check import (
    JUNIT_NAME,
    add_check_arguments,
    check_fmu,
    check_fmus,
    failures,
    junit_cases,
    run_check,
)
from cosim.conformance.findings import RULES, errors
from cosim.conformance.static import STATIC_RULES
from cosim.conformance.waivers import WaiverError, apply_waivers, load_waivers
from cosim.fmi import fmilog
from cosim.junit import junit_xml

OUR_FMUS = ("ClutchActuator", "TripleStepController", "PIDController")
# ClutchActuator's current_start (1-based index): where it is moves as plant parameters are added
CURRENT_START = 1 + [v.name for v in actuator_variables(load_actuator())].index("current_start")
PYTHONFMU_LEAK = "no-leak"  # the known finding on our FMUs (see test_our_fmus_do_not_leak)
OUR_WAIVERS = Path(__file__).resolve().parents[2] / "models" / "conformance-waivers.toml"
# what our FMUs fail without an error (info): step-sizes, the controllers refuse (fmi2Error, as FMI 2.0
# 4.2.2 allows) a communication step that spans a sample instant (10 and 100 ms: their sample is 1 ms)
KNOWN_INFO = {
    "ClutchActuator": set(),
    "TripleStepController": {"step-sizes"},
    "PIDController": {"step-sizes"},
}


DO_STEP_END = "    comp->time = currentCommunicationPoint + communicationStepSize;\n    return fmi2OK;"
GET_REAL_UNKNOWN = (
    '            LOG_ERROR(comp, "fmi2GetReal: unknown value reference %u", (unsigned)vr[k]);\n'
    "            return fmi2Error;"
)
C_VARIANTS = {
    "ActuatorMM": [],
    # every doStep computes the step, then reports fmi2Error
    "ActuatorMMStepError": [(DO_STEP_END, DO_STEP_END.replace("fmi2OK", "fmi2Error"))],
    # getReal of an unknown value reference crashes instead of returning fmi2Error
    "ActuatorMMCrash": [
        ("#include <math.h>\n", "#include <math.h>\n#include <signal.h>\n"),
        (GET_REAL_UNKNOWN, "            raise(SIGSEGV);\n            return fmi2Error;"),
    ],
    # initialization is refused: every rule that needs an initialized instance cannot run
    "ActuatorMMInitError": [(
        "    resetStates(comp); /* the outputs are valid from here on */\n",
        '    return fail(comp, "fmi2ExitInitializationMode", "refused on purpose");\n',
    )],
    # every instance leaks an open file and 64 KiB of touched memory
    "ActuatorMMLeak": [
        (
            "#include <string.h>\n",
            "#include <string.h>\n#include <fcntl.h>\n#include <stdlib.h>\nstatic char *volatile ballast;\n",
        ),
        (
            "    memcpy(comp->instanceName, instanceName, len + 1);\n",
            "    memcpy(comp->instanceName, instanceName, len + 1);\n"
            "    ballast = (char *)malloc(65536);\n    if (ballast) memset(ballast, 1, 65536);\n"
            '    (void)open("/dev/null", O_RDONLY);\n',
        ),
    ],
}


@pytest.fixture(scope="module")
def c_fmus(tmp_path_factory, actuator_mm_fmu) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("cfmus")
    fmus = {"ActuatorMM": actuator_mm_fmu}
    for name, replacements in C_VARIANTS.items():
        if replacements:
            fmus[name] = patched_c_fmu(out, name, replacements)
    return fmus


@pytest.fixture(scope="module")
def checked(fmu_dir, c_fmus) -> dict[str, list]:
    """Every rule on our three FMUs and the four C FMUs, all checked at once (each in its own processes)."""
    paths = [fmu_dir / f"{name}.fmu" for name in OUR_FMUS] + list(c_fmus.values())
    findings = check_fmus(paths, jobs=len(paths))
    return {path.stem: [f for f in findings if f.fmu == path] for path in paths}


def failed(findings) -> dict[str, list[str]]:
    """rule -> the elements it failed on."""
    out: dict[str, list[str]] = {}
    for f in failures(findings):
        out.setdefault(f.rule, []).append(f.element)
    return out


def by_rule(findings, rule):
    return [f for f in findings if f.rule == rule]


# -- the FMUs we ship ---------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("name", OUR_FMUS)
def test_our_fmus_pass_every_rule_but_the_known_leak(checked, name):
    findings = checked[name]
    assert {f.rule for f in findings} == set(RULES)  # every rule was checked and reported
    assert set(failed(findings)) <= {PYTHONFMU_LEAK} | KNOWN_INFO[name], "\n".join(
        f.line() for f in failures(findings))
    assert {f.rule for f in errors(findings)} <= {PYTHONFMU_LEAK}
    assert all(f.counts_as() == "info" for f in failures(findings) if f.rule in KNOWN_INFO[name])
    assert not [f for f in findings if f.not_run]
    assert by_rule(findings, "guid-checked")[0].passed  # our FMUs refuse a wrong GUID
    for rule in ("lifecycle", "finite-outputs"):  # the default run: 1 s (no stopTime) of 1 ms steps
        default = by_rule(findings, rule)[0]
        assert default.passed and "1000 steps" in default.message, default.message
    identity = by_rule(findings, "fmu-state-identity")[0]
    assert identity.passed and "identical bit for bit" in identity.message and "weak" not in identity.message
    assert "identical bit for bit" in by_rule(findings, "fmu-state-serialize")[0].message


@pytest.mark.xfail(
    strict=True,
    reason="pythonfmu 0.7.0's C++ loader keeps 1 list per instance (the MRO of the class it inspects) and "
    "5-18 KiB per instance after fmi2FreeInstance (waived within that bound: "
    "test_the_waiver_covers_exactly_pythonfmus_leak); the sys.path growth and the class per instance "
    "are fixed in the generated entry module (test_entry_module_does_not_grow_sys_path)",
)
@pytest.mark.slow
@pytest.mark.parametrize("name", OUR_FMUS)
def test_our_fmus_do_not_leak(checked, name):
    (finding,) = by_rule(checked[name], "no-leak")
    assert finding.passed, finding.message


@pytest.mark.slow
def test_the_c_fmu_passes_everything(checked):
    findings = checked["ActuatorMM"]
    assert {f.rule for f in findings} == set(RULES)
    assert failures(findings) == [], "\n".join(f.line() for f in failures(findings))
    # it declares no FMU state capability: the state rules pass as not applicable, they are not run
    for rule in ("fmu-state-identity", "fmu-state-serialize"):
        assert by_rule(findings, rule)[0].message == "not applicable: canGetAndSetFMUstate=false"
    leak = by_rule(findings, "no-leak")[0].message
    assert "resident memory +0 KiB" in leak and "open file descriptors +0" in leak


# -- binaries that misbehave --------------------------------------------------------------------------
@pytest.mark.slow
def test_an_error_in_do_step_is_a_lifecycle_finding(checked):
    findings = checked["ActuatorMMStepError"]
    assert failed(findings) == {"lifecycle": ["fmi2DoStep"]}
    (lifecycle,) = by_rule(findings, "lifecycle")
    assert lifecycle.message.startswith("returned fmi2Error at t = 0 s (step 1 of 500, h = 0.001 s)")
    # the coarser runs are not run: the failure is counted once, in lifecycle
    assert [f.not_run for f in by_rule(findings, "step-sizes")] == [True]


@pytest.mark.slow
def test_a_crash_fails_its_rule_and_the_other_rules_still_run(checked):
    findings = checked["ActuatorMMCrash"]
    assert failed(findings) == {"invalid-vr-getReal": ["fmi2GetReal"]}
    assert "crashed (SIGSEGV)" in by_rule(findings, "invalid-vr-getReal")[0].message
    after = ("invalid-vr-setReal", "invalid-step-size", "fmu-state-identity", "clean-exit")
    assert all(by_rule(findings, rule)[0].passed for rule in after)


@pytest.mark.slow
def test_a_refused_initialization_fails_lifecycle_and_the_rules_that_need_it_are_not_run(checked):
    findings = checked["ActuatorMMInitError"]
    needs_init = ("invalid-vr-getReal", "invalid-vr-setReal", "invalid-step-size")
    assert failed(findings) == {"lifecycle": ["fmi2ExitInitializationMode"]}  # counted once
    for rule in needs_init:
        (finding,) = by_rule(findings, rule)
        assert finding.not_run and finding.counts_as() == "not run" and finding.message == (
            "not run: fmi2ExitInitializationMode returned fmi2Error "
            "(FMU log: [fmi2Error] fmi2ExitInitializationMode: refused on purpose); as in lifecycle "
            "(counted there)")
    for rule in ("finite-outputs", "step-sizes"):  # the runs' other rules: not run either
        assert all(f.not_run for f in by_rule(findings, rule))
    assert by_rule(findings, "wrong-state-doStep")[0].passed  # needs no initialization


@pytest.mark.slow
def test_a_leaking_instance_is_measured(checked):
    findings = checked["ActuatorMMLeak"]
    assert failed(findings) == {"no-leak": ["fmi2Instantiate/fmi2FreeInstance"]}
    message = by_rule(findings, "no-leak")[0].message
    assert "open file descriptors +100 " in message
    resident = float(re.search(r"resident memory \+([\d.]+) KiB per instance", message).group(1))
    assert resident >= 64 * 0.9  # 64 KiB per instance
    assert dict(by_rule(findings, "no-leak")[0].values)["open_file_descriptors"] == 100


# -- model descriptions broken on purpose ---------------------------------------------------------------
LOAD_FORCE = '<Real unit="N" start="0.0"/>'
BROKEN = {  # case: (old, new, {failing rule: [elements]})
    "duplicate value reference": (
        'name="load_force" valueReference="1"',
        'name="load_force" valueReference="0"',
        {"unique-value-references": ['ScalarVariable "load_force"']},
    ),
    "Real without unit": (
        LOAD_FORCE,
        '<Real start="0.0"/>',
        {"real-unit-declared": ['ScalarVariable "load_force"']},
    ),
    "output missing from InitialUnknowns": (
        f'<Unknown index="5" dependencies="{CURRENT_START}" dependenciesKind="dependent"/>',
        "",
        {
            "initial-unknowns-complete": ['ScalarVariable "current"'],
            "fmpy-validation": ["modelDescription.xml"],
        },
    ),
    "output missing from Outputs": (
        '<Unknown index="5" dependencies=""/>',
        "",
        {"outputs-listed": ['ScalarVariable "current"'], "fmpy-validation": ["modelDescription.xml"]},
    ),
    "unknown unit": (
        LOAD_FORCE,
        '<Real unit="kN" start="0.0"/>',
        {"unit-defined": ['ScalarVariable "load_force"'], "fmpy-validation": ["modelDescription.xml"]},
    ),
    "initial on an input": (
        'causality="input" variability="continuous">\n      <Real unit="1"',
        'causality="input" variability="continuous" initial="exact">\n      <Real unit="1"',
        {"causality-variability-initial": ['ScalarVariable "u"']},
    ),
    "output depending on a parameter": (
        '<Unknown index="7" dependencies="2" dependenciesKind',
        '<Unknown index="7" dependencies="14" dependenciesKind',
        {"dependencies-valid": ["ModelStructure/Outputs/Unknown[index=7]"]},
    ),
    "serialization without get/set": (
        'canGetAndSetFMUstate="true"',
        'canGetAndSetFMUstate="false"',
        {"capability-flags": ["CoSimulation"]},
    ),
    "a DTD": (
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE fmiModelDescription [<!ENTITY x "y">]>',
        {"xml-safe": ["modelDescription.xml"]},
    ),
}


@pytest.mark.parametrize("case", BROKEN)
def test_a_broken_description_is_caught_by_the_rule_that_names_it(actuator_fmu, tmp_path, case):
    old, new, expected = BROKEN[case]
    broken = edited_copy(actuator_fmu, tmp_path / "ClutchActuator.fmu", old, new)
    findings = check_fmu(broken, dynamic=False)
    assert failed(findings) == expected, "\n".join(f.line() for f in failures(findings))
    assert all(f.fmu == broken for f in findings)


def test_the_combination_table_follows_fmi_2_section_2_2_7():
    from cosim.conformance.static import INITIAL_TABLE

    assert len(INITIAL_TABLE) == 15  # of the 30 causality/variability pairs
    assert INITIAL_TABLE[("parameter", "fixed")] == (("exact",), "exact")
    assert INITIAL_TABLE[("calculatedParameter", "tunable")] == (("calculated", "approx"), "calculated")
    assert INITIAL_TABLE[("output", "continuous")][1] == "calculated"
    assert INITIAL_TABLE[("input", "continuous")] == ((), None)
    assert ("output", "fixed") not in INITIAL_TABLE and ("parameter", "continuous") not in INITIAL_TABLE


# -- in process, the command line, JUnit -----------------------------------------------------------------
def test_in_process_gives_the_same_findings_and_leaves_no_logger(c_fmus):
    sinks = dict(fmilog._SINKS)
    findings = check_fmu(c_fmus["ActuatorMM"], isolate=False)
    assert fmilog._SINKS == sinks  # every instance's log sink was released
    assert failures(findings) == []
    assert {f.rule for f in findings} == set(RULES) - {"clean-exit"}  # no child process: no exit to check


def test_the_command_prints_findings_and_a_table_and_fails_on_a_finding(
    actuator_fmu, c_fmus, tmp_path, capsys, monkeypatch
):
    broken = edited_copy(actuator_fmu, tmp_path / "Broken.fmu", LOAD_FORCE, '<Real unit="kN" start="0.0"/>')
    parser = argparse.ArgumentParser()
    add_check_arguments(parser)
    report = tmp_path / "report.xml"
    args = parser.parse_args(
        [str(c_fmus["ActuatorMM"]), str(broken), "--static-only", "--junit", str(report)]
    )
    assert run_check(args) == 1
    out = capsys.readouterr().out
    assert f'{broken}: ScalarVariable "load_force": unit-defined: ERROR: unit "kN" is not defined' in out
    # fmpy's validator agrees, as a second opinion (info): it does not count twice
    assert f"{broken}: modelDescription.xml: fmpy-validation: INFO: " in out
    assert f"{c_fmus['ActuatorMM']}: UnitDefinitions: unit-defined: ok" in out
    table = out.split("\n\n")[-1]
    # rules, passed, errors, warnings, info, not run, waived, result
    n = len(STATIC_RULES)
    assert re.search(rf"{re.escape(str(broken))}\s+{n}\s+{n - 2}\s+1\s+0\s+1\s+0\s+0\s+FAIL", table)
    assert re.search(rf"{re.escape(str(c_fmus['ActuatorMM']))}\s+{n}\s+{n}(\s+0){{5}}\s+pass", table)
    suites = ElementTree.parse(report).getroot().findall("testsuite")
    assert [(s.get("tests"), s.get("failures")) for s in suites] == [(str(n), "0"), (str(n), "1")]
    (case,) = [c for c in suites[1].iter("testcase") if c.find("failure") is not None]
    properties = {p.get("name"): p.get("value") for p in case.iter("property")}
    assert case.get("name") == "unit-defined" and properties["severity"] == "error"
    assert properties["clause"].startswith("FMI 2.0.x 2.2")
    # under the project profile fmpy's finding is an error too
    assert run_check(parser.parse_args([str(broken), "--static-only", "--profile", "project",
                                        "--failures-only"])) == 1
    assert f"{broken}: modelDescription.xml: fmpy-validation: ERROR: " in capsys.readouterr().out

    assert run_check(parser.parse_args([str(c_fmus["ActuatorMM"]), "--static-only"])) == 0
    monkeypatch.chdir(tmp_path)  # no ./fmus/ here
    assert run_check(parser.parse_args([])) == 2


@pytest.mark.slow
def test_junit_lists_every_finding(checked):
    findings = checked["ActuatorMMStepError"]
    root = ElementTree.fromstring(junit_xml(JUNIT_NAME, junit_cases(findings)))
    cases = root.findall("testsuite/testcase")
    assert len(cases) == len({f.rule for f in findings})  # a case per rule
    assert [c.get("name") for c in cases if c.find("failure") is not None] == ["lifecycle"]
    # the coarser runs were not run (the failure is lifecycle's): skipped, not failed
    assert "step-sizes" in [c.get("name") for c in cases if c.find("skipped") is not None]


@pytest.mark.slow
def test_entry_module_does_not_grow_sys_path(checked):
    """Our part of the leak is gone: 100 instantiate/free cycles add no sys.path entries."""
    for name in OUR_FMUS:
        (finding,) = by_rule(checked[name], "no-leak")
        assert "sys.path entries +0" in finding.message, finding.message


@pytest.mark.slow
def test_clutch_fmu_check_command_on_our_fmus(fmu_dir, tmp_path, capsys, monkeypatch):
    """What CI runs: `clutch-fmu check --profile project` (default: every FMU in fmus/; our policy
    rules are errors) with JUnit on all six FMUs we build. No error; pythonfmu's own per-instance leak
    is WAIVED on the three Python FMUs by models/conformance-waivers.toml (printed, a skipped JUnit
    case), the C FMUs need no waiver; the controllers' refused coarse steps are info; with --no-waivers
    it fails, and only by the leak."""
    from xml.etree import ElementTree as ET

    from clutch_fmu import cli
    from clutch_fmu.build import all_specs

    names = sorted(all_specs())
    assert len(names) == 7 and set(OUR_FMUS) < set(names)
    # `clutch-fmu check` without FMUs checks the project's FMUs in its build folder ($CLUTCH_FMU_FMUS)
    monkeypatch.setenv("CLUTCH_FMU_FMUS", str(tmp_path / "fmus"))
    (tmp_path / "fmus").mkdir()
    for name in names:
        (tmp_path / "fmus" / f"{name}.fmu").symlink_to(fmu_dir / f"{name}.fmu")
    junit = tmp_path / "check.xml"
    status = cli.main(["check", "--profile", "project", "--junit", str(junit)])
    out = capsys.readouterr().out
    assert status == 0 and ": ERROR" not in out and ": WARNING" not in out
    infos = [line for line in out.splitlines() if ": INFO:" in line]
    assert {line.split(".fmu:")[0].split("/")[-1] for line in infos} == {
        "TripleStepController", "PIDController", "PIDControllerC", "TripleStepControllerC"}
    assert all(": step-sizes: INFO:" in line and "spans the sample instant" in line for line in infos)
    table = out.split("\n\n")[-1]
    assert all(re.search(rf"fmus/{name}\.fmu\s+{len(RULES)}\s+", table) for name in names), table
    waived = [line for line in out.splitlines() if ": WAIVED:" in line]
    assert len(waived) == len(OUR_FMUS) and all(": no-leak: WAIVED:" in line for line in waived)
    assert {line.split(".fmu:")[0].split("/")[-1] for line in waived} == set(OUR_FMUS)
    assert all("pythonfmu 0.7.0" in line and "conformance-waivers.toml: waiver 1]" in line for line in waived)
    cases = list(ET.parse(junit).getroot().iter("testcase"))
    assert len(cases) == len(RULES) * len(names)
    assert not [case for case in cases if case.find("failure") is not None]
    skipped = [case.get("name") for case in cases if case.find("skipped") is not None]
    assert len(skipped) == len(OUR_FMUS) and all("no-leak" in name for name in skipped), skipped

    fmu = str(fmu_dir / "ClutchActuator.fmu")
    status = cli.main(["check", fmu, "--profile", "project", "--no-waivers", "--failures-only"])
    failed = [line for line in capsys.readouterr().out.splitlines() if ": ERROR" in line]
    assert status == 1 and len(failed) == 1 and ": no-leak: ERROR:" in failed[0]


# -- waivers ------------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("name", OUR_FMUS)
def test_the_waiver_covers_exactly_pythonfmus_leak(checked, name):
    """Waived: the one failure, within its bound; the measured leak is one Python object per instance
    (the MRO list pythonfmu's loader keeps) and a few KiB; nothing else grows."""
    findings = apply_waivers(checked[name], load_waivers(OUR_WAIVERS))
    assert [f for f in failures(findings) if f.rule not in KNOWN_INFO[name]] == []
    (leak,) = [f for f in findings if f.waiver]
    assert leak.rule == "no-leak" and leak.passed and "pythonfmu 0.7.0" in leak.waiver
    values = dict(leak.values)
    assert values["python_objects_per_instance"] == pytest.approx(1.0, abs=0.02)
    assert 0.5 < values["resident_kib_per_instance"] <= 24.0
    assert values["sys_path_entries"] == 0 and values["open_file_descriptors"] == 0


def write_waiver(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "waivers.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.slow
def test_a_waiver_does_not_cover_a_leak_past_its_limits(checked, tmp_path):
    """The C FMU that leaks 64 KiB and a file per instance: a waiver for its tool with the pythonfmu
    limits still fails it, and says which waiver's limits it passed; another tool's waiver is not used."""
    leaky = checked["ActuatorMMLeak"]
    assert failures(apply_waivers(leaky, load_waivers(OUR_WAIVERS))) == failures(leaky)  # not pythonfmu
    waiver = write_waiver(
        tmp_path,
        '[[waiver]]\nrule = "no-leak"\ngeneration_tool = "hand-written C"\nreason = "test"\n'
        "[waiver.limits]\nresident_kib_per_instance = 80.0\n",
    )
    (leak,) = failures(apply_waivers(leaky, load_waivers(waiver)))
    assert leak.rule == "no-leak" and not leak.waiver
    assert "open file descriptors beyond the limit" in leak.message
    assert "resident memory beyond" not in leak.message  # 64 KiB is within the raised 80
    assert f"beyond the limits of {waiver}: waiver 1" in leak.message
    # a waiver for a rule that does not measure accepts its failure, printed as WAIVED
    step_error = write_waiver(
        tmp_path, '[[waiver]]\nrule = "lifecycle"\ngeneration_tool = "hand-written C"\nreason = "known"\n'
    )
    findings = apply_waivers(checked["ActuatorMMStepError"], load_waivers(step_error))
    (waived,) = [f for f in findings if f.waiver]
    assert failures(findings) == [] and ": lifecycle: WAIVED:" in waived.line()
    assert "(waived: known [" in waived.line()


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ('[[waiver]]\nrule = "no-such-rule"\ngeneration_tool = "x"\nreason = "r"\n',
         "unknown rule 'no-such-rule'"),
        ('[[waiver]]\nrule = "no-leak"\ngeneration_tool = "x"\n', "`reason` must be a non-empty string"),
        ('[[waiver]]\nrule = "no-leak"\ngeneration_tool = "x"\nreason = "r"\nlimits = {heap = 1}\n',
         "limits.heap: not a quantity of no-leak"),
        ('[[waiver]]\nrule = "no-leak"\ngeneration_tool = "x"\nreason = "r"\n'
         "limits = {sys_path_entries = -1}\n", "limits.sys_path_entries: must be a number >= 0"),
        ('[[waiver]]\nrule = "lifecycle"\ngeneration_tool = "x"\nreason = "r"\n'
         "limits = {sys_path_entries = 1}\n", "[limits] is only for a rule that measures"),
        ('[[waiver]]\nrule = "no-leak"\ngeneration_tool = "x"\nreason = "r"\nexpires = 1\n',
         "unknown key expires"),
        ("[[waiver]\n", "cannot read"),
    ],
)
def test_a_bad_waiver_file_is_one_line_naming_it(tmp_path, capsys, text, reason):
    path = write_waiver(tmp_path, text)
    with pytest.raises(WaiverError, match=re.escape(reason)) as info:
        load_waivers(path)
    assert str(info.value).startswith(f"{path}:") and "\n" not in str(info.value)
    # the command stops before checking anything, with that line and exit status 2
    parser = argparse.ArgumentParser()
    add_check_arguments(parser)
    assert run_check(parser.parse_args([str(path), "--waivers", str(path)])) == 2
    captured = capsys.readouterr()
    assert captured.err == f"check: error: {info.value}\n" and captured.out == ""
