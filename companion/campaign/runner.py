"""One campaign run = one draw = one ``towcable fly`` subprocess in the run's own folder (two with
``compare_open_loop``: the closed loop, then the same draw ``--open-loop``).

``run_task(task)`` is what a Dask worker executes (a plain function of a plain dict, so it pickles to
any worker): it writes the run's scenario files (their text travels in the task) into
``task["run_dir"]``, starts ``python -m companion fly RUN_DIR/scenario.toml --out RUN_DIR/fly ...``
(``--belief RUN_DIR/belief/scenario.toml`` when the spec gives the companion its own belief; ``fly`` picks
a free UDP port for its sim itself, so concurrent runs on one host do not collide), waits up to
``timeout_s`` + a margin (:func:`kill_after_s`), then reads ``RUN_DIR/fly/report.json``.  The open-loop
twin flies into ``RUN_DIR/fly-open`` and its result is the ``open`` entry of the run's result.

Each attempt has one outcome (:func:`classify`):
  ok         the flight flew to the end with a miss distance (exit 0), and report.json's ``verdict``, if
             the report has one, is "met";
  not met    it flew to the end with a miss distance but its verdict is not "met": a failure that is not
             flown again (a lockstep flight of the same draw would fly the same);
  refused    the scenario cannot fly: fly (or the companion it starts) exited 2 before any flight with a
             one-line cause, or the sim refused the scenario before its "ready" line (its own exit 2,
             ``sim: error: ...``); recorded with that cause, not flown again, not a failure;
  failed     anything else (timeout, a crash, an abort, no report): flown once more in
             ``RUN_DIR/fly-retry1`` (``retries`` in the spec), every attempt's reason kept.
The result dict carries the report's figures, the verdict, every attempt's reason and wall time, the
least and greatest true airspeed and the true tip path near the target (from the flight's truth.csv,
decimated) for the campaign's map, and the sim's ground strikes (its events.csv: payload or cable
touching the terrain, any speed).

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

__all__ = ["run_task", "fly_command", "REPORT_FIELDS", "tip_path_near_target", "truth_summary", "classify",
           "verdict_text", "verdict_met", "ground_strikes", "OUTCOMES"]

REPORT_FIELDS = ["miss_m", "miss_t_s", "tip_speed_mps", "max_tension_N", "replan_count", "replans_attempted",
                 "solve_time_median_s", "solve_time_p99_s", "setpoint_rate_hz", "exit_reason", "wall_time_s"]
OUTCOMES = ("ok", "not met", "refused", "failed")
REFUSED_EXIT_CODE = 2           # fly's (and the companion's and the sim's) exit code for a user mistake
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


def truth_summary(truth_csv, target, radius_m=TIP_PATH_RADIUS_M, max_points=TIP_PATH_MAX_POINTS):
    """One pass over a flight's truth.csv: {"tip_path": [[t_s, x_N, y_E, z_up], ...] of the true tip within
    ``radius_m`` (horizontal) of the target (decimated to ``max_points``), "airspeed_min_mps",
    "airspeed_max_mps": the aircraft's least and greatest true airspeed over the log}; None without a log."""
    import csv
    path = Path(truth_csv)
    if not path.is_file():
        return None
    rows, air = [], []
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
        ia = head.index("airspeed_mps") if "airspeed_mps" in head else None
        for r in rd:
            try:
                t, n, e, d = float(r[it]), float(r[ix]), float(r[iy]), float(r[iz])
            except (ValueError, IndexError):
                continue
            if ia is not None:
                try:
                    a = float(r[ia])
                    if math.isfinite(a):
                        air.append(a)
                except (ValueError, IndexError):
                    pass
            if math.hypot(n - target[0], e - target[1]) <= radius_m:
                rows.append([t, n, e, -d])
    if len(rows) > max_points:
        step = math.ceil(len(rows) / max_points)
        rows = rows[::step]
    return {"tip_path": rows, "airspeed_min_mps": min(air) if air else None,
            "airspeed_max_mps": max(air) if air else None}


def ground_strikes(events_csv, target, exemption_radius_m=0.0, max_rows=5) -> dict | None:
    """The sim's ground strikes (events.csv rows with event = ground_strike: the payload or a cable node
    touching the terrain, any speed): {"count", "payload", "cable", "outside_exemption" (strikes farther
    than ``exemption_radius_m`` horizontally from the target), "fastest_mps", "first": the first
    ``max_rows`` as {t_s, what, speed_mps, n_m, e_m, target_distance_m}}; None without an events file."""
    import csv
    path = Path(events_csv)
    if not path.is_file():
        return None
    out = {"count": 0, "payload": 0, "cable": 0, "outside_exemption": 0, "fastest_mps": None, "first": []}
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            if r.get("event") != "ground_strike":
                continue
            try:
                t, n, e, v = (float(r[k]) for k in ("t_s", "n_m", "e_m", "speed_mps"))
            except (KeyError, TypeError, ValueError):
                continue
            dist = math.hypot(n - target[0], e - target[1])
            out["count"] += 1
            out["payload" if r.get("what") == "payload" else "cable"] += 1
            out["outside_exemption"] += int(dist > exemption_radius_m)
            out["fastest_mps"] = v if out["fastest_mps"] is None else max(out["fastest_mps"], v)
            if len(out["first"]) < max_rows:
                out["first"].append({"t_s": t, "what": r.get("what"), "speed_mps": v, "n_m": n, "e_m": e,
                                     "target_distance_m": dist})
    return out


def tip_path_near_target(truth_csv, target, radius_m=TIP_PATH_RADIUS_M, max_points=TIP_PATH_MAX_POINTS):
    """[[t_s, x_N, y_E, z_up], ...] of the true tip within ``radius_m`` (horizontal) of the target."""
    s = truth_summary(truth_csv, target, radius_m, max_points)
    return None if s is None else s["tip_path"]


def verdict_text(report) -> str | None:
    """report.json's ``verdict`` as one line (a string as is; of a table its verdict/status/summary), or None."""
    v = report.get("verdict") if isinstance(report, dict) else None
    if v is None:
        return None
    if isinstance(v, dict):
        v = v.get("verdict", v.get("status", v.get("summary", json.dumps(v, sort_keys=True))))
    return " ".join(str(v).split())


def verdict_met(verdict: str) -> bool:
    """The verdict says the rendezvous met its tolerance with no limit broken (its first word is "met")."""
    words = verdict.replace(":", " ").replace(",", " ").replace("(", " ").split()
    return bool(words) and words[0].lower() == "met"


_ERROR_MARK = "error: "


def _error_line(*logs) -> str | None:
    """The cause after the last ``...: error: `` line of the first log that has one (a CLI's one-line error)."""
    for path in logs:
        try:
            lines = Path(path).read_text(errors="replace").splitlines()
        except OSError:
            continue
        for ln in reversed(lines):
            k = ln.find(_ERROR_MARK)
            if k >= 0 and ln[:k].rstrip().endswith(":"):
                return ln[k + len(_ERROR_MARK):].strip()[:300] or None
    return None


def classify(rc, timed_out, report, log_path, out_dir) -> tuple[str, str | None]:
    """(outcome, reason) of one attempt (module docstring); reason is None for "ok", the cause for "refused"."""
    out_dir = Path(out_dir)
    miss = report.get("miss_m") if isinstance(report, dict) else None
    flown = isinstance(miss, (int, float)) and not isinstance(miss, bool) and math.isfinite(miss)
    verdict = verdict_text(report)
    if timed_out:
        return "failed", None
    if flown and verdict is not None:
        if verdict_met(verdict):
            return ("ok", None) if rc == 0 else ("failed", f"exit code {rc} with verdict {verdict!r}")
        return "not met", f"verdict: {verdict}"
    if flown:
        return ("ok", None) if rc == 0 else ("failed", None)
    reason = str(report.get("exit_reason") or "") if isinstance(report, dict) else ""
    if rc == REFUSED_EXIT_CODE:
        cause = _error_line(log_path, out_dir / "companion.log", out_dir / "sim.log")
        return "refused", cause or reason or f"exit code {rc}"
    if reason.startswith("sim did not start"):
        cause = _error_line(out_dir / "sim.log")
        if cause is not None:
            return "refused", cause
    return "failed", None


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
    outcome, reason = classify(rc, timed_out, report, log_path, out_dir)
    if outcome == "failed" and reason is None:
        if timed_out:
            reason = f"timeout: no result after {timeout_s:g} s wall"
        elif report is None:
            reason = f"exit code {rc}, no report.json ({_last_line(log_path)})"
        elif rc != 0:
            reason = f"exit code {rc}: {report.get('exit_reason')}"
        else:
            reason = f"no miss distance: {report.get('exit_reason')}"
    return {"outcome": outcome, "ok": outcome == "ok", "returncode": rc, "reason": reason, "wall_s": wall,
            "out": str(out_dir), "report": report}


def _last_line(path):
    try:
        lines = [ln for ln in Path(path).read_text(errors="replace").splitlines() if ln.strip()]
        return lines[-1][:200] if lines else "no output"
    except OSError:
        return "no log"


def _fly(task, scenario: Path, env, open_loop: bool) -> dict:
    """Fly one loop of the draw with its retries; the flight's result dict (no index/digest)."""
    run_dir = Path(task["run_dir"])
    command = list(task.get("command") or default_fly_command())
    argv_opts = list(task.get("fly_argv", []))
    if open_loop and "--open-loop" not in argv_opts:
        argv_opts.append("--open-loop")
    if task.get("belief"):
        argv_opts += ["--belief", str(run_dir / task["belief"])]
    stem = "fly-open" if open_loop else "fly"
    attempts = []
    best = None
    t0 = time.monotonic()
    for k in range(1 + int(task.get("retries", 1))):
        name = stem if k == 0 else f"{stem}-retry{k}"
        out = run_dir / name
        argv = command + [str(scenario), "--out", str(out)] + argv_opts
        a = _attempt(argv, out, run_dir / f"{name}.log", kill_after_s(float(task.get("timeout_s", 900.0))), env)
        attempts.append({key: a[key] for key in ("outcome", "returncode", "reason", "wall_s", "out")})
        best = a
        if a["outcome"] != "failed":         # ok, not met and refused are final
            break
    return _flight_result(task, best, attempts, time.monotonic() - t0)


def _flight_result(task, best, attempts, wall) -> dict:
    rep = best["report"] if isinstance(best["report"], dict) else {}
    status = {"ok": "ok", "not met": "failed", "refused": "refused", "failed": "failed"}[best["outcome"]]
    if best["outcome"] == "refused":
        reason = best["reason"]
    else:
        reason = "; ".join(f"attempt {i + 1}: {a['reason']}" for i, a in enumerate(attempts) if a["reason"]) or None
    res = {"status": status, "outcome": best["outcome"], "completed": best["outcome"] in ("ok", "not met"),
           "verdict": verdict_text(rep), "reason": reason, "attempts": attempts, "wall_s": wall,
           "report_path": str(Path(best["out"]) / "report.json")}
    if best["outcome"] == "refused":
        res["refused_cause"] = best["reason"]
    for f in REPORT_FIELDS:
        res[f] = rep.get(f)
    clear = rep.get("min_clearance_m") or {}
    for part in ("tip", "joint", "aircraft"):
        res[f"min_clearance_{part}_m"] = clear.get(part) if isinstance(clear, dict) else None
    res["failsafes"] = rep.get("failsafes")
    truth = (rep.get("files") or {}).get("truth_csv") or str(Path(best["out"]) / "sim" / "truth.csv")
    ts = truth_summary(truth, task.get("target", [0.0, 0.0, 0.0])) or {}
    res["tip_path"] = ts.get("tip_path")
    res["airspeed_min_mps"], res["airspeed_max_mps"] = ts.get("airspeed_min_mps"), ts.get("airspeed_max_mps")
    radius = (task.get("limits") or {}).get("exemption_radius_m", 0.0)
    res["ground_strikes"] = ground_strikes(Path(truth).parent / "events.csv", task.get("target", [0.0, 0.0, 0.0]),
                                           radius)
    return res


def run_task(task: dict) -> dict:
    """Fly one draw (module docstring).  ``task``: index, run_dir, files {name: text}, fly_argv [str],
    command [str] or None (the fly command; None: :func:`default_fly_command`), timeout_s, retries, target
    [x, y, z], digest, and optionally compare_open_loop (bool), belief (the companion's scenario, relative
    to run_dir), limits and geometry (copied into the result).  Returns the result dict (never raises for a
    failed flight): the (closed-loop) flight's fields, plus ``open`` = the open-loop twin's (None when the
    draw was refused or not compared)."""
    from .scenario_writer import write_files

    t0 = time.monotonic()
    run_dir = Path(task["run_dir"])
    scenario = write_files(run_dir, task["files"])
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    root = str(repo_root())
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    res = {"index": task["index"], "digest": task.get("digest")}
    res.update(_fly(task, scenario, env, open_loop=False))
    res["open"] = None
    if task.get("compare_open_loop") and res["status"] != "refused":
        res["open"] = _fly(task, scenario, env, open_loop=True)
    res.update({"wall_s": time.monotonic() - t0, "host": os.uname().nodename, "target": task.get("target"),
                "limits": task.get("limits"), "geometry": task.get("geometry")})
    return res
