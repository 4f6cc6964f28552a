"""Processes forked from one that has used its FMU store, for tests/orchestrator/test_forked_store.py.
Run as `python forked_store_users.py MODE SCENARIO FMU_DIR WORK` in a fresh interpreter whose
$HYDROARM_CACHE_DIR is the test's; prints one JSON line of what it saw, exits 0 if every run
and check passed (a failed check: an AssertionError's traceback, exit 1).

MODE fork: the parent simulates SCENARIO, exports it as an SSP package (`hydroarm export-ssp`),
forks a child that simulates the package and ends normally (sys.exit through the interpreter's
shutdown, atexit included), then simulates again.
MODE pool: the same with a multiprocessing Pool of 2 workers (the 'fork' start method) that
simulate the package 4 times, closed and joined (each worker ends normally).
MODE shared: two processes with one store folder (FmuStore(folder)) extract Trajectory.fmu.
"""
import json
import multiprocessing
import os
import sys
import threading
import traceback
from pathlib import Path

import numpy as np

from orchestrator.cli import main as cli_main
from orchestrator.core import file_cache, system
from orchestrator.core.simulation import simulate

STOP = 0.1  # s: 20 steps of the scenario's 5 ms


def run_theta(scenario, fmu_dir=None) -> list:
    """plant.theta (rad) at every recorded step of a complete run."""
    run = simulate(scenario, stop_time=STOP, fmu_dir=fmu_dir)
    assert run.complete, run
    return [float(x) for x in np.asarray(run.result["plant.theta"])]


def pool_task(ssp: str):
    return os.getpid(), run_theta(ssp)


def owners(root: Path) -> list:
    """The pids of the folders under the cache root."""
    return sorted(int(p.name.split(".")[0]) for p in root.iterdir() if p.is_dir())


def export(scenario, fmu_dir, work: Path) -> str:
    ssp = work / "scenario.ssp"
    assert cli_main(["export-ssp", scenario, "--fmu-dir", fmu_dir, "--stop-time", str(STOP), "--out", str(ssp)]) == 0
    return str(ssp)


def forked(scenario, fmu_dir, work: Path) -> dict:
    before = run_theta(scenario, fmu_dir)
    ssp = export(scenario, fmu_dir, work)
    mine = file_cache.process_folder().path
    child = os.fork()
    if child == 0:
        code = 1
        try:
            assert file_cache.process_folder().path != mine
            (work / "child.json").write_text(json.dumps(run_theta(ssp)))
            code = 0
        finally:
            sys.exit(code)  # an exception's traceback is printed, and the exit is a normal one either way
    _, status = os.waitpid(child, 0)
    after = run_theta(scenario, fmu_dir)
    return {"child_exit": os.waitstatus_to_exitcode(status), "child": json.loads((work / "child.json").read_text()),
            "before": before, "after": after, "folder_kept": file_cache.process_folder().path == mine and mine.is_dir(),
            "owners": owners(file_cache.cache_root()), "parent": os.getpid()}


def pooled(scenario, fmu_dir, work: Path) -> dict:
    before = run_theta(scenario, fmu_dir)
    ssp = export(scenario, fmu_dir, work)
    mine = file_cache.process_folder().path
    pool = multiprocessing.get_context("fork").Pool(2)
    try:
        done = pool.map(pool_task, [ssp] * 4, chunksize=1)
        seen = owners(file_cache.cache_root())
    finally:
        pool.close()
        pool.join()
    after = run_theta(scenario, fmu_dir)
    return {"children": [theta for _, theta in done], "workers": sorted({pid for pid, _ in done}),
            "owners_while_pool": seen, "before": before, "after": after,
            "folder_kept": file_cache.process_folder().path == mine and mine.is_dir(),
            "owners": owners(file_cache.cache_root()), "parent": os.getpid()}


def shared(scenario, fmu_dir, work: Path) -> dict:
    """The first child extracts Trajectory.fmu first and stops halfway (after its
    modelDescription.xml); meanwhile the parent lists the entry's folder and extracts it too,
    in a thread; then a second child asks for the FMU the parent has. Each has a store of its
    own on one folder; the children end with os._exit, since a store given a folder removes it
    at exit (this is about extraction only)."""
    fmu = Path(fmu_dir) / "Trajectory.fmu"
    folder = work / "shared-store"
    folder.mkdir()
    halfway_r, halfway_w = os.pipe()
    go_r, go_w = os.pipe()
    extract = system.extract
    calls = {"n": 0}

    def counted_extract(*args, **kwargs):
        calls["n"] += 1
        return extract(*args, **kwargs)

    def paused_extract(path, unzipdir, include):
        calls["n"] += 1
        extract(path, unzipdir=unzipdir, include=lambda name: name == "modelDescription.xml")
        os.write(halfway_w, b"h")
        os.read(go_r, 1)
        return extract(path, unzipdir=unzipdir, include=include)

    def child(pause: bool) -> None:
        code = 1
        try:
            file_cache.use_store(file_cache.FmuStore(folder))
            system.extract = paused_extract if pause else counted_extract
            system.extracted_fmu(fmu)
            os.write(halfway_w, b"%d" % calls["n"])  # the extractions this child made
            code = 0
        except BaseException:
            traceback.print_exc()
        finally:
            os._exit(code)

    def extractions_of(child_pid: int) -> tuple:
        """(exit code, the extractions it made, or None if it failed)."""
        status = os.waitstatus_to_exitcode(os.waitpid(child_pid, 0)[1])
        return status, int(os.read(halfway_r, 16)) if status == 0 else None

    first = os.fork()
    if first == 0:
        child(pause=True)
    assert os.read(halfway_r, 1) == b"h"
    names_halfway = sorted(p.name for p in folder.glob("*/*"))
    file_cache.use_store(file_cache.FmuStore(folder))
    system.extract = counted_extract
    got = {}
    parent = threading.Thread(target=lambda: got.update(dir=system.extracted_fmu(fmu)[0]))
    parent.start()
    os.write(go_w, b"g")
    parent.join(timeout=60)
    assert not parent.is_alive()
    first_exit, first_extractions = extractions_of(first)
    unzip = Path(got["dir"])
    listing = sorted(str(p.relative_to(unzip)) for p in unzip.rglob("*"))
    inode = unzip.stat().st_ino
    second = os.fork()
    if second == 0:
        child(pause=False)
    second_exit, second_extractions = extractions_of(second)
    return {"exits": [first_exit, second_exit], "names_halfway": names_halfway,
            "extractions": [first_extractions, calls["n"], second_extractions],
            "complete": (unzip / "modelDescription.xml").is_file() and any(n.startswith("binaries/") for n in listing),
            "unchanged": sorted(str(p.relative_to(unzip)) for p in unzip.rglob("*")) == listing
            and unzip.stat().st_ino == inode}


if __name__ == "__main__":
    mode, scenario, fmu_dir, work = sys.argv[1:]
    outcome = {"fork": forked, "pool": pooled, "shared": shared}[mode](scenario, fmu_dir, Path(work))
    print(json.dumps(outcome), flush=True)
