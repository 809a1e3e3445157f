"""The rule table is grounded: every rule names an FMI 2.0.x clause that exists, a requirement, a remedy
and a known severity; policy is what the standard does not demand; docs/conformance.md names every rule.

The section numbers are checked against the standard's own text (../shared/fmi2/*.adoc beside the
checkout: chapters 2.1, 2.2 and 4.2 of the 2.0.x document), numbered as the document numbers them:
the file's `===` heading is x.y, each `====` heading below it the next x.y.z.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cosim.conformance import rules

from conftest import ROOT

SPEC = Path(ROOT).parent / "shared" / "fmi2"
CHAPTERS = {"2_1": "2.1", "2_2": "2.2", "4_2": "4.2"}  # file name prefix -> section
# a section number of one of those chapters: 2.1, 2.1.5, 4.2.4 (not 2.3, 4.3.1 nor a version "2.0")
SECTION = re.compile(r"(?<![\d.])((?:2\.[12]|4\.2)(?:\.\d+)?)(?![\d.]*\d)")


def spec_sections() -> dict[str, str]:
    """Every section number of the spec text -> its heading."""
    if not SPEC.is_dir():
        pytest.fail(f"the FMI 2.0.x standard text is missing: {SPEC} (chapters 2.1, 2.2, 4.2 as .adoc)")
    sections: dict[str, str] = {}
    for prefix, chapter in CHAPTERS.items():
        files = sorted(SPEC.glob(f"{prefix}_*.adoc"))
        assert len(files) == 1, f"{SPEC}: expected one {prefix}_*.adoc, found {[f.name for f in files]}"
        sub = 0
        for line in files[0].read_text(encoding="utf-8").splitlines():
            if re.match(r"===\s", line):
                sections[chapter] = line[4:].strip()
            elif re.match(r"====\s", line):
                sub += 1
                sections[f"{chapter}.{sub}"] = line[5:].strip()
    return sections


def test_the_spec_numbering_is_the_documents():
    """Spot checks against the numbers the standard itself cites (e.g. 'see section 2.1.4')."""
    sections = spec_sections()
    assert sections["2.1.2"].startswith("Platform Dependent Definitions")
    assert sections["2.1.4"].startswith("Inquire Platform and Version")
    assert sections["2.1.8"].startswith("Getting and Setting the Complete FMU State")
    assert sections["2.2.7"].startswith("Definition of Model Variables")
    assert sections["2.2.8"].startswith("Definition of the Model Structure")
    assert sections["4.2.4"].startswith("State Machine of Calling Sequence")


def test_section_pattern():
    assert SECTION.findall("2.2.7 (start), 4.3.1 (x), 2.1, FMI 2.0, 2.3 (zip), 4.2.2") == [
        "2.2.7", "2.1", "4.2.2"]


@pytest.mark.parametrize("rule", list(rules.RULES.values()), ids=list(rules.RULES))
def test_every_rule_is_grounded(rule: rules.Rule):
    assert rule.kind in ("static", "dynamic", "option")
    assert rule.severity in rules.SEVERITIES
    for name in ("summary", "clause", "requirement", "remedy"):
        assert getattr(rule, name).strip(), f"{rule.id}: empty {name}"
    if rule.severity == rules.INFO:
        assert rule.policy, f"{rule.id}: an info rule is project policy"
        assert "policy" in rule.clause, f"{rule.id}: the clause says it is project policy"
    # no long verbatim quote of the standard (CC-BY-SA): a quoted phrase stays short
    for quoted in re.findall(r'"([^"]*)"', rule.requirement):
        assert len(quoted.split()) <= 8, f"{rule.id}: quote too long: {quoted!r}"


@pytest.mark.parametrize("rule", list(rules.RULES.values()), ids=list(rules.RULES))
def test_every_cited_section_exists(rule: rules.Rule):
    sections = spec_sections()
    cited = SECTION.findall(rule.clause)
    if rule.kind != "option":
        # every rule except the cross-check option cites the standard (2.3 and 4.3.1 are read from the
        # standard's repository, not checked here)
        assert cited or re.search(r"\b(2\.3|4\.3\.1)\b", rule.clause), f"{rule.id}: no FMI 2.0.x section"
    for number in cited:
        assert number in sections, f"{rule.id}: section {number} is no heading of the FMI 2.0.x text"


def test_profiles_and_severities():
    policy = [r for r in rules.RULES.values() if r.policy]
    assert policy and all(rules.severity(r.id, "project") == rules.ERROR for r in policy)
    for r in rules.RULES.values():
        assert rules.severity(r.id, "fmi") == r.severity
        if not r.policy:
            assert rules.severity(r.id, "project") == r.severity
    # a finding's own, lower severity (e.g. a harmless dependency) wins under the standard's profile
    assert rules.severity("dependencies-valid", "fmi", own=rules.WARNING) == rules.WARNING


def test_docs_name_every_rule():
    text = (ROOT / "docs" / "conformance.md").read_text(encoding="utf-8")
    missing = [rule for rule in rules.RULES if f"`{rule}`" not in text]
    assert not missing, f"docs/conformance.md does not name {missing}"


def test_list_rules_prints_every_rule():
    table = rules.rules_table()
    for rule in rules.RULES.values():
        assert rule.id in table and rule.clause in table and rule.remedy in table
