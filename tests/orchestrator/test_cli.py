"""The hydroarm command line, its outputs and its error paths (plain message, exit 1, no traceback)."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.cli import build_parser, main

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def faulty_plant(tmp_path_factory):
    from fmu_build.builder import FmuRecipe, build_fmu

    return build_fmu(FmuRecipe("FaultyArm", DATA / "faulty_arm_slave.py"), tmp_path_factory.mktemp("faulty"))


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


@pytest.mark.parametrize("command", ["build", "simulate", "compare", "validate", "info", "sweep", "export-ssp", "export-fmu"])
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args([command, "--help"])
    assert info.value.code == 0
    assert command in capsys.readouterr().out


def test_build_writes_every_fmu(tmp_path, capsys):
    code, out, _ = run_cli(capsys, "build", "--out", tmp_path)
    assert code == 0
    assert sorted(p.name for p in tmp_path.glob("*.fmu")) == ["HydraulicArm.fmu", "HydraulicArmME.fmu", "PIDController.fmu",
                                                              "SlidingModeController.fmu", "Trajectory.fmu"]


def test_simulate_writes_a_run_folder(fmu_dir, scenarios_dir, tmp_path, capsys):
    out_dir = tmp_path / "run"
    code, out, _ = run_cli(capsys, "simulate", scenarios_dir / "step.toml", "--fmu-dir", fmu_dir, "--stop-time", "1",
                           "--set", "plant.M=25", "--set", "plant.theta0=16deg", "--algorithm", "jacobi", "--out", out_dir)
    assert code == 0, out
    manifest = json.loads((out_dir / "manifest.json").read_text())
    assert manifest["parameters"]["plant"]["M"] == 25.0
    assert manifest["parameters"]["plant"]["theta0"] == pytest.approx(0.27925268031909273)
    assert manifest["algorithm"] == "jacobi"
    assert (out_dir / "tracking.png").stat().st_size > 1000


def test_simulate_with_pid_controller(fmu_dir, scenarios_dir, tmp_path, capsys):
    # Issue 10's stiff-oil PID (its gains given, no feed-forward: that law exactly, as
    # tests/orchestrator/test_html_report.py runs it): the PID's kick empties the head side
    # (measured: from 0.04 s on): metrics.json counts the time at the floor from the recorded
    # pressures, sample interval by sample interval; the plant's own count sums its internal
    # steps (docs/model.md), so the two differ by less than one 5 ms step per entry to or exit
    # from the floor that the samples show.
    code, out, _ = run_cli(capsys, "simulate", scenarios_dir / "sine.toml", "--fmu-dir", fmu_dir, "--stop-time", "0.5",
                           "--controller", fmu_dir / "PIDController.fmu", "--out", tmp_path / "pid",
                           "--set", "controller.gain_rule=given", "--set", "controller.Kp=700", "--set", "controller.Ki=5600",
                           "--set", "controller.feed_forward=none")
    assert code == 0
    manifest = json.loads((tmp_path / "pid" / "manifest.json").read_text())
    assert manifest["fmus"]["controller"]["modelIdentifier"] == "PIDController"
    metrics = json.loads((tmp_path / "pid" / "metrics.json").read_text())
    with open(tmp_path / "pid" / "results.csv", newline="") as handle:
        last = list(csv.DictReader(handle))[-1]
    assert metrics["cavitation_time_s"] > 0.0
    with open(tmp_path / "pid" / "results.csv", newline="") as handle:
        at_floor = [min(float(row["plant.p1"]), float(row["plant.p2"])) <= -1e5 for row in csv.DictReader(handle)]
    crossings = sum(a != b for a, b in zip(at_floor, at_floor[1:]))
    assert crossings >= 1
    assert abs(metrics["cavitation_time_s"] - float(last["plant.cavitation_time"])) < 0.005 * crossings
    assert metrics["relief_time_s"] == 0.0 == float(last["plant.relief_time"])
    assert f"cavitation_time_s                  {metrics['cavitation_time_s']}" in out


@pytest.mark.parametrize("extra,message", [
    (["--controller", "/nonexistent/C.fmu"], "FMU not found: /nonexistent/C.fmu"),
    (["--set", "plant.Mass=3"], "no parameter or input named 'Mass'"),
    (["--set", "robot.M=3"], "unknown component 'robot'"),
    (["--set", "plantM3"], "expected component.name=value"),
    (["--set", "plant.m=-2"], "m = -2"),
])
def test_simulate_errors_are_plain(fmu_dir, scenarios_dir, tmp_path, capsys, extra, message):
    code, out, err = run_cli(capsys, "simulate", scenarios_dir / "sine.toml", "--fmu-dir", fmu_dir, "--out", tmp_path / "x", *extra)
    assert code == 1
    assert message in err


def test_bad_scenario_file(tmp_path, capsys, fmu_dir):
    bad = tmp_path / "bad.toml"
    bad.write_text("[run]\nstop_time = 'long'\n")
    code, _, err = run_cli(capsys, "simulate", bad, "--fmu-dir", fmu_dir)
    assert code == 1 and "run.stop_time" in err
    code, _, err = run_cli(capsys, "simulate", tmp_path / "missing.toml", "--fmu-dir", fmu_dir)
    assert code == 1 and "scenario file not found" in err
    broken = tmp_path / "broken.toml"
    broken.write_text("[run\n")
    code, _, err = run_cli(capsys, "simulate", broken, "--fmu-dir", fmu_dir)
    assert code == 1 and "not valid TOML" in err


def test_fmu_failing_mid_run(fmu_dir, scenarios_dir, faulty_plant, tmp_path, capsys):
    out_dir = tmp_path / "fail"
    code, out, err = run_cli(capsys, "simulate", scenarios_dir / "sine.toml", "--fmu-dir", fmu_dir, "--plant", faulty_plant,
                             "--out", out_dir)
    assert code == 1
    assert "injected failure" in err and "t = 0.2" in err
    assert (out_dir / "INCOMPLETE").exists()
    assert (out_dir / "results.csv").read_text().count("\n") == 1 + 41  # header + rows 0 .. 0.2 s


def test_compare_table(fmu_dir, scenarios_dir, tmp_path, capsys):
    code, out, _ = run_cli(capsys, "compare", scenarios_dir / "sine.toml", scenarios_dir / "step.toml", "--fmu-dir", fmu_dir,
                           "--controller", fmu_dir / "SlidingModeController.fmu", "--controller", fmu_dir / "PIDController.fmu",
                           "--stop-time", "1", "--out", tmp_path / "cmp")
    assert code == 0
    table = (tmp_path / "cmp" / "compare.md").read_text()
    assert table.count("| sine |") == 2 and table.count("| step |") == 2
    assert "SlidingModeController" in out and "PIDController" in out
    assert (tmp_path / "cmp" / "compare.csv").exists()
    assert (tmp_path / "cmp" / "sine__overlay" / "tracking.png").exists()


def test_validate_good_and_bad(fmu_dir, tmp_path, capsys):
    fmus = sorted(fmu_dir.glob("*.fmu"))  # the Model Exchange plant too: its smoke test integrates a step
    code, out, _ = run_cli(capsys, "validate", *fmus)
    assert code == 0 and out.count("no problems found") == len(fmus) == 5, out
    bogus = tmp_path / "bogus.fmu"
    bogus.write_bytes(b"PK\x05\x06" + b"\0" * 18)
    code, out, err = run_cli(capsys, "validate", bogus)
    assert code == 1 and "problem" in out


def test_info(fmu_dir, capsys, tmp_path):
    code, out, _ = run_cli(capsys, "info", fmu_dir / "HydraulicArm.fmu")
    assert code == 0 and "i_valve" in out and "beta_e" in out
    code, _, err = run_cli(capsys, "info", tmp_path / "none.fmu")
    assert code == 1 and "FMU not found" in err


def test_info_into_a_closed_pipe_is_not_called_an_unreadable_fmu(fmu_dir):
    """`hydroarm info F | head`: the reader closes the pipe before the listing is written."""
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "info", str(fmu_dir / "HydraulicArm.fmu")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # before the command has imported fmpy, let alone printed
    err = proc.stderr.read().decode()
    assert proc.wait() == 1
    assert "not a readable FMU" not in err and "Traceback" not in err and "BrokenPipe" not in err, err


def test_console_script_runs(tmp_path):
    exe = Path(sys.executable).parent / "hydroarm"
    if not exe.exists():
        pytest.skip("console script not installed in this environment")
    proc = subprocess.run([str(exe), "simulate", "/nonexistent.toml"], capture_output=True, text=True)
    assert proc.returncode == 1
    assert "scenario file not found" in proc.stderr and "Traceback" not in proc.stderr


def test_simulate_never_replaces_a_folder_that_is_not_a_run_folder(fmu_dir, scenarios_dir, tmp_path, capsys, monkeypatch):
    """--out naming a folder of the user's files, a file, or the current folder is refused in one
    line before the run, and nothing of it is touched (before: the folder was removed and replaced)."""
    precious = tmp_path / "precious"
    (precious / "sub").mkdir(parents=True)
    (precious / "thesis.tex").write_text("chapter 1")
    (precious / "sub" / "data.csv").write_text("1,2")
    a_file = tmp_path / "notes.txt"
    a_file.write_text("keep")
    (tmp_path / "work").mkdir()
    for cwd, out, words in ((tmp_path / "work", precious, "holds files and is not a run folder"),
                            (tmp_path / "work", a_file, "is not a folder"),
                            (precious, Path("."), "is the current folder"), (precious, tmp_path, "is the current folder or holds it")):
        monkeypatch.chdir(cwd)
        code, _, err = run_cli(capsys, "simulate", scenarios_dir / "sine.toml", "--fmu-dir", fmu_dir, "--stop-time", "0.01",
                                "--out", out)
        assert code == 1 and words in err and len(err.strip().splitlines()) == 1, err
    assert (precious / "thesis.tex").read_text() == "chapter 1" and (precious / "sub" / "data.csv").read_text() == "1,2"
    assert a_file.read_text() == "keep"
    assert sorted(p.name for p in precious.iterdir()) == ["sub", "thesis.tex"]  # no staging folder left either
    # A run folder, and an empty folder, are replaced as before.
    run_folder = tmp_path / "runs" / "sine"
    for _ in range(2):
        code, _, err = run_cli(capsys, "simulate", scenarios_dir / "sine.toml", "--fmu-dir", fmu_dir, "--stop-time", "0.01",
                                "--out", run_folder)
        assert code == 0 and (run_folder / "manifest.json").is_file(), err
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, err = run_cli(capsys, "simulate", scenarios_dir / "sine.toml", "--fmu-dir", fmu_dir, "--stop-time", "0.01",
                            "--out", empty)
    assert code == 0 and (empty / "manifest.json").is_file(), err
