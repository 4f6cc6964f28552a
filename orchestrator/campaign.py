"""Campaigns: Monte Carlo samples and/or a full-factorial grid of parameter values, run for one
or more controllers on dask.distributed (see docs/campaigns.md).

Samples are drawn on the client (numpy Generator, PCG64, seeded), so the same seed gives the
same samples and - the runs being deterministic - the same metrics, bit for bit, whatever the
cluster. Each task is one (sample, controller) run: `simulate()` in the worker process, whose
per-process cache extracts each FMU file once; every run makes fresh FMU instances. A Python
error inside a run becomes a 'failed' row; only the death of a worker process makes Dask run a
task again (once, on a LocalCluster started here).

Output folder: samples.csv, summary.csv, summary.md, campaign_*.png, worst_<controller>/ (the
worst sample re-run, a normal run folder), manifest.json.
"""
import copy
import csv
import logging
import math
import os
import re
import signal
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from itertools import product
from pathlib import Path

import numpy as np

from orchestrator.metrics import compute_metrics
from orchestrator.progress import ProgressBar
from orchestrator.scenario import COMPONENTS, ScenarioError
from orchestrator.simulation import RunError, SystemConfigError, package_versions, resolve_scenario, simulate

DISTRIBUTIONS = ("uniform", "normal")
STATUSES = ("ok", "failed", "incomplete")
PRIMARY_METRIC = "max_abs_error_after_settle_deg"  # the "max error" of the plots and the worst case
LOWER_IS_WORSE = {"min_pressure_pa"}  # every other metric: higher is worse
METRIC_KEYS = ("max_abs_error_deg", "max_abs_error_after_settle_deg", "settle_time_s", "rms_error_deg", "iae_deg_s",
               "ise_deg2_s", "itae_deg_s2", "overshoot_deg", "settling_time_s", "control_effort",
               "current_total_variation_per_s", "max_abs_current", "min_pressure_pa", "max_pressure_pa")
_NUMBER = r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*"
_DIST = re.compile(rf"^\s*([a-z_]+)\s*\({_NUMBER},{_NUMBER}\)\s*$")


class CampaignError(ValueError):
    """A campaign definition that cannot be run; the message names the option and the value."""


# ----------------------------------------------------------------------------- definition

@dataclass
class Vary:
    """A random parameter: uniform(a = low, b = high) or normal(a = mean, b = std)."""

    component: str
    name: str
    dist: str
    a: float
    b: float

    @property
    def key(self):
        return f"{self.component}.{self.name}"

    def spec(self):
        return f"{self.key}={self.dist}({self.a!r},{self.b!r})"

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.dist == "uniform":
            return rng.uniform(self.a, self.b, n)
        return rng.normal(self.a, self.b, n)


@dataclass
class GridAxis:
    component: str
    name: str
    values: list

    @property
    def key(self):
        return f"{self.component}.{self.name}"


@dataclass
class CampaignDefinition:
    samples: int = 0  # Monte Carlo samples
    vary: list = field(default_factory=list)  # [Vary]
    grid: list = field(default_factory=list)  # [GridAxis]
    seed: int = 0

    @property
    def keys(self):
        return [v.key for v in self.vary] + [g.key for g in self.grid]

    def grid_points(self):
        return list(product(*[axis.values for axis in self.grid])) if self.grid else [()]

    def size(self) -> int:
        if not (self.vary or self.grid):
            return 0
        return (self.samples if self.vary else 1) * len(self.grid_points())

    def to_dict(self) -> dict:
        return {"monte_carlo_samples": self.samples,
                "vary": [{"parameter": v.key, "distribution": v.dist,
                          **({"low": v.a, "high": v.b} if v.dist == "uniform" else {"mean": v.a, "std": v.b})}
                         for v in self.vary],
                "grid": [{"parameter": g.key, "values": g.values} for g in self.grid],
                "combination": "each Monte Carlo sample with each grid point (full factorial); "
                               "sample id = mc_index * grid_points + grid_index",
                "grid_points": len(self.grid_points()), "total_samples": self.size(),
                "seed": self.seed, "rng": "numpy.random.default_rng(seed) (PCG64); one column per --vary, in order"}


def _split_key(option: str, item: str, key: str):
    comp, dot, name = key.strip().partition(".")
    if not dot or not name:
        raise CampaignError(f"{option} {item!r}: expected component.name=..., e.g. plant.M")
    if comp not in COMPONENTS:
        raise CampaignError(f"{option} {item!r}: unknown component {comp!r} (components: {', '.join(COMPONENTS)})")
    return comp, name.strip()


def parse_vary(items) -> list:
    """['plant.M=uniform(22,33)', 'plant.beta_e=normal(15e9,1.5e9)'] -> [Vary]."""
    out = []
    for item in items or []:
        key, eq, text = item.partition("=")
        if not eq:
            raise CampaignError(f"--vary {item!r}: expected component.name=uniform(low,high) or normal(mean,std)")
        comp, name = _split_key("--vary", item, key)
        match = _DIST.match(text)
        if not match:
            raise CampaignError(f"--vary {item!r}: {text.strip()!r} is not uniform(low,high) or normal(mean,std) "
                                f"with two numbers")
        dist, a, b = match.group(1), float(match.group(2)), float(match.group(3))
        if dist not in DISTRIBUTIONS:
            raise CampaignError(f"--vary {item!r}: unknown distribution {dist!r}; expected uniform(low,high) or normal(mean,std)")
        if not (math.isfinite(a) and math.isfinite(b)):
            raise CampaignError(f"--vary {item!r}: bounds must be finite")
        if dist == "uniform" and not a < b:
            raise CampaignError(f"--vary {item!r}: uniform(low,high) needs low < high, got {a!r} >= {b!r}")
        if dist == "normal" and not b > 0:
            raise CampaignError(f"--vary {item!r}: normal(mean,std) needs std > 0, got {b!r}")
        out.append(Vary(comp, name, dist, a, b))
    return out


def _grid_value(item: str, text: str):
    text = text.strip()
    if not text:
        raise CampaignError(f"--grid {item!r}: empty value")
    if text in ("true", "false"):
        return text == "true"
    deg = re.fullmatch(rf"{_NUMBER}deg\s*", text)
    if deg:
        return float(deg.group(1)) * math.pi / 180.0
    for convert in (int, float):
        try:
            value = convert(text)
        except ValueError:
            continue
        if isinstance(value, float) and not math.isfinite(value):
            raise CampaignError(f"--grid {item!r}: {text!r} is not finite")
        return value
    return text  # a String parameter (e.g. plant.solver); the FMU checks it


def parse_grid(items) -> list:
    """['plant.b1=0,2,4'] -> [GridAxis('plant', 'b1', [0, 2, 4])] (numbers, true/false, '<x>deg', strings)."""
    out = []
    for item in items or []:
        key, eq, text = item.partition("=")
        if not eq:
            raise CampaignError(f"--grid {item!r}: expected component.name=v1,v2,..., e.g. plant.b1=0,2,4")
        comp, name = _split_key("--grid", item, key)
        values = [_grid_value(item, v) for v in text.split(",")]
        if len(set(map(repr, values))) != len(values):
            raise CampaignError(f"--grid {item!r}: repeated value")
        out.append(GridAxis(comp, name, values))
    return out


def make_definition(samples=0, vary=(), grid=(), seed=0, fixed=None) -> CampaignDefinition:
    """Check a campaign definition (vary/grid as parsed lists or as CLI strings)."""
    vary = parse_vary(vary) if vary and isinstance(vary[0], str) else list(vary or [])
    grid = parse_grid(grid) if grid and isinstance(grid[0], str) else list(grid or [])
    if samples < 0:
        raise CampaignError(f"--samples {samples}: must not be negative")
    if vary and samples == 0:
        raise CampaignError("--vary needs --samples N with N > 0 (the number of Monte Carlo samples)")
    if samples and not vary:
        raise CampaignError(f"--samples {samples} without --vary: nothing to sample (give --vary component.name=uniform(lo,hi))")
    if not vary and not grid:
        raise CampaignError("nothing to vary: give --samples N with --vary ..., and/or --grid ...")
    keys = [v.key for v in vary] + [g.key for g in grid]
    for key in keys:
        if keys.count(key) > 1:
            raise CampaignError(f"{key} is varied more than once (--vary/--grid)")
        comp, _, name = key.partition(".")
        if fixed and name in fixed.get(comp, {}):
            raise CampaignError(f"{key} is both varied and fixed with --set")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise CampaignError(f"--seed {seed!r}: must be a non-negative integer")
    return CampaignDefinition(int(samples), vary, grid, int(seed))


def generate_samples(definition: CampaignDefinition) -> list:
    """[(sample id, {component: {name: value}}, {'comp.name': value})], on the client, seeded."""
    rng = np.random.default_rng(definition.seed)
    n_mc = definition.samples if definition.vary else 1
    columns = [v.draw(rng, n_mc) for v in definition.vary]
    points = definition.grid_points()
    out = []
    for i in range(n_mc):
        for j, point in enumerate(points):
            flat = {v.key: float(col[i]) for v, col in zip(definition.vary, columns)}
            flat.update({g.key: value for g, value in zip(definition.grid, point)})
            overrides = {}
            for key, value in flat.items():
                comp, _, name = key.partition(".")
                overrides.setdefault(comp, {})[name] = value
            out.append((i * len(points) + j, overrides, flat))
    return out


# ----------------------------------------------------------------------------- one task

class _ThreadRecords(logging.Handler):
    """Collects FMU log records of warning level and above emitted by this thread."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.thread = threading.get_ident()
        self.messages = []

    def emit(self, record):
        if record.thread == self.thread:
            self.messages.append(record.getMessage())


def _non_finite(result) -> str:
    bad = [name for name in result.dtype.names if result.dtype[name].kind == "f" and not np.all(np.isfinite(result[name]))]
    if not bad:
        return ""
    first = min(int(np.argmax(~np.isfinite(result[name]))) for name in bad)
    return f"non-finite values (NaN/inf) in {', '.join(bad[:4])}{' ...' if len(bad) > 4 else ''} from t = {result['time'][first]:.6g} s"


def run_sample(scenario, fmus: dict, overrides: dict, expected_sha: dict = None, keep_result: bool = False) -> dict:
    """One (sample, controller) run -> a row dict; never raises for a failure of the run itself.
    keep_result: also return the SimulationRun as row['_run'] (the client's re-run of the worst case).

    Runs in a Dask worker; simulate() reuses the FMUs extracted in this process.
    """
    from orchestrator import system

    handler = _ThreadRecords()
    fmu_logger = logging.getLogger("hydroarm.fmu")
    fmu_logger.addHandler(handler)
    propagate, fmu_logger.propagate = fmu_logger.propagate, False
    row = {"status": "ok", "error": "", "warnings": ""}
    metrics = {}
    started = time.perf_counter()
    try:
        run = simulate(copy.deepcopy(scenario), fmus=fmus, overrides=overrides)
        if expected_sha:
            for comp, sha in expected_sha.items():
                if run.fmus[comp]["sha256"] != sha:
                    raise RunError(f"{comp}: {run.fmus[comp]['path']} on this worker is not the client's file "
                                   f"(sha256 {run.fmus[comp]['sha256'][:12]} != {sha[:12]})")
        if len(run.result) > 1:
            with np.errstate(all="ignore"):
                metrics = compute_metrics(run.result, run.scenario.settle_time)
        bad = _non_finite(run.result)
        if not run.complete:
            row.update(status="incomplete", error=run.message)
        elif bad:
            row.update(status="failed", error=bad)
        else:
            nan_metrics = [k for k, v in metrics.items() if isinstance(v, float) and math.isnan(v)
                           and not (k == "max_abs_error_after_settle_deg" and scenario.settle_time >= scenario.stop_time)]
            if nan_metrics:
                row.update(status="failed", error=f"NaN metrics: {', '.join(nan_metrics)}")
        if keep_result:
            row["_run"] = run
    except (ScenarioError, SystemConfigError, RunError) as error:
        row.update(status="failed", error=str(error))
    except Exception as error:  # any other failure of the FMU or the master is this sample's, not the campaign's
        row.update(status="failed", error=f"{type(error).__name__}: {error}")
    finally:
        fmu_logger.removeHandler(handler)
        fmu_logger.propagate = propagate
    row["warnings"] = " | ".join(dict.fromkeys(m.strip() for m in handler.messages))[:500]
    row.update({k: metrics.get(k) for k in METRIC_KEYS})
    row["_elapsed_s"] = time.perf_counter() - started
    row["_pid"] = os.getpid()
    row["_extracted"] = len(system._EXTRACTED)
    return row


# ----------------------------------------------------------------------------- outputs

def _cell(value):
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)  # shortest round-trip: bit-for-bit in the file
    return str(value)


def _sort_key(row, controller_order):
    return row["sample"], controller_order.index(row["controller"])


class SamplesFile:
    """samples.csv, appended as rows arrive (a hard kill keeps them) and rewritten sorted at the end."""

    def __init__(self, path: Path, parameter_keys):
        self.path = Path(path)
        self.header = ["sample", "controller", *parameter_keys, *METRIC_KEYS, "status", "error", "warnings"]
        self.handle = open(self.path, "w", newline="")
        self.writer = csv.writer(self.handle)
        self.writer.writerow(self.header)
        self.handle.flush()

    def append(self, row):
        self.writer.writerow([_cell(row.get(h)) for h in self.header])
        self.handle.flush()

    def rewrite(self, rows):
        self.handle.close()
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(self.header)
            for row in rows:
                writer.writerow([_cell(row.get(h)) for h in self.header])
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


def _fmt(value):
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
            writer.writerow([_cell(entry[c]) for c in SUMMARY_COLUMNS])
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
            lines.append(f"| {e['metric']}{note} | " + " | ".join(_fmt(e[c]) for c in ("mean", "std", "p5", "p50", "p95", "worst", "worst_sample")) + " |")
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


# ----------------------------------------------------------------------------- the campaign

@dataclass
class CampaignResult:
    out_dir: Path
    rows: list  # sorted by (sample, controller), with the private _pid/_elapsed_s/_extracted fields
    summary: list
    manifest: dict
    interrupted: bool = False


class CampaignProgress(ProgressBar):
    """ProgressBar with done / total, failed and the rate; a plain line every 10 % when not on a terminal."""

    def __init__(self, label, total, stream=None, enabled=True):
        super().__init__(label, delay_s=0.5, stream=stream, enabled=enabled)
        self.total = total
        self.plain = enabled and not self.enabled and stream is not None
        self.next_plain = 0.1

    def update(self, done, failed):
        extra = f"{done}/{self.total} done, {failed} failed"
        self(done, self.total, extra)
        if self.plain and self.total and done / self.total >= self.next_plain - 1e-12:
            rate = done / max(time.monotonic() - self.started, 1e-9)
            self.stream.write(f"{self.label}: {extra}, {rate:.2f}/s\n")
            self.stream.flush()
            self.next_plain += 0.1


def _controller_labels(controllers):
    labels = []
    for path in controllers:
        label = Path(path).stem
        base, k = label, 2
        while label in labels:
            label, k = f"{base}_{k}", k + 1
        labels.append(label)
    return labels


def _fmu_record(path: Path) -> dict:
    from orchestrator.system import Component

    c = Component.load("x", path)
    return {"path": str(Path(path).resolve()), "sha256": c.sha256, "guid": c.model_description.guid,
            "modelIdentifier": c.model_description.coSimulation.modelIdentifier}


def _check_names(scenario, fmus, definition, fixed):
    """Every varied or fixed name must be a parameter/input of its FMU (fails before the cluster starts)."""
    from orchestrator.system import Component

    loaded = {}
    for key in definition.keys + [f"{c}.{n}" for c, names in (fixed or {}).items() for n in names]:
        comp, _, name = key.partition(".")
        paths = fmus["controller"] if comp == "controller" else [fmus[comp]]
        for path in paths:
            c = loaded.setdefault(str(path), Component.load(comp, path))
            var = c.variable(name, "parameter or input")
            if var.causality not in ("parameter", "input"):
                raise SystemConfigError(f"{key} is an {var.causality} of {Path(path).name}, not a parameter: it cannot be varied")


def start_cluster(scheduler=None, workers=None):
    """(client, cluster or None, description): an existing scheduler, else a LocalCluster of
    worker processes (one thread each); a task whose worker dies is run once more, then failed."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        if workers:
            raise CampaignError("--workers applies to the LocalCluster; with --scheduler the cluster is as it is")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as error:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect ({error})") from None
        info = client.scheduler_info()
        return client, None, {"kind": "external", "scheduler": scheduler, "workers": len(info.get("workers", {}))}
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise CampaignError(f"--workers {n}: must be at least 1")
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
    client = Client(cluster)
    return client, cluster, {"kind": "LocalCluster", "workers": n, "threads_per_worker": 1,
                             "scheduler": cluster.scheduler_address, "allowed_failures": 1}


def run_campaign(scenario, controllers, definition: CampaignDefinition, out_dir, fixed=None, stop_time=None,
                 plant=None, trajectory=None, fmu_dir=None, algorithm=None, scheduler=None, workers=None,
                 progress_stream=None, rerun_worst=True) -> CampaignResult:
    """Run every sample of `definition` for every controller FMU; write and return the results."""
    if not controllers:
        raise CampaignError("give at least one --controller FMU")
    sc = resolve_scenario(scenario, {"plant": plant, "trajectory": trajectory}, fixed, algorithm, stop_time, fmu_dir)
    for comp in COMPONENTS:
        sc.fmus[comp] = Path(sc.fmus[comp]).resolve()
    controllers = [Path(c).resolve() for c in controllers]
    for path in controllers:
        if not path.is_file():
            raise SystemConfigError(f"controller FMU not found: {path}")
    labels = _controller_labels(controllers)
    fmus_all = {"trajectory": sc.fmus["trajectory"], "plant": sc.fmus["plant"], "controller": controllers}
    _check_names(sc, fmus_all, definition, fixed)
    fmu_records = {label: {comp: _fmu_record(sc.fmus[comp] if comp != "controller" else path) for comp in COMPONENTS}
                   for label, path in zip(labels, controllers)}
    samples = generate_samples(definition)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in ["samples.csv", "summary.csv", "summary.md", "manifest.json", "INTERRUPTED"] + \
            [p.name for p in out_dir.glob("campaign_*.png")]:
        (out_dir / stale).unlink(missing_ok=True)

    total = len(samples) * len(controllers)
    rows, futures = [], {}
    interrupted = False
    client = cluster = None
    cluster_info = {}
    import distributed  # noqa: F401  (its import sets the 'distributed' log level; quieten it after)

    quiet = [(name, logging.getLogger(name).level) for name in ("distributed", "tornado")]
    if not logging.getLogger().isEnabledFor(logging.INFO):  # hydroarm -v shows the cluster's messages
        for name, _ in quiet:
            logging.getLogger(name).setLevel(logging.ERROR)
    samples_file = SamplesFile(out_dir / "samples.csv", definition.keys)
    bar = CampaignProgress("sweep", total, stream=progress_stream)
    t0 = time.monotonic()
    t_submit = t_done = None
    cluster = None
    try:
        from distributed import as_completed

        client, cluster, cluster_info = start_cluster(scheduler, workers)
        t_submit = bar.started = time.monotonic()
        scenario_future = client.scatter(sc, broadcast=True)
        for sample_id, overrides, flat in samples:
            for label, path in zip(labels, controllers):
                sha = {comp: fmu_records[label][comp]["sha256"] for comp in COMPONENTS}
                future = client.submit(run_sample, scenario_future, {"controller": str(path), "plant": str(sc.fmus["plant"]),
                                                                     "trajectory": str(sc.fmus["trajectory"])},
                                       overrides, sha, pure=False, retries=1, key=f"sample-{sample_id}-{label}-{os.urandom(4).hex()}")
                futures[future] = {"sample": sample_id, "controller": label, **flat}
        failed = 0
        for future in as_completed(list(futures)):
            base = futures.pop(future)
            try:
                row = future.result()
            except Exception as error:  # KilledWorker (the worker died twice) or a task that could not run
                row = {"status": "failed", "error": f"{type(error).__name__}: {error}",
                       **{k: None for k in METRIC_KEYS}}
            row.update(base)
            rows.append(row)
            failed += row["status"] != "ok"
            samples_file.append(row)
            bar.update(len(rows), failed)
        t_done = time.monotonic()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        # Clean up and write what finished even if Ctrl-C is pressed again meanwhile.
        sigint = _ignore_sigint()
        try:
            t_done = t_done or time.monotonic()
            steps = []
            if client is not None:
                steps += [lambda: futures and client.cancel(list(futures), force=True), lambda: client.close(timeout=10)]
            if cluster is not None:
                steps.append(lambda: cluster.close(timeout=20))
            for step in steps:
                try:
                    step()
                except BaseException as error:  # noqa: BLE001 - a dying cluster must not lose the rows
                    logging.getLogger("hydroarm.campaign").debug("cluster cleanup: %r", error)
            for name, level in quiet:
                logging.getLogger(name).setLevel(level)
            rows.sort(key=lambda r: _sort_key(r, labels))
            samples_file.rewrite(rows)
        finally:
            _restore_sigint(sigint)
    if interrupted:
        sigint = _ignore_sigint()
        try:
            return _finish(out_dir, sc, fixed, labels, controllers, fmu_records, definition, samples, rows, total,
                           cluster_info, t0, t_submit, t_done, True, False)
        finally:
            _restore_sigint(sigint)
    return _finish(out_dir, sc, fixed, labels, controllers, fmu_records, definition, samples, rows, total,
                   cluster_info, t0, t_submit, t_done, False, rerun_worst)


def _ignore_sigint():
    if threading.current_thread() is threading.main_thread():
        return signal.signal(signal.SIGINT, signal.SIG_IGN)
    return None


def _restore_sigint(previous):
    if previous is not None:
        signal.signal(signal.SIGINT, previous)


def _finish(out_dir, sc, fixed, labels, controllers, fmu_records, definition, samples, rows, total, cluster_info,
            t0, t_submit, t_done, interrupted, rerun_worst):
    """Summary, worst-case re-runs, plots and manifest; raises KeyboardInterrupt at the end if interrupted."""
    if interrupted:
        (out_dir / "INTERRUPTED").write_text(f"interrupted after {len(rows)} of {total} runs; samples.csv has those\n")

    summary = summarize(rows, labels)
    write_summary(summary, out_dir)
    worst_runs, worst_info = {}, {}
    if rerun_worst:
        from orchestrator.results import write_run_folder

        for label, path in zip(labels, controllers):
            entry = next(e for e in summary if e["controller"] == label and e["metric"] == PRIMARY_METRIC)
            if entry["worst_sample"] is None:
                continue
            overrides = next(s[1] for s in samples if s[0] == entry["worst_sample"])
            row = run_sample(sc, {"controller": str(path)}, overrides, keep_result=True)
            if "_run" not in row:
                worst_info[label] = {"sample": entry["worst_sample"], "error": row["error"]}
                continue
            run = row["_run"]
            metrics = {k: row[k] for k in METRIC_KEYS}
            write_run_folder(run, metrics, out_dir / f"worst_{label}")
            worst_runs[f"{label} (sample {entry['worst_sample']})"] = run.result
            worst_info[label] = {"sample": entry["worst_sample"], PRIMARY_METRIC: metrics[PRIMARY_METRIC],
                                 "same_as_campaign": metrics[PRIMARY_METRIC] == entry["worst"],
                                 "folder": f"worst_{label}"}
    plots = plot_campaign(rows, labels, definition.keys, out_dir, worst_runs=worst_runs)

    compute_s = (t_done - t_submit) if t_submit else 0.0
    manifest = {
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "kind": "campaign",
        "interrupted": interrupted,
        "scenario": sc.to_dict(),
        "fixed_overrides": fixed or {},
        "controllers": labels,
        "fmus": fmu_records,
        "sweep": definition.to_dict(),
        "seed": definition.seed,
        "runs": {"total": total, "done": len(rows), **{s: sum(r["status"] == s for r in rows) for s in STATUSES}},
        "cluster": cluster_info,
        "timing": {"wall_s": time.monotonic() - t0, "compute_s": compute_s,
                   "runs_per_s": len(rows) / compute_s if compute_s > 0 else None,
                   "mean_run_s": float(np.mean([r["_elapsed_s"] for r in rows if "_elapsed_s" in r])) if rows else None,
                   "worker_processes_used": len({r["_pid"] for r in rows if "_pid" in r})},
        "worst": worst_info,
        "plots": [p.name for p in plots],
        "versions": package_versions(),
    }
    from orchestrator.results import write_json

    write_json(out_dir / "manifest.json", manifest)
    result = CampaignResult(out_dir, rows, summary, manifest, interrupted)
    if interrupted:
        raise KeyboardInterrupt
    return result


def run_sweep_command(args):
    """`hydroarm sweep ...` (see orchestrator/cli.py)."""
    import sys

    from orchestrator.cli import CliError, parse_sets

    fixed = parse_sets(args.set)
    try:
        definition = make_definition(args.samples, args.vary or [], args.grid or [], args.seed, fixed)
        if args.workers is not None and args.workers < 1:
            raise CampaignError(f"--workers {args.workers}: must be at least 1")
        result = run_campaign(args.scenario, args.controller, definition, args.out, fixed=fixed,
                              stop_time=args.stop_time, plant=args.plant, fmu_dir=args.fmu_dir, algorithm=args.algorithm,
                              scheduler=args.scheduler, workers=args.workers, progress_stream=sys.stderr)
    except CampaignError as error:
        raise CliError(str(error)) from None
    runs = result.manifest["runs"]
    timing = result.manifest["timing"]
    print(f"campaign folder: {result.out_dir}")
    print(f"  {runs['done']} runs: {runs['ok']} ok, {runs['failed']} failed, {runs['incomplete']} incomplete; "
          f"{timing['runs_per_s'] or 0:.2f} runs/s on {result.manifest['cluster'].get('workers')} worker(s)")
    for e in result.summary:
        if e["metric"] == PRIMARY_METRIC:
            print(f"  {e['controller']:28s} {PRIMARY_METRIC}: p50 {_fmt(e['p50'])}  p95 {_fmt(e['p95'])}  worst {_fmt(e['worst'])} (sample {e['worst_sample']})")
    if runs["failed"] or runs["incomplete"]:
        print(f"  failed/incomplete samples are listed in {result.out_dir / 'samples.csv'} with their errors")


__all__ = ["run_campaign", "run_sweep_command", "make_definition", "generate_samples", "parse_vary", "parse_grid",
           "run_sample", "summarize", "CampaignDefinition", "CampaignError", "CampaignResult"]
