"""FMI cross-check artefacts of a co-simulation FMU: written from a reference run, a run checked on them.

The files follow the FMI cross-check rules (modelica/fmi-cross-check, FMI-CROSS-CHECK-RULES.md, 9.1.4
and appendix B), one folder per model, DIR/<Model>/ with <Model> the FMU's file name without `.fmu`:

  <Model>_in.csv   the input signals (only if the FMU has inputs): `"time"` then one column per input
                   of the FMU, every input and nothing else; a repeated time is a step (the row after
                   it holds from that time on), values in between are interpolated linearly. It is
                   also fmpy's input format: `fmpy.util.read_csv` gives the array `simulate_fmu` takes.
  <Model>_ref.csv  the reference result: `"time"` then the recorded variables (here: every output),
                   from StartTime to StopTime.
  <Model>_ref.opt  the experiment, one `Key, value` line each: StartTime, StopTime, StepSize (for
                   co-simulation the communication step; 0 means the importer chooses), RelTol
                   (passed as the tolerance of fmi2SetupExperiment).

CSV: comma-separated, the header's names in double quotes, numbers unquoted (C float literals),
time non-decreasing, at most 1 MB. Written by `cosim.results` in fmpy's layout, read with fmpy's
cross-check helpers (`fmpy.util.read_csv`, `fmpy.util.read_ref_opt_file`).

Comparison: fmpy's `fmpy.cross_check.validate_signal`, the band the cross-check repository's own
validator (`fmpy.cross_check.validate_vendor_repo`, through `fmpy.cross_check.validate_result`) applies.
The reference is resampled on 1000 points from StartTime to StopTime; the band is its running minimum
and maximum over 21 of those points (about +-1 % of the duration in time) widened by 10 % of the
reference's range (10 % of its magnitude if it is constant, 0.5 if it is constantly 0). A signal passes
when at most 10 % of the result's samples lie outside (fmpy's `validate_result` threshold).

Every simulation runs in a child process (`python -m cosim.conformance.crosscheck`): an FMU that runs
Python code in the host's interpreter (pythonfmu) then imports its own copy from its resources, not a module
already loaded in this process, and a crash becomes a failed check instead of ending the caller.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import warnings
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..fmi.description import DescriptionError, model_description
from ..results import Column, write_array
from .child import run_module

RULE = "cross-check-reference"
MAX_CSV_BYTES = 1_000_000  # cross-check rules, appendix B
MAX_OUTLIER_FRACTION = 0.1  # fmpy.cross_check.validate_result
BAND_POINTS, BAND_WINDOW, BAND_HEIGHT = 1000, 21, 0.1  # fmpy.cross_check.validate_signal's defaults
SIMULATION_TIMEOUT = 300.0
OPT_KEYS = ("StartTime", "StopTime", "StepSize", "RelTol")


class CrossCheckError(RuntimeError):
    """An artefact is missing or malformed, or does not fit the FMU; the message names the file."""


class SimulationFailed(CrossCheckError):
    """The FMU could not be simulated (its run failed, crashed or timed out)."""


@dataclass(frozen=True)
class Experiment:
    """The contents of a `_ref.opt` file."""

    start_time: float
    stop_time: float
    step_size: float
    rel_tol: float

    def opt_text(self) -> str:
        values = (self.start_time, self.stop_time, self.step_size, self.rel_tol)
        return "".join(f"{key}, {float(value)!r}\n" for key, value in zip(OPT_KEYS, values, strict=True))

    @classmethod
    def read(cls, path: Path) -> Experiment:
        from fmpy.util import read_ref_opt_file

        path = _existing(Path(path), "experiment options (StartTime, StopTime, StepSize, RelTol)")
        try:
            opts = read_ref_opt_file(str(path))
        except Exception as exc:  # fmpy raises plain Exceptions naming the problem
            raise CrossCheckError(f"{path}: {exc}") from None
        return cls(*(float(opts[key]) for key in OPT_KEYS))


@dataclass(frozen=True)
class Artefacts:
    """Where the cross-check files of one model are: DIR/<Model>/<Model>_{in.csv,ref.csv,ref.opt}."""

    directory: Path
    model: str

    @property
    def folder(self) -> Path:
        return Path(self.directory) / self.model

    @property
    def in_csv(self) -> Path:
        return self.folder / f"{self.model}_in.csv"

    @property
    def ref_csv(self) -> Path:
        return self.folder / f"{self.model}_ref.csv"

    @property
    def ref_opt(self) -> Path:
        return self.folder / f"{self.model}_ref.opt"

    @classmethod
    def of(cls, fmu: str | Path, directory: str | Path) -> Artefacts:
        return cls(Path(directory), Path(fmu).stem)


@dataclass(frozen=True)
class Interface:
    """The variable names of an FMU, in model-description order."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    variables: frozenset[str]

    @classmethod
    def of(cls, fmu: str | Path) -> Interface:
        try:
            md = model_description(Path(fmu))
        except DescriptionError as exc:
            raise CrossCheckError(f"{fmu}: cannot read modelDescription.xml: {exc.cause}") from None
        variables = md.modelVariables
        return cls(tuple(v.name for v in variables if v.causality == "input"),
                   tuple(v.name for v in variables if v.causality == "output"),
                   frozenset(v.name for v in variables))


@dataclass(frozen=True)
class SignalCheck:
    """One recorded variable of a run compared with its reference column."""

    name: str
    passed: bool
    message: str
    outliers: int = 0
    samples: int = 0


# -- files ------------------------------------------------------------------------------------------
def _existing(path: Path, what: str) -> Path:
    if not path.is_file():
        raise CrossCheckError(f"{path}: cross-check file not found ({what})")
    return path


def read_signals(path: str | Path, what: str = "signals") -> np.ndarray:
    """A cross-check CSV as a structured array (first field the time), checked against the CSV rules."""
    from fmpy.util import read_csv

    path = _existing(Path(path), what)
    try:
        data = read_csv(str(path))
    except Exception as exc:
        raise CrossCheckError(f"{path}: not a cross-check CSV file ({exc})") from None
    names = data.dtype.names
    if len(names) < 2 or data.size < 2:
        raise CrossCheckError(f"{path}: needs a time column, at least one signal and two rows")
    if len(set(names)) != len(names):
        raise CrossCheckError(f"{path}: a column name is repeated in the header")
    if any(data.dtype[name].shape for name in names):
        raise CrossCheckError(f"{path}: only scalar columns are supported")
    for name in names:
        if not np.all(np.isfinite(data[name])):
            raise CrossCheckError(f"{path}: column \"{name}\" has a value that is not a finite number")
    if np.any(np.diff(data[names[0]]) < 0):
        raise CrossCheckError(f"{path}: the time (first column \"{names[0]}\") decreases")
    return data


def write_signals(path: Path, data: np.ndarray) -> None:
    """The cross-check CSV (quoted names, shortest round-trip numbers, as `fmpy.util.write_csv`) through
    `cosim.results`, without a units file (the rules fix the folder's files; the units are the FMU's),
    within the 1 MB limit; Booleans as 0 and 1 (the cross-check CSV holds numbers only)."""

    if any(data.dtype[n] == np.bool_ for n in data.dtype.names):
        as_numbers = np.empty(data.shape, dtype=[(n, int if data.dtype[n] == np.bool_ else data.dtype[n])
                                                 for n in data.dtype.names])
        for n in data.dtype.names:
            as_numbers[n] = data[n]
        data = as_numbers
    for name in data.dtype.names:
        if not np.all(np.isfinite(data[name])):
            raise CrossCheckError(f"{path}: column \"{name}\" has a value that is not a finite number")
    path.parent.mkdir(parents=True, exist_ok=True)
    write_array(path, data, [Column(n) for n in data.dtype.names], sidecar=False, quote_names=True)
    size = path.stat().st_size
    if size > MAX_CSV_BYTES:
        raise CrossCheckError(f"{path}: {size} bytes, the cross-check rules allow at most {MAX_CSV_BYTES}: "
                              "shorten the experiment or make StepSize larger")


def _check_columns(columns, required, allowed, source: str, kind: str, allowed_text: str) -> None:
    """Every `required` name is a column and every column is `allowed`; else a CrossCheckError."""
    missing = [n for n in required if n not in columns]
    if missing:
        raise CrossCheckError(f"{source}: {kind} column(s) {', '.join(missing)} missing")
    extra = [n for n in columns if n not in allowed]
    if extra:
        raise CrossCheckError(f"{source}: column(s) {', '.join(extra)} are not {allowed_text}")


def _check_inputs(inputs: np.ndarray | None, interface: Interface, source: str) -> None:
    if not interface.inputs:
        return
    if inputs is None:
        raise CrossCheckError(f"{source}: input signals needed for {', '.join(interface.inputs)}")
    _check_columns(inputs.dtype.names[1:], interface.inputs, interface.inputs, source, "input",
                   "inputs of the FMU")


# -- simulation -------------------------------------------------------------------------------------
def simulate(fmu: str | Path, experiment: Experiment, inputs: np.ndarray | None, outputs: Iterable[str],
             timeout: float = SIMULATION_TIMEOUT) -> np.ndarray:
    """`fmpy.simulate_fmu` of `fmu` in a child process: time plus `outputs` at every communication point.

    Raises SimulationFailed with the child's error if the run fails, crashes or exceeds `timeout` s."""
    fmu = Path(fmu).resolve()
    with tempfile.TemporaryDirectory(prefix="cosim-crosscheck-") as tmp:
        result_file, input_file = Path(tmp) / "result.npy", Path(tmp) / "input.npy"
        args = [str(fmu), str(result_file),
                "--start", repr(experiment.start_time), "--stop", repr(experiment.stop_time),
                "--step", repr(experiment.step_size), "--rel-tol", repr(experiment.rel_tol),
                "--outputs", ",".join(outputs)]
        if inputs is not None:
            np.save(input_file, np.asarray(inputs), allow_pickle=False)
            args += ["--input", str(input_file)]
        child = run_module("cosim.conformance.crosscheck", args, timeout, cwd=Path(tmp))
        if child.returncode is None:
            raise SimulationFailed(f"{fmu}: the simulation did not finish within {timeout:g} s")
        if child.returncode != 0 or not result_file.is_file():
            # the FMU's own messages (fmpy's logger prints them) and the last line of the traceback
            logged = [ln.strip() for ln in child.stdout.splitlines() if ln.startswith(("[ERROR]", "[FATAL]"))]
            tail = " | ".join([*logged[-3:], *child.stderr.strip().splitlines()[-1:]])
            code = child.returncode
            why = f"exit status {code}" if code >= 0 else f"signal {-code}"
            raise SimulationFailed(f"{fmu}: the simulation failed ({why}): {tail or 'no error output'}")
        return np.load(result_file, allow_pickle=False)


def _simulate_here(args: argparse.Namespace) -> int:
    """The child: run the FMU, save the result as .npy."""
    import fmpy

    inputs = np.load(args.input, allow_pickle=False) if args.input else None
    step = args.step if args.step > 0 else None  # 0: the importer chooses (cross-check rules)
    result = fmpy.simulate_fmu(args.fmu, start_time=args.start, stop_time=args.stop, step_size=step,
                               output_interval=step, relative_tolerance=args.rel_tol, input=inputs,
                               output=[n for n in args.outputs.split(",") if n])
    np.save(args.result, np.asarray(result), allow_pickle=False)
    return 0


# -- writing ----------------------------------------------------------------------------------------
def write_artefacts(fmu: str | Path, directory: str | Path, experiment: Experiment,
                    inputs: np.ndarray | None, timeout: float = SIMULATION_TIMEOUT) -> Artefacts:
    """Run `fmu` with `inputs` (structured array: time, then every input of the FMU) under `experiment`
    and write DIR/<Model>/<Model>_in.csv (if the FMU has inputs), _ref.opt and _ref.csv (every output)."""
    files = Artefacts.of(fmu, directory)
    interface = Interface.of(fmu)
    _check_inputs(inputs, interface, f"inputs of {files.model}")
    if not interface.outputs:
        raise CrossCheckError(f"{fmu}: the FMU has no outputs to make a reference of")
    if interface.inputs:  # time first, then the inputs in model-description order
        names = (inputs.dtype.names[0], *interface.inputs)
        packed = np.empty(inputs.shape, dtype=[(n, inputs.dtype[n]) for n in names])
        for n in names:
            packed[n] = inputs[n]
        inputs = packed
        if np.any(np.diff(inputs[names[0]]) < 0):
            raise CrossCheckError(f"inputs of {files.model}: the time decreases")
    result = simulate(fmu, experiment, inputs if interface.inputs else None, interface.outputs, timeout)
    t = result[result.dtype.names[0]]
    if not (math.isclose(t[0], experiment.start_time, abs_tol=1e-12)
            and math.isclose(t[-1], experiment.stop_time, rel_tol=1e-9, abs_tol=1e-12)):
        raise CrossCheckError(f"{fmu}: the reference run covers {t[0]:g} s to {t[-1]:g} s, not StartTime "
                              f"{experiment.start_time:g} s to StopTime {experiment.stop_time:g} s")
    files.folder.mkdir(parents=True, exist_ok=True)
    if interface.inputs:
        write_signals(files.in_csv, inputs)
    elif files.in_csv.exists():
        files.in_csv.unlink()  # a stale input file would contradict the FMU
    files.ref_opt.write_text(experiment.opt_text())
    Experiment.read(files.ref_opt)  # fmpy's reader accepts what was written
    write_signals(files.ref_csv, result)
    return files


# -- checking ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Reference:
    """The artefacts of one FMU, read and checked against its interface."""

    fmu: Path
    files: Artefacts
    experiment: Experiment
    inputs: np.ndarray | None
    reference: np.ndarray

    @property
    def columns(self) -> tuple[str, ...]:
        return self.reference.dtype.names[1:]


def read_reference(fmu: str | Path, directory: str | Path) -> Reference:
    """The artefacts of `fmu` in `directory`; CrossCheckError if a file or a column is missing or wrong.

    The reference must have a column for every output of the FMU and only variables of the FMU; the
    input file must have a column for every input and nothing else."""
    fmu = Path(fmu)
    files = Artefacts.of(fmu, directory)
    if not files.folder.is_dir():
        raise CrossCheckError(f"{files.folder}: no cross-check folder for {files.model}")
    interface = Interface.of(fmu)
    experiment = Experiment.read(files.ref_opt)
    inputs = read_signals(files.in_csv, f"input signals of {', '.join(interface.inputs)}") \
        if interface.inputs else None
    _check_inputs(inputs, interface, str(files.in_csv))
    reference = read_signals(files.ref_csv, "reference result")
    _check_columns(reference.dtype.names[1:], interface.outputs, interface.variables, str(files.ref_csv),
                   "output", f"variables of {fmu}")
    t_ref = reference[reference.dtype.names[0]]
    if t_ref[0] > experiment.start_time or t_ref[-1] < experiment.stop_time * (1 - 1e-9) - 1e-12:
        raise CrossCheckError(f"{files.ref_csv}: covers {t_ref[0]:g} s to {t_ref[-1]:g} s, not StartTime "
                              f"{experiment.start_time:g} s to StopTime {experiment.stop_time:g} s")
    return Reference(fmu, files, experiment, inputs, reference)


def band(t: np.ndarray, y: np.ndarray, t_ref: np.ndarray, y_ref: np.ndarray, t_start: float, t_stop: float):
    """fmpy's cross-check band: (t_band, y_min, y_max, outlier mask of y)."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    t_ref, y_ref = np.array(t_ref, dtype=float), np.array(y_ref, dtype=float)  # copies: fmpy may edit
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # it imports scipy.ndimage.filters
        try:
            from fmpy.cross_check import validate_signal

            return validate_signal(t=t, y=y, t_ref=t_ref, y_ref=y_ref, t_start=t_start, t_stop=t_stop,
                                   num=BAND_POINTS, dx=BAND_WINDOW, dy=BAND_HEIGHT)
        except ImportError:  # SciPy without scipy.ndimage.filters: fmpy.util's version of the same band
            from fmpy.util import validate_signal

            inside = (t_ref >= t_start) & (t_ref <= t_stop)
            return validate_signal(t=t, y=y, t_ref=t_ref[inside], y_ref=y_ref[inside],
                                   num=BAND_POINTS, dx=BAND_WINDOW, dy=BAND_HEIGHT)


def _band_height(t_band: np.ndarray, t_ref: np.ndarray, y_ref: np.ndarray) -> float:
    """The vertical half-width fmpy adds to the band (for messages): 10 % of the resampled reference's
    range, 10 % of its magnitude if it is constant, 0.5 if it is constantly 0."""
    y_band = np.interp(t_band, t_ref, y_ref)
    low, high = float(np.min(y_band)), float(np.max(y_band))
    if low == high:
        return 0.5 if low == 0 else abs(low) * BAND_HEIGHT
    return (high - low) * BAND_HEIGHT


def compare(result: np.ndarray, ref: Reference,
            max_outlier_fraction: float = MAX_OUTLIER_FRACTION) -> list[SignalCheck]:
    """Every reference column of `ref` against the same column of `result`, with fmpy's band."""
    exp = ref.experiment
    t = result[result.dtype.names[0]]
    t_ref = ref.reference[ref.reference.dtype.names[0]]
    where = f"{ref.files.ref_csv}"
    if t.size < 2 or t[0] > exp.start_time or t[-1] < exp.stop_time * (1 - 1e-9) - 1e-12:
        span = f"{t[0]:g} s to {t[-1]:g} s" if t.size else "no samples"
        return [SignalCheck(n, False, f"the run covers {span}, not {exp.start_time:g} s to "
                            f"{exp.stop_time:g} s (StartTime, StopTime of {ref.files.ref_opt})")
                for n in ref.columns]
    checks = []
    for name in ref.columns:
        if name not in result.dtype.names:
            checks.append(SignalCheck(name, False, f"not recorded in the run (column of {where})"))
            continue
        y, y_ref = result[name], ref.reference[name]
        t_band, y_min, y_max, out = band(t, y, t_ref, y_ref, exp.start_time, exp.stop_time)
        n_out, n = int(np.sum(out)), int(out.size)
        width = _band_height(t_band, t_ref, y_ref)
        dt = (BAND_WINDOW // 2) * (exp.stop_time - exp.start_time) / (BAND_POINTS - 1)
        text = (f"{n_out} of {n} samples ({100.0 * n_out / n:.1f} %) outside the cross-check band of {where} "
                f"(fmpy.cross_check.validate_signal: +-{width:.3g} in value, +-{dt:.3g} s in time; "
                f"at most {100 * max_outlier_fraction:g} % allowed)")
        if n_out:
            k = int(np.flatnonzero(out)[0])
            lo, hi = np.interp(t[k], t_band, y_min), np.interp(t[k], t_band, y_max)
            text += f"; first at t = {t[k]:.6g} s: {y[k]:.6g} outside [{lo:.6g}, {hi:.6g}]"
        checks.append(SignalCheck(name, n_out <= max_outlier_fraction * n, text, n_out, n))
    return checks


def check_reference(fmu: str | Path, directory: str | Path, timeout: float = SIMULATION_TIMEOUT,
                    ref: Reference | None = None) -> list[SignalCheck]:
    """Run `fmu` with its artefacts in `directory` and compare each reference column; a failed run gives
    a failed check per column. CrossCheckError if an artefact is missing or malformed."""
    ref = ref or read_reference(fmu, directory)
    try:
        result = simulate(fmu, ref.experiment, ref.inputs, ref.columns, timeout)
    except SimulationFailed as exc:
        return [SignalCheck(n, False, str(exc)) for n in ref.columns]
    return compare(result, ref)


def reference_findings(fmus: Iterable[str | Path], directory: str | Path, jobs: int = 1,
                       timeout: float = SIMULATION_TIMEOUT) -> list:
    """`cosim.conformance.check.Finding`s of rule cross-check-reference, one per reference column of each FMU.

    Every FMU's artefacts are read first, so a missing or malformed one raises CrossCheckError before
    anything runs."""
    from .findings import Finding

    fmus = [Path(p) for p in fmus]
    refs = [read_reference(p, directory) for p in fmus]

    def run(ref: Reference) -> list[SignalCheck]:
        return check_reference(ref.fmu, directory, timeout, ref)

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        results = list(pool.map(run, refs))
    return [Finding(ref.fmu, f"output {c.name}", RULE, c.message, c.passed)
            for ref, checks in zip(refs, results, strict=True) for c in checks]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.conformance.crosscheck",
                                     description="child process: simulate an FMU with fmpy, save .npy")
    parser.add_argument("fmu")
    parser.add_argument("result")
    parser.add_argument("--input")
    parser.add_argument("--start", type=float, required=True)
    parser.add_argument("--stop", type=float, required=True)
    parser.add_argument("--step", type=float, required=True)
    parser.add_argument("--rel-tol", type=float, required=True)
    parser.add_argument("--outputs", default="")
    return _simulate_here(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
