"""Swap and compare: several controller FMUs on the same scenarios; one table row per
(controller, scenario), written as markdown and CSV, with overlaid plots per scenario, and all
of it in one report.html (html_report.py).

Each row also says whether the run kept the plant's limits (column "constraints": "ok", or the
ones it broke: "cavitation" for time at the vapour floor, "relief" for time at the relief
setting, both from the run's own plant parameters); report.html marks the best value of a
column only among the runs that kept them."""
import csv
from pathlib import Path

from orchestrator.campaigns.html_report import write_compare_report
from orchestrator.core.metrics import constraint_breaches, pressure_limits
from orchestrator.core.plots import plot_runs
from orchestrator.core.results import run_into_folder
from orchestrator.core.scenario import load_scenario

TABLE_METRICS = ("max_abs_error_after_settle_deg", "max_abs_error_deg", "iae_deg_s", "rms_error_deg", "ise_deg2_s",
                 "itae_deg_s2", "overshoot_deg", "settling_time_s", "min_pressure_pa", "max_pressure_pa",
                 "cavitation_time_s", "relief_time_s", "max_abs_current", "current_total_variation_per_s")
# The limits each row was judged against (gauge Pa, the run's plant parameters): in the CSV and the report.
LIMIT_COLUMNS = ("p_vapor_pa", "p_relief_pa")


def _fmt(value):
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def compare(scenarios, controllers, out_dir: Path, overrides=None, algorithm=None, stop_time=None,
            fmu_dir=None, plant=None) -> str:
    """Run each controller FMU on each scenario; returns the markdown table (also written)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows, overlays, settle_times = [], {}, {}
    for scenario_path in scenarios:
        scenario = load_scenario(scenario_path)
        name = scenario.name
        overlay = {}
        for controller in controllers:
            label = Path(controller).stem
            # the rows in memory: the overlay plots of the scenario draw every controller's
            run, metrics, _ = run_into_folder(scenario_path, out_dir / f"{name}__{label}", stream=False,
                                              fmus={"controller": controller, "plant": plant}, overrides=overrides,
                                              algorithm=algorithm, stop_time=stop_time, fmu_dir=fmu_dir,
                                              reachable=controllers)
            limits = pressure_limits(run.parameters.get("plant", {}))
            if run.interrupted:  # Ctrl-C: stop the comparison here (the CLI exits 130)
                raise KeyboardInterrupt(f"{run.message} ({label} on {name}; its run folder is marked INCOMPLETE)")
            overlay[label] = run.result
            rows.append({"scenario": name, "controller": label, "complete": run.complete,
                         "constraints": ", ".join(constraint_breaches(metrics)) or "ok",
                         **{k: metrics[k] for k in TABLE_METRICS}, **limits})
        scenario_dir = out_dir / f"{name}__overlay"
        scenario_dir.mkdir(exist_ok=True)
        overlays[name] = plot_runs(overlay, scenario_dir, title=name, settle_time_s=scenario.settle_time)
        settle_times[name] = scenario.settle_time
    header = ["scenario", "controller", "complete", "constraints", *TABLE_METRICS]
    with open(out_dir / "compare.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=[*header, *LIMIT_COLUMNS])
        writer.writeheader()
        writer.writerows(rows)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(row[h]) for h in header) + " |" for row in rows]
    table = "\n".join(lines)
    (out_dir / "compare.md").write_text(table + "\n")
    write_compare_report(out_dir, rows, TABLE_METRICS, overlays, settle_times)
    return table
