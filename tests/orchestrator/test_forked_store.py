"""A forked child does not touch its parent's extracted FMUs (issue 24, item 2), and two
processes extracting one FMU into one folder never see half of it
(orchestrator/core/file_cache.py: a folder and a store belong to the process that made them;
an extraction is renamed into place under a flock).

Each case runs tests/data/forked_store_users.py in a fresh interpreter with a cache root of its
own, so that the pids of the folders under it are the script's and its children's only."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.core import file_cache

USERS = Path(__file__).resolve().parents[1] / "data" / "forked_store_users.py"


def run_users(mode: str, scenarios_dir, fmu_dir, tmp_path) -> tuple:
    """(what the script saw, its cache root)."""
    root, work = tmp_path / "cache", tmp_path / "work"
    work.mkdir()
    env = dict(os.environ, **{file_cache.CACHE_DIR_ENV: str(root)}, OPENBLAS_NUM_THREADS="1",
               MPLCONFIGDIR=str(tmp_path / "mpl"))
    done = subprocess.run([sys.executable, str(USERS), mode, str(scenarios_dir / "step.toml"), str(fmu_dir), str(work)],
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(done.stdout.splitlines()[-1]), root


def test_a_forked_child_running_an_ssp_package_leaves_the_parents_fmus_in_place(scenarios_dir, fmu_dir, tmp_path):
    """Today's fault: the child's exit removed the parent's folder, and the parent's next run
    failed ("Cannot find shared library .../Trajectory.so")."""
    seen, root = run_users("fork", scenarios_dir, fmu_dir, tmp_path)
    assert seen["child_exit"] == 0
    assert len(seen["before"]) == 21  # 0.1 s in 5 ms steps, and t = 0
    assert seen["after"] == seen["before"] and seen["child"] == seen["before"]
    assert seen["folder_kept"]
    assert seen["owners"] == [seen["parent"]]  # the child removed its own folder, and only it
    assert not root.exists()  # the parent's goes at its exit


def test_fork_pool_workers_running_an_ssp_package_leave_the_parents_fmus_in_place(scenarios_dir, fmu_dir, tmp_path):
    """A multiprocessing Pool (fork): its workers end with os._exit after multiprocessing's own
    exit handlers, not atexit; each removes its folder there."""
    seen, root = run_users("pool", scenarios_dir, fmu_dir, tmp_path)
    assert len(seen["children"]) == 4 and all(theta == seen["before"] for theta in seen["children"])
    assert seen["after"] == seen["before"] and seen["folder_kept"]
    workers = seen["workers"]
    assert seen["parent"] not in workers
    assert set(seen["owners_while_pool"]) == {seen["parent"], *workers}  # a folder of its own each
    assert seen["owners"] == [seen["parent"]]
    assert not root.exists()


def test_two_processes_extracting_one_fmu_into_one_folder_never_see_half_of_it(scenarios_dir, fmu_dir, tmp_path):
    seen, _ = run_users("shared", scenarios_dir, fmu_dir, tmp_path)
    assert seen["exits"] == [0, 0]
    # Halfway through the first child's extraction, nothing is under the name a reader takes.
    assert "extracted" not in seen["names_halfway"], seen["names_halfway"]
    assert [n for n in seen["names_halfway"] if n.endswith(".part")]
    # The parent waited for the child's extraction and the second child took it, whole and untouched.
    assert seen["extractions"] == [1, 0, 0]
    assert seen["complete"] and seen["unchanged"]


def test_an_interrupted_extraction_leaves_nothing_taken_for_one(fmu_dir, tmp_path, monkeypatch):
    """Ctrl-C inside fmpy's extract removes its staging folder; one left by a killed process is
    removed by the next extraction, which is whole."""
    from orchestrator.core import system

    store = file_cache.FmuStore(tmp_path / "store")
    previous = file_cache.use_store(store)
    try:
        extract = system.extract

        def interrupted(path, unzipdir, include):
            extract(path, unzipdir=unzipdir, include=lambda name: name == "modelDescription.xml")
            raise KeyboardInterrupt

        monkeypatch.setattr(system, "extract", interrupted)
        with pytest.raises(KeyboardInterrupt):
            system.extracted_fmu(fmu_dir / "Trajectory.fmu")
        [entry] = (tmp_path / "store").iterdir()
        assert sorted(p.name for p in entry.iterdir()) == ["extract.lock"]
        (entry / "extracted.killed.part" / "binaries").mkdir(parents=True)  # as a SIGKILL leaves it
        monkeypatch.setattr(system, "extract", extract)
        unzip_dir, md, sha = system.extracted_fmu(fmu_dir / "Trajectory.fmu")
        assert entry == store.entry_folder(sha) and Path(unzip_dir) == entry / "extracted"
        assert sorted(p.name for p in entry.iterdir()) == ["extract.lock", "extracted"]
        assert (entry / "extracted" / "modelDescription.xml").is_file() and md.coSimulation is not None
        assert list((entry / "extracted" / "binaries").iterdir())
    finally:
        file_cache.use_store(previous)
    assert not (tmp_path / "store").exists()


def test_a_child_forked_during_an_extraction_does_not_keep_its_lock(tmp_path):
    """A thread holds an FMU's extraction lock when the process forks; once that thread lets go,
    the lock is free for every process although the child lives on (before: the child's copy of
    the descriptor held the flock until the child exited, and the next extraction waited)."""
    import fcntl
    import threading

    store = file_cache.FmuStore(tmp_path / "store")
    entered, release = threading.Event(), threading.Event()

    def extract():
        with store.extraction_lock("0" * 64):
            entered.set()
            release.wait(10)

    holder = threading.Thread(target=extract)
    holder.start()
    assert entered.wait(10)
    child_may_exit_r, child_may_exit_w = os.pipe()
    child_ready_r, child_ready_w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child (its at-fork hooks have run): alive until the parent has checked the lock
        os.close(child_may_exit_w)
        os.write(child_ready_w, b"x")
        os.read(child_may_exit_r, 1)
        os._exit(0)
    os.close(child_may_exit_r)
    os.close(child_ready_w)
    try:
        assert os.read(child_ready_r, 1) == b"x"
        os.close(child_ready_r)
        release.set()
        holder.join(10)
        fd = os.open(store.entry_folder("0" * 64) / "extract.lock", os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # BlockingIOError while the child holds it
        finally:
            os.close(fd)
    finally:
        os.write(child_may_exit_w, b"x")
        os.close(child_may_exit_w)
        os.waitpid(pid, 0)
