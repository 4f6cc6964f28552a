"""Figures of a run, after the seed paper's figs. 4-11: tracking, tracking error, sliding
function s and control input (angles in degrees, axes labelled with units)."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

FIGURES = ("tracking", "tracking_error", "sliding_function", "control_input", "pressures")


def _series(result, name, scale=1.0):
    return np.asarray(result[name]) * scale if name in result.dtype.names else None


def plot_runs(runs: dict, out_dir, title: str = "") -> list:
    """One PNG per figure, every run of `runs` ({label: result array}) overlaid; returns the paths."""
    deg = 180.0 / np.pi
    paths = []
    specs = {
        "tracking": ("Position tracking", "arm angle [deg]", lambda r: _series(r, "plant.theta", deg)),
        "tracking_error": ("Position tracking error", "theta - theta_ref [deg]",
                           lambda r: (np.asarray(r["plant.theta"]) - np.asarray(r["trajectory.theta_ref"])) * deg),
        "sliding_function": ("Switching function s(x, t)", "s [-]", lambda r: _series(r, "controller.s")),
        "control_input": ("Control input", "valve current i_valve [mA]", lambda r: _series(r, "controller.i_valve")),
        "pressures": ("Chamber pressures", "pressure [MPa]", None),
    }
    for name in FIGURES:
        label, ylabel, getter = specs[name]
        fig, ax = plt.subplots(figsize=(7.0, 3.8))
        drawn = False
        for run_label, result in runs.items():
            t = result["time"]
            if name == "pressures":
                for p in ("plant.p1", "plant.p2"):
                    ax.plot(t, np.asarray(result[p]) / 1e6, label=f"{run_label} {p.split('.')[1]}")
                drawn = True
                continue
            y = getter(result)
            if y is None:
                continue
            ax.plot(t, y, label=run_label)
            drawn = True
        if name == "tracking" and runs:
            first = next(iter(runs.values()))
            ax.plot(first["time"], np.asarray(first["trajectory.theta_ref"]) * deg, "k--", linewidth=1.0, label="reference")
        if not drawn:
            plt.close(fig)
            continue
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{label}{' - ' + title if title else ''}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = f"{out_dir}/{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
