"""`python -m cosim run SYSTEM --stop-time T [--step H] [--input CSV] [--record VAR ...]
[--replace NAME=FMU [--map INNER=OUTER ...]] [--algorithm gauss-seidel|jacobi] --out results.csv`

Exit status 0 on success; 1 with one line `cosim: <reason>` on any refused input or failed run (the
CSV then holds the rows computed so far); 2 for bad command-line usage.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import CosimError
from .master.algorithm import ALGORITHMS
from .master.signals import INTERPOLATIONS, read_csv
from .master.system import System


def _pairs(values: list[str], option: str, parser: argparse.ArgumentParser) -> list[tuple[str, str]]:
    out = []
    for value in values:
        name, sep, target = value.partition("=")
        if not sep or not name or not target:
            parser.error(f"{option} expects NAME=VALUE, got '{value}'")
        out.append((name, target))
    return out


def replacements(argv_pairs: list[tuple[str, str, str]]) -> dict:
    """{unit: (FMU, {inner: outer}, {dropped connectors})} from (option, name, value) triples of
    --replace NAME=FMU, --map INNER=OUTER and --drop CONNECTOR (value "") in command-line order:
    each --map and --drop belongs to the --replace before it."""
    replace: dict[str, tuple[str, dict[str, str], set[str]]] = {}
    current = None
    for option, name, value in argv_pairs:
        if option == "--replace":
            replace[name] = (value, {}, set())
            current = name
        elif current is None:
            shown = f"{name}={value}" if option == "--map" else name
            raise CosimError(f"{option} {shown} must follow the --replace it belongs to")
        elif option == "--drop":
            replace[current][2].add(name)
        else:
            replace[current][1][name] = value
    return replace


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim", description="FMI 2.0 co-simulation of SSP systems"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="simulate a system (.ssd or .ssp)")
    run.add_argument("system", type=Path)
    run.add_argument("--stop-time", type=float, help="seconds (default: the DefaultExperiment's)")
    run.add_argument("--step", type=float, help="step of units without an osp:StepSizeHint [s]")
    run.add_argument("--input", type=Path, help="CSV with a time column and one column per system input")
    run.add_argument(
        "--interpolation",
        choices=INTERPOLATIONS,
        default="hold",
        help="between input samples: hold (piecewise constant, default) or linear",
    )
    run.add_argument(
        "--record",
        nargs="+",
        default=None,
        metavar="VAR",
        help="system outputs or Unit.variable (default: the system's outputs)",
    )
    run.add_argument("--record-interval", type=float, help="seconds, a multiple of the base step")
    run.add_argument("--replace", action="append", default=[], metavar="NAME=FMU", help="swap a unit's FMU")
    run.add_argument(
        "--map",
        action="append",
        default=[],
        metavar="INNER=OUTER",
        help="the new FMU's variable INNER serves the system's connector OUTER",
    )
    run.add_argument(
        "--drop",
        action="append",
        default=[],
        metavar="CONNECTOR",
        help="an input connector of the replaced unit the new FMU does not serve: its connections end",
    )
    run.add_argument("--algorithm", choices=ALGORITHMS, default="gauss-seidel")
    run.add_argument("--out", type=Path, required=True, help="results CSV (streamed while it runs)")
    args = parser.parse_args(argv)

    ordered = []
    raw = list(sys.argv[1:] if argv is None else argv)
    for i, token in enumerate(raw):
        for option in ("--replace", "--map", "--drop"):
            if token == option and i + 1 < len(raw):
                ordered.append((option, raw[i + 1]))
            elif token.startswith(option + "="):
                ordered.append((option, token[len(option) + 1 :]))
    try:
        pairs = [
            (option, value, "") if option == "--drop" else (option, *_pairs([value], option, parser)[0])
            for option, value in ordered
        ]
        replace = replacements(pairs)
        inputs = read_csv(args.input, args.interpolation) if args.input else None
        with System.load(args.system, replace=replace, step=args.step) as system:
            for name, (fmu, _, dropped) in replace.items():
                for connector in sorted(dropped):
                    print(f"note: --replace {name}={fmu}: connector '{connector}' dropped, "
                          "its connections end")
            result = system.run(
                args.stop_time,
                inputs=inputs,
                record=args.record,
                record_interval=args.record_interval,
                out=args.out,
                algorithm=args.algorithm,
            )
    except CosimError as exc:
        print(f"cosim: {exc}", file=sys.stderr)
        return 1
    print(
        f"{args.system}: {result.steps} steps to t = {result.data['time'][-1]:g} s "
        f"in {result.wall_time:.3f} s; {len(result.data)} rows -> {args.out}"
    )
    return 0
