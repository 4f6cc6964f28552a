"""Campaigns on dask.distributed (orchestrator/campaigns/campaign.py): sampling, reproducibility, faults, CLI.

Short runs (stop time 1 s of the step scenario) on 2 worker processes; one LocalCluster is
shared through its scheduler address (the --scheduler path), one is started by the campaign.
"""
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from orchestrator.campaigns import campaign
from orchestrator.campaigns.campaign import run_campaign
from orchestrator.campaigns.campaign_report import read_samples
from orchestrator.core.metrics import METRIC_KEYS
from orchestrator.campaigns.sampling import CampaignError, generate_samples, make_definition, parse_grid, parse_vary
from orchestrator.cli import main

STOP = 1.0
VARY = ["plant.M=uniform(22,33)", "plant.beta_e=normal(15e9,1.5e9)"]


@pytest.fixture(scope="module")
def controllers(fmu_dir):
    return [str((fmu_dir / "SlidingModeController.fmu").resolve()), str((fmu_dir / "PIDController.fmu").resolve())]


@pytest.fixture(scope="module")
def common(fmu_dir, scenarios_dir):
    return {"scenario": str(scenarios_dir / "step.toml"), "stop_time": STOP,
            "plant": str((fmu_dir / "HydraulicArm.fmu").resolve()),
            "trajectory": str((fmu_dir / "Trajectory.fmu").resolve())}


@pytest.fixture(scope="module")
def scheduler():
    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                           scheduler_kwargs={"dashboard": False})
    yield cluster.scheduler_address
    cluster.close()


@pytest.fixture(scope="module")
def first(tmp_path_factory, controllers, common):
    """10 Monte Carlo samples x 2 controllers on a LocalCluster of 2 processes started by the campaign."""
    out = tmp_path_factory.mktemp("sweep") / "first"
    definition = make_definition(10, VARY, [], seed=7)
    return run_campaign(common["scenario"], controllers, definition, out, stop_time=STOP, plant=common["plant"],
                        trajectory=common["trajectory"], workers=2)


def test_definition_parsing_and_combination():
    vary = parse_vary(["plant.M=uniform(22, 33)", "plant.beta_e = normal(15e9,1.5e9)"])
    assert [(v.key, v.dist, v.a, v.b) for v in vary] == [("plant.M", "uniform", 22.0, 33.0),
                                                         ("plant.beta_e", "normal", 15e9, 1.5e9)]
    assert parse_grid(["plant.b1=0,2,4"])[0].values == [0, 2, 4]
    definition = make_definition(3, vary, parse_grid(["plant.b1=0,2", "plant.b2=1,3,5"]), seed=1)
    samples = generate_samples(definition)
    assert definition.size() == len(samples) == 3 * 2 * 3
    assert [s[0] for s in samples] == list(range(18))
    # each Monte Carlo draw is combined with every grid point
    assert len({s[2]["plant.M"] for s in samples}) == 3
    assert sorted({(s[2]["plant.b1"], s[2]["plant.b2"]) for s in samples if s[2]["plant.M"] == samples[0][2]["plant.M"]}) \
        == [(0, 1), (0, 3), (0, 5), (2, 1), (2, 3), (2, 5)]
    assert samples == generate_samples(make_definition(3, vary, definition.grid, seed=1))
    assert samples != generate_samples(make_definition(3, vary, definition.grid, seed=2))
    assert len(generate_samples(make_definition(0, [], ["plant.b1=0,2,4"]))) == 3


@pytest.mark.parametrize("spec, words", [
    ("plant.M=gauss(1,2)", ["gauss", "uniform", "normal"]),
    ("plant.M=uniform(33,22)", ["low < high"]),
    ("plant.M=normal(22,-1)", ["std > 0"]),
    ("plant.M=uniform(22)", ["two numbers"]),
    ("pump.M=uniform(1,2)", ["unknown component 'pump'"]),
    ("M=uniform(1,2)", ["component.name"]),
])
def test_bad_vary_specs(spec, words):
    with pytest.raises(CampaignError) as info:
        parse_vary([spec])
    for word in words:
        assert word in str(info.value)


def test_non_finite_detection():
    result = np.zeros(4, dtype=[("time", float), ("plant.theta", float)])
    result["time"] = [0, 1, 2, 3]
    assert campaign._non_finite(result) == ""
    result["plant.theta"][2] = np.nan
    assert "plant.theta" in campaign._non_finite(result) and "t = 2 s" in campaign._non_finite(result)


def test_small_campaign(first):
    out = first.out_dir
    rows = read_samples(out / "samples.csv")
    assert len(rows) == 20
    assert [(r["sample"], r["controller"]) for r in rows] == [(i, c) for i in range(10) for c in ("SlidingModeController", "PIDController")]
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    with open(out / "samples.csv") as handle:
        header = next(csv.reader(handle))
    assert header[:4] == ["sample", "controller", "plant.M", "plant.beta_e"]
    assert set(METRIC_KEYS) <= set(header) and {"status", "error"} <= set(header)
    # every controller saw the same samples
    for i in range(10):
        pair = [r for r in rows if r["sample"] == i]
        assert pair[0]["plant.M"] == pair[1]["plant.M"] and pair[0]["plant.beta_e"] == pair[1]["plant.beta_e"]
    assert all(22 <= r["plant.M"] <= 33 for r in rows)
    # the workers extracted each FMU once and reused it (4 distinct FMUs at most per process)
    assert {r["_pid"] for r in first.rows} and len({r["_pid"] for r in first.rows}) <= 2
    assert max(r["_extracted"] for r in first.rows) <= 4
    for name in ("summary.csv", "summary.md", "campaign_max_error.png", "campaign_scatter.png", "campaign_worst.png",
                 "manifest.json"):
        assert (out / name).is_file(), name
    summary = list(csv.DictReader(open(out / "summary.csv")))
    assert {(s["controller"], s["metric"]) for s in summary} == {(c, m) for c in ("SlidingModeController", "PIDController")
                                                               for m in METRIC_KEYS}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["seed"] == 7 and manifest["sweep"]["total_samples"] == 10
    assert manifest["runs"] == {"total": 20, "done": 20, "ok": 20, "failed": 0, "incomplete": 0, "from_the_folder": 0,
                                "run_now": 20}
    assert len(manifest["fmus"]["PIDController"]["plant"]["sha256"]) == 64
    assert manifest["cluster"]["kind"] == "LocalCluster" and manifest["cluster"]["workers"] == 2
    assert manifest["versions"]["distributed"]
    # the worst case re-run on the client reproduces the worker's metric exactly
    assert all(w["same_as_campaign"] for w in manifest["worst"].values())
    assert (out / "worst_PIDController" / "results.csv").is_file()


def test_same_seed_same_samples_csv(first, tmp_path, controllers, common, scheduler):
    """The same seed on another cluster (an existing scheduler) gives the identical samples.csv."""
    definition = make_definition(10, VARY, [], seed=7)
    again = run_campaign(common["scenario"], controllers, definition, tmp_path / "again", stop_time=STOP,
                         plant=common["plant"], trajectory=common["trajectory"], scheduler=scheduler, rerun_worst=False)
    assert again.manifest["cluster"]["kind"] == "external"
    assert (tmp_path / "again" / "samples.csv").read_bytes() == (first.out_dir / "samples.csv").read_bytes()


def test_failing_samples_are_recorded_and_do_not_stop_the_campaign(tmp_path, controllers, common, scheduler):
    definition = make_definition(4, ["plant.b1=uniform(-3,3)"], ["plant.m=20,-5"], seed=3)
    result = run_campaign(common["scenario"], controllers[:1], definition, tmp_path / "faults", stop_time=STOP,
                          plant=common["plant"], trajectory=common["trajectory"], scheduler=scheduler)
    rows = read_samples(tmp_path / "faults" / "samples.csv")
    assert len(rows) == 8
    for row in rows:
        bad_m, bad_b1 = row["plant.m"] < 0, row["plant.b1"] < 0
        if bad_m or bad_b1:
            assert row["status"] == "failed"
            assert ("m = -5" in row["error"]) if bad_m else ("b1 = " in row["error"] and "negative" in row["error"])
            assert row["max_abs_error_deg"] is None
        else:
            assert row["status"] == "ok", row["error"]
            assert row["max_abs_error_deg"] > 0
    assert any(r["status"] == "ok" for r in rows) and any(r["status"] == "failed" for r in rows)
    assert result.manifest["runs"]["failed"] == sum(r["status"] == "failed" for r in rows)


def test_cli_sweep_on_existing_scheduler(tmp_path, controllers, common, scheduler, capsys):
    out = tmp_path / "cli"
    code = main(["sweep", common["scenario"], "--controller", controllers[1], "--plant", common["plant"],
                 "--fmu-dir", str(Path(common["trajectory"]).parent), "--grid", "plant.b2=1,5", "--set", "plant.M=30", "--stop-time", str(STOP), "--scheduler", scheduler,
                 "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    rows = read_samples(out / "samples.csv")
    assert [r["plant.b2"] for r in rows] == [1.0, 5.0] and all(r["status"] == "ok" for r in rows)
    assert json.loads((out / "manifest.json").read_text())["scenario"]["parameters"]["plant"]["M"] == 30
    assert "2 runs: 2 ok" in capsys.readouterr().out


@pytest.mark.parametrize("extra, words", [
    (["--samples", "5", "--vary", "plant.M=gauss(22,33)"], ["--vary", "plant.M=gauss(22,33)", "uniform(low,high)"]),
    (["--samples", "5", "--vary", "plant.M=uniform(33,22)"], ["low < high"]),
    (["--samples", "5"], ["--vary"]),
    (["--vary", "plant.M=uniform(22,33)"], ["--samples"]),
    (["--samples", "2", "--vary", "plant.Mass=uniform(22,33)"], ["no parameter or input named 'Mass'"]),
    (["--grid", "plant.M=22,33", "--set", "plant.M=30"], ["both varied and fixed"]),
    # issue 28: values with units, converted to the declared unit before anything starts
    (["--grid", "plant.M=22kg,22000g"], ["--grid plant.M: '22kg' and '22000g' are the same value, 22.0 in its declared unit"]),
    (["--samples", "2", "--vary", "plant.beta_e=loguniform(1kg,2kg)"], ["plant.beta_e = '1.0kg': kg is a mass", "Pa"]),
    (["--samples", "2", "--vary", "plant.beta_e=uniform(1GPa,500MPa)"],
     ["uniform(low,high) needs low < high, got 1000000000.0 >= 500000000.0"]),
])
def test_cli_bad_definitions_exit_1_with_a_clear_message(extra, words, controllers, common, tmp_path, capsys):
    code = main(["sweep", common["scenario"], "--controller", controllers[0], "--plant", common["plant"],
                 "--fmu-dir", str(Path(common["trajectory"]).parent), "--out", str(tmp_path / "bad"), *extra])
    err = capsys.readouterr().err
    assert code == 1
    assert err.startswith("hydroarm sweep: error: ") and "Traceback" not in err
    for word in words:
        assert word in err
    assert not (tmp_path / "bad").exists()  # nothing started, nothing written


def test_vary_bounds_and_grid_values_with_units_are_the_same_campaign_as_plain_numbers(tmp_path, controllers, common,
                                                                                     scheduler, capsys):
    """issue 28: --vary bounds took no unit. loguniform(1GPa,30GPa) is loguniform(1e9,3e10) (1 GPa
    = 1e9 Pa, 30 GPa = 3e10 Pa) and i_max 0.15A,180mA is 150,180 (mA): the same samples, the
    same runs, the same metrics."""
    def sweep(out, vary, grid):
        code = main(["sweep", common["scenario"], "--controller", controllers[1], "--plant", common["plant"],
                     "--fmu-dir", str(Path(common["trajectory"]).parent), "--samples", "2", "--vary", vary,
                     "--grid", grid, "--seed", "3", "--stop-time", str(STOP), "--scheduler", scheduler, "--out", str(out)])
        assert code == 0, capsys.readouterr().err
        return read_samples(out / "samples.csv")

    with_units = sweep(tmp_path / "units", "plant.beta_e=loguniform(1GPa,30GPa)", "controller.i_max=0.15A,180mA")
    plain = sweep(tmp_path / "plain", "plant.beta_e=loguniform(1e9,3e10)", "controller.i_max=150,180")
    assert [r["controller.i_max"] for r in with_units] == [150.0, 180.0, 150.0, 180.0]
    assert all(1e9 <= r["plant.beta_e"] <= 3e10 for r in with_units)
    assert with_units == plain
    assert (json.loads((tmp_path / "units" / "campaign.json").read_text())["sweep"]
            == json.loads((tmp_path / "plain" / "campaign.json").read_text())["sweep"])


def test_the_study_bench_fills_both_generated_blocks_of_the_doc(tmp_path):
    """bench/campaign_study.py rewrites docs/campaigns.md between markers: they must be there, and
    the tables must come from the study's numbers (a synthetic study here)."""
    from bench.campaign_study import study_markdown, update_doc

    doc = tmp_path / "campaigns.md"
    doc.write_text((Path(__file__).resolve().parents[2] / "docs" / "campaigns.md").read_text())
    stats = {"n_ok": 3, "n_failed": 0, "n_never": 0, "mean": 0.125, "std": 0.01, "p5": 0.1, "p50": 0.12, "p95": 0.15,
             "worst": 0.16, "worst_sample": 2}
    study = {"samples": 3, "seed": 1, "scenario": "scenarios/sine_disturbance.toml", "load_before": 1.0,
             "load_after": 1.5, "wall_s": 10.0, "runs": {"ok": 6, "failed": 0, "incomplete": 0},
             "summary": {c: {m: dict(stats) for m in METRIC_KEYS} for c in ("SMC", "PID")},
             "within_band": {"SMC": 1 / 3, "PID": 0.0}, "rank_r2": {c: {"plant.M": 0.9} for c in ("SMC", "PID")},
             "throughput": {"samples": 3, "rounds": [{"round": 0, "workers": w, "runs": 6, "compute_s": 6.0 / w,
                                                      "runs_per_s": w * 1.0, "mean_run_s": 0.9, "load_before": 1.0,
                                                      "worker_cores_used": 0.9 * w, "client_cpu_s": 1.0,
                                                      "load_after": 2.0} for w in (1, 2)],
                            "speedup_2_over_1": 1.93, "speedup_per_round": [1.93],
                            "pooled_worker_cores": {1: 0.9, 2: 1.8}, "runs_per_core_s": {1: 1.1, 2: 1.1}}}
    update_doc(study_markdown(study), doc)
    text = doc.read_text()
    assert "| SMC | 0.125° | 0.1° | 0.12° | 0.15° | 0.16° (2) | 33% |" in text
    assert "2 workers give **1.93x** the rate of 1" in text
    assert text.count("campaign_study:begin") == 1 and text.count("campaign_throughput:end") == 1


def test_the_disturbance_can_be_varied(tmp_path, controllers, common, scheduler, scenarios_dir):
    """disturbance.magnitude is a field of the scenario, not an FMU variable: the torque step of
    sine_disturbance.toml (at 5 s) at 0 and 300 N.m moves the SMC's error after 5 s."""
    with pytest.raises(CampaignError, match="fields magnitude, start, duration, frequency, not 'torque'"):
        parse_grid(["disturbance.torque=0,300"])
    definition = make_definition(0, [], ["disturbance.magnitude=0,300"])
    with pytest.raises(CampaignError, match="the scenario has no disturbance"):
        run_campaign(common["scenario"], controllers[:1], definition, tmp_path / "none", stop_time=STOP,
                     plant=common["plant"], trajectory=common["trajectory"], scheduler=scheduler)
    result = run_campaign(scenarios_dir / "sine_disturbance.toml", controllers[:1], definition, tmp_path / "torque",
                          stop_time=6.0, plant=common["plant"], trajectory=common["trajectory"], scheduler=scheduler,
                          rerun_worst=False)
    without, with_step = (r["max_abs_error_after_settle_deg"] for r in result.rows)
    assert [r["disturbance.magnitude"] for r in result.rows] == [0, 300]
    # measured on commit f516e76 (simulate of this scenario at 6 s, both magnitudes): 0.0012 deg without,
    # 0.0100 deg with the step (the transient after it). A step not applied gives equal errors.
    assert with_step > 3 * without, (without, with_step)
