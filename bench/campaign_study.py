"""The robustness study of docs/campaigns.md: SMC against PID, plant uncertain (payload M, bulk
modulus beta_e, friction b1/b2), controllers nominal, sine scenario (10 s); plus the throughput
of the campaign machinery with 1 and 2 worker processes.

    python -m bench.campaign_study [--samples 200] [--throughput-samples 40] [--out runs/campaign_study]

Builds its own copy of the FMUs (so that a rebuild of fmus/ meanwhile cannot mix files), runs the
campaigns through orchestrator.campaigns.campaign.run_campaign, copies the figures to docs/img/campaign_*.png
and writes study.json with the numbers quoted in the doc.
"""
import argparse
import json
import shutil
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
VARY = ["plant.M=uniform(22,33)",              # payload: nominal 22 kg up to +50 %
        "plant.beta_e=normal(15e9,1.5e9)",     # bulk modulus: the paper's 15e9 Pa, 10 % std
        "plant.b1=uniform(1,6)",               # Coulomb friction torque: nominal 2 N.m, x0.5 .. x3
        "plant.b2=uniform(1.5,9)"]             # viscous friction: nominal 3 N.m.s/rad, x0.5 .. x3
SEED = 2024


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--throughput-samples", type=int, default=40)
    parser.add_argument("--out", default=str(REPO / "runs" / "campaign_study"))
    parser.add_argument("--no-docs", action="store_true", help="do not copy figures into docs/img")
    args = parser.parse_args(argv)

    from fmu_build.builder import build_all
    from orchestrator.campaigns.campaign import run_campaign
    from orchestrator.campaigns.campaign_report import PRIMARY_METRIC
    from orchestrator.campaigns.sampling import make_definition

    out = Path(args.out)
    fmu_dir = out / "fmus"
    if fmu_dir.exists():
        shutil.rmtree(fmu_dir)
    build_all(fmu_dir)
    fmu_dir = fmu_dir.resolve()
    controllers = [fmu_dir / "SlidingModeController.fmu", fmu_dir / "PIDController.fmu"]
    scenario = REPO / "scenarios" / "sine.toml"
    common = dict(fmu_dir=fmu_dir, progress_stream=sys.stderr)

    study = {"scenario": "scenarios/sine.toml", "stop_time_s": 10.0, "vary": VARY, "seed": SEED}
    t = time.monotonic()
    result = run_campaign(scenario, controllers, make_definition(args.samples, VARY, [], SEED), out / "study",
                          workers=2, **common)
    study["study_wall_s"] = time.monotonic() - t
    study["study_manifest_timing"] = result.manifest["timing"]
    study["runs"] = result.manifest["runs"]
    study["summary"] = {e["controller"]: {} for e in result.summary}
    for e in result.summary:
        study["summary"][e["controller"]][e["metric"]] = {k: e[k] for k in ("n_ok", "n_failed", "n_never", "mean", "std",
                                                                           "p5", "p50", "p95", "worst", "worst_sample")}
    # fraction of samples inside the paper's 0.02 deg band after 0.5 s, per controller
    study["within_0.02deg"] = {}
    for label in study["summary"]:
        ok = [r for r in result.rows if r["controller"] == label and r["status"] == "ok"]
        study["within_0.02deg"][label] = sum(r[PRIMARY_METRIC] <= 0.02 for r in ok) / max(len(ok), 1)
    # paired comparison: on how many samples is SMC better than PID?
    by = {(r["sample"], r["controller"]): r for r in result.rows if r["status"] == "ok"}
    pairs = [(by[(i, "SlidingModeController")][PRIMARY_METRIC], by[(i, "PIDController")][PRIMARY_METRIC])
             for i in range(args.samples) if (i, "SlidingModeController") in by and (i, "PIDController") in by]
    study["smc_better_fraction"] = sum(a < b for a, b in pairs) / max(len(pairs), 1)

    study["throughput"] = {}
    definition = make_definition(args.throughput_samples, VARY, [], SEED)
    for workers in (1, 2):
        t = time.monotonic()
        r = run_campaign(scenario, controllers, definition, out / f"throughput_{workers}w", workers=workers,
                         rerun_worst=False, **common)
        study["throughput"][f"{workers}_workers"] = {"runs": r.manifest["runs"]["done"],
                                                     "wall_s_incl_cluster_start": time.monotonic() - t,
                                                     "compute_s": r.manifest["timing"]["compute_s"],
                                                     "runs_per_s": r.manifest["timing"]["runs_per_s"],
                                                     "mean_run_s": r.manifest["timing"]["mean_run_s"]}
    (out / "study.json").write_text(json.dumps(study, indent=2) + "\n")
    if not args.no_docs:
        img = REPO / "docs" / "img"
        img.mkdir(parents=True, exist_ok=True)
        for png in (out / "study").glob("campaign_*.png"):
            shutil.copy(png, img / png.name)
    print(json.dumps(study, indent=2))


if __name__ == "__main__":
    from orchestrator.core.process_exit import exit_after_fmus

    main()
    exit_after_fmus(0)
