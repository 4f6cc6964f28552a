"""Input that used to be ignored or taken silently (issue 28, item 2): a model table no FMU can
use, a PID gain given beside its gain rule, same_instant under a Jacobi master, and the
defaults a run takes (listed in its manifest and its log)."""
import json
import logging
import math

import pytest

from controller_fmu import pid_law
from orchestrator.cli import main
from orchestrator.core.scenario import ScenarioError
from orchestrator.core.simulation import simulate

E0_RAD = math.radians(22.5 - 15.0)  # the sine's reference at t = 0 (22.5 deg) less the plant's theta0 (15 deg)
# The PID's model at its defaults (M 22 kg, beta_e 1e9, beta_e_max 30e9): what its rule is designed for.
RULE_MODEL = {name: pid_law.default_parameters()[name] for name in pid_law.PID_MODEL_NAMES}


def _scenario(tmp_path, text: str, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_model_table_no_reachable_fmu_has_is_refused_naming_those_it_can(fmu_dir, tmp_path):
    path = _scenario(tmp_path, "[controller.SlidingModeControler]\nK = 50.0\n")
    with pytest.raises(ScenarioError) as error:
        simulate(path, stop_time=0.01, fmu_dir=fmu_dir)
    message = str(error.value)
    assert "[controller.SlidingModeControler]" in message and str(path) in message
    for reachable in ("SlidingModeController", "PIDController", "HydraulicArm", "Trajectory"):
        assert reachable in message
    # A table of a controller the scenario can reach is kept for when it fills the slot.
    ok = _scenario(tmp_path, '[controller.PIDController]\nKp = 300.0\n', "ok.toml")
    assert simulate(ok, stop_time=0.01, fmu_dir=fmu_dir).complete


def test_a_misspelt_name_in_the_model_table_of_an_fmu_not_in_its_slot_is_refused(fmu_dir, tmp_path):
    """The SMC runs; the PID's table is checked against the PID's modelDescription all the same
    (before: carried silently until the PID ran)."""
    path = _scenario(tmp_path, "[controller.PIDController]\nKpp = 30.0\nKp = 300.0\n")
    with pytest.raises(ScenarioError, match=r"\[controller.PIDController\]: PIDController has no parameter or input named 'Kpp'"):
        simulate(path, stop_time=0.01, fmu_dir=fmu_dir)


def test_a_model_table_of_an_fmu_outside_the_folder_is_reachable_when_the_command_names_it(fmu_dir, tmp_path):
    """compare and sweep pass every controller they will run: a table for the one outside the
    FMU folder is not refused while another controller runs."""
    folder = tmp_path / "folder"
    folder.mkdir()
    for name in ("Trajectory.fmu", "SlidingModeController.fmu", "HydraulicArm.fmu"):
        (folder / name).write_bytes((fmu_dir / name).read_bytes())
    path = _scenario(tmp_path, '[controller.PIDController]\nKp = 300.0\n')
    with pytest.raises(ScenarioError, match="PIDController"):
        simulate(path, stop_time=0.01, fmu_dir=folder)
    run = simulate(path, stop_time=0.01, fmu_dir=folder, reachable=[fmu_dir / "PIDController.fmu"])
    assert run.complete and run.fmus["controller"]["modelIdentifier"] == "SlidingModeController"


def test_a_pid_gain_given_is_used_beside_the_rule_as_the_smcs_are(fmu_dir, tmp_path):
    """docs/scenarios.md's example: Kp given under gain_rule = model. same_instant, Gauss-Seidel:
    the first row's i_p is Kp e(0) = 300 mA/rad x 0.1309 rad = 39.27 mA (the rule's Kp, 108.7,
    would give 14.2 mA); Ki is the rule's, so i_i after one period is Ki Tc e(0). The integral's
    window and the braking curve's decelerations are given too (1 rad, 1e6 rad/s2), so that e(0)
    is inside the window and on the linear part of the loop (the rule's window, 0.825 deg, and
    braking from 4.9 deg at Kp 300 would hold the integral and bend the P term)."""
    path = _scenario(tmp_path, '[controller]\ntiming = "same_instant"\n[controller.PIDController]\nKp = 300.0\n'
                     'integral_window = 1.0\ndecel_up = 1e6\ndecel_down = 1e6\n')
    run = simulate(path, fmus={"controller": fmu_dir / "PIDController.fmu"}, stop_time=0.01, fmu_dir=fmu_dir)
    assert run.result["controller.i_p"][0] == pytest.approx(300.0 * E0_RAD, rel=1e-9)  # 39.27 mA
    Ki_rule = pid_law.pid_gains(RULE_MODEL, 0.005)["Ki"]
    assert run.result["controller.i_i"][1] == pytest.approx(Ki_rule * 0.005 * E0_RAD, rel=1e-9)
    # gain_rule = given keeps a 0 as 0 (a PI without P).
    given = simulate(path, fmus={"controller": fmu_dir / "PIDController.fmu"}, stop_time=0.01, fmu_dir=fmu_dir,
                     overrides={"controller": {"gain_rule": "given", "Kp": 0.0, "Ki": 100.0}})
    assert given.result["controller.i_p"][0] == 0.0
    assert given.result["controller.i_i"][1] == pytest.approx(100.0 * 0.005 * E0_RAD, rel=1e-9)


def test_pid_law_takes_a_given_gain_over_its_rule():
    rule = pid_law.pid_gains(RULE_MODEL, 0.005)
    law = pid_law.PIDController({"Kp": 300.0}, 0.005)
    assert law.params["Kp"] == 300.0 and law.params["Ki"] == rule["Ki"]
    law = pid_law.PIDController({"Ki": 50.0}, 0.005)
    assert law.params["Kp"] == rule["Kp"] and law.params["Ki"] == 50.0


@pytest.mark.parametrize("overrides", [{"controller": {"timing": "same_instant"}},
                                       {"controller": {"preset": "paper"}}])  # the preset fixes same_instant
def test_same_instant_under_jacobi_is_refused_in_one_line(fmu_dir, scenarios_dir, overrides):
    with pytest.raises(ScenarioError) as error:
        simulate(scenarios_dir / "sine.toml", algorithm="jacobi", overrides=overrides, stop_time=0.01, fmu_dir=fmu_dir)
    message = str(error.value)
    assert "\n" not in message
    assert "same_instant needs algorithm = gauss-seidel" in message and "t_k-1" in message
    # Each alone runs: same_instant under Gauss-Seidel, predictive under Jacobi.
    assert simulate(scenarios_dir / "sine.toml", overrides=overrides, stop_time=0.01, fmu_dir=fmu_dir).complete
    assert simulate(scenarios_dir / "sine.toml", algorithm="jacobi", stop_time=0.01, fmu_dir=fmu_dir).complete


def test_an_empty_scenario_says_which_defaults_it_took(fmu_dir, tmp_path, caplog):
    path = _scenario(tmp_path, "", "empty.toml")
    out = tmp_path / "run"
    with caplog.at_level(logging.INFO, logger="hydroarm.run"):
        assert main(["simulate", str(path), "--stop-time", "0.02", "--fmu-dir", str(fmu_dir), "--out", str(out)]) == 0
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "gives no [trajectory] values: Trajectory.fmu runs with its own defaults" in warnings[0]
    info = " ".join(r.getMessage() for r in caplog.records if r.levelno == logging.INFO)
    assert "defaults taken:" in info and "shape = 'sine'" in info
    defaults = json.loads((out / "manifest.json").read_text())["defaults"]
    assert defaults["run"] == {"step": 0.005, "algorithm": "gauss-seidel", "settle_time": 0.5, "output_interval": None}
    assert defaults["trajectory"]["shape"] == "sine"
    assert defaults["trajectory"]["offset"] == pytest.approx(math.radians(22.5))
    assert defaults["plant"]["M"] == 22.0
    assert "Tc" not in defaults["controller"]  # set by the master: the step


def test_what_a_scenario_gives_is_not_listed_as_a_default(fmu_dir, scenarios_dir, tmp_path, caplog):
    out = tmp_path / "run"
    with caplog.at_level(logging.WARNING, logger="hydroarm.run"):
        assert main(["simulate", str(scenarios_dir / "sine.toml"), "--stop-time", "0.02", "--fmu-dir", str(fmu_dir),
                     "--set", "plant.M=30", "--out", str(out)]) == 0
    assert not [r for r in caplog.records if r.name == "hydroarm.run"]
    defaults = json.loads((out / "manifest.json").read_text())["defaults"]
    assert defaults["run"] == {"output_interval": None}  # sine.toml gives every other [run] key
    assert "M" not in defaults["plant"] and "theta0" not in defaults["plant"] and defaults["plant"]["b1"] == 2.0
    assert "shape" not in defaults["trajectory"] and defaults["trajectory"]["phase"] == 0.0


def _manifest_of(fmu_dir, scenarios_dir, out, *options):
    assert main(["simulate", str(scenarios_dir / "sine.toml"), "--stop-time", "0.05", "--fmu-dir", str(fmu_dir),
                 "--out", str(out), *options]) == 0
    return json.loads((out / "manifest.json").read_text())


def test_the_manifest_says_the_gains_in_force_not_the_zeros_that_ask_for_the_rule(fmu_dir, scenarios_dir, tmp_path):
    """issue 28: the manifest listed the PID's Kp = 0 "by default" where the rule's 108.7 mA/rad
    ran. After initialization a gain left at 0 reads the value it runs with, and "resolved" says
    which the FMU resolved (start -> in force). The run with every such gain given, as read, under
    gain_rule = given is the same run, row for row: the values read back are the ones that ran."""
    pid = ["--controller", str(fmu_dir / "PIDController.fmu")]
    manifest = _manifest_of(fmu_dir, scenarios_dir, tmp_path / "rule", *pid)
    rule = pid_law.pid_gains(RULE_MODEL, 0.005)
    in_force = manifest["parameters"]["controller"]
    assert in_force["Kp"] == pytest.approx(108.7, abs=0.05) and in_force["Kp"] == rule["Kp"]
    assert manifest["defaults"]["controller"]["Kp"] == rule["Kp"]
    resolved = manifest["resolved"]["controller"]
    assert resolved == {name: {"start": 0.0, "in_force": rule[name]} for name in pid_law.RULE_GAINS}
    assert set(manifest["resolved"]) == {"controller"}  # the plant and the trajectory resolve nothing
    given = _manifest_of(fmu_dir, scenarios_dir, tmp_path / "given", *pid, "--set", "controller.Kp=300")
    assert given["parameters"]["controller"]["Kp"] == 300.0 and "Kp" not in given["resolved"]["controller"]
    assert given["resolved"]["controller"]["Ki"] == {"start": 0.0, "in_force": rule["Ki"]}
    sets = [f"--set=controller.{name}={rule[name]!r}" for name in pid_law.RULE_GAINS]
    as_read = _manifest_of(fmu_dir, scenarios_dir, tmp_path / "as_read", *pid, "--set", "controller.gain_rule=given", *sets)
    assert as_read["resolved"] == {}
    assert (tmp_path / "as_read" / "results.csv").read_text() == (tmp_path / "rule" / "results.csv").read_text()


def test_the_manifest_says_the_smcs_rule_gains_and_the_paper_presets_structure(fmu_dir, scenarios_dir, tmp_path):
    from controller_fmu import sliding_mode_law, smc_gain_rule

    model = sliding_mode_law.default_parameters()
    rule = smc_gain_rule.model_gains(model, model["beta_e"], 0.005)  # at the start: the model's beta_e
    manifest = _manifest_of(fmu_dir, scenarios_dir, tmp_path / "smc")
    assert manifest["resolved"]["controller"] == {name: {"start": 0.0, "in_force": rule[name]} for name in smc_gain_rule.GAIN_NAMES}
    paper = _manifest_of(fmu_dir, scenarios_dir, tmp_path / "paper", "--set", "controller.preset=paper")["resolved"]["controller"]
    assert paper["switching"] == {"start": "sat", "in_force": "sign"} and paper["tau_obs"]["in_force"] == 0.0
    assert paper["timing"] == {"start": "predictive", "in_force": "same_instant"}
    assert paper["w1"] == {"start": 0.0, "in_force": sliding_mode_law.PAPER_GAINS["w1"]}
