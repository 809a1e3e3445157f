"""A conformance checker for FMI 2.0 co-simulation FMUs: `check_fmu(path) -> list[Finding]`.

One finding per rule checked, passed or failed (a rule that finds several problems gives one failed
finding per problem, each naming its element), so a JUnit report can list them all. The static rules
(`cosim.conformance.static`) read the archive and modelDescription.xml; the dynamic rules
(`cosim.conformance.dynamic`) drive the binary through fmpy in a child process, so a crashing FMU becomes
a finding instead of ending the checker.

Every rule, with the FMI 2.0.x clause it enforces, its severity and a remedy, is in
`cosim.conformance.rules` (`--list-rules` prints them): static rules first, then the dynamic ones in the
order they run, then `cross-check-reference` (only with `--reference DIR`, crosscheck.py).

`run_check(args)` is the command line (`add_check_arguments` declares it): `--format text` (default)
prints one line per finding `FILE: element: rule: ok|ERROR|WARNING|INFO|NOT RUN|WAIVED: message` and
a summary table; `--format json` the findings as JSON; `--format junit` a JUnit report (a testcase per
FMU and rule, its severity and clause as properties). Exit status 1 when a finding counts as an error
(`--profile project`: policy rules are errors; `--strict`: warnings count too), 2 when there is nothing
to check or an input is wrong. `--waivers FILE` accepts the known failures a file lists, each within its
bound (conformance/waivers.py).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .. import exits
from ..errors import CosimError
from ..junit import Case, junit_xml, write_junit
from .dynamic import CHILD_TIMEOUT, DYNAMIC_RULES, check_dynamic
from .findings import Finding, counted, failures
from .rules import ERROR, INFO, PROFILES, RULES, WARNING, rules_table
from .static import check_static

JUNIT_NAME = "fmi2-conformance"


def check_fmu(
    path: str | Path, dynamic: bool = True, isolate: bool = True, timeout: float = CHILD_TIMEOUT
) -> list[Finding]:
    """Every rule on one FMU. `dynamic=False`: the static rules only. `isolate=False`: the dynamic rules
    in this process (a crashing FMU then ends it). `timeout`: seconds for each child process."""
    path = Path(path)
    findings: list[Finding] = []

    def emit(
        element: str, rule: str, message: str, passed: bool, values: dict[str, float] | None = None,
        *, severity: str = "", not_run: bool = False,
    ) -> None:
        findings.append(Finding(path, element, rule, message, passed and not not_run,
                                tuple((values or {}).items()), severity=severity, not_run=not_run))

    md = check_static(path, emit)
    if dynamic:
        blocking = {"archive-safe", "xml-safe", "fmi2-cosimulation", "linux64-binary"}
        blocked = sorted({f.rule for f in failures(findings)} & blocking)
        if md is None or blocked:
            reason = f"{', '.join(blocked) or 'reading the description'} failed"
            for rule in DYNAMIC_RULES:
                emit("binaries/linux64", rule, reason, False, not_run=True)
        else:
            check_dynamic(path, emit, timeout=timeout, isolate=isolate)
    return findings


def check_fmus(paths: Iterable[str | Path], jobs: int = 1, **options) -> list[Finding]:
    """`check_fmu` on each path (`jobs` at a time: each runs its dynamic rules in its own processes),
    the findings in the order of `paths`."""
    paths = list(paths)
    if jobs <= 1 or not options.get("isolate", True):
        return [f for p in paths for f in check_fmu(p, **options)]
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        results = list(pool.map(lambda p: check_fmu(p, **options), paths))
    return [f for result in results for f in result]


def rule_outcome(items: list[Finding], profile: str = "fmi") -> str:
    """One rule's outcome on one FMU from its findings: the worst severity of its failures, else
    "not run" if none of them ran, "waived" if a failure was waived, else "ok"."""
    kinds = {f.counts_as(profile) for f in items}
    for kind in (ERROR, WARNING, INFO):
        if kind in kinds:
            return kind
    if kinds == {"not run"}:
        return "not run"
    return "waived" if "waived" in kinds else "ok"


def _by_fmu_and_rule(findings: Iterable[Finding]) -> dict[Path, dict[str, list[Finding]]]:
    grouped: dict[Path, dict[str, list[Finding]]] = {}
    for f in findings:
        grouped.setdefault(f.fmu, {}).setdefault(f.rule, []).append(f)
    return grouped


def junit_cases(findings: Iterable[Finding], profile: str = "fmi", strict: bool = False
                ) -> dict[str, list[Case]]:
    """The findings as JUnit cases (`cosim.junit`): a testsuite per FMU, a testcase per rule (its
    severity, clause and outcome as properties). A rule fails the case when one of its findings counts
    (an error; a warning too when `strict`); a rule not run or only waived is skipped; the other
    findings' lines (warnings, info, passes) are the case's output."""
    levels = {ERROR, WARNING} if strict else {ERROR}
    suites: dict[str, list[Case]] = {}
    for fmu, rules in _by_fmu_and_rule(findings).items():
        cases = suites.setdefault(str(fmu), [])
        for rule, items in rules.items():
            outcome = rule_outcome(items, profile)
            meta = RULES.get(rule)
            properties = (("severity", outcome if outcome in (ERROR, WARNING, INFO) else
                           (meta.severity if meta else ERROR)),
                          ("rule-severity", meta.severity if meta else ERROR),
                          ("clause", meta.citation if meta else ""),
                          ("outcome", outcome))
            text = "\n".join(f.line(profile) for f in items)
            counting = [f for f in items if f.failed and f.counts_as(profile) in levels]
            if counting:
                case = Case(rule, fmu.stem, failure=text, message=counting[0].line(profile),
                            properties=properties)
            elif outcome in ("not run", "waived"):
                case = Case(rule, fmu.stem, skipped=text, message=items[0].line(profile),
                            properties=properties)
            else:
                case = Case(rule, fmu.stem, output=text or None, properties=properties)
            cases.append(case)
    return suites


def report_lines(findings: list[Finding], profile: str = "fmi", failures_only: bool = False) -> list[str]:
    """The text report: a line per finding (`Finding.line`; the passed ones left out when
    `failures_only`), except that the rules of one FMU not run for one reason share one line, in the
    place of the first: `FILE: element: NOT RUN (N rules: a, b, ...): reason`."""
    groups: dict[tuple[Path, str, str], list[Finding]] = {}
    for f in findings:
        if f.not_run:
            groups.setdefault((f.fmu, f.element, f.message), []).append(f)
    lines = []
    for f in findings:
        if f.not_run:
            group = groups.pop((f.fmu, f.element, f.message), None)
            if group is not None:
                rules = ", ".join(g.rule for g in group)
                what = f"{len(group)} rules: {rules}" if len(group) > 1 else rules
                reason = " ".join(f.message.split()).removeprefix("not run: ")
                lines.append(f"{f.fmu}: {f.element}: NOT RUN ({what}): {reason}")
        elif not (f.passed and failures_only):
            lines.append(f.line(profile))
    return lines


COLUMNS = ("ok", ERROR, WARNING, INFO, "not run", "waived")


def _result(failing: list[Finding], outcomes: list[str]) -> str:
    """FAIL when a finding counts; "partial" when none does but some rules could not run (no evidence
    for them: for instance no linux64 binary); else "pass"."""
    if failing:
        return "FAIL"
    return "partial" if "not run" in outcomes else "pass"


def summary_table(findings: list[Finding], paths: list[Path], profile: str = "fmi",
                  strict: bool = False) -> str:
    """A row per FMU: how many rules ended ok, with an error, warning or info, not run, waived; and the
    result (`_result`)."""
    rows = [("FMU", "rules", "passed", "errors", "warnings", "info", "not run", "waived", "result")]
    grouped = _by_fmu_and_rule(findings)
    for path in paths:
        rules = grouped.get(path, {})
        outcomes = [rule_outcome(items, profile) for items in rules.values()]
        failing = counted([f for items in rules.values() for f in items], profile, strict)
        rows.append((str(path), str(len(rules)), *(str(outcomes.count(c)) for c in COLUMNS),
                     _result(failing, outcomes)))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = [
        "  ".join(
            cell.ljust(w) if i == 0 else cell.rjust(w)
            for i, (cell, w) in enumerate(zip(row, widths, strict=True))
        )
        for row in rows
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def findings_json(findings: list[Finding], paths: list[Path], profile: str = "fmi",
                  strict: bool = False) -> dict:
    """The report as JSON data: the options, a result per FMU, and every finding with its rule,
    clause, severity (as counted under `profile`), status, element, message and measured values."""
    grouped = _by_fmu_and_rule(findings)
    fmus = []
    for path in paths:
        rules = grouped.get(path, {})
        outcomes = [rule_outcome(items, profile) for items in rules.values()]
        failing = counted([f for items in rules.values() for f in items], profile, strict)
        fmus.append({"fmu": str(path), "result": _result(failing, outcomes),
                     "rules": {c: outcomes.count(c) for c in COLUMNS}})
    items = []
    for f in findings:
        meta = RULES.get(f.rule)
        kind = f.counts_as(profile)
        items.append({
            "fmu": str(f.fmu), "rule": f.rule, "clause": meta.citation if meta else "",
            "severity": kind if kind in (ERROR, WARNING, INFO) else (meta.severity if meta else ERROR),
            "status": {"ok": "passed", "waived": "waived", "not run": "not run"}.get(kind, "failed"),
            "element": f.element, "message": f.message, "values": dict(f.values),
            **({"waiver": f.waiver} if f.waiver else {}),
        })
    return {"profile": profile, "strict": strict, "fmus": fmus, "findings": items}


def add_check_arguments(
    parser: argparse.ArgumentParser,
    default_waivers: Callable[[], Path] | None = None,
    default_fmus: Callable[[], list[Path]] | None = None,
) -> None:
    """The command's options. `default_waivers`: the waiver file used unless --waivers or --no-waivers;
    `default_fmus`: the FMUs checked when none is given (default: every *.fmu in ./fmus/). Both are
    called only when needed, after the command line is read."""
    parser.set_defaults(default_waivers=default_waivers, default_fmus=default_fmus)
    parser.add_argument("fmus", nargs="*", type=Path,
                        help="FMU files, or folders of them (default: " + (
                            "the project's FMUs" if default_fmus else "every *.fmu in ./fmus/") + ")")
    parser.add_argument("--static-only", action="store_true", help="only the rules on the archive and XML")
    parser.add_argument("--failures-only", action="store_true", help="print failed findings only")
    parser.add_argument("--list-rules", action="store_true",
                        help="print every rule (its FMI 2.0.x clause, severity, remedy) and exit")
    parser.add_argument("--format", choices=("text", "json", "junit"), default="text",
                        help="stdout: finding lines and a table (text), JSON, or a JUnit XML report")
    parser.add_argument("--profile", choices=PROFILES, default="fmi",
                        help="fmi (default): the standard's severities; project: our policy rules "
                        "(units on every Real, robustness, fmpy's validator) are errors too")
    parser.add_argument("--strict", action="store_true", help="warnings fail the check too")
    parser.add_argument("--junit", type=Path, metavar="FILE", help="also write a JUnit XML report")
    parser.add_argument("--jobs", type=int, default=4, help="FMUs checked at the same time (default 4)")
    parser.add_argument(
        "--timeout",
        type=float,
        default=CHILD_TIMEOUT,
        help=f"seconds a child process may run an FMU (default {CHILD_TIMEOUT:g})",
    )
    parser.add_argument(
        "--waivers",
        type=Path,
        metavar="FILE",
        help="accept the known failures this TOML file lists, each within its bound, printed as WAIVED "
        + ("(default: the project's list)" if default_waivers else "(cosim/conformance/waivers.py)"),
    )
    parser.add_argument(
        "--no-waivers", action="store_true", help="waive nothing: every failure fails"
    )
    parser.add_argument(
        "--reference",
        type=Path,
        metavar="DIR",
        help="also compare a run of each FMU with its FMI cross-check files DIR/<Model>/<Model>_in.csv, "
        "_ref.opt, _ref.csv (rule cross-check-reference)",
    )


def run_check(args: argparse.Namespace, prog: str = "check") -> int:
    """The command: the report on stdout (`--format`); 0 if no finding counts as an error (under
    `--profile`, with warnings when `--strict`), 1 otherwise, 2 if there is nothing to check or an
    input is wrong (one line `PROG: error: ...` on stderr; the statuses of `cosim.exits`)."""
    if getattr(args, "list_rules", False):
        print(rules_table())
        return 0
    profile, strict = getattr(args, "profile", "fmi"), getattr(args, "strict", False)
    default_fmus = getattr(args, "default_fmus", None)
    try:
        paths = list(getattr(args, "fmus", None) or
                     (default_fmus() if default_fmus else sorted(Path("fmus").glob("*.fmu"))))
    except (CosimError, RuntimeError, OSError, ValueError) as exc:  # the caller's FMUs could not be built
        return exits.fail(prog, exc)
    if not paths:
        return exits.error(prog, "no FMU given and no *.fmu in ./fmus/")
    empty = [str(p) for p in paths if Path(p).is_dir() and not any(Path(p).glob("*.fmu"))]
    if empty:
        return exits.error(prog, f"{', '.join(empty)}: a folder with no *.fmu in it")
    paths = [f for p in paths for f in (sorted(Path(p).glob("*.fmu")) if Path(p).is_dir() else [p])]
    missing = [p for p in paths if not Path(p).is_file()]
    if missing:
        return exits.error(prog, f"FMU not found: {', '.join(map(str, missing))}")
    waivers = []
    waiver_file = getattr(args, "waivers", None)
    if waiver_file is None and getattr(args, "default_waivers", None) is not None:
        waiver_file = args.default_waivers()
    if getattr(args, "no_waivers", False):
        waiver_file = None
    if waiver_file is not None:
        from .waivers import WaiverError, load_waivers

        try:
            waivers = load_waivers(waiver_file)
        except WaiverError as exc:
            return exits.error(prog, exc)
    compared = []
    if getattr(args, "reference", None) is not None:
        from .crosscheck import CrossCheckError, reference_findings

        try:
            jobs, timeout = getattr(args, "jobs", 4), getattr(args, "timeout", CHILD_TIMEOUT)
            compared = reference_findings(paths, args.reference, jobs=jobs, timeout=timeout)
        except CrossCheckError as exc:
            return exits.error(prog, exc)
    findings = check_fmus(
        paths,
        jobs=getattr(args, "jobs", 4),
        dynamic=not getattr(args, "static_only", False),
        timeout=getattr(args, "timeout", CHILD_TIMEOUT),
    )
    findings += compared
    if waivers:
        from .waivers import apply_waivers

        findings = apply_waivers(findings, waivers)
    paths = [Path(p) for p in paths]
    output = getattr(args, "format", "text")
    if output == "json":
        import json

        print(json.dumps(findings_json(findings, paths, profile, strict), indent=1))
    elif output == "junit":
        sys.stdout.write(junit_xml(JUNIT_NAME, junit_cases(findings, profile, strict)).decode("utf-8"))
    else:
        for line in report_lines(findings, profile, getattr(args, "failures_only", False)):
            print(line)
        print()
        print(summary_table(findings, paths, profile, strict))
    junit = getattr(args, "junit", None)
    if junit:
        write_junit(junit, JUNIT_NAME, junit_cases(findings, profile, strict))
    return 1 if counted(findings, profile, strict) else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.conformance.check", description="FMI 2.0 co-simulation conformance of FMUs"
    )
    add_check_arguments(parser)
    return run_check(parser.parse_args(argv), prog=parser.prog)


if __name__ == "__main__":
    raise SystemExit(main())
