"""Open-loop demo: the ClutchActuator FMU under fmpy's `simulate_fmu`, answering a duty step.

Prints a table (mm, where people read) and writes a four-panel PNG: duty, position, current, forces.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import save_figure
from .tables import Column, write_series


def run_demo(fmu: Path, out_dir: Path, duty: float = 0.15, step_time: float = 0.02,
             stop_time: float = 1.5) -> np.ndarray:
    """Simulate the duty step on the FMU at 1 ms; write demo.csv (SI), demo.json (its columns' units)
    and demo.png to out_dir."""
    import fmpy

    points = [(0.0, 0.0, 0.0), (step_time, 0.0, 0.0), (step_time, duty, 0.0), (stop_time, duty, 0.0)]
    signal = np.array(points, dtype=[("time", float), ("u", float), ("load_force", float)])
    outputs = ["position", "velocity", "current", "spring_force", "friction_force", "stop_force"]
    result = fmpy.simulate_fmu(str(fmu), stop_time=stop_time, step_size=1e-3, output_interval=1e-3,
                               input=signal, output=outputs)
    out_dir.mkdir(parents=True, exist_ok=True)
    declared = {v.name: v for v in fmpy.read_model_description(str(fmu)).modelVariables}
    columns = [Column("time", "s", "simulation time"),
               *(Column(n, declared[n].unit or "", declared[n].description or "") for n in outputs)]
    write_series(out_dir / "demo.csv", result, columns)
    _print_table(result, duty, step_time)
    _plot(result, signal, out_dir / "demo.png")
    return result


def _print_table(result: np.ndarray, duty: float, step_time: float) -> None:
    print(f"ClutchActuator open loop: duty 0 -> {duty:g} at t = {step_time:g} s")
    print(f"{'t [s]':>7} {'position [mm]':>14} {'speed [mm/s]':>13} {'current [A]':>12} "
          f"{'spring [N]':>11} {'friction [N]':>13} {'stop [N]':>10}")
    for t in (0.0, 0.02, 0.03, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.25, 1.5):
        k = int(np.argmin(np.abs(result["time"] - t)))
        r = result[k]
        print(f"{r['time']:7.3f} {r['position'] * 1e3:14.4f} {r['velocity'] * 1e3:13.2f} "
              f"{r['current']:12.3f} {r['spring_force']:11.2f} {r['friction_force']:13.2f} "
              f"{r['stop_force']:10.2f}")


def _plot(result: np.ndarray, signal: np.ndarray, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = result["time"]
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    axes[0].step(signal["time"], signal["u"] * 100, where="post", color="k")
    axes[0].set_ylabel("PWM duty [%]")
    axes[1].plot(t, result["position"] * 1e3)
    axes[1].set_ylabel("position [mm]")
    axes[2].plot(t, result["current"], color="tab:red")
    axes[2].set_ylabel("current [A]")
    axes[3].plot(t, result["spring_force"], label="spring Fs")
    axes[3].plot(t, result["friction_force"], label="friction Ff")
    axes[3].plot(t, result["stop_force"], label="end stops")
    axes[3].set_ylabel("force [N]")
    axes[3].legend(loc="best")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle("ClutchActuator FMU, open-loop duty step (fmpy)")
    fig.tight_layout()
    save_figure(fig, png, dpi=110)
    plt.close(fig)
