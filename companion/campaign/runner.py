"""One campaign run = one ``towcable fly`` subprocess in the run's own folder.

``run_task(task)`` is what a Dask worker executes (a plain function of a plain dict, so it pickles to
any worker): it writes the run's scenario files (their text travels in the task) into
``task["run_dir"]``, starts ``python -m companion fly RUN_DIR/scenario.toml --out RUN_DIR/fly ...``
(``fly`` picks a free UDP port for its sim itself, so concurrent runs on one host do not collide),
waits up to ``timeout_s`` + a margin (:func:`kill_after_s`), then reads ``RUN_DIR/fly/report.json``.

A run is ``ok`` when fly exits 0 and the report holds a miss distance; otherwise the attempt's
reason is recorded (timeout, exit code and the report's exit_reason, no report) and the run is
flown once more in ``RUN_DIR/fly-retry1`` (``retries`` in the spec).  The result dict carries the
report's figures, every attempt's reason and wall time, and the true tip path near the target
(from the flight's truth.csv, decimated) for the campaign's map.

Process hygiene: fly runs in its own session; on a timeout it gets SIGTERM (it then stops its sim
and companion), then its process tree is killed by PID.  On Linux fly also gets SIGTERM if the
worker thread that started it dies (PR_SET_PDEATHSIG), so an interrupted campaign leaves no flight.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["run_task", "fly_command", "REPORT_FIELDS", "tip_path_near_target"]

REPORT_FIELDS = ["miss_m", "miss_t_s", "tip_speed_mps", "max_tension_N", "replan_count",
                 "solve_time_median_s", "solve_time_p99_s", "setpoint_rate_hz", "exit_reason", "wall_time_s"]
TIP_PATH_RADIUS_M = 400.0     # tip samples kept for the map: within this horizontal distance of the target
TIP_PATH_MAX_POINTS = 600


def kill_after_s(timeout_s: float) -> float:
    """Wall time after which a flight is killed: fly's own --timeout plus time to stop its children and
    write the report (a quarter of it, 5 to 60 s)."""
    return timeout_s + min(60.0, max(5.0, 0.25 * timeout_s))


def repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


FLY_COMMAND_ENV = "TOWCABLE_CAMPAIGN_FLY"


def default_fly_command() -> list[str]:
    """This interpreter and this source tree's ``companion fly`` (evaluated where the run executes)."""
    return [sys.executable, "-m", "companion", "fly"]


def fly_command() -> list[str] | None:
    """The flight command a campaign asks for: None = each worker's :func:`default_fly_command` (its own
    interpreter, so a worker on another machine need not share the client's paths), unless the
    environment variable TOWCABLE_CAMPAIGN_FLY holds another command as a JSON list of strings (a
    stand-in runner in tests, or a wrapper such as a container launcher), which then travels in each
    task so every worker runs the same command."""
    alt = os.environ.get(FLY_COMMAND_ENV)
    if alt:
        try:
            cmd = json.loads(alt)
        except json.JSONDecodeError:
            cmd = None
        if not (isinstance(cmd, list) and cmd and all(isinstance(x, str) for x in cmd)):
            from towcable.errors import UserError
            raise UserError(f"{FLY_COMMAND_ENV}: must be a JSON list of strings (got {alt[:80]!r})")
        return cmd
    return None


try:   # loaded here, in the parent: the child between fork and exec only calls it
    import ctypes as _ctypes
    _PRCTL = _ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith("linux") else None
except Exception:  # pragma: no cover
    _PRCTL = None


def _pdeathsig():
    """In the child: SIGTERM when the thread that started it dies (PR_SET_PDEATHSIG = 1)."""
    _PRCTL(1, int(signal.SIGTERM))


def _kill_tree(p: subprocess.Popen, grace_s: float = 20.0):
    """SIGTERM to fly (it stops its own children), then SIGKILL to what is left of its tree, by PID."""
    try:
        import psutil
        kids = psutil.Process(p.pid).children(recursive=True)
    except Exception:
        kids = []
    if p.poll() is None:
        try:
            os.kill(p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        try:
            p.wait(grace_s)
        except subprocess.TimeoutExpired:
            try:
                os.kill(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait(5.0)
    for k in kids:
        try:
            if k.is_running():
                k.kill()
        except Exception:
            pass


def tip_path_near_target(truth_csv, target, radius_m=TIP_PATH_RADIUS_M, max_points=TIP_PATH_MAX_POINTS):
    """[[t_s, x_N, y_E, z_up], ...] of the true tip within ``radius_m`` (horizontal) of the target."""
    import csv
    path = Path(truth_csv)
    if not path.is_file():
        return None
    rows = []
    with open(path, newline="") as fh:
        rd = csv.reader(fh)
        try:
            head = next(rd)
        except StopIteration:
            return None
        try:
            it, ix, iy, iz = (head.index(c) for c in ("t_s", "tip_n_m", "tip_e_m", "tip_d_m"))
        except ValueError:
            return None
        for r in rd:
            try:
                t, n, e, d = float(r[it]), float(r[ix]), float(r[iy]), float(r[iz])
            except (ValueError, IndexError):
                continue
            if math.hypot(n - target[0], e - target[1]) <= radius_m:
                rows.append([t, n, e, -d])
    if len(rows) > max_points:
        step = math.ceil(len(rows) / max_points)
        rows = rows[::step]
    return rows


def _attempt(argv, out_dir: Path, log_path: Path, timeout_s: float, env) -> dict:
    t0 = time.monotonic()
    out_dir.mkdir(parents=True, exist_ok=True)
    rep_path = out_dir / "report.json"
    if rep_path.exists():
        rep_path.unlink()                 # never read a previous attempt's report
    with open(log_path, "w") as log:
        p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             start_new_session=True, env=env, cwd=str(repo_root()),
                             preexec_fn=_pdeathsig if _PRCTL is not None else None)
        try:
            rc = p.wait(timeout_s)
            timed_out = False
        except subprocess.TimeoutExpired:
            _kill_tree(p)
            rc, timed_out = p.returncode, True
        except BaseException:
            _kill_tree(p)
            raise
    wall = time.monotonic() - t0
    report = None
    if rep_path.is_file():
        try:
            report = json.loads(rep_path.read_text())
        except (OSError, json.JSONDecodeError):
            report = None
    miss = report.get("miss_m") if isinstance(report, dict) else None
    ok = (not timed_out) and rc == 0 and isinstance(miss, (int, float)) and math.isfinite(miss)
    if ok:
        reason = None
    elif timed_out:
        reason = f"timeout: no result after {timeout_s:g} s wall"
    elif report is None:
        reason = f"exit code {rc}, no report.json ({_last_line(log_path)})"
    elif rc != 0:
        reason = f"exit code {rc}: {report.get('exit_reason')}"
    else:
        reason = f"no miss distance: {report.get('exit_reason')}"
    return {"ok": ok, "returncode": rc, "reason": reason, "wall_s": wall, "out": str(out_dir), "report": report}


def _last_line(path):
    try:
        lines = [ln for ln in Path(path).read_text(errors="replace").splitlines() if ln.strip()]
        return lines[-1][:200] if lines else "no output"
    except OSError:
        return "no log"


def run_task(task: dict) -> dict:
    """Fly one run (module docstring).  ``task``: index, run_dir, files {name: text}, fly_argv [str],
    command [str] or None (the fly command; None: :func:`default_fly_command`), timeout_s, retries, target [x, y, z],
    digest.  Returns the result dict (never raises for a failed flight)."""
    from .scenario_writer import write_files

    t0 = time.monotonic()
    run_dir = Path(task["run_dir"])
    scenario = write_files(run_dir, task["files"])
    command = list(task.get("command") or default_fly_command())
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    root = str(repo_root())
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    attempts = []
    best = None
    for k in range(1 + int(task.get("retries", 1))):
        out = run_dir / ("fly" if k == 0 else f"fly-retry{k}")
        argv = command + [str(scenario), "--out", str(out)] + list(task.get("fly_argv", []))
        a = _attempt(argv, out, run_dir / ("fly.log" if k == 0 else f"fly-retry{k}.log"),
                     kill_after_s(float(task.get("timeout_s", 900.0))), env)
        attempts.append({key: a[key] for key in ("returncode", "reason", "wall_s", "out")})
        best = a
        if a["ok"]:
            break
    rep = best["report"] if isinstance(best["report"], dict) else {}
    res = {
        "index": task["index"], "digest": task.get("digest"),
        "status": "ok" if best["ok"] else "failed",
        "reason": ("; ".join(f"attempt {i + 1}: {a['reason']}" for i, a in enumerate(attempts) if a["reason"])
                   or None),
        "attempts": attempts, "wall_s": time.monotonic() - t0,
        "host": os.uname().nodename, "report_path": str(Path(best["out"]) / "report.json"),
    }
    for f in REPORT_FIELDS:
        res[f] = rep.get(f)
    clear = rep.get("min_clearance_m") or {}
    for part in ("tip", "joint", "aircraft"):
        res[f"min_clearance_{part}_m"] = clear.get(part) if isinstance(clear, dict) else None
    res["failsafes"] = rep.get("failsafes")
    truth = (rep.get("files") or {}).get("truth_csv") or str(Path(best["out"]) / "sim" / "truth.csv")
    res["tip_path"] = tip_path_near_target(truth, task.get("target", [0.0, 0.0, 0.0]))
    return res
