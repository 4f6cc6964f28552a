"""Campaign outputs: samples.csv (written as rows arrive), the per-controller summary table
(markdown and CSV) and the campaign figures."""
import csv
import math
import os
import time
from pathlib import Path

import numpy as np

from orchestrator.campaigns.sampling import CampaignError
from orchestrator.core.metrics import METRIC_KEYS

STATUSES = ("ok", "failed", "incomplete")
PRIMARY_METRIC = "max_abs_error_after_settle_deg"  # the "max error" of the plots and the worst case
LOWER_IS_WORSE = {"min_pressure_pa"}  # every other metric: higher is worse


def csv_cell(value):
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)  # shortest round-trip: bit-for-bit in the file
    # one physical line per row, so that a line cut short by a killed client is recognisable
    return str(value).replace("\r", " ").replace("\n", " ")


def row_order_key(row, controller_order):
    return row["sample"], controller_order.index(row["controller"])


class SamplesFile:
    """samples.csv, one line per row: appended as each run finishes (flushed at once, so a killed
    client keeps every finished row; fsynced at most once a second, so a machine crash loses at
    most that second) and rewritten sorted at the end.

    keep_rows: a resumed campaign's file is kept; a last line without its newline (a write cut
    by the kill) is cut off, and the rows before it are in `kept` (dicts of strings)."""

    FSYNC_INTERVAL_S = 1.0

    @staticmethod
    def columns(parameter_keys) -> list:
        return ["sample", "controller", *parameter_keys, *METRIC_KEYS, "status", "error", "warnings"]

    def __init__(self, path: Path, parameter_keys, keep_rows=False):
        self.path = Path(path)
        self.header = self.columns(parameter_keys)
        self.kept = self._read_kept() if keep_rows and self.path.is_file() else None
        if self.kept is not None:
            self.handle = open(self.path, "a", newline="")
        else:  # a new file, or one killed before its header line was complete
            self.kept = []
            self.handle = open(self.path, "w", newline="")
            csv.writer(self.handle).writerow(self.header)
        self.writer = csv.writer(self.handle)
        self.handle.flush()
        self.synced = 0.0

    def _read_kept(self):
        data = self.path.read_bytes()
        whole = data[: data.rfind(b"\n") + 1]
        if len(whole) != len(data):
            os.truncate(self.path, len(whole))
        lines = whole.decode("utf-8").splitlines()
        if not lines:
            return None
        header = next(csv.reader(lines[:1]), [])
        if header != self.header:
            raise CampaignError(f"{self.path}: its columns ({', '.join(header) or 'none'}) are not this campaign's "
                             f"({', '.join(self.header)})")
        return [dict(zip(self.header, cells)) for cells in csv.reader(lines[1:]) if len(cells) == len(self.header)]

    def append(self, row):
        self.writer.writerow([csv_cell(row.get(h)) for h in self.header])
        self.handle.flush()
        now = time.monotonic()
        if now - self.synced >= self.FSYNC_INTERVAL_S:
            os.fsync(self.handle.fileno())
            self.synced = now

    def rewrite(self, rows):
        self.handle.close()
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(self.header)
            for row in rows:
                writer.writerow([csv_cell(row.get(h)) for h in self.header])
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, self.path)


def read_samples(path) -> list:
    """samples.csv -> list of dicts (numbers as floats, empty as None)."""
    rows = []
    with open(path, newline="") as handle:
        for raw in csv.DictReader(handle):
            row = {}
            for key, text in raw.items():
                if key in ("controller", "status", "error", "warnings"):
                    row[key] = text
                elif text == "":
                    row[key] = None
                else:
                    try:
                        row[key] = int(text) if key == "sample" else float(text)
                    except ValueError:
                        row[key] = text
            rows.append(row)
    return rows


def summarize(rows, controllers) -> list:
    """Per controller and metric: n ok, mean, std (ddof 1), p5, p50, p95 and the worst case
    over the 'ok' samples; settling_time_s: statistics over the samples that settle."""
    out = []
    for controller in controllers:
        mine = [r for r in rows if r["controller"] == controller]
        ok = [r for r in mine if r["status"] == "ok"]
        for key in METRIC_KEYS:
            pairs = [(r[key], r["sample"]) for r in ok if r.get(key) is not None and math.isfinite(r[key])]
            never = sum(1 for r in ok if r.get(key) is None) if key == "settling_time_s" else 0
            entry = {"controller": controller, "metric": key, "n_ok": len(ok),
                     "n_failed": sum(r["status"] == "failed" for r in mine),
                     "n_incomplete": sum(r["status"] == "incomplete" for r in mine), "n_never": never}
            if pairs:
                v = np.array([p[0] for p in pairs])
                pick = (np.argmin if key in LOWER_IS_WORSE else np.argmax)(v)
                entry.update(mean=float(np.mean(v)), std=float(np.std(v, ddof=1)) if len(v) > 1 else 0.0,
                             p5=float(np.percentile(v, 5)), p50=float(np.percentile(v, 50)),
                             p95=float(np.percentile(v, 95)), worst=float(v[pick]), worst_sample=int(pairs[pick][1]))
            else:
                entry.update(mean=None, std=None, p5=None, p50=None, p95=None, worst=None, worst_sample=None)
            if never:
                entry.update(worst=math.inf, worst_sample=next(r["sample"] for r in ok if r.get(key) is None))
            out.append(entry)
    return out


SUMMARY_COLUMNS = ("controller", "metric", "n_ok", "n_failed", "n_incomplete", "n_never", "mean", "std", "p5", "p50",
                   "p95", "worst", "worst_sample")


def format_cell(value):
    if value is None:
        return "-"
    if isinstance(value, float):
        return "never" if math.isinf(value) else f"{value:.4g}"
    return str(value)


def write_summary(summary, out_dir: Path) -> str:
    with open(out_dir / "summary.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(SUMMARY_COLUMNS)
        for entry in summary:
            writer.writerow([csv_cell(entry[c]) for c in SUMMARY_COLUMNS])
    lines = []
    for controller in dict.fromkeys(e["controller"] for e in summary):
        mine = [e for e in summary if e["controller"] == controller]
        first = mine[0]
        lines += [f"### {controller}", "",
                  f"{first['n_ok']} ok, {first['n_failed']} failed, {first['n_incomplete']} incomplete "
                  "(statistics over the ok samples; std with ddof = 1)", "",
                  "| metric | mean | std | p5 | p50 | p95 | worst | worst sample |", "|---|---|---|---|---|---|---|---|"]
        for e in mine:
            note = f" ({e['n_never']} never settle)" if e["n_never"] else ""
            lines.append(f"| {e['metric']}{note} | " + " | ".join(format_cell(e[c]) for c in ("mean", "std", "p5", "p50", "p95", "worst", "worst_sample")) + " |")
        lines.append("")
    text = "\n".join(lines)
    (out_dir / "summary.md").write_text(text)
    return text


def plot_campaign(rows, controllers, parameter_keys, out_dir: Path, metric=PRIMARY_METRIC, worst_runs=None) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    ok = {c: [r for r in rows if r["controller"] == c and r["status"] == "ok" and r.get(metric) is not None] for c in controllers}
    positive = all(r[metric] > 0 for rs in ok.values() for r in rs)
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    data = [[r[metric] for r in ok[c]] or [math.nan] for c in controllers]
    ax.boxplot(data, whis=(5, 95), showmeans=True)
    ax.set_xticks(range(1, len(controllers) + 1), [f"{c}\n(n = {len(ok[c])})" for c in controllers])
    for k, values in enumerate(data, start=1):
        jitter = np.random.default_rng(k).uniform(-0.12, 0.12, len(values))
        ax.plot(k + jitter, values, ".", alpha=0.35, markersize=4)
    if positive and any(ok.values()):
        ax.set_yscale("log")
    ax.set_ylabel(f"{metric} [deg]")
    ax.set_title("Distribution over the samples (whiskers 5-95 %, triangle = mean)")
    ax.grid(True, alpha=0.3, which="both")
    fig.tight_layout()
    paths.append(out_dir / "campaign_max_error.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    if parameter_keys:
        n = len(parameter_keys)
        cols = min(n, 2)
        fig, axes = plt.subplots((n + cols - 1) // cols, cols, figsize=(5.2 * cols, 3.4 * ((n + cols - 1) // cols)), squeeze=False)
        for ax, key in zip(axes.flat, parameter_keys):
            for c in controllers:
                xs = [r[key] for r in ok[c] if isinstance(r.get(key), (int, float)) and not isinstance(r.get(key), bool)]
                ys = [r[metric] for r in ok[c] if isinstance(r.get(key), (int, float)) and not isinstance(r.get(key), bool)]
                ax.plot(xs, ys, ".", alpha=0.6, label=c)
            if positive and any(ok.values()):
                ax.set_yscale("log")
            ax.set_xlabel(key)
            ax.set_ylabel(f"{metric} [deg]", fontsize=8)
            ax.grid(True, alpha=0.3, which="both")
            ax.legend(fontsize=7)
        for ax in list(axes.flat)[n:]:
            ax.set_visible(False)
        fig.suptitle(f"{metric} against each varied parameter")
        fig.tight_layout()
        paths.append(out_dir / "campaign_scatter.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    if worst_runs:
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.0, 5.5), sharex=True)
        for label, result in worst_runs.items():
            e = np.degrees(np.asarray(result["plant.theta"]) - np.asarray(result["trajectory.theta_ref"]))
            ax1.plot(result["time"], e, label=label, linewidth=0.9)
            ax2.plot(result["time"], result["controller.i_valve"], label=label, linewidth=0.9)
        ax1.set_ylabel("theta - theta_ref [deg]")
        ax1.set_title("Worst sample of each controller (re-run)")
        ymax = max(max(abs(r[metric]) for r in ok[c]) if ok[c] else 0.0 for c in controllers)
        if ymax > 0:
            ax1.set_ylim(-4 * ymax, 4 * ymax)  # the after-settle band; the initial error goes off scale
        ax2.set_ylabel("i_valve [mA]")
        ax2.set_xlabel("time [s]")
        for ax in (ax1, ax2):
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        fig.tight_layout()
        paths.append(out_dir / "campaign_worst.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths
