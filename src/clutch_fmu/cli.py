"""The `clutch-fmu` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import ClutchFmuError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="clutch-fmu", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    build = sub.add_parser("build", help="build the FMUs")
    build.add_argument("--out", default="fmus", help="output folder (default: fmus/)")
    build.add_argument("names", nargs="*", help="FMUs to build (default: all)")
    build.add_argument("--cross-check", metavar="DIR", type=Path,
                       help="also write the FMI cross-check files DIR/<Model>/<Model>_in.csv, _ref.csv, "
                       "_ref.opt from a reference run of each built FMU")

    demo = sub.add_parser("demo", help="open-loop duty step on the ClutchActuator FMU (builds it if missing)")
    demo.add_argument("--fmus", default="fmus", help="folder of the built FMUs (default: fmus/)")
    demo.add_argument("--out", default="out/demo", help="folder for demo.csv and demo.png")
    demo.add_argument("--duty", type=float, default=0.15, help="duty after the step (default 0.15)")
    demo.add_argument("--stop-time", type=float, default=1.5, help="simulated time [s]")

    analyze = sub.add_parser("analyze", help="poles of the linearized sampled closed loop, per variant")
    analyze.add_argument("--variant", action="extend", nargs="+", metavar="NAME",
                         help="triple-step variant(s) to analyze (default: all four)")
    analyze.add_argument("--position", type=float, default=8.0, metavar="MM",
                         help="operating point at rest [mm] (default 8)")
    analyze.add_argument("--controller", metavar="PATH",
                         help="controller file (default: models/controller.toml)")

    run = sub.add_parser("run", help="a scenario through the FMUs and the cosim master (builds stale FMUs)")
    run.add_argument("scenario", nargs="?", default="step-0-10-11-0",
                     help="scenario name from models/scenarios/ (default step-0-10-11-0), or a vehicle "
                     "launch from models/launches/ (launch, launch-stall) through models/systems/launch.ssd")
    run.add_argument("--controller", default="default",
                     help="default, paper, full, filtered (triple-step variants) or pid")
    run.add_argument("--mismatch", metavar="SPEC",
                     help="plant perturbation, e.g. mass=+20%%,friction=-50%%,vbat=10,spring=x1.1,"
                     "inductance=+20%%")
    run.add_argument("--battery", choices=("measured", "unknown"), default="measured",
                     help="whether the controller measures the battery voltage (default measured)")
    run.add_argument("--sensor-noise", action="store_true",
                     help="seeded sensor noise (2 um, 50 mA rms) before the controller's ADC")
    run.add_argument("--out", default=None, help="output folder (default out/SCENARIO-CONTROLLER)")
    run.add_argument("--fmus", default=None, help="folder of the FMUs (default fmus/)")

    report = sub.add_parser("report", help="every scenario with every controller through the FMUs, "
                            "plant mismatches, and report.md against the paper's claims")
    report.add_argument("--out", default="out/report", help="output folder (default out/report)")
    report.add_argument("--fmus", default=None, help="folder of the FMUs (default fmus/)")
    report.add_argument("--quick", action="store_true",
                        help="only step-0-10-11-0 with default and pid and one mismatch (seconds)")

    from cosim.conformance.check import add_check_arguments

    from .plant.parameters import models_dir
    add_check_arguments(sub.add_parser(
        "check", help="FMI 2.0 conformance of FMUs (default: every FMU in fmus/), static and dynamic"),
        default_waivers=models_dir() / "conformance-waivers.toml")
    from .studies.bench import add_bench_arguments
    add_bench_arguments(sub.add_parser(
        "bench", help="wall time per simulated second of the clutch loop: our master, libcosimpy, a plain "
                      "fmpy loop, plain Python, the C plant; ratios and peak memory"))
    from .studies.sweep import add_sweep_arguments
    add_sweep_arguments(sub.add_parser(
        "sweep", help="a grid or Monte Carlo of plant mismatches, controllers and scenarios on Dask: one "
                      "results table and a summary figure (exit 0 even when variants fail)"))
    from .studies.verify import add_verify_arguments
    add_verify_arguments(sub.add_parser(
        "verify", help="check a requirements file (default paper-spec) through the FMUs and the master"))

    args = parser.parse_args(argv)
    if args.command == "bench":
        from .studies.bench import run_bench_command
        return run_bench_command(args)
    if args.command == "sweep":
        from .studies.sweep import run_sweep
        return run_sweep(args)
    if args.command == "check":
        from cosim.conformance.check import run_check
        return run_check(args)
    if args.command == "verify":
        from .studies.verify import run_verify
        return run_verify(args)
    if args.command == "analyze":
        from .control.settings import VARIANTS
        unknown = [v for v in args.variant or () if v not in VARIANTS]
        if unknown:
            analyze.error(f"unknown variant(s) {', '.join(unknown)}: choose from {', '.join(VARIANTS)}")
    try:
        if args.command == "build":
            from .build import build_all
            paths = build_all(args.out, args.names or None)
            for path in paths:
                print(f"built {path}")
            if args.cross_check:
                from .studies.crosscheck_inputs import write_cross_check
                for files in write_cross_check(paths, args.cross_check):
                    print(f"wrote {files.in_csv}, {files.ref_csv.name}, {files.ref_opt.name}")
        elif args.command == "demo":
            from .build import build_all
            from .studies.demo import run_demo
            fmu = Path(args.fmus) / "ClutchActuator.fmu"
            if not fmu.is_file():
                build_all(args.fmus, ["ClutchActuator"])
            run_demo(fmu, Path(args.out), duty=args.duty, stop_time=args.stop_time)
            print(f"wrote {Path(args.out) / 'demo.csv'} and {Path(args.out) / 'demo.png'}")
        elif args.command == "run" and args.scenario in _launch_names():
            from .studies.launch import launch_table, run_launch, write_launch
            if args.controller != "default" or args.mismatch or args.sensor_noise:
                run.error("a launch runs the default controller on the nominal plant: "
                          "--controller, --mismatch and --sensor-noise are for the clutch-loop scenarios")
            result = run_launch(args.scenario, Path(args.fmus) if args.fmus else None)
            out = Path(args.out or f"out/{args.scenario}")
            write_launch(result, out)
            print(launch_table(result))
            print(f"wrote {out / 'results.csv'}, {out / 'metrics.json'} and {out / 'figure.png'}")
        elif args.command == "run":
            from .studies.experiment import Mismatch, metrics_table, run_scenario, write_run
            mismatch = Mismatch.parse(args.mismatch, battery_measured=args.battery == "measured")
            fmus = Path(args.fmus) if args.fmus else None
            result = run_scenario(args.scenario, args.controller, mismatch, fmus, args.sensor_noise)
            out = Path(args.out or f"out/{args.scenario}-{args.controller}")
            write_run(result, out)
            print(metrics_table(result))
            print(f"wrote {out / 'results.csv'}, {out / 'metrics.json'} and {out / 'figure.png'}")
        elif args.command == "report":
            from .studies.report import write_report
            path = write_report(Path(args.out), Path(args.fmus) if args.fmus else None, quick=args.quick)
            print(f"wrote {path}")
        elif args.command == "analyze":
            from .control.analysis import closed_loop_poles, format_report
            from .control.settings import load_controller
            settings = load_controller(args.controller)
            reports = [format_report(closed_loop_poles(settings, v, args.position * 1e-3))  # mm -> m
                       for v in args.variant or VARIANTS]
            print("\n\n".join(reports))
    except (ClutchFmuError, RuntimeError, OSError) as exc:
        print(f"clutch-fmu: error: {exc}", file=sys.stderr)
        return 1
    return 0


def _launch_names() -> list[str]:
    from .studies.launch import launch_names
    return launch_names()


if __name__ == "__main__":
    sys.exit(main())
