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

# `hydroarm simulate` with one function replaced by one that first sends the process a SIGINT
# (once): the Ctrl-C comes, deterministically, at that point of the run. argv: the module, the
# function's dotted name in it, then hydroarm's arguments.
SIGINT_AT = """
import importlib, os, signal, sys
module, name = importlib.import_module(sys.argv[1]), sys.argv[2]
owner = module
for part in name.split(".")[:-1]:
    owner = getattr(owner, part)
attribute = name.split(".")[-1]
original, sent = getattr(owner, attribute), []
def after_ctrl_c(*args, **kwargs):
    if not sent:
        sent.append(True)
        os.kill(os.getpid(), signal.SIGINT)
    return original(*args, **kwargs)
setattr(owner, attribute, after_ctrl_c)
from orchestrator.cli import main
sys.exit(main(sys.argv[3:]))
"""

# From the last step to the complete folder, the worst moments: the outcome of the last step
# (the stepping loop's flag was restored here before), the FMUs' release, the metrics, the
# staging folder's creation of results.csv.
AFTER_THE_LAST_STEP = [("orchestrator.core.algorithm", "_outcome"), ("orchestrator.core.system", "Component.free"),
                       ("orchestrator.core.results", "metrics_of"), ("orchestrator.core.results", "write_csv")]


@pytest.mark.parametrize("module, function", AFTER_THE_LAST_STEP, ids=[f for _, f in AFTER_THE_LAST_STEP])
def test_ctrl_c_after_the_last_step_keeps_the_finished_run(fmu_dir, scenarios_dir, tmp_path, module, function):
    out = tmp_path / "runs" / "sine"
    done = subprocess.run([sys.executable, "-c", SIGINT_AT, module, function, "simulate", str(scenarios_dir / "sine.toml"),
                           "--stop-time", str(STOP_S), "--fmu-dir", str(fmu_dir), "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 130, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last == f"hydroarm simulate: interrupted after the run's last step: its results were finished first, kept in {out}"
    assert "Traceback" not in done.stderr and "Fatal" not in done.stderr
    with open(out / "results.csv") as handle:
        times = [float(row["time"]) for row in csv.DictReader(handle)]
    assert len(times) == 101 and times[-1] == pytest.approx(STOP_S)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is True and json.loads((out / "metrics.json").read_text())["complete"] is True
    assert not (out / "INCOMPLETE").exists() and (out / "tracking.png").is_file()
    assert sorted(p.name for p in out.parent.iterdir()) == ["sine"]  # no staging folder, no lock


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
