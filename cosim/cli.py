"""The `cosim` command line (also `python -m cosim`):

    cosim run SYSTEM [--start-time T0] [--stop-time T] [--step H] [--input CSV [--interpolation hold|linear]]
        [--parameters FILE.ssv] [--start UNIT.VARIABLE=VALUE ...]
        [--record VAR ...] [--record-interval DT] [--algorithm gauss-seidel|jacobi]
        [--replace NAME=FMU [--map INNER=OUTER ...] [--drop CONNECTOR ...]] ... --out results.csv
        [--timeout S] [--in-process] [--wait] [--kernel c|python]
    cosim inspect SYSTEM [--step H] [--parameters FILE.ssv] [--start UNIT.VARIABLE=VALUE ...]
        [--replace NAME=FMU [--map INNER=OUTER ...] [--drop CONNECTOR ...]] ...
    cosim pack SYSTEM.ssd OUT.ssp
    cosim --version

The convention of `cosim.exits`: exit status 0 on success; 1 when an FMU fails during the run (the CSV
then holds the rows computed so far and its JSON says "incomplete"); 2 for a refused system, input or
option. The summary goes to stdout; notes and the one-line error `cosim: error: REASON` to stderr.

`cosim run` simulates in a supervised child process (`cosim.supervisor`): an FMU that crashes, exits
or hangs past `--timeout` ends the run with one line naming the unit, the FMI call and the time, exit
status 1, the CSV kept up to its last full row; `--in-process` runs in this process (for a debugger).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from pathlib import Path

from . import exits
from .atomic import output_lock
from .errors import CosimError
from .master.algorithm import ALGORITHMS
from .master.signals import INTERPOLATIONS, read_csv
from .master.system import System
from .numbers import seconds_flag, step_flag
from .paths import file_flag
from .ssp.ssd import SspWarning

PROG = "cosim"


class SwapAction(argparse.Action):
    """--replace NAME=FMU, --map INNER=OUTER and --drop CONNECTOR into one list of (option, name,
    value) in command-line order (each --map and --drop belongs to the --replace before it;
    `replacements` reads the list). Give the three options the same `dest`."""

    def __call__(self, parser, namespace, values, option_string=None):
        name, sep, value = str(values).partition("=")
        if option_string == "--drop":
            name, sep, value = str(values), "", ""
        elif not sep or not name or not value:
            parser.error(f"{option_string} expects {self.metavar}, got '{values}'")
        swaps = list(getattr(namespace, self.dest) or [])
        if option_string in ("--map", "--drop") and not swaps:
            parser.error(f"{option_string} {values} must follow the --replace it belongs to")
        swaps.append((option_string, name, value))
        setattr(namespace, self.dest, swaps)


def add_swap_arguments(parser: argparse.ArgumentParser, unit_help: str = "swap a unit's FMU") -> None:
    """--replace, --map and --drop on `parser`, collected by SwapAction into `args.swaps`."""
    parser.add_argument("--replace", dest="swaps", action=SwapAction, default=None, metavar="NAME=FMU",
                        help=unit_help)
    parser.add_argument("--map", dest="swaps", action=SwapAction, default=None, metavar="INNER=OUTER",
                        help="the new FMU's variable INNER serves the system's connector OUTER")
    parser.add_argument("--drop", dest="swaps", action=SwapAction, default=None, metavar="CONNECTOR",
                        help="an input connector of the replaced unit the new FMU does not serve: "
                             "its connections end")


def add_supervision_arguments(parser: argparse.ArgumentParser, default: float | None = None) -> None:
    """--timeout SECONDS and --in-process (`cosim.supervisor`) on `parser`."""
    limit = f"default {default:g} s" if default is not None else "default: none"
    parser.add_argument("--timeout", type=step_flag, default=default, metavar="SECONDS",
                        help=f"wall seconds a simulation run may take before it counts as hung ({limit})")
    parser.add_argument("--in-process", action="store_true",
                        help="simulate in this process, not in a supervised child (for a debugger: a "
                             "crashing FMU then takes the command with it)")


KERNELS = ("c", "python")  # `System.run(kernel=...)`: the C stepping kernel, the Python loop


def add_kernel_argument(parser: argparse.ArgumentParser) -> None:
    """--kernel c|python on `parser` (`args.kernel`, None when not given: the System's default)."""
    parser.add_argument("--kernel", choices=KERNELS, default=None,
                        help="the stepping loop: c (the compiled kernel, cosim/master/kernel.c) or python "
                             "(the reference loop); the results are the same bit for bit (default: "
                             "$COSIM_KERNEL if set, else c where it builds and loads, a warning naming why "
                             "not)")


def supervisor_of(args: argparse.Namespace):
    """The `Supervisor` the options ask for, or None with --in-process."""
    from .supervisor import Supervisor

    return None if args.in_process else Supervisor(args.timeout)


def replacements(swaps: list[tuple[str, str, str]]) -> dict:
    """{unit: (FMU, {inner: outer}, {dropped connectors})} from (option, name, value) triples of
    --replace NAME=FMU, --map INNER=OUTER and --drop CONNECTOR (value "") in command-line order:
    each --map and --drop belongs to the --replace before it."""
    replace: dict[str, tuple[str, dict[str, str], set[str]]] = {}
    current = None
    for option, name, value in swaps:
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


def build_parser() -> argparse.ArgumentParser:
    parser = exits.Parser(prog=PROG, description="FMI 2.0 co-simulation of SSP systems")
    parser.add_argument("--version", action="version", version=f"{PROG} {exits.version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run = sub.add_parser("run", help="simulate a system (.ssd or .ssp)", description="simulate a system")
    run.add_argument("system", type=Path)
    run.add_argument("--start-time", type=seconds_flag, help="seconds (default: the DefaultExperiment's)")
    run.add_argument("--stop-time", type=seconds_flag, help="seconds (default: the DefaultExperiment's)")
    run.add_argument("--step", type=step_flag, help="step of units without an osp:StepSizeHint [s]")
    run.add_argument("--input", type=file_flag, help="CSV with a time column and one column per system input")
    run.add_argument("--interpolation", choices=INTERPOLATIONS, default="hold",
                     help="between input samples: hold (piecewise constant, default) or linear")
    run.add_argument("--parameters", type=file_flag, metavar="FILE.ssv",
                     help="parameter values for the top system (names Unit.variable), before --start")
    run.add_argument("--start", action="append", default=[], metavar="UNIT.VARIABLE=VALUE",
                     help="a start value or parameter (repeatable; the variable's type: 2.5, 3, true)")
    run.add_argument("--record", nargs="+", default=None, metavar="VAR",
                     help="system outputs or Unit.variable (default: the system's outputs)")
    run.add_argument("--record-interval", type=step_flag, help="seconds, a multiple of the base step")
    add_swap_arguments(run)
    run.add_argument("--algorithm", choices=ALGORITHMS, default="gauss-seidel")
    run.add_argument("--out", type=file_flag, required=True,
                     help="results CSV (streamed into OUT.partial while it runs, renamed at the end)")
    run.add_argument("--wait", action="store_true",
                     help="if another run writes the same CSV, wait for it (default: fail at once)")
    add_supervision_arguments(run)
    add_kernel_argument(run)
    run.set_defaults(handler=run_command)
    inspect = sub.add_parser("inspect", help="print the flattened system a run would simulate",
                             description="print the flattened system (components, links with their unit "
                             "conversions, start values and their origins, recorded outputs, warnings) "
                             "without instantiating an FMU")
    inspect.add_argument("system", type=Path)
    inspect.add_argument("--step", type=step_flag, help="step of units without an osp:StepSizeHint [s]")
    inspect.add_argument("--parameters", type=file_flag, metavar="FILE.ssv",
                         help="parameter values for the top system (names Unit.variable), before --start")
    inspect.add_argument("--start", action="append", default=[], metavar="UNIT.VARIABLE=VALUE",
                         help="a start value or parameter (repeatable)")
    add_swap_arguments(inspect)
    inspect.set_defaults(handler=inspect_command)
    pack = sub.add_parser("pack", help="write a self-contained .ssp of a .ssd and the files it references",
                          description="write a self-contained SSP archive: the .ssd as SystemStructure.ssd, "
                          "its FMUs, .ssv and .ssm files under resources/ with the sources rewritten")
    pack.add_argument("system", type=Path, metavar="SYSTEM.ssd")
    pack.add_argument("out", type=file_flag, metavar="OUT.ssp")
    pack.set_defaults(handler=pack_command)
    return parser


def _given_starts(items: list[str]) -> dict[str, str]:
    """{'Unit.variable': text} of the --start options."""
    given: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise CosimError(f"--start expects UNIT.VARIABLE=VALUE, got '{item}'")
        given[name.strip()] = value
    return given


def inspect_command(args: argparse.Namespace) -> int:
    """`cosim inspect`: the flattened system on stdout (the reader's warnings among its lines)."""
    from .master.inspect import describe

    replace = replacements(args.swaps or [])
    given = _given_starts(args.start)
    warnings.simplefilter("ignore", SspWarning)  # listed in the output's warnings section
    with System.load(args.system, replace=replace, step=args.step) as system:
        lines = describe(system, given, args.parameters)
    print("\n".join(lines))
    return exits.OK


def pack_command(args: argparse.Namespace) -> int:
    """`cosim pack`: the archive, one summary line."""
    from .ssp.pack import pack

    members = pack(args.system, args.out)
    print(f"{args.system}: {len(members)} files -> {args.out}")
    return exits.OK


def run_command(args: argparse.Namespace) -> int:
    """`cosim run`: simulate (in a supervised child unless --in-process), stream the CSV (no rows kept
    in memory), print one summary line."""
    from .supervisor import call_in

    replace = replacements(args.swaps or [])
    inputs = read_csv(args.input, args.interpolation) if args.input else None
    given = _given_starts(args.start)
    options = {"stop_time": args.stop_time, "inputs": inputs, "record": args.record,
               "record_interval": args.record_interval, "out": args.out, "algorithm": args.algorithm,
               "start_time": args.start_time}
    if args.kernel is not None:
        options["kernel"] = args.kernel
    supervisor = supervisor_of(args)
    with output_lock(args.out, wait=args.wait, file=True), supervisor or contextlib.nullcontext():
        steps, end, rows, wall, kernel = call_in(supervisor, simulate, args.system, replace, args.step,
                                                 args.parameters, given, options, outputs=[args.out])
    print(f"{args.system}: {steps} steps to t = {end:g} s in {wall:.3f} s (kernel {kernel}); {rows} rows -> "
          f"{args.out}")
    return exits.OK


def simulate(path: Path, replace: dict, step: float | None, parameters: Path | None,
             given: dict[str, str], options: dict) -> tuple[int, float, int, float, str]:
    """Load the system, apply the parameter file then the --start values, run it with `options`
    (`System.run`'s): (steps, last recorded time [s], rows, wall seconds of the stepping, the kernel that
    stepped: c or python). The notes
    of dropped connectors go to stderr once the system is loaded."""
    from .supervisor import tell

    with System.load(path, replace=replace, step=step) as system:
        for name, (fmu, _, dropped) in replace.items():
            for connector in sorted(dropped):
                tell(f"note: --replace {name}={fmu}: connector '{connector}' dropped, its connections end")
        start_values = system.parameters_file(parameters) if parameters else {}
        for unit, values in system.start_values(given).items():
            start_values.setdefault(unit, {}).update(values)
        result = system.run(**options, start_values=start_values, keep_data=False)
    return result.steps, result.last_time, result.rows, result.wall_time, result.kernel


def main(argv: list[str] | None = None) -> int:
    """Parse, run, and map a refusal or failure to its exit status (`cosim.exits`)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, --version, a usage error
        return exc.code if isinstance(exc.code, int) else exits.USAGE
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warnings(warnings.showwarning)
            return args.handler(args)
    except (CosimError, OSError, ValueError) as exc:
        return exits.fail(PROG, exc)
    except KeyboardInterrupt:  # outside a supervised run (which names where it was)
        return exits.error(PROG, "interrupted (Ctrl-C)", exits.FAILED)


def _one_line_warnings(show):
    """A `warnings.showwarning` that prints a system file's warning (`SspWarning`) as one line
    `cosim: warning: ...` and passes the others to `show`."""

    def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
        if issubclass(category, SspWarning):
            print(f"{PROG}: warning: {message}", file=sys.stderr)
        else:
            show(message, category, filename, lineno, file, line)

    return show_warning


if __name__ == "__main__":
    sys.exit(main())
