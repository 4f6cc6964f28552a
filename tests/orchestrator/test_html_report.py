"""report.html of `hydroarm compare` and `hydroarm sweep` (orchestrator/campaigns/html_report.py):
one self-contained file, checked as written and in a real headless chromium (Debian's chromium;
the browser tests skip, naming the package, where it is absent): the page loads with no console
error and no request beyond itself, every image has decoded, and the tables hold the numbers of
metrics.json (compare) and summary.csv / samples.csv (sweep), with the best of each column marked."""
import csv
import json
import math
import re

import pytest

from browser import HeadlessChromium
from orchestrator.campaigns.campaign import run_campaign
from orchestrator.campaigns.campaign_report import format_cell, read_samples
from orchestrator.campaigns.compare import TABLE_METRICS
from orchestrator.campaigns.html_report import metrics_table
from orchestrator.campaigns.sampling import make_definition
from orchestrator.cli import main
from system_packages import require_program

STOP_S = 2.0  # past the 0.5 s settle time, long enough for an after-settle panel
CONTROLLERS = ("SlidingModeController", "PIDController")
SCENARIOS = ("sine", "step")
OVERLAY_FIGURES = ("tracking", "tracking_error", "sliding_function", "control_input", "pressures")

# Every cell of every table: its table id, the row's first cell, its column, text, data-value, best.
READ_TABLES = """Array.from(document.querySelectorAll('table')).flatMap(table =>
  Array.from(table.querySelectorAll('tbody tr')).flatMap(tr => {
    const cells = Array.from(tr.children);
    return cells.map(td => ({table: table.id, row: cells[0].textContent, column: td.dataset.column,
      text: td.textContent, value: td.dataset.value ?? null, best: td.classList.contains('best')}));
  }))"""
READ_IMAGES = "Array.from(document.images).map(i => ({complete: i.complete, width: i.naturalWidth, alt: i.alt}))"


def _with_stiff_oil_pid(scenarios_dir, folder):
    """The paper's scenarios with issue 10's stiff-oil PID given (Kp 700, Ki 5600, and none of issue
    26's feed-forward, pressure feedback, braking curve or rate limit: gain_rule = given with
    feed_forward = none is that law exactly): that PID cavitates and relieves, which is what the
    report's flags and best marks are checked on (the rule-tuned default PID keeps the limits,
    docs/controller.md 7.4)."""
    folder.mkdir(parents=True, exist_ok=True)
    for s in SCENARIOS:
        text = (scenarios_dir / f"{s}.toml").read_text()
        (folder / f"{s}.toml").write_text(text + '\n[controller.PIDController]\ngain_rule = "given"\nKp = 700.0\nKi = 5600.0\nfeed_forward = "none"\n')
    return folder


@pytest.fixture(scope="module")
def compare_dir(fmu_dir, scenarios_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "cmp"
    scenarios = _with_stiff_oil_pid(scenarios_dir, out.parent / "scenarios")
    code = main(["compare", *(str(scenarios / f"{s}.toml") for s in SCENARIOS),
                 *(f"--controller={fmu_dir / f'{c}.fmu'}" for c in CONTROLLERS),
                 "--fmu-dir", str(fmu_dir), "--stop-time", str(STOP_S), "--out", str(out)])
    assert code == 0
    return out


@pytest.fixture(scope="module")
def sweep_dir(fmu_dir, scenarios_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "sweep"
    definition = make_definition(4, ["plant.M=uniform(22,33)"], [], seed=3)
    scenarios = _with_stiff_oil_pid(scenarios_dir, out.parent / "scenarios")
    run_campaign(scenarios / "step.toml", [fmu_dir / f"{c}.fmu" for c in CONTROLLERS], definition, out,
                 stop_time=1.0, fmu_dir=fmu_dir, workers=1)
    return out


@pytest.fixture(scope="module")
def chromium():
    return require_program("chromium", "chromium")


def _self_contained(text: str):
    """No script, and every src/href is a data: URI (nothing to fetch, from the network or the disk)."""
    assert "<script" not in text.lower()
    links = re.findall(r"""(?:src|href)\s*=\s*["']([^"']*)""", text, re.I)
    assert links and all(link.startswith("data:image/png;base64,") for link in links), [l[:40] for l in links]
    assert not re.search(r"url\(|@import|https?://", text, re.I)


def _in_chromium(chromium, page, tmp_path):
    with HeadlessChromium(chromium, tmp_path) as browser:
        visit = browser.open(page.as_uri())
        cells = browser.evaluate(READ_TABLES)
        images = browser.evaluate(READ_IMAGES)
    assert visit.console_errors == []
    assert [url for url in visit.requests if url != page.as_uri() and not url.startswith("data:")] == []
    assert images and all(i["complete"] and i["width"] > 0 for i in images), images
    return cells, images


def _check_best_marks(cells, table, columns, higher_is_better=(), ranked_rows=None):
    """The marked cells of each column are exactly those holding its best finite value among the
    ranked rows (None: every row); no other row has a mark."""
    for column in columns:
        mine = [c for c in cells if c["table"] == table and c["column"] == column]
        ranked = [c for c in mine if ranked_rows is None or c["row"] in ranked_rows]
        values = [float(c["value"]) for c in ranked if c["value"] not in (None, "inf")]
        best = (max if column.split(" ")[-1] in higher_is_better else min)(values)
        assert {c["row"] for c in mine if c["best"]} == {c["row"] for c in ranked if c["value"] not in (None, "inf")
                                                          and float(c["value"]) == best}, (table, column)


# ----------------------------------------------------------------------------------- compare

def test_compare_writes_a_self_contained_report(compare_dir):
    _self_contained((compare_dir / "report.html").read_text())


def test_compare_report_html_in_chromium(chromium, compare_dir, tmp_path):
    cells, images = _in_chromium(chromium, compare_dir / "report.html", tmp_path)
    assert len(images) == len(SCENARIOS) * len(OVERLAY_FIGURES)
    for scenario in SCENARIOS:
        table = f"metrics-{scenario}"
        for controller in CONTROLLERS:
            metrics = json.loads((compare_dir / f"{scenario}__{controller}" / "metrics.json").read_text())
            row = {c["column"]: c for c in cells if c["table"] == table and c["row"] == controller}
            assert row["complete"]["text"] == "True"
            for key in TABLE_METRICS:
                expected = metrics[key]
                if expected is None:  # never settles within the run
                    assert row[key]["value"] is None and row[key]["text"] == "-"
                    continue
                assert float(row[key]["value"]) == expected, (scenario, controller, key)  # exact: repr round trip
                assert row[key]["text"].rstrip(" \u2605") == format_cell(expected)
            broken = [name for name, key in (("cavitation", "cavitation_time_s"), ("relief", "relief_time_s")) if metrics[key] > 0]
            assert row["constraints"]["text"] == (", ".join(broken) or "ok"), (scenario, controller)
        # Best among the runs that kept the limits (the SMC's); the constraint times are not ranked.
        ranked = {c["row"] for c in cells if c["table"] == table and c["column"] == "constraints" and c["text"] == "ok"}
        assert ranked == {"SlidingModeController"}
        _check_best_marks(cells, table, [k for k in TABLE_METRICS if not k.endswith(("cavitation_time_s", "relief_time_s"))],
                          higher_is_better={"min_pressure_pa"}, ranked_rows=ranked)
        assert not any(c["best"] for c in cells if c["table"] == table and c["column"] in ("cavitation_time_s", "relief_time_s"))
    # The PID cavitates on both (sine 0.045 s, step 0.065 s) and its step relieves (25 ms at
    # 346.5 bar): flagged, and never the best, although its ISE on the step (17.6 against 17.75
    # deg2.s; 15.7 with the relief sized for 10 mA before issue 24) and its IAE on the sine (0.60
    # against 0.70 deg.s) are smaller than the SMC's.
    pid = {(c["table"], c["column"]): c for c in cells if c["row"] == "PIDController"}
    assert pid["metrics-sine", "constraints"]["text"] == "cavitation"
    assert pid["metrics-step", "constraints"]["text"] == "cavitation, relief"
    assert not any(c["best"] for c in pid.values())
    for table, column in (("metrics-step", "ise_deg2_s"), ("metrics-sine", "iae_deg_s")):
        smc = next(c for c in cells if (c["table"], c["row"], c["column"]) == (table, "SlidingModeController", column))
        assert float(pid[table, column]["value"]) < float(smc["value"]) and smc["best"], (table, column)
    text = (compare_dir / "report.html").read_text()
    assert "broke a plant limit: PIDController: cavitation, relief; not ranked" in text
    assert "p_vapor -100000 Pa, p_relief 3.465e+07 Pa" in text


# ------------------------------------------------------------------------------------- sweep

def test_sweep_writes_a_self_contained_report(sweep_dir):
    text = (sweep_dir / "report.html").read_text()
    _self_contained(text)
    assert "Sampled parameters" in text and "Worst cases" in text and "uniform(low 22.0, high 33.0)" in text


def test_sweep_report_html_in_chromium(chromium, sweep_dir, tmp_path):
    cells, images = _in_chromium(chromium, sweep_dir / "report.html", tmp_path)
    alts = [i["alt"] for i in images]
    assert any("distribution" in a for a in alts) and any("worst sample" in a for a in alts)
    assert sum("re-run" in a for a in alts) == len(CONTROLLERS)  # each worst_<controller>/tracking_error.png

    with open(sweep_dir / "summary.csv") as handle:
        summary = {(r["controller"], r["metric"]): r for r in csv.DictReader(handle)}
    for controller in CONTROLLERS:
        row = {c["column"]: c for c in cells if c["table"] == "metrics" and c["row"] == controller}
        assert len(row) == 2 + 6 * 3  # the controller, its constraints, then p50, p95, worst of 6 metrics
        for column, cell in row.items():
            if column in ("controller", "constraints"):
                continue
            stat, metric = column.split(" ")
            expected = summary[(controller, metric)][stat]
            assert cell["value"] == (expected or None) or float(cell["value"]) == float(expected), (controller, column)
        primary = summary[(controller, "max_abs_error_after_settle_deg")]
        spread = {c["column"]: c for c in cells if c["table"] == "distribution" and c["row"] == controller}
        assert float(spread["ok runs"]["value"]) == float(primary["n_ok"]) == 4
        assert all(float(spread[s]["value"]) == float(primary[s]) for s in ("mean", "std", "p5", "p50", "p95", "worst"))
    # The PID cavitates on the step in every sample (the SMC in none): flagged, and never best.
    samples = read_samples(sweep_dir / "samples.csv")
    constraints = {c["row"]: c["text"] for c in cells if c["table"] == "metrics" and c["column"] == "constraints"}
    for controller in CONTROLLERS:
        mine = [r for r in samples if r["controller"] == controller]
        cavitated = sum(r["cavitation_time_s"] > 0 for r in mine)
        relieved = sum(r["relief_time_s"] > 0 for r in mine)
        expected = "; ".join([f"cavitation in {cavitated} of 4 runs"] * bool(cavitated) + [f"relief in {relieved} of 4 runs"] * bool(relieved))
        assert constraints[controller] == (expected or "ok")
    assert constraints["SlidingModeController"] == "ok" and constraints["PIDController"].startswith("cavitation in 4 of 4 runs")
    _check_best_marks(cells, "metrics", [c for c in {c["column"] for c in cells if c["table"] == "metrics"}
                                         if c not in ("controller", "constraints")], higher_is_better={"min_pressure_pa"},
                      ranked_rows={"SlidingModeController"})
    _check_best_marks(cells, "distribution", ("mean", "std", "p5", "p50", "p95", "worst"), ranked_rows={"SlidingModeController"})
    assert not any(c["best"] for c in cells if c["column"] == "ok runs")

    drawn = [r["plant.M"] for r in samples]
    parameter = {c["column"]: c for c in cells if c["table"] == "parameters"}
    assert float(parameter["min sampled"]["value"]) == min(drawn) and float(parameter["max sampled"]["value"]) == max(drawn)
    for controller in CONTROLLERS:
        mine = sorted((r for r in samples if r["controller"] == controller), key=lambda r: -r["max_abs_error_after_settle_deg"])
        listed = [c for c in cells if c["table"] == f"worst-{controller}" and c["column"] == "max_abs_error_after_settle_deg"]
        assert [float(c["value"]) for c in listed] == [r["max_abs_error_after_settle_deg"] for r in mine]


# ----------------------------------------------------------------------------- the table alone

def test_best_marks_ties_skip_missing_values_and_follow_the_direction():
    rows = [{"name": "a", "err": 0.5, "min_pressure_pa": 1.0, "n": 3}, {"name": "b", "err": 0.5, "min_pressure_pa": 2.0, "n": 4},
            {"name": "c", "err": None, "min_pressure_pa": math.nan, "n": 5}]
    text = metrics_table(rows, ("name",), ("err", "min_pressure_pa", "n"), unmarked={"n"})
    cells = re.findall(r"<td([^>]*)>([^<]*)</td>", text)
    assert len(cells) == 12
    marked = [(i // 4, i % 4) for i, (attrs, _) in enumerate(cells) if 'class="best"' in attrs]
    assert marked == [(0, 1), (1, 1), (1, 2)]  # both 0.5 (a tie), the larger min pressure; never n


def test_a_run_that_broke_a_limit_is_flagged_and_never_best():
    """Row b has the smallest error and the largest min pressure but broke a limit: the marks go
    to the best of a and c instead (c's 0.4 error, a's 2.0 min pressure); with every row
    breaching, nothing is marked."""
    rows = [{"name": "a", "err": 0.6, "min_pressure_pa": 2.0}, {"name": "b", "err": 0.1, "min_pressure_pa": 9.0},
            {"name": "c", "err": 0.4, "min_pressure_pa": 1.0}]
    text = metrics_table(rows, ("name",), ("err", "min_pressure_pa"), breaches=[1])
    body = re.findall(r"<tr([^>]*)>(.*?)</tr>", text.split("<tbody>")[1])
    assert [attrs for attrs, _ in body] == ["", ' class="breach"', ""]
    marked = [(r, c) for r, (_, cells) in enumerate(body)
              for c, attrs in enumerate(re.findall(r"<td([^>]*)>", cells)) if 'class="best"' in attrs]
    assert marked == [(0, 2), (2, 1)]
    assert 'class="best"' not in metrics_table(rows, ("name",), ("err", "min_pressure_pa"), breaches=[0, 1, 2])


def test_chromium_check_sees_a_broken_page(chromium, tmp_path):
    """The checks above can fail: a script error, an image that does not decode and a request
    that leaves the page are each seen."""
    page = tmp_path / "broken.html"
    page.write_text('<!DOCTYPE html><html><body><img src="data:image/png;base64,AAAA">'
                    '<img src="http://127.0.0.1:9/none.png"><script>console.error("boom"); undefined_call();</script>'
                    "</body></html>")
    with HeadlessChromium(chromium, tmp_path) as browser:
        visit = browser.open(page.as_uri())
        images = browser.evaluate(READ_IMAGES)
    assert any("boom" in e for e in visit.console_errors)
    assert any("undefined_call" in e or "Uncaught" in e for e in visit.console_errors), visit.console_errors
    assert "http://127.0.0.1:9/none.png" in visit.requests
    assert [i["width"] for i in images] == [0, 0]
