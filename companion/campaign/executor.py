"""A campaign's runs on Dask distributed, resumable.

``run_campaign(spec, out_dir, workers=None, scheduler=None)``:

  1. samples the dispersion table (companion/campaign/dispersion.py) and writes ``DIR/campaign.json``
     (spec, seed, table) and every run's files into ``DIR/runs/NNNN/`` (scenario_writer.py: the truth, and
     the companion's belief with ``[fly] belief = "nominal"``); a run whose dispersed scenario the params
     loader (or the writer) rejects is recorded at once as ``invalid`` with that reason;
  2. skips every run whose ``DIR/runs/NNNN/result.json`` exists with the same inputs digest (files + fly
     options + fly command: a changed spec re-flies only the runs it changes) — so an interrupted
     campaign resumes without redoing finished runs (``retry_failed`` also re-flies runs that failed);
  3. submits the rest, one Dask task each (runner.run_task; one ``towcable fly`` per task): on a
     ``LocalCluster`` (``workers`` processes, default the number of cores, one thread each — each task
     is a subprocess tree that needs a core, not a thread) or on an existing scheduler (``scheduler =
     "tcp://host:port"``, whose workers must see ``DIR``: a shared file system, or the same host);
  4. writes each run's ``result.json`` the moment it finishes and updates the progress bar on stderr;
  5. at the end (also after Ctrl-C) writes ``runs.csv``, ``summary.json`` and the figures (results.py).

A task is resubmitted by Dask once if its worker dies (``retries=1``); a flight that fails is flown a
second time by the runner itself, and the reasons of both attempts are kept.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from towcable.errors import UserError
from towcable.params import ParamsError

from . import results as R
from .dispersion import sample_table
from .runner import fly_command, run_task
from .scenario_writer import BELIEF_DIR, inputs_digest, render_run, run_geometry, write_files
from .spec import CampaignSpec

__all__ = ["run_campaign", "plan_runs", "run_dir"]

FINAL = ("ok", "failed", "invalid")


def run_dir(out_dir, index: int) -> Path:
    return Path(out_dir) / "runs" / f"{index:04d}"


def _read_result(path: Path):
    try:
        r = json.loads(path.read_text())
        return r if isinstance(r, dict) else None
    except (OSError, json.JSONDecodeError):
        return None


def plan_runs(spec: CampaignSpec, out_dir, command=None, only=None, retry_failed=False):
    """(table, tasks to fly, results already final) — writes the run folders and campaign.json."""
    out = Path(out_dir)
    command = command or fly_command()        # None: each worker's own `python -m companion fly`
    table = sample_table(spec.seed, spec.runs, spec.distributions)
    fly_argv = spec.fly.argv()
    (out / "runs").mkdir(parents=True, exist_ok=True)
    R.write_json(out / "campaign.json", {
        "name": spec.name, "spec": str(spec.path), "scenario": str(spec.scenario_path), "runs": spec.runs,
        "seed": spec.seed, "miss_threshold_m": spec.miss_threshold_m, "fly_argv": fly_argv, "command": command,
        "compare_open_loop": spec.fly.compare_open_loop, "belief": spec.fly.belief,
        "dispersions": {n: {"param": d.param, "how": d.how, "dist": d.dist.kind, "known": d.known, **d.dist.params}
                        for n, d in spec.dispersions.items()},
        "table": [{"index": i, **v} for i, v in enumerate(table)]})
    tasks, done = [], {}
    indices = range(spec.runs) if only is None else sorted(set(only))
    for i in indices:
        if not 0 <= i < spec.runs:
            raise UserError(f"--only: run {i} is not in 0..{spec.runs - 1}")
        d = run_dir(out, i)
        try:
            files = render_run(spec, i, table[i])
        except ParamsError as exc:
            done[i] = _invalid(d, i, _digest_of_error(str(exc), fly_argv, command), str(exc))
            continue
        digest = inputs_digest(files, fly_argv + [f"compare_open_loop={spec.fly.compare_open_loop}"],
                               command or ["<default fly>"])
        prev = _read_result(d / "result.json")
        if prev is not None and prev.get("digest") == digest and prev.get("status") in FINAL \
                and not (retry_failed and prev.get("status") == "failed"):
            done[i] = prev
            continue
        write_files(d, files)
        truth, bad = _load_run(d, spec.fly.belief == "nominal")
        if bad is not None:
            done[i] = _invalid(d, i, digest, bad)
            continue
        tasks.append({"index": i, "run_dir": str(d.resolve()), "files": files, "fly_argv": fly_argv,
                      "command": command, "timeout_s": spec.fly.timeout_s, "retries": spec.fly.retries,
                      "target": list(truth.target.position_m), "digest": digest,
                      "compare_open_loop": spec.fly.compare_open_loop,
                      # belief "truth": the companion is given the run's own scenario (towcable fly's default
                      # would give it that scenario without its wind, companion/belief.py)
                      "belief": f"{BELIEF_DIR}/scenario.toml" if spec.fly.belief == "nominal" else "scenario.toml",
                      "limits": run_limits(truth), "geometry": run_geometry(truth)})
    return table, tasks, done


def run_limits(s) -> dict:
    """The limits a flight of scenario ``s`` is held to: least tip/joint clearance outside the exemption
    radius (z_tol of eq. 38) and aircraft clearance [m], the aircraft's airspeed range [m/s], and that
    radius [m]."""
    return {"tip_m": s.target.terrain_tolerance_m, "joint_m": s.target.terrain_tolerance_m,
            "aircraft_m": s.aircraft.clearance_m, "airspeed_min_mps": s.aircraft.speed_min_mps,
            "airspeed_max_mps": s.aircraft.speed_max_mps, "exemption_radius_m": s.target.exemption_radius_m}


def _load_run(d: Path, belief: bool):
    """(truth Scenario, None) or (None, the loader's one-line reason) for a written run folder."""
    from towcable.params import load_scenario
    try:
        truth = load_scenario(d / "scenario.toml")
        if belief:
            load_scenario(d / BELIEF_DIR / "scenario.toml")
    except ParamsError as exc:
        return None, str(exc)
    return truth, None


def _invalid(d: Path, i: int, digest: str, why: str) -> dict:
    res = {"index": i, "digest": digest, "status": "invalid", "reason": f"dispersed scenario rejected: {why}",
           "attempts": [], "wall_s": 0.0}
    R.write_json(d / "result.json", res)
    return res


def _digest_of_error(msg, fly_argv, command) -> str:
    return inputs_digest({"error": msg}, fly_argv, command or ["<default fly>"])


def _client(workers, scheduler):
    """(dask Client, LocalCluster or None)."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise UserError("dask[distributed] is not installed: pip install 'dask[distributed]>=2024.1'") from None
    import dask
    dask.config.set({"distributed.worker.daemon": False,        # workers start subprocess trees
                     "distributed.scheduler.worker-ttl": "15 minutes",
                     "distributed.logging.distributed": "error"})
    if scheduler:
        try:
            client = Client(scheduler, timeout=20)
        except (OSError, TimeoutError) as exc:
            raise UserError(f"--scheduler {scheduler}: cannot connect: {' '.join(str(exc).split())}") from None
        except ValueError as exc:
            raise UserError(f"--scheduler {scheduler}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=60)
        except (TimeoutError, OSError):
            client.close()
            raise UserError(f"--scheduler {scheduler}: no worker joined within 60 s") from None
        return client, None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           host="127.0.0.1", memory_limit=0, silence_logs=50)
    return Client(cluster), cluster


def run_campaign(spec: CampaignSpec, out_dir, workers=None, scheduler=None, command=None, progress=True,
                 only=None, retry_failed=False, stream=None) -> dict:
    """Fly the campaign (module docstring); returns the summary dict."""
    out = Path(out_dir)
    t0 = time.monotonic()
    table, tasks, done = plan_runs(spec, out, command, only, retry_failed)
    stream = stream if stream is not None else sys.stderr
    bar = R.Progress(spec.runs, stream=stream, enabled=progress, threshold_m=spec.miss_threshold_m)
    for r in done.values():
        bar.add(r, resumed=True)
    bar.show()
    interrupted = False
    if tasks:
        client, cluster = _client(workers, scheduler)
        futures = []
        try:
            from dask.distributed import as_completed
            futures = [client.submit(run_task, t, key=f"towcable-run-{t['index']:04d}-{t['digest'][:12]}",
                                     pure=False, retries=1) for t in tasks]
            by_key = {f.key: t for f, t in zip(futures, tasks)}
            for fut in as_completed(futures):
                t = by_key[fut.key]
                try:
                    res = fut.result()
                except Exception as exc:          # the task itself crashed (not a failed flight)
                    res = {"index": t["index"], "digest": t["digest"], "status": "failed",
                           "reason": f"task error: {type(exc).__name__}: {' '.join(str(exc).split())[:200]}",
                           "attempts": [], "wall_s": None}
                R.write_json(run_dir(out, t["index"]) / "result.json", res)
                done[t["index"]] = res
                bar.add(res)
                bar.show()
        except KeyboardInterrupt:
            interrupted = True
            for f in futures:
                f.cancel()
        finally:
            try:
                client.close(timeout=10)
            except Exception:
                pass
            if cluster is not None:
                try:
                    cluster.close(timeout=20)
                except Exception:
                    pass
    bar.finish()
    summary = R.write_outputs(spec, out, table, wall_s=time.monotonic() - t0, interrupted=interrupted,
                              workers=workers, scheduler=scheduler)
    if interrupted:
        raise KeyboardInterrupt
    return summary
