"""What a campaign folder already holds, so that `hydroarm sweep --out DIR` on a folder with a
partial campaign runs only the missing samples: the definition record (campaign.json, written
before the first run) and the rows already finished (samples.csv)."""
import contextlib
import fcntl
import json
import logging
import os
import socket
import time
from pathlib import Path

from orchestrator.campaigns.campaign_report import STATUSES, csv_cell
from orchestrator.campaigns.sampling import CampaignError
from orchestrator.core.metrics import METRIC_KEYS

DEFINITION_FILE = "campaign.json"
LOCK_FILE = "campaign.lock"
# error prefix of a row whose run the cluster lost (a worker died twice on it, the data was lost):
# not the sample's fault, so a resumed campaign runs it again
LOST_RUN = "not run: "


def definition_record(scenario, fixed, labels, fmu_records, definition, columns) -> dict:
    """What makes two campaigns the same: the scenario as data (without file paths), the fixed
    overrides, the controllers and the sha256 of every FMU, the sweep (distributions, grid,
    samples, seed) and the columns of samples.csv. FMU paths may differ (content counts)."""
    sc = scenario.to_dict()
    for where in ("fmus", "source"):
        sc.pop(where, None)
    record = {"scenario": sc, "fixed_overrides": fixed or {}, "controllers": list(labels),
              "fmu_sha256": {label: {comp: info["sha256"] for comp, info in comps.items()}
                             for label, comps in fmu_records.items()},
              "sweep": definition.to_dict(), "samples_columns": list(columns)}
    return json.loads(json.dumps(record))  # as it reads back from the file (tuples become lists)


def _flat(value, prefix=""):
    if isinstance(value, dict) and value:
        out = {}
        for key, item in value.items():
            out.update(_flat(item, f"{prefix}.{key}" if prefix else str(key)))
        return out
    if isinstance(value, list) and value and prefix != "samples_columns":
        out = {}
        for k, item in enumerate(value):
            out.update(_flat(item, f"{prefix}[{k}]"))
        return out
    return {prefix: value}


_ABSENT = object()


def _show(value):
    if value is _ABSENT:
        return "absent"
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def differences(old: dict, new: dict) -> list:
    """'key: X in the folder, Y now' for every field that differs (dotted keys, [i] for lists)."""
    a, b = _flat(old), _flat(new)
    return [f"{key}: {_show(a.get(key, _ABSENT))} in the folder, {_show(b.get(key, _ABSENT))} now"
            for key in dict.fromkeys([*b, *a]) if a.get(key, _ABSENT) != b.get(key, _ABSENT)]


@contextlib.contextmanager
def campaign_folder_lock(out_dir: Path):
    """Hold out_dir for one client for the duration: a second client on the same folder (which
    would append its rows to the same samples.csv) gets CampaignError naming the holder.

    An flock on out_dir/campaign.lock: the kernel releases it when the holder's process ends,
    however it ends, so a killed client leaves no stale lock and a resume just takes it. The
    file stays; it only says who held it last. (On NFS, flock is honoured across machines with
    NFSv4 on Linux; a filesystem without locking makes this a no-op, as the error says.)"""
    path = Path(out_dir) / LOCK_FILE
    handle = open(path, "a+")
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise CampaignError(f"--out {out_dir} is being written by another client ({holder}): wait for it to "
                                "end, or use another --out folder") from None
        except OSError as error:  # a filesystem without flock: go on unguarded, but say so
            logging.getLogger("hydroarm.campaign").warning(
                "cannot lock %s (%s): two clients writing this folder at once would not be stopped", path, error)
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {socket.gethostname()} since "
                     f"{time.strftime('%Y-%m-%d %H:%M:%S', time.localtime())}\n")
        handle.flush()
        yield
    finally:
        handle.close()  # releases the lock


def open_campaign_folder(out_dir: Path, record: dict) -> bool:
    """True if out_dir already holds this campaign (resume it), False if it is new (the record
    is written); a folder holding another campaign raises CampaignError saying what differs."""
    path = Path(out_dir) / DEFINITION_FILE
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise CampaignError(f"{path} is not readable ({error}): use another --out folder, or delete this one") from None
        diff = differences(old, record)
        if diff:
            shown = "; ".join(diff[:6]) + (f"; and {len(diff) - 6} more" if len(diff) > 6 else "")
            raise CampaignError(f"--out {out_dir} holds another campaign, so it cannot be resumed: {shown}. "
                                "Use another --out folder, or delete that one to start afresh")
        return True
    if (Path(out_dir) / "samples.csv").exists():
        raise CampaignError(f"--out {out_dir} holds a samples.csv without {DEFINITION_FILE} (a campaign of an older "
                            "hydroarm, or not a campaign): use another --out folder, or delete that one")
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    os.replace(tmp, path)
    return False


def _same_cell(cell: str, value) -> bool:
    """True if samples.csv's cell holds the definition's value: a number compared as a number,
    exactly (a grid of 0.15A,180mA wrote 150.0 where 150,180 gives 150: the same value)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            return float(cell) == value
        except ValueError:
            return False
    return cell == csv_cell(value)


def finished_rows(kept: list, samples: list, labels: list) -> list:
    """The rows of samples.csv (dicts of strings) that count as done, as run_sample's rows: the
    parameters taken from the definition's samples (and checked against the file), the metrics
    parsed back (repr floats round-trip exactly), one row per (sample, controller); rows the
    cluster lost are left out, to be run again."""
    params = {sample_id: flat for sample_id, _, flat in samples}
    rows = {}
    for raw in kept:
        try:
            sample_id = int(raw["sample"])
        except ValueError:
            continue
        if sample_id not in params or raw["controller"] not in labels or raw["status"] not in STATUSES \
                or raw["error"].startswith(LOST_RUN) or (sample_id, raw["controller"]) in rows:
            continue
        for key, value in params[sample_id].items():
            if not _same_cell(raw[key], value):
                raise CampaignError(f"samples.csv, sample {sample_id}: {key} = {raw[key]} in the file, but the campaign's "
                                    f"definition gives {csv_cell(value)}: the file was changed; use another --out folder")
        row = {"sample": sample_id, "controller": raw["controller"], **params[sample_id],
               "status": raw["status"], "error": raw["error"], "warnings": raw["warnings"]}
        row.update({key: float(raw[key]) if raw[key] != "" else None for key in METRIC_KEYS})
        rows[(sample_id, raw["controller"])] = row
    return list(rows.values())
