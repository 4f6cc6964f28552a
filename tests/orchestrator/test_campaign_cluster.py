"""Campaigns on clusters that share no disk with the client, lose a worker, or lose the client
(issue 13): each compares samples.csv byte for byte with the same seeded campaign run
undisturbed on a LocalCluster started by the campaign.

Short runs (step scenario, 1.5 s); one LocalCluster of 2 worker processes is shared by the
killed-worker and killed-client tests through its scheduler address.
"""
import json
import logging
import os
import re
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


# ----------------------------------------------------------------------------- a cluster on TLS

@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory):
    """(scheduler address, the cluster's certificate files, another CA's): a LocalCluster of one
    worker process on tls://127.0.0.1, every role with one certificate (Security.temporary: a
    self-signed certificate that is its own CA, needs the cryptography package)."""
    from distributed import LocalCluster
    from distributed.security import Security

    folder = tmp_path_factory.mktemp("tls")

    def written(security, name) -> dict:
        files = {"ca": security.tls_ca_file, "cert": security.tls_client_cert, "key": security.tls_client_key}
        for kind, pem in files.items():
            (folder / f"{name}-{kind}.pem").write_text(pem)
        return {kind: str(folder / f"{name}-{kind}.pem") for kind in files}

    security = Security.temporary()
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, protocol="tls://", host="127.0.0.1",
                           security=security, dashboard_address=None, scheduler_kwargs={"dashboard": False})
    try:
        yield cluster.scheduler_address, written(security, "cluster"), written(Security.temporary(), "other")
    finally:
        cluster.close()


def tiny_sweep_args(setup, out, *extra) -> list:
    """One controller, 2 samples of 0.1 s: what the TLS tests need of a sweep."""
    return ["sweep", setup["scenario"], "--controller", setup["controllers"][1], "--fmu-dir", str(Path(setup["plant"]).parent),
            "--samples", "2", "--vary", VARY[0], "--seed", "3", "--stop-time", "0.1", "--out", str(out), *extra]


def tls_options(files: dict) -> list:
    return ["--tls-ca-file", files["ca"], "--tls-cert", files["cert"], "--tls-key", files["key"]]


def test_a_sweep_on_a_tls_cluster_with_the_clients_certificates_as_options(tls_cluster, setup, tmp_path, capsys):
    address, files, _ = tls_cluster
    assert address.startswith("tls://127.0.0.1:")
    assert main(tiny_sweep_args(setup, tmp_path / "tls", "--scheduler", address, *tls_options(files))) == 0
    manifest = json.loads((tmp_path / "tls" / "manifest.json").read_text())
    assert manifest["cluster"] == {"kind": "external", "scheduler": address, "workers": 1}
    assert manifest["runs"]["ok"] == 2 and manifest["runs"]["failed"] == 0
    assert "2 runs: 2 ok, 0 failed" in capsys.readouterr().out


def test_the_clients_certificates_from_dasks_configuration_in_the_environment(tls_cluster):
    """The variables docs/campaigns.md names, read by Dask at import in a fresh interpreter."""
    address, files, _ = tls_cluster
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    env.update(DASK_DISTRIBUTED__COMM__TLS__CA_FILE=files["ca"], DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT=files["cert"],
               DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY=files["key"])
    code = ("import sys; from orchestrator.campaigns.campaign import start_cluster; "
            "from orchestrator.campaigns.cluster_security import client_security; "
            "client, _, info = start_cluster(sys.argv[1], security=client_security(sys.argv[1])); "
            "print(info['workers']); client.close()")
    done = subprocess.run([sys.executable, "-c", code, address], env=env, cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "1", done.stderr


def refusal(args: list, tmp_path) -> subprocess.CompletedProcess:
    """`hydroarm sweep` in a process of its own, with no Dask TLS configuration."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)


def test_a_client_without_the_certificates_is_refused_in_one_line(tls_cluster, setup, tmp_path):
    """Today's fault: a traceback ending in "TypeError: TLS expects a `ssl_context` argument"."""
    address, _, other = tls_cluster
    cases = {"none": ([], "is on TLS and the client has no CA file and no client certificate: "
                          "give --tls-ca-file, --tls-cert and --tls-key, or set Dask's configuration", False),
             "the cluster's CA only": (["--tls-ca-file", tls_cluster[1]["ca"]],
                                       "is on TLS and the client has no client certificate: give", False),
             "another CA's": (tls_options(other), "cannot connect (TLS certificate does not match", True)}
    for case, (options, expected, connected) in cases.items():
        done = refusal(tiny_sweep_args(setup, tmp_path / case, "--scheduler", address, *options), tmp_path)
        assert done.returncode == 1, (case, done.stdout, done.stderr)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"hydroarm sweep: error: --scheduler {address}"), (case, lines)
        assert expected in lines[0], (case, lines)
        # Refused before the campaign folder is made, unless the scheduler had to be asked.
        assert (tmp_path / case).exists() == connected, case


def test_an_address_that_accepts_and_never_answers_is_refused_at_the_timeout(tls_cluster):
    """A listening socket that no one reads: the kernel completes the connection, and Dask's
    handshake after it (which its connect timeout does not cover) would wait for ever."""
    import socket

    from orchestrator.campaigns.cluster_security import check_connection, client_security

    _, files, _ = tls_cluster
    with socket.create_server(("127.0.0.1", 0)) as mute:
        port = mute.getsockname()[1]
        for address in (f"tcp://127.0.0.1:{port}", f"tls://127.0.0.1:{port}"):
            security = client_security(address, files["ca"], files["cert"], files["key"]) if address.startswith("tls") else None
            t0 = time.monotonic()
            with pytest.raises(CampaignError, match=re.escape(f"--scheduler {address}: cannot connect (no answer within 1 s)")):
                check_connection(address, security, timeout_s=1.0)
            assert time.monotonic() - t0 < 8.0, address  # the 1 s timeout honoured (a bound on a hang, not a speed measure)


def test_certificates_for_a_plain_scheduler_are_refused(setup, tmp_path, tls_cluster):
    _, files, _ = tls_cluster
    for scheduler, expected in (("tcp://127.0.0.1:9", "but --scheduler tcp://127.0.0.1:9 is not on TLS: use tls://"),
                                (None, "apply to --scheduler tls://")):
        with pytest.raises(CampaignError, match=re.escape(expected)):
            campaign(setup, tmp_path / "plain", scheduler=scheduler, tls_ca_file=files["ca"])
    with pytest.raises(CampaignError, match=re.escape("--tls-cert /nonexistent.pem: no such file")):
        campaign(setup, tmp_path / "plain", scheduler="tls://127.0.0.1:9", tls_cert="/nonexistent.pem")
    with pytest.raises(CampaignError, match=r"the client's TLS certificates cannot be used \(.*KEY_VALUES_MISMATCH"):
        campaign(setup, tmp_path / "plain", scheduler="tls://127.0.0.1:9", tls_ca_file=files["ca"],
                 tls_cert=files["cert"], tls_key=tls_cluster[2]["key"])  # another certificate's key
    assert not (tmp_path / "plain").exists()


@pytest.mark.parametrize("address, warned", [
    ("tcp://127.0.0.1:8786", False), ("127.0.0.3:8786", False), ("tcp://[::1]:8786", False),
    ("tcp://localhost:8786", False), ("tls://10.1.2.3:8786", False),
    ("tcp://10.1.2.3:8786", True), ("10.1.2.3:8786", True), ("tcp://[2001:db8::5]:8786", True),
    ("ws://192.0.2.7:8786", True)])
def test_plain_tcp_beyond_loopback_is_named(address, warned):
    """Addresses only parsed: nothing is contacted."""
    from orchestrator.campaigns.cluster_security import plain_exposure

    message = plain_exposure(address)
    assert (message is not None) == warned, message
    if warned:
        assert message.startswith(f"--scheduler {address}: plain ") and "not a loopback address" in message


def test_a_sweep_on_plain_tcp_beyond_loopback_warns_before_connecting(setup, tmp_path, monkeypatch, caplog):
    """The connection is replaced by a refusal, so that no address beyond loopback is contacted."""
    from orchestrator.campaigns import campaign as campaign_module

    def refuse(address, security):
        raise CampaignError(f"--scheduler {address}: cannot connect (not tried: the test)")

    monkeypatch.setattr(campaign_module, "check_connection", refuse)
    with caplog.at_level(logging.WARNING, logger="hydroarm.campaign"):
        assert main(tiny_sweep_args(setup, tmp_path / "far", "--scheduler", "tcp://10.1.2.3:8786")) == 1
    warnings = [r.getMessage() for r in caplog.records if r.name == "hydroarm.campaign"]
    assert len(warnings) == 1 and "plain tcp:// to 10.1.2.3, which is not a loopback address" in warnings[0]
