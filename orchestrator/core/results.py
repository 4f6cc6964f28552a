"""The run folder: results.csv, metrics.json, manifest.json and the figures, written into a
temporary folder that is renamed at the end, so that no half-written run looks complete; a
Ctrl-C from the run's last step on waits for the folder to be complete, and a killed run's
temporary folder is removed by the next run into the same parent folder.

A run of the command line streams its rows into that folder as it goes (STREAMED_ROWS, float64
rows, recorder.py), and results.csv is written from the file piece by piece, so that the memory
of a run does not grow with its length. The figures of a run longer than PLOT_MAX_ROWS rows show
its first PLOT_MAX_ROWS rows at full rate (100 s at the 5 ms step: the transient and the
settling), and their title says so: drawn whole, thousands of periods of a sine in one line cost
Agg hundreds of MB (545 MB for 5000 periods in 20 001 points) and show nothing; the whole run's
extremes are in metrics.json."""
import json
import math
import os
import re
import shutil
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

from orchestrator.core.file_cache import owned_folder
from orchestrator.core.interrupt import InterruptFlag, interrupts_deferred
from orchestrator.core.plots import plot_runs
from orchestrator.core.recorder import result_chunks
from orchestrator.core.simulation import RunError, SimulationRun, metrics_of, package_versions, simulate

STREAMED_ROWS = "results.bin"
PLOT_MAX_ROWS = 20001
STAGING_MARK = "hydroarm-staging"  # in a staging folder's name: .<out name>.hydroarm-staging.<pid>.<random>
CSV_PIECE_ROWS = 2048  # rows turned into Python floats at once (about 2 MB of objects for 29 columns)


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def manifest_for(run: SimulationRun, metrics: dict) -> dict:
    return {
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "complete": run.complete,
        "message": run.message,
        "scenario": run.scenario.to_dict(),
        "algorithm": run.scenario.algorithm,
        "fmus": run.fmus,
        "parameters": run.parameters,
        "defaults": run.defaults,  # what the run took because nothing gave it (docs/scenarios.md, "Defaults")
        "resolved": run.resolved,  # parameters an FMU resolved at initialization: start -> in force
        "connections": run.connections,
        "versions": package_versions(),
        "metrics": metrics,
        # a Model Exchange plant: what the master's CVode did (core/model_exchange.py's counts)
        **({"plant_integration": run.plant_integration} if run.plant_integration else {}),
    }


def write_json(path: Path, data) -> None:
    Path(path).write_text(json.dumps(_json_safe(data), indent=2, sort_keys=False) + "\n")


def write_csv(path: Path, result) -> None:
    """results.csv as fmpy.util.write_csv writes it (quoted names, then each value's shortest
    repr), piece by piece."""
    with open(path, "w") as csv:
        csv.write(",".join(f'"{name}"' for name in result.dtype.names) + "\n")
        for piece in result_chunks(result, CSV_PIECE_ROWS):
            csv.writelines(",".join(map(repr, row)) + "\n" for row in piece.tolist())


def check_replaceable(out_dir) -> None:
    """RunError unless out_dir may become a run folder: it does not exist, or it is an empty
    folder or a run folder (its manifest.json) that the new run replaces. A folder of anything
    else, and the current folder or one above it, are never replaced: their files are not ours."""
    out_dir = Path(out_dir)
    if not out_dir.exists() and not out_dir.is_symlink():
        return
    here = Path.cwd().resolve()
    if out_dir.resolve() == here or out_dir.resolve() in here.parents:
        raise RunError(f"--out {out_dir}: is the current folder or holds it; a run folder replaces what is there: "
                       "give a folder of its own")
    if not out_dir.is_dir() or out_dir.is_symlink():
        raise RunError(f"--out {out_dir}: exists and is not a folder; a run folder would replace it")
    if any(out_dir.iterdir()) and not (out_dir / "manifest.json").is_file():
        raise RunError(f"--out {out_dir}: holds files and is not a run folder (no manifest.json); "
                       "a run folder replaces what is there: give a new or empty folder, or a run folder")


def _staging_locks(out_name: str):
    """The names of the staging folders' locks a run into a folder beside out_name reclaims:
    every run's (any out name, marked STAGING_MARK) and, for out_name itself, those named before
    the mark was (.<out name>.<pid>.<random>.lock); never a name that is not one of these."""
    return re.compile(rf"\.(?:.+\.{STAGING_MARK}|{re.escape(out_name)})\.\d+\.[a-z0-9_]+\.lock")


@contextmanager
def staging_folder(out_dir):
    """The hidden temporary folder beside out_dir (.<out name>.hydroarm-staging.<pid>.<random>)
    where a run streams its rows (folder / STREAMED_ROWS) and write_run_folder(..., staging=folder)
    writes the run folder; removed on the way out unless it became out_dir. It is owned as the
    FMU cache's folders are (file_cache.owned_folder): those of killed runs into the same parent
    folder (whatever their --out) are removed when the next one starts, a live run's never."""
    out_dir = Path(out_dir)
    check_replaceable(out_dir)  # before the run: a refused --out costs nothing
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    owned = owned_folder(out_dir.parent, f".{out_dir.name}.{STAGING_MARK}.", _staging_locks(out_dir.name))
    try:
        yield owned.path
    finally:
        owned.remove()


def run_into_folder(scenario, out_dir, stream: bool = True, **options):
    """simulate(scenario, **options), then its run folder out_dir: (run, metrics, folder).
    stream: the rows go to the staging folder as the run steps (else they stay in memory).
    From the stepping loop's start to the complete folder Ctrl-C is one flag (core/interrupt.py):
    during the steps it stops the run (its folder then marked INCOMPLETE, run.interrupted);
    after the last step (the FMUs' release, the metrics, the write) it is held until the folder
    is in place, then raised as KeyboardInterrupt saying where it is. No Ctrl-C loses a
    finished run."""
    held = InterruptFlag()
    try:
        with staging_folder(out_dir) as staging:
            run = simulate(scenario, results_file=staging / STREAMED_ROWS if stream else None, interrupt=held, **options)
            metrics = metrics_of(run)
            return run, metrics, write_run_folder(run, metrics, out_dir, staging=staging, interrupt=held)
    finally:
        held.restore()


def write_run_folder(run: SimulationRun, metrics: dict, out_dir, staging=None, interrupt=None) -> Path:
    """Write the run into out_dir (which must not exist yet, or is replaced); returns it.
    staging: the staging_folder the run streamed its rows into (else a new one). Ctrl-C while
    it writes is held back until the folder is complete, then raised as KeyboardInterrupt
    saying where the results are (core/interrupt.py); interrupt: the flag that has held it
    since the run's last step (run_into_folder), whose Ctrl-C counts too."""
    out_dir = Path(out_dir)
    if staging is None:
        with staging_folder(out_dir) as tmp:
            return write_run_folder(run, metrics, out_dir, staging=tmp, interrupt=interrupt)
    if run.complete:
        said = f"interrupted after the run's last step: its results were finished first, kept in {out_dir}"
    else:  # stopped by a first Ctrl-C (its message: "interrupted at t = ... s", as without this one) or an error
        said = (run.message if run.interrupted else f"interrupted while its folder was written; {run.message}") \
            + f" (results up to that point are in {out_dir}, marked INCOMPLETE)"
    with interrupts_deferred(said, interrupt):
        _write_into(run, metrics, out_dir, Path(staging))
    return out_dir


def _write_into(run: SimulationRun, metrics: dict, out_dir: Path, tmp: Path) -> None:
    """Write the run folder into tmp, then rename tmp to out_dir (replacing it)."""
    try:
        write_csv(tmp / "results.csv", run.result)
        interval = {"output_interval_s": run.output_interval, "metrics_step_s": run.scenario.step} \
            if run.output_interval is not None else {}
        write_json(tmp / "metrics.json", dict(metrics, complete=run.complete, **interval))
        write_json(tmp / "manifest.json", manifest_for(run, metrics))
        if not run.complete:
            (tmp / "INCOMPLETE").write_text(run.message + "\n")
        if len(run.result) > 1:
            shown, title = run.result, run.scenario.name
            if len(run.result) > PLOT_MAX_ROWS:  # the first rows at full rate, where the transient is
                shown = next(result_chunks(run.result, PLOT_MAX_ROWS))
                title = f"{title} (first {shown['time'][-1]:g} s of {run.result['time'][-1]:g} s)"
            plot_runs({run.scenario.name: shown}, tmp, title=title, settle_time_s=run.scenario.settle_time)
        (tmp / STREAMED_ROWS).unlink(missing_ok=True)  # results.csv has it; run.result still maps it
        if out_dir.exists():
            check_replaceable(out_dir)
            shutil.rmtree(out_dir)
        os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
