"""Nothing lost, nothing left (issue 28, item 3): Ctrl-C after a run's last step (the FMUs'
release, the metrics, the write of its folder) waits for the folder to be complete and then
exits 130 saying where it is; the staging folder
of a run killed with SIGKILL (its results.bin) is removed by the next run to the same --out, as
the FMU cache reclaims a killed process's extractions (core/file_cache.py)."""
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchestrator.cli import main
from orchestrator.core.results import STREAMED_ROWS, staging_folder

STOP_S = 0.5  # 100 steps of 5 ms: 101 rows

# `hydroarm simulate` with functions replaced by ones that send the process a SIGINT at one of
# their calls: the Ctrl-C comes, deterministically, at that point of the run. argv: a JSON list
# of [module, the function's dotted name in it, which call (1 = the first)], then hydroarm's
# arguments.
SIGINTS_AT = """
import importlib, json, os, signal, sys
for module, name, nth in json.loads(sys.argv[1]):
    owner = importlib.import_module(module)
    for part in name.split(".")[:-1]:
        owner = getattr(owner, part)
    attribute = name.split(".")[-1]
    def after_ctrl_c(*args, _original=getattr(owner, attribute), _calls=[], _nth=nth, **kwargs):
        _calls.append(True)
        if len(_calls) == _nth:
            os.kill(os.getpid(), signal.SIGINT)
        return _original(*args, **kwargs)
    setattr(owner, attribute, after_ctrl_c)
from orchestrator.cli import main
sys.exit(main(sys.argv[2:]))
"""

def _simulate_with_ctrl_c(at, fmu_dir, scenarios_dir, out):
    """(stderr's last line, the times of results.csv) of `hydroarm simulate` on the sine for
    STOP_S, with a SIGINT at each call of `at` (SIGINTS_AT); it must exit 130, no traceback."""
    done = subprocess.run([sys.executable, "-c", SIGINTS_AT, json.dumps(at), "simulate", str(scenarios_dir / "sine.toml"),
                           "--stop-time", str(STOP_S), "--fmu-dir", str(fmu_dir), "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 130, done.stderr
    assert "Traceback" not in done.stderr and "Fatal" not in done.stderr
    with open(out / "results.csv") as handle:
        times = [float(row["time"]) for row in csv.DictReader(handle)]
    return done.stderr.strip().splitlines()[-1], times


# From the last step to the complete folder, the worst moments: the outcome of the last step
# (the stepping loop's flag was restored here before), the FMUs' release, the metrics, the
# staging folder's creation of results.csv.
AFTER_THE_LAST_STEP = [("orchestrator.core.algorithm", "_outcome"), ("orchestrator.core.system", "Component.free"),
                       ("orchestrator.core.results", "metrics_of"), ("orchestrator.core.results", "write_csv")]


@pytest.mark.parametrize("module, function", AFTER_THE_LAST_STEP, ids=[f for _, f in AFTER_THE_LAST_STEP])
def test_ctrl_c_after_the_last_step_keeps_the_finished_run(fmu_dir, scenarios_dir, tmp_path, module, function):
    out = tmp_path / "runs" / "sine"
    last, times = _simulate_with_ctrl_c([[module, function, 1]], fmu_dir, scenarios_dir, out)
    assert last == f"hydroarm simulate: interrupted after the run's last step: its results were finished first, kept in {out}"
    assert len(times) == 101 and times[-1] == pytest.approx(STOP_S)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is True and json.loads((out / "metrics.json").read_text())["complete"] is True
    assert not (out / "INCOMPLETE").exists() and (out / "tracking.png").is_file()
    assert sorted(p.name for p in out.parent.iterdir()) == ["sine"]  # no staging folder, no lock


def test_a_second_ctrl_c_while_an_interrupted_run_is_written_says_where_it_stopped(fmu_dir, scenarios_dir, tmp_path):
    """The first Ctrl-C at the progress bar's second call (after the step from 0.25 s: the loop
    stops at its next check, t = 0.255 s), the second as results.csv is written: the line said
    "interrupted after the run's last step: its results were finished first" of a run that had
    not finished. It says where the run stopped, as a single Ctrl-C does, and the folder is there,
    marked INCOMPLETE."""
    out = tmp_path / "runs" / "sine"
    at = [["orchestrator.core.progress", "ProgressBar.__call__", 2], ["orchestrator.core.results", "write_csv", 1]]
    last, times = _simulate_with_ctrl_c(at, fmu_dir, scenarios_dir, out)
    assert last == f"hydroarm simulate: interrupted at t = 0.255 s (results up to that point are in {out}, marked INCOMPLETE)"
    assert len(times) == 52 and times[-1] == pytest.approx(0.255)
    assert (out / "INCOMPLETE").read_text() == "interrupted at t = 0.255 s\n"
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
    assert sorted(p.name for p in out.parent.iterdir()) == ["sine"]


def _staging_beside(out):
    if not out.parent.is_dir():
        return []
    return [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.") and p.is_dir()]


def test_a_killed_runs_staging_folder_is_reclaimed_by_the_next_run_to_the_same_out(fmu_dir, scenarios_dir, tmp_path):
    out = tmp_path / "runs" / "sine"
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "simulate", str(scenarios_dir / "sine.toml"),
                             "--stop-time", "600", "--fmu-dir", str(fmu_dir), "--out", str(out)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and not any((p / STREAMED_ROWS).is_file() for p in _staging_beside(out)):
            time.sleep(0.05)
        time.sleep(1.0)  # stepping, its rows streaming into results.bin
        assert proc.poll() is None, "the run ended before it was killed"
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=60) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    left = _staging_beside(out)
    assert len(left) == 1 and (left[0] / STREAMED_ROWS).is_file()  # what the issue found
    lock = left[0].with_name(left[0].name + ".lock")
    assert lock.is_file()
    assert main(["simulate", str(scenarios_dir / "sine.toml"), "--stop-time", "0.02", "--fmu-dir", str(fmu_dir),
                 "--out", str(out)]) == 0
    assert not left[0].exists() and not lock.exists()
    assert sorted(p.name for p in out.parent.iterdir()) == ["sine"] and (out / "results.csv").is_file()


def test_a_live_runs_staging_folder_is_not_reclaimed(tmp_path):
    out = tmp_path / "runs" / "sine"
    with staging_folder(out) as first:
        (first / STREAMED_ROWS).write_bytes(b"\0" * 64)
        with staging_folder(out) as second:  # another run to the same --out, while the first lives
            assert first.is_dir() and (first / STREAMED_ROWS).is_file() and second.is_dir()
        assert not second.exists() and first.is_dir()
    assert list(out.parent.iterdir()) == []


# A process that makes a staging folder for argv[1], streams a few bytes into it, says its path
# and then waits (to be killed, or to live while the test runs).
HOLD_A_STAGING_FOLDER = """
import sys, time
from pathlib import Path
from orchestrator.core.results import STREAMED_ROWS, staging_folder
with staging_folder(Path(sys.argv[1])) as folder:
    (folder / STREAMED_ROWS).write_bytes(bytes(64))
    print(folder, flush=True)
    time.sleep(600)
"""


def _holding(out):
    proc = subprocess.Popen([sys.executable, "-c", HOLD_A_STAGING_FOLDER, str(out)], stdout=subprocess.PIPE, text=True)
    return proc, Path(proc.stdout.readline().strip())


def test_a_killed_runs_staging_folder_is_reclaimed_by_a_run_to_another_out_beside_it_and_a_live_one_is_not(tmp_path):
    runs = tmp_path / "runs"
    killed, killed_folder = _holding(runs / "first")
    live, live_folder = _holding(runs / "second")
    try:
        killed.send_signal(signal.SIGKILL)
        assert killed.wait(timeout=60) == -signal.SIGKILL
        assert (killed_folder / STREAMED_ROWS).is_file() and killed_folder.name.startswith(".first.hydroarm-staging.")
        # a user's own hidden files beside the run folders, named as the staging folders once were
        (runs / ".notes.1234.abcdefgh").mkdir()
        (runs / ".notes.1234.abcdefgh.lock").write_text("")
        with staging_folder(runs / "third") as third:  # a later run, to another --out in the same folder
            assert third.is_dir()
            assert not killed_folder.exists() and not killed_folder.with_name(killed_folder.name + ".lock").exists()
            assert (live_folder / STREAMED_ROWS).is_file() and live_folder.with_name(live_folder.name + ".lock").is_file()
        assert (runs / ".notes.1234.abcdefgh").is_dir() and (runs / ".notes.1234.abcdefgh.lock").is_file()
    finally:
        for proc in (killed, live):
            if proc.poll() is None:
                proc.kill()
            proc.wait()
    with staging_folder(runs / "fourth"):  # the live one killed meanwhile: now it is reclaimed too
        assert not live_folder.exists()
    assert sorted(p.name for p in runs.iterdir()) == [".notes.1234.abcdefgh", ".notes.1234.abcdefgh.lock"]
