"""The outputs of `clutch-fmu sweep`: the table (CSV through `cosim.results`, or Parquet with pyarrow),
results.json beside it (the columns' units and meanings, the sweep), and the summary figure. Values are
SI in the files; mm and % on the axes."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from cosim.atomic import atomic_path, atomic_write_text
from cosim.results import Column, sidecar_json, sidecar_path

from .figures import save_figure
from .requirements import paper_spec
from .sweep_spec import PARAMETERS, SweepSpec
from .tables import si_units, write_rows

# (name, SI unit, meaning) of the table's columns, in order; `noise_seed` only with sensor noise
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("run", "", "run index (rows sorted by it)"),
    ("scenario", "", "scenario name (models/scenarios)"),
    ("controller", "", "controller: default, paper, full, filtered, pid"),
    *((name, info.si_unit, info.description) for name, info in PARAMETERS.items()),
    ("battery_measured", "", "true: the controller measures the battery voltage; false: it does not "
     "(default estimates it online, the other variants assume 12 V)"),
    ("noise_seed", "", "seed of the controller's sensor noise (from the sweep seed and the run index)"),
    ("status", "", "ok or error"),
    ("error", "", "the error message of a failed run"),
    ("settling_time", "s", "worst settling time over the step segments (inf: a step never settles)"),
    ("overshoot", "m", "largest overshoot over the step segments"),
    ("steady_state_error", "m", "largest steady-state error over the step segments"),
    ("dither", "1/s", "largest control dither over the step segments"),
    ("meets_spec", "", "every step settles < {settling} with steady error < {steady}"),  # paper_spec()
    ("sine_peak_error", "m", "sine scenario: peak |r - y|"),
    ("sine_rms_error", "m", "sine scenario: RMS of r - y"),
)
METRIC_COLUMNS = ("settling_time", "overshoot", "steady_state_error", "dither", "meets_spec",
                  "sine_peak_error", "sine_rms_error")


def columns(noise: bool) -> list[tuple[str, str, str]]:
    """The table's columns (name, SI unit, meaning); the spec's bounds from `requirements.paper_spec`."""
    spec = paper_spec()
    return [(n, u, d.format(settling=spec.settling_text, steady=spec.steady_text) if n == "meets_spec" else d)
            for n, u, d in COLUMNS if noise or n != "noise_seed"]


def table_columns(noise: bool) -> list[Column]:
    """The table's columns with their SI units and meanings, as results.json names them."""
    return [Column(n, u, d) for n, u, d in columns(noise)]


def write_csv(rows: Iterable[dict[str, Any]], path: Path, spec: SweepSpec) -> None:
    """results.csv (one row per run, in COLUMNS' order) and results.json beside it (`cosim.results`)."""
    rows = list(rows)
    write_rows(path, table_columns(spec.sensor_noise), rows, extra=sidecar(spec, rows))


def write_parquet(rows: list[dict[str, Any]], path: Path, spec: SweepSpec) -> None:
    """results.parquet and the same results.json beside it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = table_columns(spec.sensor_noise)
    names = [c.name for c in table]
    with atomic_path(path) as partial:
        pq.write_table(pa.Table.from_pylist([{n: r.get(n) for n in names} for r in rows]), partial)
    info = sidecar_json(path.name, table, si_units(table), sidecar(spec, rows))
    atomic_write_text(sidecar_path(path), json.dumps(info, indent=2) + "\n")


def sidecar(spec: SweepSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """What results.json says of the sweep beside the table's columns and units (no timings: the folder
    is reproducible)."""
    bounds = paper_spec()
    return {
        "sweep": spec.name,
        "description": spec.description,
        "spec": str(spec.path),
        "kind": spec.kind,
        "seed": spec.seed,
        "samples": spec.samples,
        "battery": "measured" if spec.battery_measured else "unknown",
        "sensor_noise": spec.sensor_noise,
        "runs": len(rows),
        "failures": sum(r["status"] != "ok" for r in rows),
        "spec_bounds": {"settling_time_s": bounds.settling_time,
                        "steady_state_error_m": bounds.steady_state_error},
    }


def _display(name: str, value: float) -> float:
    return value * 100.0 if PARAMETERS[name].unit == "%" else value


def summary_figure(spec: SweepSpec, rows: list[dict[str, Any]], path: Path) -> None:
    """Worst settling time [s] and steady error [mm] (sine: peak error [mm]) of each run against each
    swept parameter, one colour per controller, the spec bounds dashed; failed runs left out."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    steps = [r for r in ok if r.get("settling_time") is not None]
    sines = [r for r in ok if r.get("sine_peak_error") is not None]
    swept = [p for p in spec.swept if len({r[p] for r in rows}) > 1] or ["run"]
    bounds = paper_spec()
    panels: list[tuple[str, list[dict[str, Any]], Callable[[dict], float], float | None, str]] = []
    if steps or not sines:
        panels += [("worst settling time [s]", steps, lambda r: r["settling_time"], bounds.settling_time,
                    bounds.settling_text),
                   ("max steady error [mm]", steps, lambda r: r["steady_state_error"] * 1e3,
                    bounds.steady_state_error * 1e3, bounds.steady_text)]
    if sines:
        panels.append(("sine peak error [mm]", sines, lambda r: r["sine_peak_error"] * 1e3, None, ""))
    size = (max(6.5, 3.6 * len(swept) + 1.2), 2.8 * len(panels) + 0.4)
    fig, axes = plt.subplots(len(panels), len(swept), figsize=size, squeeze=False, constrained_layout=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for col, param in enumerate(swept):
        for row_i, (label, subset, value, bound, bound_text) in enumerate(panels):
            ax = axes[row_i][col]
            finite = [value(r) for r in subset if math.isfinite(value(r))]
            top = max(finite + [bound or 0.0]) * 1.15 or 1.0
            for k, controller in enumerate(spec.controllers):
                mine = [r for r in subset if r["controller"] == controller]
                x = [_display(param, r[param]) if param != "run" else r["run"] for r in mine]
                y = [value(r) for r in mine]
                colour = colours[k % len(colours)]
                ax.scatter([a for a, b in zip(x, y, strict=True) if math.isfinite(b)],
                           [b for b in y if math.isfinite(b)], s=14, alpha=0.6, color=colour,
                           label=controller)
                never = [a for a, b in zip(x, y, strict=True) if not math.isfinite(b)]
                if never:
                    ax.scatter(never, [top] * len(never), marker="^", s=28, color=colour)
                if spec.kind == "grid" and param != "run" and y:
                    worst: dict[float, float] = {}
                    for a, b in zip(x, y, strict=True):
                        worst[a] = max(worst.get(a, -math.inf), min(b, top))
                    xs = sorted(worst)
                    ax.plot(xs, [worst[a] for a in xs], color=colour, linewidth=1.0)
            if bound is not None:
                ax.axhline(bound, color="0.3", linestyle="--", linewidth=0.8)
                ax.annotate(f"spec {bound_text}", (0.01, bound), xycoords=("axes fraction", "data"),
                            fontsize=7, color="0.3", va="bottom")
            ax.set_ylim(0.0, top * 1.05)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel(label)
            if row_i == len(panels) - 1:
                ax.set_xlabel(PARAMETERS[param].display if param != "run" else "run")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="outside right upper")
    failed = len(rows) - len(ok)
    lines = "; lines: worst at each value" if spec.kind == "grid" else ""
    fig.suptitle(f"sweep {spec.name}: {len(rows)} runs, {failed} failed (left out)\n▲ never settles{lines}",
                 fontsize=9)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
