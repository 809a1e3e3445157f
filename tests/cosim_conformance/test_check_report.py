"""The checker's report: `--list-rules`, `--format json|junit`, `--profile`, `--strict`, and the exit
status (1 only when a finding counts as an error)."""

from __future__ import annotations

import argparse
import json
from xml.etree import ElementTree

import pytest
from fmu_edit import edited_copy

from cosim.conformance.check import add_check_arguments, run_check
from cosim.conformance.dynamic import DYNAMIC_RULES
from cosim.conformance.rules import RULES
from cosim.conformance.static import STATIC_RULES

# the ClutchActuator's `current` output (index 5) made to depend on a fixed parameter (index 14): a
# warning of dependencies-valid (FMI 2.0 2.2.8 does not show parameters; harmless)
ON_A_PARAMETER = ('<Unknown index="7" dependencies="2" dependenciesKind',
                  '<Unknown index="7" dependencies="14" dependenciesKind')


@pytest.fixture
def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    add_check_arguments(parser)
    return parser


@pytest.fixture
def warned(actuator_fmu, tmp_path):
    return edited_copy(actuator_fmu, tmp_path / "Warned.fmu", *ON_A_PARAMETER)


def test_list_rules_prints_every_rule_with_its_clause_severity_and_remedy(parser, capsys):
    assert run_check(parser.parse_args(["--list-rules"])) == 0
    assert RULES["cross-check-reference"].citation.startswith("(none")  # no FMI clause grounds it
    out = capsys.readouterr().out
    for rule in RULES.values():
        assert f"{rule.id}  [{rule.kind}, {rule.severity}" in out and rule.citation in out
        assert f"remedy:      {rule.remedy}" in out


def test_a_warning_fails_only_when_strict(parser, warned, capsys):
    assert run_check(parser.parse_args([str(warned), "--static-only"])) == 0
    out = capsys.readouterr().out
    assert f"{warned}: ModelStructure/Outputs/Unknown[index=7]: dependencies-valid: WARNING: " in out
    assert run_check(parser.parse_args([str(warned), "--static-only", "--strict"])) == 1


def test_json_lists_each_finding_with_rule_clause_severity_and_status(parser, warned, capsys):
    assert run_check(parser.parse_args([str(warned), "--static-only", "--format", "json"])) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["profile"] == "fmi" and report["strict"] is False
    assert report["fmus"] == [{"fmu": str(warned), "result": "pass", "rules": {
        "ok": len(STATIC_RULES) - 1, "error": 0, "warning": 1, "info": 0, "not run": 0, "waived": 0}}]
    (warning,) = [f for f in report["findings"] if f["status"] != "passed"]
    assert warning["rule"] == "dependencies-valid" and warning["severity"] == "warning"
    assert warning["clause"] == RULES["dependencies-valid"].citation
    assert warning["element"] == "ModelStructure/Outputs/Unknown[index=7]"
    assert "harmless" in warning["message"]
    passed = [f for f in report["findings"] if f["status"] == "passed"]
    assert {f["severity"] for f in passed} <= {"error", "warning", "info"}
    assert len(passed) == len(STATIC_RULES) - 1


def test_junit_on_stdout_is_a_testcase_per_rule_with_its_severity_and_clause(parser, warned, capsys):
    assert run_check(parser.parse_args([str(warned), "--static-only", "--format", "junit", "--strict"])) == 1
    root = ElementTree.fromstring(capsys.readouterr().out.encode())
    cases = list(root.iter("testcase"))
    assert len(cases) == len({c.get("name") for c in cases}) == len(STATIC_RULES)  # one per rule
    (failed,) = [c for c in cases if c.find("failure") is not None]
    properties = {p.get("name"): p.get("value") for p in failed.iter("property")}
    assert failed.get("name") == "dependencies-valid" and failed.get("classname") == "Warned"
    assert properties["severity"] == "warning" and properties["clause"].startswith("FMI 2.0.x 2.2.8")
    assert "WARNING" in failed.find("failure").get("message")


@pytest.mark.hosts("mingw")
def test_a_windows_only_fmu_is_partial_not_failed_and_fails_the_project_profile(parser, pid_c_fmu,
                                                                                tmp_path, capsys):
    """A C FMU's win64 build alone (its binaries/linux64 left out: valid FMI, no platform is required):
    the static rules run (win64-binary passes on the real DLL), the dynamic ones are NOT RUN (counted
    apart), the result is partial, exit 0; under the project profile the missing linux64 binary is an
    error."""
    import zipfile

    windows = tmp_path / "WindowsOnly.fmu"
    with zipfile.ZipFile(pid_c_fmu) as source, zipfile.ZipFile(windows, "w") as target:
        for info in source.infolist():
            if not info.filename.startswith("binaries/linux64/"):
                target.writestr(info, source.read(info))
    assert run_check(parser.parse_args([str(windows)])) == 0
    out = capsys.readouterr().out
    (line,) = [line for line in out.splitlines() if "NOT RUN" in line]  # the reason once
    assert line == (f"{windows}: binaries/linux64: NOT RUN ({len(DYNAMIC_RULES)} rules: "
                    f"{', '.join(DYNAMIC_RULES)}): linux64-binary failed")
    row = out.split("\n\n")[-1].splitlines()[-1].split()
    assert row[-3:] == [str(len(DYNAMIC_RULES)), "0", "partial"] and row[5] == "1"  # info: linux64-binary
    assert run_check(parser.parse_args([str(windows), "--profile", "project"])) == 1


ENCODINGS = {  # case: (codec, declaration, text after the declaration, {rule: counted severity})
    "UTF-16 with a byte order mark": ("utf-16", "UTF-16", "", {"utf8-encoding": "error"}),
    "UTF-32 big-endian": ("utf-32-be", "UTF-32", "", {"utf8-encoding": "error"}),
    "ISO-8859-1 with only ASCII in it": ("iso-8859-1", "ISO-8859-1", "", {"utf8-encoding": "warning"}),
    "ISO-8859-1 with a Latin-1 letter": ("iso-8859-1", "ISO-8859-1", "<!-- Förster -->",
                                         {"utf8-encoding": "error"}),
    "UTF-16 with a DTD": ("utf-16", "UTF-16", '<!DOCTYPE fmiModelDescription [<!ENTITY x "y">]>',
                          {"utf8-encoding": "error", "xml-safe": "error"}),
}


@pytest.mark.parametrize("case", ENCODINGS)
def test_a_description_not_in_utf8_is_an_error_and_a_dtd_is_refused_in_any_encoding(case, actuator_mm_fmu,
                                                                                   tmp_path):
    from fmu_edit import reencoded_copy

    from cosim.conformance.check import check_fmu

    codec, declared, prefix, expected = ENCODINGS[case]
    fmu = reencoded_copy(actuator_mm_fmu, tmp_path / "Encoded.fmu", codec, declared, prefix)
    findings = check_fmu(fmu, dynamic=False)
    assert {f.rule: f.counts_as() for f in findings if f.failed} == expected, [f.line() for f in findings]
    if "xml-safe" in expected:
        (refused,) = [f for f in findings if f.rule == "xml-safe"]
        assert "DTD" in refused.message or "DOCTYPE" in refused.message, refused.message
