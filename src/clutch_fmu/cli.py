"""The `clutch-fmu` command line: a table of subcommands, each a small function of its parsed arguments.

Every subcommand follows `cosim.exits`: exit status 0 on success, 1 when a simulation, check or
requirement failed, 2 for a usage or input error; results on stdout; progress, notes, warnings and
the one-line error `clutch-fmu: error: REASON` on stderr. Without `--fmus DIR` the FMUs come from the
project's own build folder (`build.default_fmu_dir`), built there when missing or stale; a folder the
user names is used as it is. `--models DIR` (or `$CLUTCH_FMU_MODELS`) reads a copy of the data.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cosim import exits
from cosim.cli import (
    add_kernel_argument,
    add_supervision_arguments,
    add_swap_arguments,
    replacements,
    supervisor_of,
)
from cosim.errors import CosimError
from cosim.numbers import number_flag, seconds_flag
from cosim.paths import folder_flag

from .build import FMUS_HELP
from .datafile import MODELS_ENV, using_models_dir
from .errors import ClutchFmuError

PROG = "clutch-fmu"
DESCRIPTION = "FMI 2.0 co-simulation FMUs of the electric clutch actuator of Gao et al. (2014), and studies"
EPILOG = ("Exit status: 0 success, 1 a simulation, check or requirement failed, 2 a usage or input error. "
          "FMUs are built into the project's build folder ($CLUTCH_FMU_FMUS, else fmus/ of a source "
          "checkout, else ~/.cache/clutch-fmu/VERSION/fmus) unless --fmus DIR names one.")
DEFAULT_SCENARIO = "step-0-10-11-0"


# -- the subcommands: arguments, then what they do ----------------------------------------------------------
def _build_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("names", nargs="*", help="FMUs to build (default: all)")
    p.add_argument("--out", type=folder_flag, metavar="DIR",
                   help="output folder (default: the project's build folder, where the other commands look)")
    p.add_argument("--no-python", action="store_true",
                   help="a folder that needs no Python (requires --out DIR): the C FMUs only (linux64 and "
                        "win64 binaries), the all-C systems clutch_loop_c.ssd and launch_c.ssd with their "
                        "FMUs beside them (and as .ssp archives), clutch_reference.csv")
    p.add_argument("--cross-check", metavar="DIR", type=folder_flag,
                   help="also write the FMI cross-check files DIR/<Model>/<Model>_in.csv, _ref.csv, _ref.opt "
                        "from a reference run of each built FMU")


def _build(args: argparse.Namespace) -> int:
    from .build import build_all, default_fmu_dir, known_names

    names = known_names(args.names or None)
    if args.no_python:
        from .no_python import c_fmu_names, write_no_python

        if args.out is None:
            return exits.error(PROG, "build: --no-python writes a folder of its own: name it with --out DIR")
        names = c_fmu_names(args.names or None)
        print(f"building {', '.join(names)} and the all-C systems into {args.out}/", file=sys.stderr,
              flush=True)
        written = write_no_python(args.out, names)
        paths = [p for p in written if p.suffix == ".fmu"]
        for path in written:
            print(f"{'built' if path.suffix == '.fmu' else 'wrote'} {path}")
    else:
        out = args.out or default_fmu_dir()
        print(f"building {', '.join(names)} into {out}/", file=sys.stderr, flush=True)
        paths = build_all(out, names)
        for path in paths:
            print(f"built {path}")
    if args.cross_check:
        from .studies.crosscheck_inputs import write_cross_check

        for files in write_cross_check(paths, args.cross_check):
            print(f"wrote {files.in_csv}, {files.ref_csv.name}, {files.ref_opt.name}")
    return exits.OK


def _demo_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fmus", type=Path, metavar="DIR", help=FMUS_HELP)
    p.add_argument("--out", type=folder_flag, default=Path("out/demo"), metavar="DIR",
                   help="folder for demo.csv and demo.png (default out/demo)")
    p.add_argument("--duty", type=number_flag, default=0.15, help="duty after the step (default 0.15)")
    p.add_argument("--stop-time", type=seconds_flag, default=1.5, help="simulated time [s] (default 1.5)")


def _demo(args: argparse.Namespace) -> int:
    from .build import ensure_built
    from .studies.demo import run_demo

    fmu = ensure_built(args.fmus, ["ClutchActuator"]) / "ClutchActuator.fmu"
    run_demo(fmu, args.out, duty=args.duty, stop_time=args.stop_time)
    print(f"wrote {args.out / 'demo.csv'}, {args.out / 'demo.json'} and {args.out / 'demo.png'}")
    return exits.OK


def _analyze_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", action="extend", nargs="+", metavar="NAME",
                   help="triple-step variant(s) to analyze (default: all four)")
    p.add_argument("--position", type=number_flag, default=8.0, metavar="MM",
                   help="operating point at rest [mm] (default 8)")
    p.add_argument("--controller", metavar="PATH", help="controller file (default: models/controller.toml)")


def _analyze(args: argparse.Namespace) -> int:
    from .control.analysis import closed_loop_poles, format_report
    from .control.settings import VARIANTS, load_controller

    unknown = [v for v in args.variant or () if v not in VARIANTS]
    if unknown:
        return exits.error(PROG, f"analyze: unknown variant(s) {', '.join(unknown)}: choose from "
                                 f"{', '.join(VARIANTS)}")
    settings = load_controller(args.controller)
    reports = [format_report(closed_loop_poles(settings, v, args.position * 1e-3))  # mm -> m
               for v in args.variant or VARIANTS]
    print("\n\n".join(reports))
    return exits.OK


def _run_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO,
                   help=f"scenario name from models/scenarios/ (default {DEFAULT_SCENARIO}), or a vehicle "
                        "launch from models/launches/ (launch, launch-stall) through "
                        "models/systems/launch.ssd")
    p.add_argument("--controller", default="default",
                   help="default, paper, full, filtered (triple-step variants) or pid")
    p.add_argument("--mismatch", metavar="SPEC",
                   help="plant perturbation, e.g. mass=+20%%,friction=-50%%,vbat=10,spring=x1.1,"
                        "inductance=+20%%,resistance=+35%%,inertia=+10%%,lead=-5%%,kt=+5%%,kv=+5%%")
    p.add_argument("--battery", choices=("measured", "unknown"), default="measured",
                   help="whether the controller measures the battery voltage (default measured); "
                        "unknown: the default variant estimates it online, the others assume 12 V")
    p.add_argument("--resistance", choices=("model", "unknown"), default="model",
                   help="whether the controller takes the armature resistance from its model (default) "
                        "or, unknown, the default variant estimates it online with the battery voltage")
    p.add_argument("--sensor-noise", action="store_true",
                   help="seeded sensor noise (2 um, 50 mA rms) before the controller's ADC")
    p.add_argument("--out", type=folder_flag, metavar="DIR",
                   help="output folder (default out/SCENARIO-CONTROLLER)")
    p.add_argument("--wait", action="store_true",
                   help="if another run writes into the output folder, wait for it (default: fail at once)")
    p.add_argument("--fmus", type=Path, metavar="DIR", help=FMUS_HELP)
    p.add_argument("--all-c", action="store_true",
                   help="the system of C FMUs only, no Python: models/systems/clutch_loop_c.ssd "
                        "(ClutchActuatorC with TripleStepControllerC, or PIDControllerC for pid), "
                        "launch_c.ssd for a launch; default output folder out/SCENARIO-CONTROLLER-c "
                        "(out/LAUNCH-c)")
    add_swap_arguments(p, "swap a unit of the clutch loop (Plant, Controller) for this FMU")
    add_supervision_arguments(p)
    add_kernel_argument(p)


def _run(args: argparse.Namespace) -> int:
    from .studies.launch import launch_names

    if args.scenario in launch_names():
        return _run_launch(args)
    from cosim.atomic import output_lock
    from cosim.supervisor import call_in

    from .build import ensure_built
    from .studies.experiment import Mismatch, loop_fmus, metrics_table, run_scenario_noted, write_run
    from .studies.scenarios import load_scenario

    mismatch = Mismatch.parse(args.mismatch, battery_measured=args.battery == "measured")
    if args.resistance == "unknown":  # the joint estimate of vbat and R (control/supply.py)
        mismatch = dataclasses.replace(mismatch, resistance_estimated=True)
    replace = replacements(args.swaps or [])
    load_scenario(args.scenario)  # an unknown name refused before anything is built
    suffix = "-c" if args.all_c else ""
    out = args.out or Path(f"out/{args.scenario}-{args.controller}{suffix}")
    fmu_dir = ensure_built(args.fmus, loop_fmus(args.controller, replace, args.all_c))
    supervisor = supervisor_of(args)
    with output_lock(out, wait=args.wait), supervisor or contextlib.nullcontext():
        result, notes = call_in(supervisor, run_scenario_noted, args.scenario, args.controller, mismatch,
                                fmu_dir, args.sensor_noise, replace=replace or None,
                                out=out / "results.csv", all_c=args.all_c, kernel=args.kernel,
                                outputs=[out / "results.csv"])
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
        write_run(result, out)
    print(metrics_table(result))
    print(_wrote(out, "results.csv", "results.json", "metrics.json", "figure.png"))
    return exits.OK


def _run_launch(args: argparse.Namespace) -> int:
    from cosim.atomic import output_lock
    from cosim.supervisor import call_in

    from .studies.launch import launch_table, run_launch, write_launch

    if args.controller != "default" or args.mismatch or args.sensor_noise:
        return exits.error(PROG, "run: a launch runs the default controller on the nominal plant: "
                                 "--controller, --mismatch and --sensor-noise are for the clutch-loop "
                                 "scenarios")
    if args.swaps:
        return exits.error(PROG, "run: --replace is for the clutch-loop scenarios (a launch runs "
                                 "models/systems/launch.ssd with our FMUs)")
    out = args.out or Path(f"out/{args.scenario}{'-c' if args.all_c else ''}")
    supervisor = supervisor_of(args)
    with output_lock(out, wait=args.wait), supervisor or contextlib.nullcontext():
        result = call_in(supervisor, run_launch, args.scenario, args.fmus, out=out / "results.csv",
                         all_c=args.all_c, kernel=args.kernel, outputs=[out / "results.csv"])
        write_launch(result, out)
    print(launch_table(result))
    print(_wrote(out, "results.csv", "results.json", "metrics.json", "figure.png"))
    return exits.OK


def _report_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=folder_flag, default=Path("out/report"), metavar="DIR",
                   help="output folder (default out/report)")
    p.add_argument("--fmus", type=Path, metavar="DIR", help=FMUS_HELP)
    p.add_argument("--quick", action="store_true",
                   help="only step-0-10-11-0 with default and pid and one mismatch (seconds)")
    add_supervision_arguments(p)
    add_kernel_argument(p)


def _report(args: argparse.Namespace) -> int:
    from cosim.atomic import output_lock

    from .studies.report import write_report

    supervisor = supervisor_of(args)
    with output_lock(args.out), supervisor or contextlib.nullcontext():
        path = write_report(args.out, args.fmus, quick=args.quick, supervisor=supervisor, kernel=args.kernel)
    print(f"wrote {path}")
    return exits.OK


def _check_arguments(p: argparse.ArgumentParser) -> None:
    from cosim.conformance.check import add_check_arguments

    add_check_arguments(p, default_waivers=_default_waivers, default_fmus=_default_fmus)


def _default_waivers() -> Path:
    from .datafile import models_dir

    return models_dir() / "conformance-waivers.toml"


def _default_fmus() -> list[Path]:
    from .build import all_specs, ensure_built

    folder = ensure_built()
    return [folder / f"{name}.fmu" for name in all_specs()]


def _check(args: argparse.Namespace) -> int:
    from cosim.conformance.check import run_check

    return run_check(args, prog=PROG)


def _bench_arguments(p: argparse.ArgumentParser) -> None:
    from .studies.bench import add_bench_arguments

    add_bench_arguments(p)


def _bench(args: argparse.Namespace) -> int:
    from .studies.bench import run_bench_command

    return run_bench_command(args)


def _sweep_arguments(p: argparse.ArgumentParser) -> None:
    from .studies.sweep import add_sweep_arguments

    add_sweep_arguments(p)


def _sweep(args: argparse.Namespace) -> int:
    from .studies.sweep import run_sweep

    return run_sweep(args)


def _verify_arguments(p: argparse.ArgumentParser) -> None:
    from .studies.verify import add_verify_arguments

    add_verify_arguments(p)


def _verify(args: argparse.Namespace) -> int:
    from .studies.verify import run_verify

    return run_verify(args)


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, its one-line help, what declares its arguments and what runs it."""

    name: str
    help: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


COMMANDS = (
    Command("build", "build the FMUs", _build_arguments, _build),
    Command("demo", "open-loop duty step on the ClutchActuator FMU", _demo_arguments, _demo),
    Command("analyze", "poles of the linearized sampled closed loop, per variant", _analyze_arguments,
            _analyze),
    Command("run", "a scenario (or a vehicle launch) through the FMUs and the cosim master", _run_arguments,
            _run),
    Command("report", "every scenario with every controller through the FMUs, plant mismatches, and "
            "report.md against the paper's claims", _report_arguments, _report),
    Command("check", "FMI 2.0 conformance of FMUs (default: the project's FMUs), static and dynamic",
            _check_arguments, _check),
    Command("bench", "wall time per simulated second of the clutch loop: our master, libcosimpy, a plain "
            "fmpy loop, plain Python, the C plant; the all-C loop in our master, libcosimpy and a C host; "
            "the master's Python loop and its C kernel; ratios against the aims, peak memory and where the "
            "master's time goes", _bench_arguments, _bench),
    Command("sweep", "a grid or Monte Carlo of plant mismatches, controllers and scenarios on Dask: one "
            "results table and a summary figure (exit 0 even when variants fail)", _sweep_arguments, _sweep),
    Command("verify", "check a requirements file (default paper-spec) through the FMUs and the master",
            _verify_arguments, _verify),
)


def build_parser() -> argparse.ArgumentParser:
    parser = exits.Parser(prog=PROG, description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"{PROG} {exits.version()}")
    parser.add_argument("--models", metavar="DIR", type=Path,
                        help=f"read the data (parameters, scenarios, systems, ...) from DIR, laid out as "
                             f"models/ (default: ${MODELS_ENV}, else the shipped models/)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        p = sub.add_parser(command.name, help=command.help, description=command.help)
        command.arguments(p)
        p.set_defaults(handler=command.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse, run the subcommand, and map a refusal or failure to its exit status (`cosim.exits`)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, --version, a usage error (printed already)
        return exc.code if isinstance(exc.code, int) else exits.USAGE
    try:
        with using_models_dir(args.models):
            return args.handler(args)
    except (ClutchFmuError, CosimError, RuntimeError, OSError) as exc:
        return exits.fail(PROG, exc)
    except KeyboardInterrupt:  # outside a supervised run (which names where it was)
        return exits.error(PROG, "interrupted (Ctrl-C)", exits.FAILED)


if __name__ == "__main__":
    sys.exit(main())


def _wrote(folder: Path, *names: str) -> str:
    """`wrote DIR/a, DIR/b and DIR/c`: the files a command wrote, on stdout."""
    paths = [str(folder / name) for name in names]
    return "wrote " + ", ".join(paths[:-1]) + " and " + paths[-1]
