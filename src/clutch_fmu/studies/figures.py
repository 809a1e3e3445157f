"""Figures in the paper's layout (Figs. 7-11): PWM duty, position with reference, the tracking error
zoomed, armature current. Millimetres and percent on the axes, as the paper plots them."""

from __future__ import annotations

from pathlib import Path

from cosim.atomic import atomic_path

from .requirements import paper_spec


def scenario_figure(run, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    band = paper_spec().steady_state_error * 1e3  # mm: the specification's steady-state band
    d = run.data
    t = d["time"]
    error_mm = (d["reference"] - d["position"]) * 1e3
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    axes[0].step(t, d["u"] * 100.0, where="post", color="k", linewidth=0.8)
    axes[0].set_ylabel("PWM duty [%]")
    axes[1].plot(t, d["reference"] * 1e3, "--", color="tab:gray", label="reference y*")
    axes[1].plot(t, d["position"] * 1e3, color="tab:blue", label="position y")
    axes[1].set_ylabel("position [mm]")
    axes[1].legend(loc="best")
    axes[2].plot(t, error_mm, color="tab:purple", linewidth=0.8)
    for bound in (-band, band):
        axes[2].axhline(bound, color="tab:green", linestyle=":", linewidth=0.8)
    axes[2].set_ylim(-5 * band, 5 * band)
    axes[2].set_ylabel(f"error y* - y [mm]\n(zoomed, band +-{band:g})")
    axes[3].plot(t, d["current"], color="tab:red", linewidth=0.8)
    axes[3].set_ylabel("current [A]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{run.scenario.name}: {run.controller} controller, plant {run.mismatch.label()}")
    fig.tight_layout()
    save_figure(fig, png, dpi=100)
    plt.close(fig)


def launch_figure(run, png: Path) -> None:
    """A launch: engine and gearbox-input speed, vehicle speed, clutch slip, clutch position and
    reference (rpm, km/h, mm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = run.data
    t = d["time"]
    rpm = 60.0 / (2.0 * 3.141592653589793)
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    axes[0].plot(t, d["engine_speed"] * rpm, color="tab:red", label="engine")
    axes[0].plot(t, (d["engine_speed"] - d["slip_speed"]) * rpm, "--", color="tab:blue",
                 label="gearbox input")
    axes[0].axhline(run.stall_speed * rpm, color="tab:gray", linestyle=":", linewidth=0.8,
                    label="stall speed")
    axes[0].set_ylabel("speed [rpm]")
    axes[0].legend(loc="best")
    axes[1].plot(t, d["vehicle_speed"] * 3.6, color="k")
    axes[1].set_ylabel("vehicle speed [km/h]")
    axes[2].plot(t, d["slip_speed"] * rpm, color="tab:purple")
    axes[2].set_ylabel("clutch slip [rpm]")
    axes[3].plot(t, d["clutch_ref"] * 1e3, "--", color="tab:gray", label="reference")
    axes[3].plot(t, d["position"] * 1e3, color="tab:blue", label="release bearing")
    axes[3].set_ylabel("clutch position [mm]")
    axes[3].set_xlabel("time [s]")
    axes[3].legend(loc="best")
    m = run.metrics
    if m.lockup_time is not None:
        for ax in axes:
            ax.axvline(m.lockup_time, color="tab:green", linestyle=":", linewidth=0.8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    title = f"{run.launch.name}: " + ("engine STALLED" if m.engine_stalled else
                                      f"locked at {m.lockup_time:.2f} s" if m.lockup_time is not None else
                                      "clutch never locked")
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, png, dpi=100)
    plt.close(fig)


def save_figure(fig, path: Path, dpi: int) -> None:
    """`fig.savefig` atomically: into PATH.partial (the format from PATH's suffix), then renamed."""
    with atomic_path(path) as partial:
        fig.savefig(partial, dpi=dpi, format=Path(path).suffix.lstrip(".") or "png")
