"""A conformance checker for FMI 2.0 co-simulation FMUs: `check_fmu(path) -> list[Finding]`.

One finding per rule checked, passed or failed (a rule that finds several problems gives one failed
finding per problem, each naming its element), so a JUnit report can list them all. The static rules
(`cosim.conformance.static`) read the archive and modelDescription.xml; the dynamic rules
(`cosim.conformance.dynamic`) drive the binary through fmpy in a child process, so a crashing FMU becomes
a finding instead of ending the checker.

Rules, in the order they run:

static   archive-safe                 no member outside the archive, no links, size and ratio bounds
         xml-safe                     modelDescription.xml: size bound, no DTD/entities, well-formed
         xsd-schema                   valid against fmpy's fmi2ModelDescription.xsd
         fmpy-validation              fmpy.validation.validate_fmu reports nothing
         fmi2-cosimulation            fmiVersion 2.0 with a CoSimulation element and modelIdentifier
         linux64-binary               binaries/linux64/<modelIdentifier>.so is in the archive
         unique-value-references      one value per reference and base type (alias sets excepted)
         causality-variability-initial  FMI 2.0 2.2.7 table of combinations and of `initial`
         start-values                 start given where required (exact/approx/input), not where forbidden
         real-unit-declared           every Real has a unit, own or through its declaredType (policy)
         unit-defined                 every unit (and displayUnit) used is defined in UnitDefinitions
         outputs-listed               ModelStructure/Outputs lists exactly the outputs
         initial-unknowns-complete    InitialUnknowns exactly as FMI 2.0 2.2.8 requires, in index order
         dependencies-valid           dependency indices exist, increase, and are knowns
         capability-flags             canSerializeFMUstate only with canGetAndSetFMUstate
dynamic  binary-interface             the binary loads, exports every FMI 2.0 CS function, version 2.0
         lifecycle                    instantiate .. 10 doSteps of the default step .. terminate, free
         repeated-instantiate         110 instantiate/free cycles succeed
         no-leak                      and leak no file descriptors, memory or Python objects
         wrong-state-doStep           doStep before initialization returns fmi2Error/fmi2Fatal
         invalid-vr-getReal           getReal of an unknown value reference returns fmi2Error/fmi2Fatal
         invalid-vr-setReal           setReal of an unknown value reference returns fmi2Error/fmi2Fatal
         invalid-step-size            doStep with a negative step returns fmi2Error/fmi2Fatal
         fmu-state-identity           save, step, restore, step: identical outputs (canGetAndSetFMUstate)
         fmu-state-serialize          the same through serialize/deserialize (canSerializeFMUstate)
         clean-exit                   the process that ran the FMU exits without crashing
option   cross-check-reference        --reference DIR: each output of a run on DIR/<Model>/<Model>_in.csv
                                      and _ref.opt within fmpy's cross-check band of _ref.csv (crosscheck.py)

`run_check(args)` is the command line (`add_check_arguments` declares it): one line per finding
`FILE: element: rule: ok|WAIVED|FAILED: message`, a summary table, exit status 1 on any failure,
2 when there is nothing to check or an input is wrong.
`--waivers FILE` accepts the known failures a file lists, each within its bound (conformance/waivers.py).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .. import exits
from ..errors import CosimError
from ..junit import Case, write_junit
from .dynamic import CHILD_TIMEOUT, check_dynamic
from .findings import Finding, failures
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
            emit(
                "binaries/linux64",
                "binary-interface",
                f"dynamic rules not run: {', '.join(blocked) or 'the description cannot be read'} failed",
                False,
            )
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


def junit_cases(findings: Iterable[Finding]) -> dict[str, list[Case]]:
    """The findings as JUnit cases (`cosim.junit`), a testsuite per FMU: a case per finding, a waived
    failure skipped, a failed one a failure."""
    suites: dict[str, list[Case]] = {}
    for f in findings:
        name = f"{f.rule} [{f.element}]"
        if f.waiver:
            case = Case(name, f.fmu.stem, skipped=f.line(), message=f"waived: {f.waiver}")
        elif f.passed:
            case = Case(name, f.fmu.stem, output=f.message or None)
        else:
            case = Case(name, f.fmu.stem, failure=f.line(), message=f.message or f.rule)
        suites.setdefault(str(f.fmu), []).append(case)
    return suites


def summary_table(findings: list[Finding], paths: list[Path]) -> str:
    rows = [("FMU", "rules", "passed", "waived", "failed", "result")]
    for path in paths:
        items = [f for f in findings if f.fmu == path]
        failed = {f.rule for f in failures(items)}
        waived = {f.rule for f in items if f.waiver} - failed
        rules = {f.rule for f in items}
        rows.append(
            (
                str(path),
                str(len(rules)),
                str(len(rules - failed - waived)),
                str(len(waived)),
                str(len(failed)),
                "FAIL" if failed else "pass",
            )
        )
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
                        help="FMU files (default: " + ("the project's FMUs" if default_fmus else
                                                       "every *.fmu in ./fmus/") + ")")
    parser.add_argument("--static-only", action="store_true", help="only the rules on the archive and XML")
    parser.add_argument("--failures-only", action="store_true", help="print failed findings only")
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
    """The command: findings and a summary table on stdout; 0 if every rule passed on every FMU, 1
    otherwise, 2 if there is nothing to check or an input is wrong (one line `PROG: error: ...` on
    stderr; the statuses of `cosim.exits`)."""
    default_fmus = getattr(args, "default_fmus", None)
    try:
        paths = list(getattr(args, "fmus", None) or
                     (default_fmus() if default_fmus else sorted(Path("fmus").glob("*.fmu"))))
    except (CosimError, RuntimeError, OSError, ValueError) as exc:  # the caller's FMUs could not be built
        return exits.fail(prog, exc)
    if not paths:
        return exits.error(prog, "no FMU given and no *.fmu in ./fmus/")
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
    for f in findings:
        if not (f.passed and getattr(args, "failures_only", False)):
            print(f.line())
    print()
    print(summary_table(findings, [Path(p) for p in paths]))
    junit = getattr(args, "junit", None)
    if junit:
        write_junit(junit, JUNIT_NAME, junit_cases(findings))
    return 1 if failures(findings) else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.conformance.check", description="FMI 2.0 co-simulation conformance of FMUs"
    )
    add_check_arguments(parser)
    return run_check(parser.parse_args(argv), prog=parser.prog)


if __name__ == "__main__":
    raise SystemExit(main())
