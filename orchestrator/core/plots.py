"""Figures of a run, after the seed paper's figs. 4-11: tracking, tracking error, sliding
function s and control input (angles in degrees, axes labelled with units).

The tracking error has a second panel from the settle time on, at the scale of the paper's
figs. 5 and 9: the arm starts 7.5 deg (sine) or 15 deg (step) off the reference, and on the
whole-run panel the error that remains (thousandths of a degree) is a flat line."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from orchestrator.core.metrics import SETTLING_BAND_DEG  # noqa: E402

FIGURES = ("tracking", "tracking_error", "sliding_function", "control_input", "pressures")


def _series(result, name, scale=1.0):
    return np.asarray(result[name]) * scale if name in result.dtype.names else None


def tracking_error_deg(result):
    return (np.asarray(result["plant.theta"]) - np.asarray(result["trajectory.theta_ref"])) * (180.0 / np.pi)


def after_settle_scale_deg(runs: dict, settle_time_s: float):
    """Half-height of the after-settle panel in deg: 1.15 x the largest |error| from settle_time_s
    on over the runs, so that an error far inside the paper's band is still seen (the band is then
    beyond the axis, and its legend entry says so); the band itself if nothing remains; None if no
    run reaches settle_time_s."""
    remaining = [np.abs(tracking_error_deg(r)[np.asarray(r["time"]) >= settle_time_s]) for r in runs.values()]
    remaining = [e[np.isfinite(e)] for e in remaining]
    if not any(len(e) for e in remaining):
        return None
    largest = max(float(e.max()) for e in remaining if len(e))
    return 1.15 * (largest if largest > 0.0 else SETTLING_BAND_DEG)


def _draw_after_settle(ax, runs: dict, settle_time_s: float, half_height_deg: float) -> None:
    """The tracking error from settle_time_s on, at the scale of what remains, with the paper's band."""
    band = SETTLING_BAND_DEG
    ax.axhspan(-band, band, color="tab:green", alpha=0.10, linewidth=0)
    for edge in (-band, band):
        ax.axhline(edge, color="tab:green", linestyle="--", linewidth=1.0)
    beyond = " (beyond this scale)" if half_height_deg < band else ""
    ax.plot([], [], color="tab:green", linestyle="--", linewidth=1.0, label=f"paper's band \u00b1{band:g}\u00b0{beyond}")
    for run_label, result in runs.items():
        t = np.asarray(result["time"])
        after = t >= settle_time_s
        e = tracking_error_deg(result)[after]
        worst = float(np.nanmax(np.abs(e))) if len(e) else float("nan")
        ax.plot(t[after], e, linewidth=1.0, label=f"{run_label} (max |e| {worst:.3g}\u00b0)")
    ax.set_ylim(-half_height_deg, half_height_deg)
    ax.set_xlim(left=settle_time_s)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("theta - theta_ref [deg]")
    ax.set_title(f"From settle_time = {settle_time_s:g} s on, scaled to the error that remains", fontsize=10)
    ax.grid(True, alpha=0.3)
    # Below the axes: inside, the legend would hide the band's edge or the error itself.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)


def plot_runs(runs: dict, out_dir, title: str = "", settle_time_s: float = None) -> list:
    """One PNG per figure, every run of `runs` ({label: result array}) overlaid; returns the paths.

    settle_time_s: the scenario's settle time; the tracking-error figure then gets a second
    panel from it on (see the module docstring)."""
    deg = 180.0 / np.pi
    paths = []
    specs = {
        "tracking": ("Position tracking", "arm angle [deg]", lambda r: _series(r, "plant.theta", deg)),
        "tracking_error": ("Position tracking error", "theta - theta_ref [deg]", tracking_error_deg),
        "sliding_function": ("Switching function s(x, t)", "s [-]", lambda r: _series(r, "controller.s")),
        "control_input": ("Control input", "valve current i_valve [mA]", lambda r: _series(r, "controller.i_valve")),
        "pressures": ("Chamber pressures", "pressure [MPa]", None),
    }
    for name in FIGURES:
        label, ylabel, getter = specs[name]
        zoom = after_settle_scale_deg(runs, settle_time_s) if name == "tracking_error" and settle_time_s is not None else None
        if zoom is None:
            fig, ax = plt.subplots(figsize=(7.0, 3.8))
        else:
            fig, (ax, zoomed) = plt.subplots(2, 1, figsize=(7.0, 6.4), height_ratios=(1.0, 1.4))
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
        if zoom is not None:
            ax.axvspan(settle_time_s, ax.get_xlim()[1], color="0.5", alpha=0.08, linewidth=0)
            ax.axvline(settle_time_s, color="0.4", linestyle=":", linewidth=1.0)
            _draw_after_settle(zoomed, runs, settle_time_s, zoom)
        fig.tight_layout()
        path = f"{out_dir}/{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
