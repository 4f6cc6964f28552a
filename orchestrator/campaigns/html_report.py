"""report.html of `hydroarm compare` and `hydroarm sweep`: one self-contained file to open in a
browser instead of a dozen. Figures are embedded as data: URIs and the page has no script, no
font and no link to load: it makes no request of its own.

Every number in a table carries its exact value in a `data-value` attribute (repr of the
float) next to the 4-digit text, so that a reader (or a test) can match it to metrics.json or
summary.csv; the best value of each column is marked (class "best" and a star). In compare's
tables a run that broke a plant limit (cavitation, relief) is flagged in its row (class
"breach") and is never marked best: the best of a column is chosen among the other runs.
"""
import base64
import html
import math
from pathlib import Path

from orchestrator.campaigns.campaign_report import LOWER_IS_WORSE, PRIMARY_METRIC, format_cell
from orchestrator.core.metrics import CONSTRAINT_METRICS, constraint_breaches

STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 72em; padding: 0 1em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #ccc; }
h3 { font-size: 1.05em; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f2f2f2; overflow-wrap: anywhere; max-width: 9em; font-weight: 600; } td.label { text-align: left; }
td, th.stat { white-space: nowrap; } td.best { background: #dff0d8; font-weight: bold; }
div.table { overflow-x: auto; }
td.best::after { content: " \\2605"; color: #3c763d; }
.note { color: #555; font-size: 0.9em; } .warning { color: #a94442; font-weight: bold; }
tr.breach td { background: #f2dede; } tr.breach td.label[data-column="constraints"] { color: #a94442; font-weight: bold; }
tr.breach td.label[data-column="constraints"]::before { content: "\\2717  "; }
figure { display: inline-block; margin: 0.5em 1em 0.5em 0; vertical-align: top; }
figure img { max-width: 100%; width: 34em; border: 1px solid #ddd; } figure.wide img { width: 60em; }
figcaption { font-size: 0.85em; color: #555; }
"""

# Metrics where a larger value is better; for every other column of these tables, smaller is.
HIGHER_IS_BETTER = set(LOWER_IS_WORSE)


def _number_cell(value, best: bool, column: str) -> str:
    attrs = f' data-column="{html.escape(column)}"' + (' class="best"' if best else "")
    if value is None:
        return f"<td{attrs}>-</td>"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f'<td class="label" data-column="{html.escape(column)}">{html.escape(str(value))}</td>'
    exact = "inf" if math.isinf(value) else repr(value)
    return f'<td{attrs} data-value="{exact}">{html.escape(format_cell(value))}</td>'


def _best_rows(rows, column, eligible=None):
    """Indices of the rows holding the best finite value of a column (ties all marked; none in a
    table of one row). A missing value (a run that never settles) is never the best, nor is a row
    outside `eligible` (a set of indices; None: every row)."""
    values = [(i, r.get(column)) for i, r in enumerate(rows) if eligible is None or i in eligible]
    values = [(i, v) for i, v in values if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)]
    if len(rows) < 2 or not values:
        return set()
    pick = max if column.split(" ")[-1] in HIGHER_IS_BETTER else min
    best = pick(v for _, v in values)
    return {i for i, v in values if v == best}


def _header(label_columns, number_columns, grouped: bool) -> str:
    """One header row; two if grouped (number columns "stat metric"): the metric spans its
    statistics, which keeps a table of many metrics narrow."""
    if not grouped:
        return "<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in (*label_columns, *number_columns)) + "</tr>"
    groups = {}
    for c in number_columns:
        groups.setdefault(c.split(" ", 1)[1], []).append(c.split(" ", 1)[0])
    top = "".join(f'<th rowspan="2">{html.escape(c)}</th>' for c in label_columns)
    top += "".join(f'<th colspan="{len(stats)}">{html.escape(metric)}</th>' for metric, stats in groups.items())
    sub = "".join(f'<th class="stat">{html.escape(stat)}</th>' for stats in groups.values() for stat in stats)
    return f"<tr>{top}</tr><tr>{sub}</tr>"


def metrics_table(rows, label_columns, number_columns, table_id="", unmarked=(), grouped=False, breaches=()) -> str:
    """An HTML table: label columns as text, number columns with the best value of each marked,
    except the `unmarked` ones (counts, parameter values). Every cell names its column in
    data-column. A column "p50 min_pressure_pa" (statistic, metric) ends in the metric that
    gives the direction of "best". `breaches`: indices of rows that broke a constraint: flagged
    (class "breach") and never marked best."""
    number_columns = list(number_columns)
    eligible = {i for i in range(len(rows)) if i not in set(breaches)}
    best = {c: set() if c in unmarked else _best_rows(rows, c, eligible) for c in number_columns}
    body = []
    for i, row in enumerate(rows):
        cells = [f'<td class="label" data-column="{html.escape(c)}">{html.escape(str(row.get(c, "")))}</td>'
                 for c in label_columns]
        cells += [_number_cell(row.get(c), i in best[c], c) for c in number_columns]
        body.append(("<tr class=\"breach\">" if i in breaches else "<tr>") + "".join(cells) + "</tr>")
    ident = f' id="{html.escape(table_id)}"' if table_id else ""
    return (f'<div class="table"><table{ident} class="metrics"><thead>{_header(label_columns, number_columns, grouped)}</thead><tbody>'
            + "".join(body) + "</tbody></table></div>")


def figure(path, caption: str, wide: bool = False) -> str:
    """A PNG embedded as a data: URI, with its caption."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    text = html.escape(caption)
    classes = ' class="wide"' if wide else ""
    return f'<figure{classes}><img src="data:image/png;base64,{data}" alt="{text}"><figcaption>{text}</figcaption></figure>'


def page(title: str, sections) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>"
            f"<h1>{html.escape(title)}</h1>" + "\n".join(sections) + "</body></html>\n")


def _write(out_dir, text) -> Path:
    path = Path(out_dir) / "report.html"
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return path


# ----------------------------------------------------------------------------- compare

def write_compare_report(out_dir, rows, metric_columns, overlays: dict, settle_time_s: dict) -> Path:
    """report.html of `hydroarm compare`: per scenario, the metrics table of its controllers (best
    per column marked among the runs that kept the plant's limits; a run that broke one flagged)
    and the overlaid figures. rows: compare.csv's rows (with "constraints" and the limits
    p_vapor_pa, p_relief_pa); overlays: {scenario: [PNG paths]}; settle_time_s: {scenario: s}."""
    sections = ['<p class="note">Each controller on each scenario; the table holds metrics.json of each run '
                "folder (exact values in the cells' data-value). &#9733; = best value of its column among the "
                "runs that kept the plant's limits (smallest; for min_pressure_pa the largest; a run that never "
                "settles has no settling time). A row marked &#10007; broke one: <b>cavitation</b> (cavitation_time_s "
                "&gt; 0: a chamber at or below the vapour floor p_vapor) or <b>relief</b> (relief_time_s &gt; 0: a "
                "chamber at or above the relief setting p_relief); it is never marked best, whatever its numbers. "
                "The limits are each run's own plant parameters. Figures: the controllers overlaid; "
                "the tracking error's lower panel is the part from the scenario's settle time on, at the "
                "scale of the paper's &#177;0.02&#176; band.</p>"]
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        mine = [r for r in rows if r["scenario"] == scenario]
        sections.append(f"<h2>{html.escape(scenario)}</h2>")
        incomplete = [r["controller"] for r in mine if not r["complete"]]
        if incomplete:
            sections.append(f'<p class="warning">incomplete run(s): {html.escape(", ".join(incomplete))}; '
                            "their metrics cover only the part that ran</p>")
        breaches = [i for i, r in enumerate(mine) if r.get("constraints", "ok") != "ok"]
        if breaches:
            listed = "; ".join(f"{mine[i]['controller']}: {mine[i]['constraints']}" for i in breaches)
            verdict = ("no run kept them: no value is marked best" if len(breaches) == len(mine)
                       else "not ranked: the best values are among the other runs")
            sections.append(f'<p class="warning">broke a plant limit: {html.escape(listed)}; {verdict}</p>')
        limits = "; ".join(f"{html.escape(str(r['controller']))}: p_vapor {_pa(r.get('p_vapor_pa'))}, "
                           f"p_relief {_pa(r.get('p_relief_pa'))}" for r in mine)
        sections.append(f'<p class="note">settle time {settle_time_s[scenario]:g} s; limits (gauge) {limits}</p>')
        sections.append(metrics_table(mine, ("controller", "complete", "constraints"), metric_columns, f"metrics-{scenario}",
                                      unmarked={"cavitation_time_s", "relief_time_s"}, breaches=breaches))
        sections += [figure(p, f"{scenario}: {Path(p).stem.replace('_', ' ')}") for p in overlays.get(scenario, [])]
    return _write(out_dir, page("hydroarm compare", sections))


def _pa(value) -> str:
    return "unknown" if value is None else f"{value:.6g} Pa"


# ----------------------------------------------------------------------------- sweep

SWEEP_METRICS = (PRIMARY_METRIC, "rms_error_deg", "settling_time_s", "max_abs_current", "current_total_variation_per_s",
                 "min_pressure_pa")
WORST_SHOWN = 5  # worst samples listed per controller


def _definition_section(manifest, rows) -> list:
    sweep = manifest["sweep"]
    out = ["<h2>Sampled parameters</h2>",
           f'<p class="note">{sweep["total_samples"]} samples x {len(manifest["controllers"])} controller(s) '
           f'(every controller sees the same samples); design {html.escape(sweep.get("design", "mc"))}, '
           f'seed {sweep["seed"]}, {html.escape(sweep["rng"])}; '
           f'{html.escape(sweep["combination"])}.</p>']
    spec_rows = []
    for v in sweep["vary"]:
        args = f"mean {v['mean']!r}, std {v['std']!r}" if "mean" in v else f"low {v['low']!r}, high {v['high']!r}"
        spec_rows.append({"parameter": v["parameter"], "drawn from": f"{v['distribution']}({args})"})
    for g in sweep["grid"]:
        spec_rows.append({"parameter": g["parameter"], "drawn from": "grid: " + ", ".join(map(str, g["values"]))})
    for row in spec_rows:
        values = [r[row["parameter"]] for r in rows if isinstance(r.get(row["parameter"]), (int, float))]
        row.update({"min sampled": min(values) if values else None, "max sampled": max(values) if values else None})
    out.append(metrics_table(spec_rows, ("parameter", "drawn from"), ("min sampled", "max sampled"), "parameters",
                             unmarked={"min sampled", "max sampled"}))
    if manifest.get("fixed_overrides"):
        fixed = ", ".join(f"{c}.{n} = {v!r}" for c, values in manifest["fixed_overrides"].items() for n, v in values.items())
        out.append(f'<p class="note">fixed for every sample: {html.escape(fixed)}</p>')
    return out


def _breach_counts(ok_rows) -> str:
    """'ok', or for each plant limit some of the runs broke: 'cavitation in 3 of 4 runs'."""
    counts = {name: sum(name in constraint_breaches(r) for r in ok_rows) for name in CONSTRAINT_METRICS}
    broken = [f"{name} in {n} of {len(ok_rows)} runs" for name, n in counts.items() if n]
    return "; ".join(broken) or "ok"


def write_sweep_report(out_dir, manifest, rows, summary, plots) -> Path:
    """report.html of `hydroarm sweep`: the sampled parameters, per controller the statistics of
    the metrics (best per column marked), the distribution of the after-settle error and the worst
    cases. manifest: the campaign's manifest.json content; rows: samples.csv's rows; summary:
    campaign_report.summarize(); plots: the campaign figures' paths."""
    out_dir = Path(out_dir)
    controllers = manifest["controllers"]
    runs = manifest["runs"]
    sections = [f'<p class="note">scenario {html.escape(manifest["scenario"]["name"])}; {runs["done"]} of {runs["total"]} runs: '
                f'{runs["ok"]} ok, {runs["failed"]} failed, {runs["incomplete"]} incomplete (statistics over the ok runs).</p>']
    if manifest.get("interrupted"):
        sections.append('<p class="warning">interrupted (Ctrl-C): only the runs that finished are here</p>')
    sections += _definition_section(manifest, rows)

    stats = {(e["controller"], e["metric"]): e for e in summary}
    table_rows = []
    for c in controllers:
        row = {"controller": c, "constraints": _breach_counts([r for r in rows if r["controller"] == c and r["status"] == "ok"])}
        for metric in SWEEP_METRICS:
            for stat in ("p50", "p95", "worst"):
                row[f"{stat} {metric}"] = stats[(c, metric)][stat]
        table_rows.append(row)
    breaches = [i for i, r in enumerate(table_rows) if r["constraints"] != "ok"]
    columns = [f"{stat} {metric}" for metric in SWEEP_METRICS for stat in ("p50", "p95", "worst")]
    sections += ["<h2>Metrics over the samples</h2>",
                 '<p class="note">Per controller: median, 95th percentile and worst sample of each metric (summary.csv has '
                 "them all). &#9733; = best of its column (smallest; for min_pressure_pa the largest) among the "
                 "controllers none of whose ok runs broke a plant limit; &#10007; in constraints: in how many ok runs "
                 "it cavitated (a chamber at the vapour floor) or relieved (a chamber at the relief setting), and such "
                 f"a controller is never marked best. {html.escape(PRIMARY_METRIC)} is the largest |theta - theta_ref| "
                 "from the scenario's settle time on, the error the paper's &#177;0.02&#176; band is about.</p>"]
    if breaches:
        listed = "; ".join(f"{table_rows[i]['controller']}: {table_rows[i]['constraints']}" for i in breaches)
        verdict = ("no controller kept them: no value is marked best" if len(breaches) == len(table_rows)
                   else "not ranked: the best values are among the other controllers")
        sections.append(f'<p class="warning">broke a plant limit: {html.escape(listed)}; {verdict}</p>')
    sections.append(metrics_table(table_rows, ("controller", "constraints"), columns, "metrics", grouped=True, breaches=breaches))

    by_name = {Path(p).name: p for p in plots}
    sections.append(f"<h2>Distribution of {html.escape(PRIMARY_METRIC)}</h2>")
    dist_rows = [{"controller": c, "ok runs": stats[(c, PRIMARY_METRIC)]["n_ok"],
                  **{s: stats[(c, PRIMARY_METRIC)][s] for s in ("mean", "std", "p5", "p50", "p95", "worst")}}
                 for c in controllers]
    sections.append(metrics_table(dist_rows, ("controller",), ("ok runs", "mean", "std", "p5", "p50", "p95", "worst"),
                                  "distribution", unmarked={"ok runs"}, breaches=breaches))
    for name, caption in (("campaign_max_error.png", "distribution per controller (box: 5-95 %, triangle: mean)"),
                          ("campaign_scatter.png", "against each varied parameter")):
        if name in by_name:
            sections.append(figure(by_name[name], caption, wide=name == "campaign_scatter.png"))

    sections.append("<h2>Worst cases</h2>")
    keys = [v["parameter"] for v in manifest["sweep"]["vary"]] + [g["parameter"] for g in manifest["sweep"]["grid"]]
    for c in controllers:
        ok = [r for r in rows if r["controller"] == c and r["status"] == "ok" and r.get(PRIMARY_METRIC) is not None]
        worst = sorted(ok, key=lambda r: r[PRIMARY_METRIC], reverse=True)[:WORST_SHOWN]
        sections.append(f"<h3>{html.escape(c)}: the {len(worst)} largest {html.escape(PRIMARY_METRIC)}</h3>")
        sections.append(metrics_table(worst, ("sample",), (*keys, PRIMARY_METRIC), f"worst-{c}",
                                      unmarked={*keys, PRIMARY_METRIC}))
        bad = [r for r in rows if r["controller"] == c and r["status"] != "ok"]
        if bad:
            listed = "; ".join(f"sample {r['sample']}: {r['status']} ({r['error']})" for r in bad[:WORST_SHOWN])
            sections.append(f'<p class="warning">{len(bad)} run(s) not ok: {html.escape(listed)}</p>')
        rerun = out_dir / f"worst_{c}" / "tracking_error.png"
        if rerun.is_file():
            sections.append(figure(rerun, f"{c}: tracking error of its worst sample, re-run (worst_{c}/)"))
    if "campaign_worst.png" in by_name:
        sections.append(figure(by_name["campaign_worst.png"], "worst sample of each controller: error and valve current"))
    return _write(out_dir, page(f"hydroarm sweep: {manifest['scenario']['name']}", sections))
