"""Campaigns: Monte Carlo samples and/or a full-factorial grid of parameter values, run for one
or more controllers on dask.distributed (see docs/campaigns.md).

Samples are drawn on the client (numpy Generator, PCG64, seeded), so the same seed gives the
same samples and - the runs being deterministic - the same metrics, bit for bit, whatever the
cluster. The FMUs travel to the workers as data (fmu_shipping.py), the scenario as a Scenario
object: the workers need the hydroarm package, not the client's files. Each task is one
(sample, controller) run: `simulate()` in the worker process, whose per-process cache extracts
each FMU once; every run makes fresh FMU instances. A Python error inside a run becomes a
'failed' row; only the death of a worker process makes Dask run a task again.

Output folder: campaign.lock (one client at a time, resume.py), campaign.json (the definition,
written first), samples.csv (appended as runs finish; a rerun on the folder runs only the
missing samples, resume.py), summary.csv, summary.md, campaign_*.png, worst_<controller>/ (the
worst sample re-run, a normal run folder), manifest.json.
"""
import copy
import logging
import math
import os
import signal
import threading
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from orchestrator.campaigns.campaign_report import (PRIMARY_METRIC, STATUSES, SamplesFile, format_cell, plot_campaign,
                                         row_order_key, summarize, write_summary)
from orchestrator.campaigns.cluster_security import check_connection, client_security, plain_exposure
from orchestrator.campaigns.code_identity import hydroarm_code
from orchestrator.campaigns.fmu_shipping import ShippedFmu, local_fmu_path, shared_value, ship_fmus
from orchestrator.campaigns.resume import (LOST_RUN, campaign_folder_lock, definition_record, finished_rows,
                                          open_campaign_folder)
from orchestrator.core.file_cache import hold_fmus
from orchestrator.core.metrics import METRIC_KEYS
from orchestrator.core.progress import ProgressBar
from orchestrator.campaigns.sampling import (DISTURBANCE, CampaignDefinition, CampaignError, apply_disturbance,
                                             check_disturbance_keys, generate_samples, in_declared_units,
                                             make_definition, parse_grid, parse_vary)
from orchestrator.core.scenario import COMPONENTS, DISTURBANCE_UNITS, ScenarioError
from orchestrator.core.units import UnitError, in_unit
from orchestrator.core.simulation import (RunError, SystemConfigError, metrics_of, package_versions, resolve_scenario,
                                         simulate, value_in_declared_unit)


# ----------------------------------------------------------------------------- one task

class _ThreadRecords(logging.Handler):
    """Collects FMU log records of warning level and above emitted by this thread."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.thread = threading.get_ident()
        self.messages = []

    def emit(self, record):
        if record.thread == self.thread:
            self.messages.append(record.getMessage())


def _non_finite(result) -> str:
    bad = [name for name in result.dtype.names if result.dtype[name].kind == "f" and not np.all(np.isfinite(result[name]))]
    if not bad:
        return ""
    first = min(int(np.argmax(~np.isfinite(result[name]))) for name in bad)
    return f"non-finite values (NaN/inf) in {', '.join(bad[:4])}{' ...' if len(bad) > 4 else ''} from t = {result['time'][first]:.6g} s"


def run_sample(scenario, fmus: dict, overrides: dict, keep_result: bool = False, client_code: str | None = None) -> dict:
    """One (sample, controller) run -> a row dict; never raises for a failure of the run itself.
    fmus: {component: ShippedFmu (on a worker) or path (on the client)} replacing the scenario's;
    overrides: {component: {name: value}}, with 'disturbance' for the scenario's disturbance.
    keep_result: also return the SimulationRun as row['_run'] (the client's re-run of the worst case).
    client_code: the client's hydroarm_code(); a worker running other code does not run the
    sample and returns a 'not run:' row naming both (run again by a resume, once fixed).

    Runs in a Dask worker; simulate() reuses the FMUs extracted in this process.
    """
    from orchestrator.core import system

    if client_code is not None and hydroarm_code() != client_code:
        return {"status": "failed", "warnings": "", **{k: None for k in METRIC_KEYS},
                "error": f"{LOST_RUN}worker {_worker_address()} runs hydroarm {hydroarm_code()}, "
                         f"the client {client_code}: install the client's hydroarm there"}
    handler = _ThreadRecords()
    fmu_logger = logging.getLogger("hydroarm.fmu")
    fmu_logger.addHandler(handler)
    propagate, fmu_logger.propagate = fmu_logger.propagate, False
    row = {"status": "ok", "error": "", "warnings": ""}
    metrics = {}
    started, cpu_started = time.perf_counter(), time.process_time()
    try:
        with hold_fmus():  # the sample's FMUs stay in a bounded worker cache until its run ends
            fmus = {comp: local_fmu_path(f) if isinstance(f, ShippedFmu) else f for comp, f in fmus.items()}
            scenario = copy.deepcopy(scenario)
            run = simulate(scenario, fmus=fmus, overrides=apply_disturbance(scenario, overrides))
        if len(run.result) > 1:
            with np.errstate(all="ignore"):
                metrics = metrics_of(run)
        bad = _non_finite(run.result)
        if not run.complete:
            row.update(status="incomplete", error=run.message)
        elif bad:
            row.update(status="failed", error=bad)
        else:
            nan_metrics = [k for k, v in metrics.items() if isinstance(v, float) and math.isnan(v)
                           and not (k == "max_abs_error_after_settle_deg" and scenario.settle_time >= scenario.stop_time)]
            if nan_metrics:
                row.update(status="failed", error=f"NaN metrics: {', '.join(nan_metrics)}")
        if keep_result:
            row["_run"] = run
    except (ScenarioError, SystemConfigError, RunError) as error:
        row.update(status="failed", error=str(error))
    except Exception as error:  # any other failure of the FMU or the master is this sample's, not the campaign's
        row.update(status="failed", error=f"{type(error).__name__}: {error}")
    finally:
        fmu_logger.removeHandler(handler)
        fmu_logger.propagate = propagate
    row["warnings"] = " | ".join(dict.fromkeys(m.strip() for m in handler.messages))[:500]
    row.update({k: metrics.get(k) for k in METRIC_KEYS})
    row["_elapsed_s"] = time.perf_counter() - started
    row["_cpu_s"] = time.process_time() - cpu_started  # below _elapsed_s when the machine is shared
    row["_pid"] = os.getpid()
    row["_extracted"] = system.extracted_count()
    return row


# ----------------------------------------------------------------------------- outputs

# ----------------------------------------------------------------------------- the campaign

@dataclass
class CampaignResult:
    out_dir: Path
    rows: list  # sorted by (sample, controller), with the private _pid/_elapsed_s/_extracted fields
    summary: list
    manifest: dict
    interrupted: bool = False


class CampaignProgress(ProgressBar):
    """ProgressBar with done / total, failed and the rate; a plain line every 10 % when not on a terminal."""

    def __init__(self, label, total, stream=None, enabled=True, already_done=0):
        super().__init__(label, delay_s=0.5, stream=stream, enabled=enabled)
        self.total = total
        self.already_done = already_done  # rows of a resumed campaign: not part of the rate
        self.plain = enabled and not self.enabled and stream is not None
        self.next_plain = 0.1

    def update(self, done, failed):
        extra = f"{done}/{self.total} done, {failed} failed"
        self(done, self.total, extra)
        if self.plain and self.total and done / self.total >= self.next_plain - 1e-12:
            rate = (done - self.already_done) / max(time.monotonic() - self.started, 1e-9)
            self.stream.write(f"{self.label}: {extra}, {rate:.2f}/s\n")
            self.stream.flush()
            self.next_plain += 0.1


def _controller_labels(controllers):
    labels = []
    for path in controllers:
        label = Path(path).stem
        base, k = label, 2
        while label in labels:
            label, k = f"{base}_{k}", k + 1
        labels.append(label)
    return labels


def _fmu_record(path: Path) -> dict:
    from orchestrator.core.system import Component

    c = Component.load("x", path)
    return {"path": str(Path(path).resolve()), "sha256": c.sha256, "guid": c.model_description.guid,
            "modelIdentifier": c.model_description.coSimulation.modelIdentifier}


def _check_names(scenario, fmus, definition, fixed):
    """Every varied or fixed name must be a parameter/input of its FMU (fails before the cluster
    starts). Returns convert(key, value): a --vary bound's or --grid value's text with a unit as
    a number in the unit its parameter declares (the same in every controller FMU, or refused),
    the disturbance's own unit for disturbance.* (sampling.in_declared_units)."""
    from orchestrator.core.system import Component

    check_disturbance_keys(definition.keys, scenario)
    loaded, components_of = {}, {}
    for key in definition.keys + [f"{c}.{n}" for c, names in (fixed or {}).items() for n in names]:
        comp, _, name = key.partition(".")
        if comp == DISTURBANCE:
            continue
        paths = fmus["controller"] if comp == "controller" else [fmus[comp]]
        for path in paths:
            c = loaded.setdefault(str(path), Component.load(comp, path))
            components_of.setdefault(key, []).append(c)
            var = c.variable(name, "parameter or input")
            if var.causality not in ("parameter", "input"):
                raise SystemConfigError(f"{key} is an {var.causality} of {Path(path).name}, not a parameter: it cannot be varied")
            if name in (fixed or {}).get(comp, {}):  # a unit that does not fit fails here, not in every sample
                value_in_declared_unit(c, name, fixed[comp][name])

    def convert(key, value):
        comp, _, name = key.partition(".")
        if comp == DISTURBANCE:
            try:
                return in_unit(key, value, DISTURBANCE_UNITS[name])
            except UnitError as error:
                raise CampaignError(str(error)) from None
        converted = {c.path.name: value_in_declared_unit(c, name, value) for c in components_of[key]}
        if len(set(map(repr, converted.values()))) > 1:
            raise CampaignError(f"{key} = {value!r} is not one number in the controllers' declared units "
                                f"({', '.join(f'{v!r} in {f}' for f, v in converted.items())}): give it per controller")
        return next(iter(converted.values()))

    return convert


def start_cluster(scheduler=None, workers=None, security=None):
    """(client, cluster or None, description): an existing scheduler (security: the client's
    distributed.Security for a tls:// one, cluster_security.py), else a LocalCluster of worker
    processes (one thread each); a task whose worker dies is run once more, then failed."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        if workers:
            raise CampaignError("--workers applies to the LocalCluster; with --scheduler the cluster is as it is")
        check_connection(scheduler, security)
        try:
            client = Client(scheduler, timeout="10s", security=security)
        except (OSError, TimeoutError, ValueError) as error:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect ({error})") from None
        info = client.scheduler_info()
        return client, None, {"kind": "external", "scheduler": scheduler, "workers": len(info.get("workers", {}))}
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise CampaignError(f"--workers {n}: must be at least 1")
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
    client = Client(cluster)
    return client, cluster, {"kind": "LocalCluster", "workers": n, "threads_per_worker": 1,
                             "scheduler": cluster.scheduler_address, "allowed_failures": 1}


def check_workers(client, code=None) -> None:
    """Every worker connected now must run the client's hydroarm code (hydroarm_code: version and
    sources; code replaces the client's, for tests): else CampaignError naming the workers,
    before any run. A worker that joins later is checked by every task it runs (run_sample's
    client_code)."""
    mine = code or hydroarm_code()
    theirs = client.run(hydroarm_code, on_error="return")  # an exception: no hydroarm there
    wrong = {worker: ("not installed" if isinstance(v, Exception) else v) for worker, v in theirs.items() if v != mine}
    if wrong:
        raise CampaignError(f"the workers need the hydroarm code the client has ({mine}); "
                            + ", ".join(f"{w}: {v}" for w, v in sorted(wrong.items())))


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):  # not in a Dask worker
        return "(not a Dask worker)"


def run_campaign(scenario, controllers, definition: CampaignDefinition, out_dir, fixed=None, stop_time=None,
                 plant=None, trajectory=None, fmu_dir=None, algorithm=None, scheduler=None, workers=None,
                 progress_stream=None, rerun_worst=True, worker_cache_bytes=None, tls_ca_file=None, tls_cert=None,
                 tls_key=None) -> CampaignResult:
    """Run every sample of `definition` for every controller FMU; write and return the results.
    worker_cache_bytes: the bound on each worker's FMU files and extractions on disk (default
    1 GiB; worker_cache.py's plugin, registered on the client; cleared when the worker closes).
    tls_*: the client's CA file, certificate and key (PEM) for a tls:// scheduler, else Dask's
    configuration's (cluster_security.py)."""
    if not controllers:
        raise CampaignError("give at least one --controller FMU")
    security = client_security(scheduler, tls_ca_file, tls_cert, tls_key)  # before anything is written
    if scheduler and (exposure := plain_exposure(scheduler)):
        logging.getLogger("hydroarm.campaign").warning(exposure)
    sc = resolve_scenario(scenario, {"plant": plant, "trajectory": trajectory}, fixed, algorithm, stop_time, fmu_dir,
                          reachable=controllers)
    for comp in COMPONENTS:
        sc.fmus[comp] = Path(sc.fmus[comp]).resolve()
    controllers = [Path(c).resolve() for c in controllers]
    for path in controllers:
        if not path.is_file():
            raise SystemConfigError(f"controller FMU not found: {path}")
    labels = _controller_labels(controllers)
    fmus_all = {"trajectory": sc.fmus["trajectory"], "plant": sc.fmus["plant"], "controller": controllers}
    definition = in_declared_units(definition, _check_names(sc, fmus_all, definition, fixed))
    fmu_records = {label: {comp: _fmu_record(sc.fmus[comp] if comp != "controller" else path) for comp in COMPONENTS}
                   for label, path in zip(labels, controllers)}
    samples = generate_samples(definition)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with campaign_folder_lock(out_dir):  # one client writes a folder at a time
        record = definition_record(sc, fixed, labels, fmu_records, definition, SamplesFile.columns(definition.keys))
        resumed = open_campaign_folder(out_dir, record)
        for stale in ["summary.csv", "summary.md", "manifest.json", "report.html", "INTERRUPTED"] + \
                [p.name for p in out_dir.glob("campaign_*.png")]:
            (out_dir / stale).unlink(missing_ok=True)
        samples_file = SamplesFile(out_dir / "samples.csv", definition.keys, keep_rows=resumed)
        rows = finished_rows(samples_file.kept, samples, labels)  # [] for a new campaign
        n_resumed = len(rows)
        done = {(r["sample"], r["controller"]) for r in rows}
        todo = [(sample_id, overrides, flat, label, path) for sample_id, overrides, flat in samples
                for label, path in zip(labels, controllers) if (sample_id, label) not in done]

        total = len(samples) * len(controllers)
        futures = {}
        interrupted = False
        client = cluster = None
        cluster_info = {}
        import distributed  # noqa: F401  (its import sets the 'distributed' log level; quieten it after)

        quiet = [(name, logging.getLogger(name).level) for name in ("distributed", "tornado")]
        if not logging.getLogger().isEnabledFor(logging.INFO):  # hydroarm -v shows the cluster's messages
            for name, _ in quiet:
                logging.getLogger(name).setLevel(logging.ERROR)
        bar = CampaignProgress("sweep", total, stream=progress_stream, already_done=n_resumed)
        t0 = time.monotonic()
        t_submit = t_done = None
        try:
            from distributed import as_completed

            if todo:
                client, cluster, cluster_info = start_cluster(scheduler, workers, security)
                check_workers(client)
                from orchestrator.campaigns.worker_cache import DEFAULT_MAX_BYTES, FmuCachePlugin

                client.register_plugin(FmuCachePlugin(worker_cache_bytes or DEFAULT_MAX_BYTES))
            else:
                cluster_info = {"kind": "none: every run was already in the folder"}
            t_submit = bar.started = time.monotonic()
            if todo:
                shipped = ship_fmus(client, [sc.fmus["trajectory"], sc.fmus["plant"], *controllers])
                worker_sc = copy.deepcopy(sc)
                worker_sc.fmus = {}  # the workers get the FMUs as data; no client path travels
                scenario_future = shared_value(client, worker_sc, f"hydroarm-scenario-{os.urandom(8).hex()}")
            for sample_id, overrides, flat, label, path in todo:
                fmus = {"trajectory": shipped[str(sc.fmus["trajectory"])], "plant": shipped[str(sc.fmus["plant"])],
                        "controller": shipped[str(path)]}
                future = client.submit(run_sample, scenario_future, fmus, overrides, client_code=hydroarm_code(), pure=False,
                                       key=f"sample-{sample_id}-{label}-{os.urandom(4).hex()}")
                futures[future] = {"sample": sample_id, "controller": label, **flat}
            failed = sum(r["status"] != "ok" for r in rows)
            bar.update(len(rows), failed)
            for future in as_completed(list(futures)) if futures else ():
                base = futures.pop(future)
                try:
                    row = future.result()
                except Exception as error:  # KilledWorker (workers died on it) or its data lost: run again on resume
                    row = {"status": "failed", "error": f"{LOST_RUN}{type(error).__name__}: {error}",
                           **{k: None for k in METRIC_KEYS}}
                row.update(base)
                rows.append(row)
                failed += row["status"] != "ok"
                samples_file.append(row)
                bar.update(len(rows), failed)
            t_done = time.monotonic()
        except KeyboardInterrupt:
            interrupted = True
        finally:
            # Clean up and write what finished even if Ctrl-C is pressed again meanwhile.
            sigint = _ignore_sigint()
            try:
                t_done = t_done or time.monotonic()
                steps = []
                if client is not None:
                    steps += [lambda: futures and client.cancel(list(futures), force=True), lambda: client.close(timeout=10)]
                if cluster is not None:
                    steps.append(lambda: cluster.close(timeout=20))
                for step in steps:
                    try:
                        step()
                    except BaseException as error:  # noqa: BLE001 - a dying cluster must not lose the rows
                        logging.getLogger("hydroarm.campaign").debug("cluster cleanup: %r", error)
                for name, level in quiet:
                    logging.getLogger(name).setLevel(level)
                rows.sort(key=lambda r: row_order_key(r, labels))
                samples_file.rewrite(rows)
            finally:
                _restore_sigint(sigint)
        finish = dict(cluster_info=cluster_info, t0=t0, t_submit=t_submit, t_done=t_done, n_resumed=n_resumed)
        if interrupted:
            sigint = _ignore_sigint()
            try:
                return _finish(out_dir, sc, fixed, labels, controllers, fmu_records, definition, samples, rows, total,
                               interrupted=True, rerun_worst=False, **finish)
            finally:
                _restore_sigint(sigint)
        return _finish(out_dir, sc, fixed, labels, controllers, fmu_records, definition, samples, rows, total,
                       interrupted=False, rerun_worst=rerun_worst, **finish)


def _ignore_sigint():
    if threading.current_thread() is threading.main_thread():
        return signal.signal(signal.SIGINT, signal.SIG_IGN)
    return None


def _restore_sigint(previous):
    if previous is not None:
        signal.signal(signal.SIGINT, previous)


def _finish(out_dir, sc, fixed, labels, controllers, fmu_records, definition, samples, rows, total, *, cluster_info,
            t0, t_submit, t_done, n_resumed, interrupted, rerun_worst):
    """Summary, worst-case re-runs, plots and manifest; raises KeyboardInterrupt at the end if interrupted."""
    if interrupted:
        (out_dir / "INTERRUPTED").write_text(f"interrupted after {len(rows)} of {total} runs; samples.csv has those\n")

    summary = summarize(rows, labels)
    write_summary(summary, out_dir)
    worst_runs, worst_info = {}, {}
    if rerun_worst:
        from orchestrator.core.results import write_run_folder

        for label, path in zip(labels, controllers):
            entry = next(e for e in summary if e["controller"] == label and e["metric"] == PRIMARY_METRIC)
            if entry["worst_sample"] is None:
                continue
            overrides = next(s[1] for s in samples if s[0] == entry["worst_sample"])
            row = run_sample(sc, {"controller": str(path)}, overrides, keep_result=True)
            if "_run" not in row:
                worst_info[label] = {"sample": entry["worst_sample"], "error": row["error"]}
                continue
            run = row["_run"]
            if run.interrupted:  # Ctrl-C during the re-run stops the campaign, as it did before the run caught it
                raise KeyboardInterrupt(run.message)
            metrics = {k: row[k] for k in METRIC_KEYS}
            write_run_folder(run, metrics, out_dir / f"worst_{label}")
            worst_runs[f"{label} (sample {entry['worst_sample']})"] = run.result
            worst_info[label] = {"sample": entry["worst_sample"], PRIMARY_METRIC: metrics[PRIMARY_METRIC],
                                 "same_as_campaign": metrics[PRIMARY_METRIC] == entry["worst"],
                                 "folder": f"worst_{label}"}
    plots = plot_campaign(rows, labels, definition.keys, out_dir, worst_runs=worst_runs)

    compute_s = (t_done - t_submit) if t_submit else 0.0
    manifest = {
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "kind": "campaign",
        "interrupted": interrupted,
        "scenario": sc.to_dict(),
        "fixed_overrides": fixed or {},
        "controllers": labels,
        "fmus": fmu_records,
        "sweep": definition.to_dict(),
        "seed": definition.seed,
        "runs": {"total": total, "done": len(rows), **{s: sum(r["status"] == s for r in rows) for s in STATUSES},
                 "from_the_folder": n_resumed, "run_now": len(rows) - n_resumed},
        "cluster": cluster_info,
        "timing": {"wall_s": time.monotonic() - t0, "compute_s": compute_s,
                   "runs_per_s": (len(rows) - n_resumed) / compute_s if compute_s > 0 else None,
                   "mean_run_s": float(np.mean(elapsed)) if (elapsed := [r["_elapsed_s"] for r in rows if "_elapsed_s" in r])
                   else None,
                   "worker_cpu_s": float(sum(r["_cpu_s"] for r in rows if "_cpu_s" in r)),
                   "worker_processes_used": len({r["_pid"] for r in rows if "_pid" in r})},
        "worst": worst_info,
        "plots": [p.name for p in plots],
        "versions": package_versions(),
    }
    from orchestrator.core.results import write_json

    write_json(out_dir / "manifest.json", manifest)
    from orchestrator.campaigns.html_report import write_sweep_report

    write_sweep_report(out_dir, manifest, rows, summary, plots)
    result = CampaignResult(out_dir, rows, summary, manifest, interrupted)
    if interrupted:
        raise KeyboardInterrupt
    return result


def run_sweep_command(args):
    """`hydroarm sweep ...` (see orchestrator/cli.py)."""
    import sys

    from orchestrator.options import CliError, parse_sets

    fixed = parse_sets(args.set)
    try:
        definition = make_definition(args.samples, args.vary or [], args.grid or [], args.seed, fixed,
                                     design=args.design)
        if args.workers is not None and args.workers < 1:
            raise CampaignError(f"--workers {args.workers}: must be at least 1")
        result = run_campaign(args.scenario, args.controller, definition, args.out, fixed=fixed,
                              stop_time=args.stop_time, plant=args.plant, fmu_dir=args.fmu_dir, algorithm=args.algorithm,
                              scheduler=args.scheduler, workers=args.workers, progress_stream=sys.stderr,
                              tls_ca_file=args.tls_ca_file, tls_cert=args.tls_cert, tls_key=args.tls_key)
    except CampaignError as error:
        raise CliError(str(error)) from None
    runs = result.manifest["runs"]
    timing = result.manifest["timing"]
    print(f"campaign folder: {result.out_dir}")
    resumed = f" ({runs['from_the_folder']} already in the folder, {runs['run_now']} run now)" if runs["from_the_folder"] else ""
    rate = (f"{timing['runs_per_s'] or 0:.2f} runs/s on {result.manifest['cluster'].get('workers')} worker(s)"
            if runs["run_now"] else "nothing left to run")
    print(f"  {runs['done']} runs{resumed}: {runs['ok']} ok, {runs['failed']} failed, {runs['incomplete']} incomplete; {rate}")
    for e in result.summary:
        if e["metric"] == PRIMARY_METRIC:
            print(f"  {e['controller']:28s} {PRIMARY_METRIC}: p50 {format_cell(e['p50'])}  p95 {format_cell(e['p95'])}  worst {format_cell(e['worst'])} (sample {e['worst_sample']})")
    if runs["failed"] or runs["incomplete"]:
        print(f"  failed/incomplete samples are listed in {result.out_dir / 'samples.csv'} with their errors")


__all__ = ["run_campaign", "run_sweep_command", "make_definition", "generate_samples", "parse_vary", "parse_grid",
           "run_sample", "summarize", "CampaignDefinition", "CampaignError", "CampaignResult"]
