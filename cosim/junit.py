"""JUnit XML reports for CI (`clutch-fmu verify`, the conformance check): `write_junit(path, name, cases)`.

    write_junit("out/verify.xml", "checks", [Case("a", "group.a", 0.1), Case("b", "group.b", 0.1, "why")])
    junit_xml("fmi2-conformance", {"a.fmu": [...], "b.fmu": [...]})   # a testsuite per key

One `<testsuites>` (tests, failures, errors = 0, time) with a `<testsuite>` per suite (the same counts
and skipped) holding a `<testcase name classname time>` per case; a failing case has a
`<failure message="first line">` whose text is the whole failure, a skipped one a `<skipped
message=...>`, a passed one with output a `<system-out>`. The XML is built with xml.etree, which escapes
markup; characters XML 1.0 cannot carry at all (control characters, lone surrogates) are written as
`\\xNN`/`\\uNNNN` instead.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from .atomic import atomic_write_bytes

_NOT_XML = re.compile("[^\t\n\r\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


@dataclass(frozen=True)
class Case:
    """One test case: `time` [s] >= 0; `failure` None for a pass, else why it failed (may be multi-line);
    `skipped` the text of a case skipped instead; `message` the failure's or skip's one-line message
    (default: the first line of its text); `output` a passed case's text (`<system-out>`);
    `properties` (name, value) pairs written as the case's `<properties>` (as pytest's record_property
    does)."""

    name: str
    classname: str
    time: float = 0.0
    failure: str | None = None
    skipped: str | None = None
    message: str | None = None
    output: str | None = None
    properties: tuple[tuple[str, str], ...] = ()  # (name, value): a <properties> element of the case


def junit_xml(name: str, cases: Iterable[Case] | Mapping[str, Iterable[Case]]) -> bytes:
    """The report as UTF-8 bytes with an XML declaration: `cases` in one testsuite named `name`, or
    {suite name: its cases} in a testsuite each."""
    suites = {k: list(v) for k, v in cases.items()} if isinstance(cases, Mapping) else {name: list(cases)}
    every = [case for items in suites.values() for case in items]
    for case in every:
        if isinstance(case.time, bool) or not isinstance(case.time, int | float) or not (
            math.isfinite(case.time) and case.time >= 0.0
        ):
            raise ValueError(
                f"JUnit case '{case.classname}.{case.name}': time must be >= 0 s, got {case.time!r}"
            )
    root = ET.Element("testsuites", {"name": _text(name), **_counts(every)})
    for suite_name, items in suites.items():
        suite = ET.SubElement(root, "testsuite", {
            "name": _text(suite_name), **_counts(items),
            "skipped": str(sum(case.skipped is not None for case in items))})
        for case in items:
            _testcase(suite, case)
    tree = ET.ElementTree(root)
    ET.indent(tree)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def _counts(cases: list[Case]) -> dict[str, str]:
    failures = sum(case.failure is not None for case in cases)
    total = sum(case.time for case in cases)
    return {"tests": str(len(cases)), "failures": str(failures), "errors": "0", "time": _seconds(total)}


def _testcase(suite: ET.Element, case: Case) -> None:
    element = ET.SubElement(
        suite,
        "testcase",
        {"name": _text(case.name), "classname": _text(case.classname), "time": _seconds(case.time)},
    )
    if case.properties:
        properties = ET.SubElement(element, "properties")
        for key, value in case.properties:
            ET.SubElement(properties, "property", {"name": _text(key), "value": _text(value)})
    if case.failure is None and case.skipped is None:
        if case.output:
            ET.SubElement(element, "system-out").text = _text(case.output)
        return
    tag, text = ("failure", case.failure) if case.failure is not None else ("skipped", case.skipped)
    text = _text(text)
    message = _text(case.message) if case.message is not None else (text.splitlines()[0] if text else "")
    ET.SubElement(element, tag, {"message": message}).text = text


def write_junit(
    path: str | Path, suite_name: str, cases: Iterable[Case] | Mapping[str, Iterable[Case]]
) -> Path:
    """Write the report (`junit_xml`) to `path` (parent folders created; replaced atomically); return
    the path."""
    path = Path(path)
    data = junit_xml(suite_name, cases)
    return atomic_write_bytes(path, data)


def _text(value: str) -> str:
    """`value` with every character XML 1.0 forbids written as a Python escape (`\\x1b`)."""
    return _NOT_XML.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), str(value))


def _seconds(value: float) -> str:
    return f"{value:.6f}"
