"""The run folder: results.csv, metrics.json, manifest.json and the figures, written into a
temporary folder that is renamed at the end, so that no half-written run looks complete."""
import json
import math
import os
import shutil
import tempfile
from datetime import datetime, timezone
from pathlib import Path

from fmpy.util import write_csv

from orchestrator.core.plots import plot_runs
from orchestrator.core.simulation import SimulationRun, package_versions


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
        "connections": run.connections,
        "versions": package_versions(),
        "metrics": metrics,
    }


def write_json(path: Path, data) -> None:
    Path(path).write_text(json.dumps(_json_safe(data), indent=2, sort_keys=False) + "\n")


def write_run_folder(run: SimulationRun, metrics: dict, out_dir) -> Path:
    """Write the run into out_dir (which must not exist yet, or is replaced); returns it."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        write_csv(str(tmp / "results.csv"), run.result)
        write_json(tmp / "metrics.json", dict(metrics, complete=run.complete))
        write_json(tmp / "manifest.json", manifest_for(run, metrics))
        if not run.complete:
            (tmp / "INCOMPLETE").write_text(run.message + "\n")
        if len(run.result) > 1:
            plot_runs({run.scenario.name: run.result}, tmp, title=run.scenario.name,
                      settle_time_s=run.scenario.settle_time)
        if out_dir.exists():
            shutil.rmtree(out_dir)
        os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir
