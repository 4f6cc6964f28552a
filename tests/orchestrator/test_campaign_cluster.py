"""Campaigns on clusters that share no disk with the client, lose a worker, or lose the client
(issue 13): each compares samples.csv byte for byte with the same seeded campaign run
undisturbed on a LocalCluster started by the campaign.

Short runs (step scenario, 1.5 s); one LocalCluster of 2 worker processes is shared by the
killed-worker and killed-client tests through its scheduler address.
"""
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from orchestrator.campaigns.campaign import run_campaign
from orchestrator.campaigns.campaign_report import SamplesFile
from orchestrator.campaigns.fmu_shipping import ShippedFmu, local_fmu_path
from orchestrator.campaigns.sampling import CampaignError, make_definition
from orchestrator.cli import main

REPO = Path(__file__).resolve().parents[2]
STOP = 1.5
VARY = ["plant.M=uniform(22,33)", "plant.b1=uniform(1,6)"]
SAMPLES, SEED = 8, 11
TOTAL = 2 * SAMPLES


def definition(seed=SEED):
    return make_definition(SAMPLES, VARY, [], seed=seed)


@pytest.fixture(scope="module")
def setup(fmu_dir, scenarios_dir):
    return {"scenario": str(scenarios_dir / "step.toml"),
            "controllers": [str(fmu_dir / "SlidingModeController.fmu"), str(fmu_dir / "PIDController.fmu")],
            "plant": str(fmu_dir / "HydraulicArm.fmu"), "trajectory": str(fmu_dir / "Trajectory.fmu")}


def campaign(setup, out, **kwargs):
    return run_campaign(setup["scenario"], setup["controllers"], kwargs.pop("definition", definition()), out,
                        stop_time=STOP, plant=setup["plant"], trajectory=setup["trajectory"], rerun_worst=False, **kwargs)


@pytest.fixture(scope="module")
def reference_folder(tmp_path_factory, setup):
    """The undisturbed campaign: a LocalCluster of 2 processes started by the campaign."""
    result = campaign(setup, tmp_path_factory.mktemp("reference") / "sweep", workers=2)
    assert result.manifest["runs"]["ok"] == TOTAL, [r["error"] for r in result.rows]
    return result.out_dir


@pytest.fixture(scope="module")
def reference(reference_folder):
    return (reference_folder / "samples.csv").read_bytes()


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                           scheduler_kwargs={"dashboard": False})
    yield cluster
    cluster.close()


def data_rows(path: Path) -> int:
    return max(path.read_bytes().count(b"\n") - 1, 0) if path.is_file() else 0


def wait_for_rows(path: Path, n: int, alive=lambda: True, timeout_s=120.0):
    deadline = time.monotonic() + timeout_s
    while data_rows(path) < n:
        if not alive() or time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


# ----------------------------------------------------------------------------- FMUs by content

def test_shipped_fmu_is_written_once_and_its_hash_checked(fmu_dir):
    fmu = ShippedFmu.read(fmu_dir / "Trajectory.fmu")
    path = local_fmu_path(fmu)
    assert path.name == "Trajectory.fmu" and path.read_bytes() == (fmu_dir / "Trajectory.fmu").read_bytes()
    assert path.parent.name == fmu.sha256 and local_fmu_path(fmu) == path
    corrupted = ShippedFmu("Trajectory.fmu", "0" * 64, fmu.data)
    with pytest.raises(ValueError, match="do not have the client's sha256 000000000000"):
        local_fmu_path(corrupted)


def _mount_namespace_problem(folder: Path) -> str:
    """Why a worker cannot be started with `folder` hidden, or '' if it can."""
    if shutil.which("unshare") is None:
        return "unshare not found (Debian package util-linux)"
    probe = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                            f"mount -t tmpfs hydroarm-probe {shlex.quote(str(folder))}"], capture_output=True, text=True)
    if probe.returncode:
        return f"no mount namespace here (unshare -m; needs root or CAP_SYS_ADMIN): {probe.stderr.strip()}"
    return ""


def test_workers_that_cannot_see_the_fmus_match_the_local_cluster(tmp_path_factory, setup, reference, tmp_path):
    """A scheduler and two `dask worker` processes, each in a mount namespace where tmpfs hides
    the test's whole temporary tree (the FMUs, the output folders) and the repository's fmus/."""
    from distributed import Client, LocalCluster

    hidden = [tmp_path_factory.getbasetemp()] + ([REPO / "fmus"] if (REPO / "fmus").is_dir() else [])
    problem = _mount_namespace_problem(hidden[0])
    if problem:
        pytest.skip(problem)
    scheduler = LocalCluster(n_workers=0, processes=True, dashboard_address=None, scheduler_kwargs={"dashboard": False})
    workers = []
    try:
        mounts = " && ".join(f"mount -t tmpfs -o size=1m hydroarm-hidden {shlex.quote(str(d))}" for d in hidden)
        for k in range(2):
            script = (f"{mounts} && exec {shlex.quote(sys.executable)} -m distributed.cli.dask_worker "  # `dask worker`
                      f"{scheduler.scheduler_address} --nthreads 1 --no-dashboard --name hidden-{k} --local-directory /tmp")
            workers.append(subprocess.Popen(["unshare", "-m", "--propagation", "private", "sh", "-c", script],
                                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(scheduler.scheduler_address) as client:
            client.wait_for_workers(2, timeout=120)
            seen = client.run(os.path.exists, setup["plant"])
        assert os.path.exists(setup["plant"]) and list(seen.values()) == [False, False], seen
        result = campaign(setup, tmp_path / "hidden", scheduler=scheduler.scheduler_address)
        assert result.manifest["cluster"] == {"kind": "external", "scheduler": scheduler.scheduler_address, "workers": 2}
        assert (tmp_path / "hidden" / "samples.csv").read_bytes() == reference
    finally:
        for process in workers:
            process.terminate()
        for process in workers:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        scheduler.close()


# ----------------------------------------------------------------------------- a lost worker

def test_a_worker_killed_mid_campaign_loses_nothing(cluster, setup, reference, tmp_path):
    from distributed import Client

    with Client(cluster.scheduler_address) as client:
        pids = client.run(os.getpid)
    out = tmp_path / "killed_worker"
    victim = sorted(pids.values())[0]
    killed = {}

    def kill_a_worker_once_runs_finish():
        if wait_for_rows(out / "samples.csv", 2):
            killed["rows"] = data_rows(out / "samples.csv")
            os.kill(victim, signal.SIGKILL)

    killer = threading.Thread(target=kill_a_worker_once_runs_finish, daemon=True)
    killer.start()
    result = campaign(setup, out, scheduler=cluster.scheduler_address)
    killer.join()
    assert "rows" in killed and killed["rows"] < TOTAL, "the worker was not killed mid-campaign"
    with pytest.raises(ProcessLookupError):
        os.kill(victim, 0)
    assert [(r["sample"], r["controller"]) for r in result.rows] == \
        [(i, c) for i in range(SAMPLES) for c in ("SlidingModeController", "PIDController")]
    assert all(r["status"] == "ok" for r in result.rows), [r["error"] for r in result.rows]
    assert (out / "samples.csv").read_bytes() == reference


# ----------------------------------------------------------------------------- a lost client, resumed

def sweep_args(setup, out, scheduler, seed=SEED):
    args = ["sweep", setup["scenario"], "--plant", setup["plant"], "--fmu-dir", str(Path(setup["trajectory"]).parent),
            "--samples", str(SAMPLES), "--seed", str(seed), "--stop-time", str(STOP), "--scheduler", scheduler,
            "--out", str(out)]
    for controller in setup["controllers"]:
        args += ["--controller", controller]
    for vary in VARY:
        args += ["--vary", vary]
    return args


def test_a_killed_client_resumes_with_only_the_missing_runs(cluster, setup, reference, tmp_path, capsys):
    out = tmp_path / "killed_client"
    client = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *sweep_args(setup, out, cluster.scheduler_address)],
                              cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        reached = wait_for_rows(out / "samples.csv", 3, alive=lambda: client.poll() is None)
        os.kill(client.pid, signal.SIGKILL)
    finally:
        client.wait()
    assert reached and client.returncode == -signal.SIGKILL, f"the client ended before the kill: {client.stderr.read()}"
    kept = data_rows(out / "samples.csv")
    assert 3 <= kept < TOTAL
    assert not (out / "manifest.json").exists()  # nothing of the end was written
    # A kill between two write() calls of one row leaves it torn; the resume must drop such a line.
    with open(out / "samples.csv", "ab") as handle:
        handle.write(b"7,PIDContro")

    code = main(sweep_args(setup, out, cluster.scheduler_address))
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert f"{TOTAL} runs ({kept} already in the folder, {TOTAL - kept} run now): {TOTAL} ok" in printed.out
    assert (out / "samples.csv").read_bytes() == reference
    runs = json.loads((out / "manifest.json").read_text())["runs"]
    assert (runs["from_the_folder"], runs["run_now"], runs["ok"]) == (kept, TOTAL - kept, TOTAL)

    # The same command once more: nothing left to run, no cluster needed, the same file.
    assert main(sweep_args(setup, out, "tcp://127.0.0.1:9")) == 0
    assert "nothing left to run" in capsys.readouterr().out
    assert (out / "samples.csv").read_bytes() == reference
    assert json.loads((out / "manifest.json").read_text())["runs"]["run_now"] == 0


def test_another_definition_is_refused_saying_what_differs(setup, reference_folder, tmp_path, capsys):
    out = tmp_path / "folder"
    shutil.copytree(reference_folder, out)
    before = (out / "samples.csv").read_bytes()
    nowhere = "tcp://127.0.0.1:9"  # refused before any cluster is contacted
    assert main(sweep_args(setup, out, nowhere, seed=SEED + 1)) == 1
    err = capsys.readouterr().err
    assert "holds another campaign" in err and f"sweep.seed: {SEED} in the folder, {SEED + 1} now" in err
    other_controllers = dict(setup, controllers=setup["controllers"][::-1])
    with pytest.raises(CampaignError, match=r"controllers\[0\]: \"SlidingModeController\" in the folder, "
                                            r"\"PIDController\" now"):
        campaign(other_controllers, out, scheduler=nowhere)
    rebuilt = tmp_path / "rebuilt" / "SlidingModeController.fmu"  # same name, other content
    rebuilt.parent.mkdir()
    shutil.copy(setup["controllers"][1], rebuilt)
    with pytest.raises(CampaignError, match=r'fmu_sha256.SlidingModeController.controller: "[0-9a-f]+\.\.\. in the folder'):
        campaign(dict(setup, controllers=[str(rebuilt), setup["controllers"][1]]), out, scheduler=nowhere)
    with pytest.raises(CampaignError, match="scenario.stop_time: 1.5 in the folder, 2.0 now"):
        run_campaign(setup["scenario"], setup["controllers"], definition(), out, stop_time=2.0, plant=setup["plant"],
                     trajectory=setup["trajectory"], scheduler=nowhere)
    with pytest.raises(CampaignError, match=r"sweep.vary\[0\].high: 33.0 in the folder, 34.0 now"):
        campaign(setup, out, definition=make_definition(SAMPLES, ["plant.M=uniform(22,34)", VARY[1]], [], seed=SEED),
                 scheduler=nowhere)
    assert (out / "samples.csv").read_bytes() == before  # a refused campaign leaves the folder as it was


def test_samples_file_drops_a_torn_last_line(tmp_path):
    path = tmp_path / "samples.csv"
    first = SamplesFile(path, ["plant.M"])
    first.append({"sample": 0, "controller": "PID", "plant.M": 22.5, "status": "ok", "error": "a\nb"})
    first.handle.close()
    path.write_bytes(path.read_bytes() + b"1,PI")
    again = SamplesFile(path, ["plant.M"], keep_rows=True)
    assert [(r["sample"], r["plant.M"], r["error"]) for r in again.kept] == [("0", "22.5", "a b")]
    assert path.read_bytes().endswith(b"a b,\r\n")
    again.handle.close()
    path.write_bytes(b"sample,contr")  # killed while writing the header
    fresh = SamplesFile(path, ["plant.M"], keep_rows=True)
    fresh.handle.close()
    assert fresh.kept == [] and path.read_bytes().startswith(b"sample,controller,plant.M,")


def test_a_worker_without_hydroarm_is_named_before_any_run(cluster):
    from distributed import Client

    from orchestrator.campaigns.campaign import check_workers

    with Client(cluster.scheduler_address) as client:
        check_workers(client)  # the test's workers share the client's environment
        with pytest.raises(CampaignError, match=r"the workers need the hydroarm code the client has \(9.9 sources 0+\); "
                                                r"tcp://[0-9.:]+: 0\.\d+\.\d+ sources [0-9a-f]{12}, tcp://"):
            check_workers(client, code="9.9 sources 000000000000")  # as if the client had other code


def test_the_code_identity_changes_with_any_source_of_the_package(tmp_path):
    from orchestrator.campaigns.code_identity import PACKAGE_DIR, hydroarm_code

    same, edited = tmp_path / "same", tmp_path / "edited"
    for copy in (same, edited):
        shutil.copytree(PACKAGE_DIR, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (edited / "core" / "metrics.py").write_text((edited / "core" / "metrics.py").read_text() + "\n# one comment more\n")
    assert hydroarm_code(same) == hydroarm_code() != hydroarm_code(edited)
    assert hydroarm_code(edited).split(" sources ")[0] == hydroarm_code().split(" sources ")[0]  # the same version


def test_a_worker_that_joins_late_with_other_code_runs_nothing(setup, tmp_path):
    """check_workers sees no worker yet; the one that joins has hydroarm of the same version but
    an older checkout (one source differs): every task refuses, as a 'not run:' row naming the
    worker and both codes, which a resume runs again."""
    from distributed import Client, LocalCluster

    from orchestrator.campaigns.code_identity import PACKAGE_DIR, hydroarm_code

    other = tmp_path / "other_checkout"
    shutil.copytree(PACKAGE_DIR, other / "orchestrator", ignore=shutil.ignore_patterns("__pycache__"))
    metrics = other / "orchestrator" / "core" / "metrics.py"
    metrics.write_text(metrics.read_text() + "\n# an older checkout\n")
    scheduler = LocalCluster(n_workers=0, processes=True, dashboard_address=":0")
    worker = None
    outcome = {}
    try:
        thread = threading.Thread(target=lambda: outcome.update(result=campaign(
            setup, tmp_path / "late", scheduler=scheduler.scheduler_address)))
        thread.start()
        with Client(scheduler.scheduler_address) as watcher:  # join once the samples wait for a worker
            deadline = time.monotonic() + 120
            while watcher.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)) < TOTAL:
                assert thread.is_alive() and time.monotonic() < deadline, outcome
                time.sleep(0.05)
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", scheduler.scheduler_address,
                                   "--nthreads", "1", "--no-dashboard", "--name", "late"],
                                  env={**os.environ, "PYTHONPATH": str(other)}, cwd=tmp_path,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        thread.join(timeout=180)
        assert not thread.is_alive(), "the campaign did not end"
    finally:
        if worker is not None:
            worker.terminate()
            worker.wait(timeout=30)
        scheduler.close()
    rows = outcome["result"].rows
    assert len(rows) == TOTAL and {r["status"] for r in rows} == {"failed"}
    theirs = hydroarm_code(other / "orchestrator")
    assert theirs != hydroarm_code()
    for row in rows:
        assert row["error"].startswith("not run: worker tcp://") and row["max_abs_error_deg"] is None
        assert f"runs hydroarm {theirs}, the client {hydroarm_code()}" in row["error"]


_HOLD_THE_FOLDER = """
import sys, time
from pathlib import Path
from orchestrator.campaigns.resume import campaign_folder_lock
with campaign_folder_lock(Path(sys.argv[1])):
    print("held", flush=True)
    time.sleep(120)
"""


def test_a_second_client_on_the_same_folder_is_refused_until_the_first_is_gone(setup, reference, tmp_path):
    out = tmp_path / "shared"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", _HOLD_THE_FOLDER, str(out)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(CampaignError, match=rf"--out {out} is being written by another client \(pid {holder.pid} on "):
            campaign(setup, out, scheduler="tcp://127.0.0.1:9")  # refused before any cluster is contacted
        assert sorted(p.name for p in out.iterdir()) == ["campaign.lock"]  # nothing else was written
    finally:
        holder.kill()  # as a killed client: the kernel drops its lock
        holder.wait()
    campaign(setup, out, workers=2)
    assert (out / "samples.csv").read_bytes() == reference
    assert f"pid {os.getpid()} on " in (out / "campaign.lock").read_text()
