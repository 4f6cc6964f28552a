"""The robustness study of docs/campaigns.md and the campaign throughput with 1 and 2 workers.

Study: the SMC against the PID, the plant uncertain (payload M, bulk modulus beta_e, friction
b1/b2) and the external torque step of scenarios/sine_disturbance.toml varied in magnitude,
the controllers nominal; 10 s runs.

    python -m bench.campaign_study                    # both parts, figures into docs/img/
    python -m bench.campaign_study --part throughput  # only the 1- against 2-worker measurement
    python -m bench.campaign_study --samples 20 --throughput-samples 8 --no-docs   # a quick look

Builds its own copy of the FMUs (a rebuild of fmus/ meanwhile cannot mix files), runs the
campaigns through orchestrator.campaigns.campaign.run_campaign on LocalClusters it starts,
writes study.json (every number quoted in the doc), study.md (the doc's tables, generated) and
campaign_error_cdf.png, and (unless --no-docs) copies the figures to docs/img/ and replaces the
generated blocks of docs/campaigns.md (between their markers) by the new tables. The reading of the numbers in the
doc is written by hand: check it against the new tables.

Throughput: the same campaign on 1 and on 2 worker processes, alternated `--rounds` times in
this one run, with the load average before and after each, because the machine is shared.
"""
import argparse
import json
import os
import re
import shutil
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SCENARIO = "scenarios/sine_disturbance.toml"
VARY = ["plant.M=uniform(22,33)",                 # payload: nominal 22 kg up to +50 %
        "plant.beta_e=normal(15e9,1.5e9)",        # bulk modulus: the paper's 15e9 Pa, 10 % std
        "plant.b1=uniform(1,6)",                  # Coulomb friction torque: nominal 2 N.m, x0.5 .. x3
        "plant.b2=uniform(1.5,9)",                # viscous friction: nominal 3 N.m.s/rad, x0.5 .. x3
        "disturbance.magnitude=uniform(0,400)"]   # torque step at t = 5 s: the scenario's 200 N.m x0 .. x2
SEED = 2024
BAND_DEG = 0.02  # the paper's claimed tracking band
STUDY_FIGURES = ("campaign_scatter.png", "campaign_error_cdf.png", "campaign_max_error.png", "campaign_worst.png")


def _load():
    return round(os.getloadavg()[0], 2)


def run_study(args, common, out):
    from orchestrator.campaigns.campaign import run_campaign
    from orchestrator.campaigns.campaign_report import PRIMARY_METRIC
    from orchestrator.campaigns.sampling import make_definition

    study = {"scenario": SCENARIO, "vary": VARY, "seed": SEED, "samples": args.samples, "load_before": _load()}
    t = time.monotonic()
    result = run_campaign(REPO / SCENARIO, common["controllers"], make_definition(args.samples, VARY, [], SEED),
                          out / "study", workers=2, fmu_dir=common["fmu_dir"], progress_stream=sys.stderr)
    study.update(wall_s=time.monotonic() - t, load_after=_load(), timing=result.manifest["timing"],
                 runs=result.manifest["runs"], worst=result.manifest["worst"])
    study["summary"] = {e["controller"]: {} for e in result.summary}
    for e in result.summary:
        study["summary"][e["controller"]][e["metric"]] = {k: e[k] for k in ("n_ok", "n_failed", "n_never", "mean", "std",
                                                                           "p5", "p50", "p95", "worst", "worst_sample")}
    ok = {c: [r for r in result.rows if r["controller"] == c and r["status"] == "ok"] for c in study["summary"]}
    study["within_band"] = {c: sum(r[PRIMARY_METRIC] <= BAND_DEG for r in rows) / max(len(rows), 1) for c, rows in ok.items()}
    # How much of each controller's spread each parameter explains: the squared rank correlation.
    study["rank_r2"] = {c: {key: _rank_r2([r[key] for r in rows], [r[PRIMARY_METRIC] for r in rows]) for key in
                            [v.split("=")[0] for v in VARY]} for c, rows in ok.items()}
    by = {(r["sample"], r["controller"]): r[PRIMARY_METRIC] for rows in ok.values() for r in rows}
    labels = list(study["summary"])
    if len(labels) == 2:
        pairs = [(by[(i, labels[0])], by[(i, labels[1])]) for i in range(args.samples)
                 if (i, labels[0]) in by and (i, labels[1]) in by]
        study["first_better_fraction"] = {"first": labels[0], "second": labels[1],
                                          "fraction": sum(a < b for a, b in pairs) / max(len(pairs), 1)}
    plot_error_cdf(ok, PRIMARY_METRIC, out / "study" / "campaign_error_cdf.png")
    return study


def _rank_r2(xs, ys):
    import numpy as np

    if len(xs) < 3:
        return None
    rx, ry = np.argsort(np.argsort(xs)), np.argsort(np.argsort(ys))
    r = np.corrcoef(rx, ry)[0, 1]
    return float(r * r) if np.isfinite(r) else None


def plot_error_cdf(ok, metric, path):
    """The error distribution as one curve per controller: the fraction of samples at or below
    each error, log scale, with the paper's band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    import numpy as np

    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    for controller, rows in ok.items():
        values = np.sort([r[metric] for r in rows])
        if len(values):
            ax.step(values, np.arange(1, len(values) + 1) / len(values), where="post", label=f"{controller} (n = {len(values)})")
    ax.axvline(BAND_DEG, color="k", linestyle="--", linewidth=0.8, label=f"paper's band {BAND_DEG} deg")
    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_ylim(0, 1.02)
    ax.set_xlabel(f"{metric} [deg]")
    ax.set_ylabel("fraction of samples at or below")
    ax.set_title("Error distribution over the samples")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_throughput(args, common, out):
    from orchestrator.campaigns.campaign import run_campaign
    from orchestrator.campaigns.sampling import make_definition

    definition = make_definition(args.throughput_samples, VARY, [], SEED)
    rounds = []
    for k in range(args.rounds):
        for workers in (1, 2):
            folder = out / f"throughput_{workers}w_{k}"
            shutil.rmtree(folder, ignore_errors=True)
            load_before, t, client_cpu = _load(), time.monotonic(), time.process_time()
            r = run_campaign(REPO / SCENARIO, common["controllers"], definition, folder, workers=workers,
                             rerun_worst=False, fmu_dir=common["fmu_dir"], progress_stream=sys.stderr)
            rounds.append({"round": k, "workers": workers, "runs": r.manifest["runs"]["run_now"],
                           "ok": r.manifest["runs"]["ok"], "wall_s_incl_cluster_start": time.monotonic() - t,
                           "compute_s": r.manifest["timing"]["compute_s"], "runs_per_s": r.manifest["timing"]["runs_per_s"],
                           "mean_run_s": r.manifest["timing"]["mean_run_s"],
                           # cores' worth of CPU the workers got during the runs (the rest went to other jobs)
                           "worker_cores_used": r.manifest["timing"]["worker_cpu_s"] / r.manifest["timing"]["compute_s"],
                           # this process: the client, the LocalCluster's scheduler and nannies, the outputs
                           "client_cpu_s": time.process_time() - client_cpu,
                           "load_before": load_before,
                           "load_after": _load()})
            print(f"throughput round {k}, {workers} worker(s): {rounds[-1]['runs_per_s']:.3f} runs/s "
                  f"(load {load_before} -> {rounds[-1]['load_after']})", file=sys.stderr)
    # pooled over the rounds (all runs / all compute time), which weighs each round by its length
    pooled = {w: sum(x["runs"] for x in rounds if x["workers"] == w) / sum(x["compute_s"] for x in rounds if x["workers"] == w)
              for w in (1, 2)}
    cores = {w: sum(x["worker_cores_used"] * x["compute_s"] for x in rounds if x["workers"] == w)
             / sum(x["compute_s"] for x in rounds if x["workers"] == w) for w in (1, 2)}
    return {"samples": args.throughput_samples, "rounds": rounds, "pooled_runs_per_s": pooled,
            "pooled_worker_cores": cores, "runs_per_core_s": {w: pooled[w] / cores[w] for w in (1, 2)},
            "speedup_2_over_1": pooled[2] / pooled[1],
            "speedup_per_round": [b["runs_per_s"] / a["runs_per_s"] for a, b in zip(rounds[::2], rounds[1::2])],
            "cpu_count": os.cpu_count()}


def _f(value, digits=3):
    if value is None:
        return "-"
    return "never" if value == float("inf") else f"{value:.{digits}g}"


def study_markdown(study) -> dict:
    """{block name: markdown} for the parts that ran."""
    blocks = {}
    lines = []
    if "summary" in study:
        metric = "max_abs_error_after_settle_deg"
        runs = study["runs"]
        lines += [f"{study['samples']} samples x {len(study['summary'])} controllers, seed {study['seed']}, "
                  f"`{study['scenario']}`: {runs['ok']} runs ok, {runs['failed']} failed, {runs['incomplete']} incomplete "
                  f"(load average {study['load_before']} before, {study['load_after']} after; {study['wall_s']:.0f} s).", "",
                  f"`{metric}` (max \\|e\\| over 0.5-10 s, the torque step at 5 s included):", "",
                  "| controller | mean | p5 | p50 | p95 | worst (sample) | within the paper's 0.02° |",
                  "|---|---|---|---|---|---|---|"]
        for c, m in study["summary"].items():
            e = m[metric]
            lines.append(f"| {c} | {_f(e['mean'])}° | {_f(e['p5'])}° | {_f(e['p50'])}° | {_f(e['p95'])}° | "
                         f"{_f(e['worst'])}° ({e['worst_sample']}) | {study['within_band'][c]:.0%} |")
        lines += ["", "Share of each controller's spread that each parameter explains (squared Spearman rank "
                  "correlation with that error):", "",
                  "| controller | " + " | ".join(f"`{k}`" for k in next(iter(study["rank_r2"].values()))) + " |",
                  "|---|" + "---|" * len(next(iter(study["rank_r2"].values())))]
        for c, r2 in study["rank_r2"].items():
            lines.append(f"| {c} | " + " | ".join(_f(v, 2) for v in r2.values()) + " |")
        lines += ["", "Other metrics, mean over the samples:", "", "| controller | RMS error | peak current | "
                  "current total variation | smallest chamber pressure (worst) |", "|---|---|---|---|---|"]
        for c, m in study["summary"].items():
            lines.append(f"| {c} | {_f(m['rms_error_deg']['mean'])}° | {_f(m['max_abs_current']['mean'])} mA | "
                         f"{_f(m['current_total_variation_per_s']['mean'])} mA/s | "
                         f"{_f(m['min_pressure_pa']['mean'] / 1e6)} MPa ({_f(m['min_pressure_pa']['worst'] / 1e6)} MPa) |")
        if "first_better_fraction" in study:
            b = study["first_better_fraction"]
            lines += ["", f"{b['first']} has the smaller error on {b['fraction']:.0%} of the paired samples."]
        lines += ["", "![error against each parameter](img/campaign_scatter.png)", "",
                  "![error distribution](img/campaign_error_cdf.png)", "",
                  "![box plot per controller](img/campaign_max_error.png)", "",
                  "![worst samples](img/campaign_worst.png)", ""]
        blocks["campaign_study"] = "\n".join(lines)
    if "throughput" in study:
        t = study["throughput"]
        lines = [f"**Throughput**, measured side by side in one run (`--part throughput`): {t['samples']} samples x 2 "
                  f"controllers = {2 * t['samples']} runs of 10 s, on LocalClusters of 1 and 2 worker processes "
                  f"alternated, {os.cpu_count()} cores shared with other jobs:", "",
                  "| round | workers | runs | compute time | runs/s | mean run (wall) | CPU the workers got | "
                  "client CPU | load average before -> after |", "|---|---|---|---|---|---|---|---|---|"]
        for x in t["rounds"]:
            lines.append(f"| {x['round']} | {x['workers']} | {x['runs']} | {x['compute_s']:.1f} s | {x['runs_per_s']:.3f} | "
                         f"{x['mean_run_s']:.3f} s | {x['worker_cores_used']:.2f} cores | {x['client_cpu_s']:.1f} s | "
                         f"{x['load_before']} -> {x['load_after']} |")
        lines += ["", f"2 workers give **{t['speedup_2_over_1']:.2f}x** the rate of 1 (all runs over all compute time "
                  f"of each; per round: "
                  + ", ".join(f"{s:.2f}x" for s in t["speedup_per_round"]) + "). The workers got "
                  f"{t['pooled_worker_cores'][1]:.2f} cores' worth of CPU with 1 worker and {t['pooled_worker_cores'][2]:.2f} "
                  f"with 2 ({t['pooled_worker_cores'][2] / t['pooled_worker_cores'][1]:.2f}x); per core-second of CPU they "
                  f"ran {t['runs_per_core_s'][1]:.2f} and {t['runs_per_core_s'][2]:.2f} runs.", ""]
        blocks["campaign_throughput"] = "\n".join(lines)
    return blocks


def update_doc(blocks: dict, doc=REPO / "docs" / "campaigns.md"):
    """Replace each generated block of docs/campaigns.md (between its begin and end markers)."""
    content = doc.read_text()
    for name, text in blocks.items():
        begin, end = f"<!-- {name}:begin (generated by bench/campaign_study.py) -->", f"<!-- {name}:end -->"
        pattern = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.S)
        if not pattern.search(content):
            raise SystemExit(f"{doc}: the markers {begin!r} ... {end!r} are missing")
        content = pattern.sub(lambda _: f"{begin}\n{text}\n{end}", content)
    doc.write_text(content)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("all", "study", "throughput"), default="all")
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--throughput-samples", type=int, default=40)
    parser.add_argument("--rounds", type=int, default=3, help="1-worker/2-worker pairs in the throughput part, "
                        "alternated so that a change of the machine's load meanwhile hits both")
    parser.add_argument("--out", default=str(REPO / "runs" / "campaign_study"))
    parser.add_argument("--no-docs", action="store_true", help="leave docs/ alone")
    args = parser.parse_args(argv)

    from fmu_build.builder import build_all

    out = Path(args.out)
    if out.exists():  # a campaign folder is resumed only with the same FMUs; this is a fresh study
        shutil.rmtree(out)
    fmu_dir = (out / "fmus").resolve()
    build_all(fmu_dir)
    common = {"fmu_dir": fmu_dir, "controllers": [fmu_dir / "SlidingModeController.fmu", fmu_dir / "PIDController.fmu"]}
    study = {}
    if args.part in ("all", "study"):
        study.update(run_study(args, common, out))
    if args.part in ("all", "throughput"):
        study["throughput"] = run_throughput(args, common, out)
    (out / "study.json").write_text(json.dumps(study, indent=2) + "\n")
    blocks = study_markdown(study)
    text = "\n\n".join(blocks.values())
    (out / "study.md").write_text(text)
    if not args.no_docs:
        if "summary" in study:
            img = REPO / "docs" / "img"
            img.mkdir(parents=True, exist_ok=True)
            for name in STUDY_FIGURES:
                shutil.copy(out / "study" / name, img / name)
        update_doc(blocks)
    print(text)


if __name__ == "__main__":
    main()
