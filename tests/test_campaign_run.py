"""Campaign execution with a stand-in flight (companion/campaign/{runner,executor,results}.py).

The stand-in takes `towcable fly`'s arguments, loads the dispersed run scenario with the params loader
and writes a report.json + truth.csv whose miss distance is a known function of the scenario's values,
so these tests check that every dispersion reaches the flight and comes back into runs.csv, that resume
re-flies nothing that finished (executions counted in a log), retries, failure reasons, timeouts (the
hung process tree is gone), a real Ctrl-C of `towcable campaign`, and `--scheduler` against a separately
started `dask scheduler` + `dask worker` on loopback.  The real flight: tests/test_campaign_e2e.py.
"""
from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from companion.campaign import dispersion as D
from companion.campaign.executor import run_campaign
from companion.campaign.runner import FLY_COMMAND_ENV, run_task
from companion.campaign.scenario_writer import render_run
from companion.campaign.spec import load_spec
from sim_harness import csv_rows

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "params" / "scenarios" / "paper.toml"

STANDIN = r'''
import json, math, os, pathlib, subprocess, sys, time
sys.path.insert(0, REPO)
from towcable.params import load_scenario
argv = sys.argv[1:]
out = pathlib.Path(argv[argv.index("--out") + 1])
s = load_scenario(argv[0])
idx = int(s.name.rsplit("-", 1)[1])
log = pathlib.Path(LOG)
beh_file = pathlib.Path(BEH)
beh = json.loads(beh_file.read_text()).get(str(idx), "ok") if beh_file.exists() else "ok"
def say(m):
    with open(log, "a") as f:
        f.write(m + "\n")
say(f"start {idx} {out.name} {os.getpid()} {os.getppid()}")
say(f"argv {idx} {out.name} {json.dumps(argv)}")
out.mkdir(parents=True, exist_ok=True)
if beh.startswith("refuse:"):
    print(f"towcable fly: error: {beh[7:]}", file=sys.stderr)
    sys.exit(2)
if beh.startswith("simrefuse:"):
    (out / "sim.log").write_text(f"sim: error: {beh[10:]}\n")
    (out / "report.json").write_text(json.dumps({"miss_m": None, "exit_reason": "sim did not start: " + beh[10:]}))
    sys.exit(1)
if beh.startswith("sleep:"):
    time.sleep(float(beh[6:]))
if beh == "hang":
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"])
    say(f"child {idx} {child.pid}")
    time.sleep(300)
if beh == "fail" or (beh == "fail_once" and out.name == "fly"):
    (out / "report.json").write_text(json.dumps({"miss_m": None, "exit_reason": "stand-in failure"}))
    say(f"end {idx} {out.name}")
    sys.exit(3)
w = s.wind.velocity_mps
miss = 2.0 * math.hypot(w[0], w[1]) + abs(s.initial.position_m[0] + 2000.0) / 10.0 + s.payload.mass_kg / 100.0
open_loop = "--open-loop" in argv
if open_loop:      # behaviour file {"open": {"3": d}}: the open-loop miss is the closed one + d (default 1 m)
    miss += float((json.loads(beh_file.read_text()).get("open", {}) if beh_file.exists() else {}).get(str(idx), 1.0))
tx, ty, tz = s.target.position_m
(out / "sim").mkdir(exist_ok=True)
with open(out / "sim" / "truth.csv", "w") as f:
    f.write("t_s,tip_n_m,tip_e_m,tip_d_m,airspeed_mps\n")
    for k in range(201):
        t = k * 0.05
        f.write(f"{t},{tx - 200 + 40 * t},{ty + miss},{-tz},{50.0 + idx + math.sin(t)}\n")
rep = {"miss_m": miss, "miss_t_s": 5.0, "tip_speed_mps": 40.0,
       "min_clearance_m": {"tip": 5.0 + idx, "joint": 100.0, "aircraft": 300.0},
       "max_tension_N": 1000.0 + idx, "replan_count": idx, "replans_attempted": 2 * idx, "exit_reason": "completed",
       "files": {"truth_csv": str(out / "sim" / "truth.csv")}}
rc = 0
if beh.startswith("verdict:") and not open_loop:
    rep["verdict"] = beh[8:]
    rc = 0 if beh[8:] == "met" else 1
(out / "report.json").write_text(json.dumps(rep))
say(f"end {idx} {out.name}")
sys.exit(rc)
'''


@pytest.fixture
def standin(tmp_path):
    """(command, log path, behaviour file) of a stand-in `towcable fly`."""
    log, beh = tmp_path / "executions.log", tmp_path / "behaviour.json"
    script = tmp_path / "standin_fly.py"
    script.write_text(f"REPO = {str(REPO)!r}\nLOG = {str(log)!r}\nBEH = {str(beh)!r}\n" + STANDIN)
    return [sys.executable, str(script)], log, beh


def _events(log: Path, what="start"):
    if not log.exists():
        return []
    return [ln.split() for ln in log.read_text().splitlines() if ln.startswith(what + " ")]


def _spec(tmp_path, runs=6, extra="", retries=1, name="spec.toml"):
    text = (f'[campaign]\nname = "t"\nscenario = "{PAPER}"\nruns = {runs}\nseed = 17\nmiss_threshold_m = 4.0\n'
            f"[fly]\ntimeout_s = 30.0\nretries = {retries}\n"
            '[dispersions.ws]\nparam = "wind.speed_mps"\ndist = "uniform"\nlow = 0.0\nhigh = 3.0\n'
            '[dispersions.dn]\nparam = "initial.position_m[0]"\nhow = "add"\ndist = "normal"\nmean = 0.0\nstd = 10.0\n'
            '[dispersions.m]\nparam = "payload.mass_kg"\nhow = "scale"\ndist = "uniform"\nlow = 0.9\nhigh = 1.1\n'
            + extra)
    p = tmp_path / name
    p.write_text(text)
    return load_spec(p)


@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import LocalCluster
    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                     host="127.0.0.1", memory_limit=0, silence_logs=40)
    yield c.scheduler_address
    c.close(timeout=20)


def _expected_miss(v):
    return 2.0 * v["ws"] + abs(v["dn"]) / 10.0 + 150.0 * v["m"] / 100.0


def test_values_reach_the_flight_results_and_resume_redoes_nothing(tmp_path, standin, cluster):
    cmd, log, _ = standin
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    err = io.StringIO()
    s1 = run_campaign(spec, out, scheduler=cluster, command=cmd, stream=err)
    assert len(_events(log)) == 6 and s1["counts"] == {"ok": 6, "failed": 0, "refused": 0, "invalid": 0, "pending": 0}
    table = D.sample_table(spec.seed, spec.runs, spec.distributions)
    rows = csv_rows(out / "runs.csv")
    assert [int(r["index"]) for r in rows] == list(range(6))
    expected = np.array([_expected_miss(v) for v in table])
    for r, v, e in zip(rows, table, expected):
        assert r["status"] == "ok" and int(r["seed"]) == 17
        for n in ("ws", "dn", "m"):
            assert float(r[n]) == v[n]               # repr round trip: bit-identical
        assert float(r["miss_m"]) == pytest.approx(e, rel=1e-12)
        assert float(r["max_tension_N"]) == 1000.0 + int(r["index"])
    summ = json.loads((out / "summary.json").read_text())
    assert summ["miss_m"]["p95"] == pytest.approx(np.percentile(expected, 95), rel=1e-12)
    assert summ["success_count"] == int((expected <= 4.0).sum())
    # the tip path from each run's truth CSV reached the results (and the map)
    res3 = json.loads((out / "runs" / "0003" / "result.json").read_text())
    tp = np.array(res3["tip_path"])
    assert tp.shape[1] == 4 and np.allclose(tp[:, 2], expected[3]) and len(tp) > 100
    for f in ("miss_hist_cdf.png", "tip_paths.png", "miss_vs_all.png", "miss_vs_ws.png"):
        assert (out / "figures" / f).stat().st_size > 5000
    assert "6/6 runs" in err.getvalue() and "p95 miss" in err.getvalue()

    # resume: nothing to do
    run_campaign(spec, out, scheduler=cluster, command=cmd, stream=io.StringIO())
    assert len(_events(log)) == 6
    # one result lost (as after an interruption): only that run flies again
    (out / "runs" / "0004" / "result.json").unlink()
    s3 = run_campaign(spec, out, scheduler=cluster, command=cmd, stream=io.StringIO())
    starts = _events(log)
    assert len(starts) == 7 and starts[-1][1] == "4" and s3["counts"]["ok"] == 6
    strip = lambda rs: [{k: v for k, v in r.items() if k != "fly_wall_s"} for r in rs]   # noqa: E731
    assert strip(csv_rows(out / "runs.csv")) == strip(rows)
    # a changed dispersion re-flies only the runs whose files change: here all (a new variable)
    spec2 = _spec(tmp_path, extra='[dispersions.cd]\nparam = "payload.cd"\ndist = "constant"\nvalue = 1.0\n',
                  name="spec2.toml")
    run_campaign(spec2, out, scheduler=cluster, command=cmd, stream=io.StringIO(), only=[0])
    assert len(_events(log)) == 8 and _events(log)[-1][1] == "0"


def test_retry_failure_reason_and_invalid_runs(tmp_path, standin, cluster):
    cmd, log, beh = standin
    extra = ('[dispersions.turb]\nparam = "wind.turbulence_intensity"\ndist = "choice"\n'
             'values = [0.0, 1.5]\nweights = [2.0, 1.0]\n')
    spec = _spec(tmp_path, runs=8, extra=extra)
    table = D.sample_table(spec.seed, spec.runs, spec.distributions)
    invalid = {i for i, v in enumerate(table) if v["turb"] > 1.0}
    valid = [i for i in range(8) if i not in invalid]
    assert invalid and len(valid) >= 4                       # this seed exercises every case
    once, always = valid[0], valid[1]
    beh.write_text(json.dumps({str(once): "fail_once", str(always): "fail"}))
    out = tmp_path / "out"
    summ = run_campaign(spec, out, scheduler=cluster, command=cmd, stream=io.StringIO())
    res = {i: json.loads((out / "runs" / f"{i:04d}" / "result.json").read_text()) for i in range(8)}
    started = [int(e[1]) for e in _events(log)]
    assert not invalid & set(started)                       # an invalid scenario is never flown
    for i in invalid:
        assert res[i]["status"] == "invalid" and "wind.turbulence_intensity: must be in [0, 1]" in res[i]["reason"]
    assert started.count(once) == 2 and res[once]["status"] == "ok" and len(res[once]["attempts"]) == 2
    assert res[once]["reason"].startswith("attempt 1: exit code 3: stand-in failure")
    assert started.count(always) == 2 and res[always]["status"] == "failed"
    assert res[always]["reason"] == ("attempt 1: exit code 3: stand-in failure; "
                                     "attempt 2: exit code 3: stand-in failure")
    ok = [i for i in valid if i != always]
    assert all(started.count(i) == 1 for i in ok if i != once)
    assert summ["counts"] == {"ok": len(ok), "failed": 1, "refused": 0, "invalid": len(invalid), "pending": 0}
    assert summ["success_rate"] == pytest.approx(
        sum(_expected_miss(table[i]) <= 4.0 for i in ok) / 8)
    assert {w["index"] for w in summ["worst_runs"]} >= invalid | {always}
    rows = csv_rows(out / "runs.csv")
    assert rows[always]["status"] == "failed" and "stand-in failure" in rows[always]["reason"]
    assert rows[always]["miss_m"] == "" and rows[once]["attempts"] == "2"
    # failed runs are final: a resume does not fly them ...
    n = len(started)
    run_campaign(spec, out, scheduler=cluster, command=cmd, stream=io.StringIO())
    assert len(_events(log)) == n
    # ... unless asked to
    beh.write_text("{}")
    summ = run_campaign(spec, out, scheduler=cluster, command=cmd, stream=io.StringIO(), retry_failed=True)
    assert [int(e[1]) for e in _events(log)[n:]] == [always] and summ["counts"]["failed"] == 0


def test_timeout_kills_the_flight_tree(tmp_path, standin):
    import psutil
    cmd, log, beh = standin
    beh.write_text(json.dumps({"0": "hang"}))
    spec = _spec(tmp_path, runs=1)
    files = render_run(spec, 0, D.sample_run(spec.seed, 0, spec.distributions))
    t0 = time.monotonic()
    res = run_task({"index": 0, "run_dir": str(tmp_path / "r0"), "files": files, "fly_argv": [], "command": cmd,
                    "timeout_s": 0.5, "retries": 0, "target": [-1000.0, 0.0, 1.5]})
    wall = time.monotonic() - t0
    assert 5.0 <= wall < 30.0
    assert res["status"] == "failed" and res["reason"].startswith("attempt 1: timeout")
    pids = [int(e[3]) for e in _events(log)] + [int(e[2]) for e in _events(log, "child")]
    assert len(pids) == 2
    time.sleep(0.5)
    for pid in pids:
        assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE, pid


def test_cli_interrupted_then_resumed(tmp_path, standin):
    cmd, log, beh = standin
    beh.write_text(json.dumps({str(i): "sleep:1.5" for i in range(6)}))
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    env = dict(os.environ, **{FLY_COMMAND_ENV: json.dumps(cmd)}, PYTHONPATH=str(REPO))
    argv = [sys.executable, "-m", "companion", "campaign", str(spec.path), "--out", str(out), "--workers", "1"]
    # Ctrl-C as at a terminal: SIGINT at its default disposition in the campaign (a pytest-xdist worker
    # ignores SIGINT, and an ignored signal is inherited; Python then raises no KeyboardInterrupt)
    p = subprocess.Popen(argv, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and len(list(out.glob("runs/*/result.json"))) < 2:
            time.sleep(0.1)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 1, err                  # interrupted (README "Exit codes")
    done = {int(r.parent.name) for r in out.glob("runs/*/result.json")}
    assert 2 <= len(done) < 6
    summ = json.loads((out / "summary.json").read_text())
    assert summ["interrupted"] and summ["counts"]["pending"] == 6 - len(done)
    n_before = len(_events(log))
    time.sleep(1.0)         # a flight the interruption cut short is gone (SIGTERM via PDEATHSIG)
    assert len(_events(log)) == n_before
    beh.write_text("{}")
    r = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, r.stderr
    assert "6/6 completed" in r.stdout and f"({len(done)} resumed)" in r.stderr
    again = [int(e[1]) for e in _events(log)[n_before:]]
    assert sorted(again) == sorted(set(range(6)) - done)


def test_scheduler_on_loopback(tmp_path, standin):
    cmd, log, _ = standin
    spec = _spec(tmp_path, runs=3)
    dask_bin = Path(sys.executable).parent / "dask"
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = []
    try:
        procs.append(subprocess.Popen([str(dask_bin), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                       "--no-dashboard", "--scheduler-file", str(sched_file)],
                                      cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        t_end = time.monotonic() + 40
        while time.monotonic() < t_end and not sched_file.exists():
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen([str(dask_bin), "worker", address, "--nthreads", "1", "--nworkers", "1",
                                       "--host", "127.0.0.1", "--no-dashboard", "--name", "loopback-worker"],
                                      cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from dask.distributed import Client
        with Client(address, timeout=20) as c:
            c.wait_for_workers(1, timeout=40)
            worker_pids = set(c.run(os.getpid).values())
        out = tmp_path / "out"
        argv = [sys.executable, "-m", "companion", "campaign", str(spec.path), "--out", str(out),
                "--scheduler", address, "--no-progress"]
        r = subprocess.run(argv, cwd=REPO, env=dict(env, **{FLY_COMMAND_ENV: json.dumps(cmd)}),
                           capture_output=True, text=True, timeout=90)
        assert r.returncode == 0, r.stderr
        assert "3/3 completed" in r.stdout
        summ = json.loads((out / "summary.json").read_text())
        assert summ["scheduler"] == address and summ["counts"]["ok"] == 3
        # the flights were started by the separately started worker process
        parents = {int(e[4]) for e in _events(log)}
        assert len(_events(log)) == 3 and parents <= worker_pids and os.getpid() not in worker_pids
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)
    assert all(p.poll() is not None for p in procs)


def _argvs(log: Path):
    return [(int(e[1]), e[2], json.loads(" ".join(e[3:]))) for e in _events(log, "argv")]


def test_refused_not_met_and_closed_open_pairs(tmp_path, standin, cluster):
    cmd, log, beh = standin
    spec = _spec(tmp_path, runs=6)
    text = spec.path.read_text().replace("[fly]\n", "[fly]\ncompare_open_loop = true\n")
    spec = load_spec(_write_text(tmp_path / "pairs.toml", text))
    causes = {1: "target is 20.0 m below the terrain at (-1000.0, 0.0)",
              4: "target is 7.5 m below the terrain at (-900.0, 12.0)"}
    beh.write_text(json.dumps({"1": "refuse:" + causes[1], "4": "refuse:" + causes[4],
                               "2": "simrefuse:cable tip 18.0 m under the ground at the start",
                               "3": "verdict:missed by 9.5 m", "5": "verdict:met",
                               "open": {"0": 2.0, "5": -0.4}}))
    out = tmp_path / "out"
    summ = run_campaign(spec, out, scheduler=cluster, command=cmd, stream=io.StringIO())
    res = {i: json.loads((out / "runs" / f"{i:04d}" / "result.json").read_text()) for i in range(6)}
    flown = [(i, name) for i, name, _ in _argvs(log)]
    # refused: once, never retried, no open-loop twin
    for i in (1, 2, 4):
        assert flown.count((i, "fly")) == 1 and (i, "fly-open") not in flown and res[i]["open"] is None
        assert res[i]["status"] == "refused"
    assert res[1]["refused_cause"] == causes[1] and res[4]["refused_cause"] == causes[4]
    assert res[2]["refused_cause"] == "cable tip 18.0 m under the ground at the start"
    # a verdict that is not met: a failure, completed, not flown again
    assert flown.count((3, "fly")) == 1 and res[3]["status"] == "failed" and res[3]["completed"]
    assert res[3]["outcome"] == "not met" and res[3]["reason"] == "attempt 1: verdict: missed by 9.5 m"
    assert res[5]["status"] == "ok" and res[5]["verdict"] == "met"
    # pairs: closed and open loop in the run's folder, open with --open-loop
    for i, name, argv in _argvs(log):
        assert ("--open-loop" in argv) == (name == "fly-open")
    for i in (0, 3, 5):
        assert flown.count((i, "fly-open")) == 1
        assert (out / "runs" / f"{i:04d}" / "fly" / "report.json").is_file()
        assert (out / "runs" / f"{i:04d}" / "fly-open" / "report.json").is_file()
    table = D.sample_table(spec.seed, spec.runs, spec.distributions)
    closed = {i: _expected_miss(table[i]) for i in (0, 3, 5)}
    opened = {0: closed[0] + 2.0, 3: closed[3] + 1.0, 5: closed[5] - 0.4}
    diff = {i: closed[i] - opened[i] for i in closed}
    assert summ["counts"] == {"ok": 2, "failed": 1, "refused": 3, "invalid": 0, "pending": 0}
    assert summ["feasible"] == 3 and summ["completed"] == 3 and summ["completed_pct"] == pytest.approx(100.0)
    assert summ["miss_m"]["p95"] == pytest.approx(np.percentile(list(closed.values()), 95), rel=1e-12)
    assert summ["verdicts"]["met"] == 1 and summ["verdicts"]["not_met"] == 1
    p = summ["closed_vs_open"]
    assert p["n_pairs"] == 3 and p["closed_le_open"] == sum(d <= 0 for d in diff.values())
    assert p["worst_excess_m"] == pytest.approx(max(diff.values()), rel=1e-9) and p["worst_run"] == 5
    groups = {g["cause"]: g for g in summ["refused"]["causes"]}
    assert groups["target is # m below the terrain at (#, #)"]["runs"] == [1, 4]
    assert groups["cable tip # m under the ground at the start"]["count"] == 1
    rows = csv_rows(out / "runs.csv")
    assert rows[1]["status"] == "refused" and rows[1]["reason"] == causes[1]
    assert float(rows[5]["closed_minus_open_m"]) == pytest.approx(diff[5], rel=1e-9)
    assert float(rows[0]["open_miss_m"]) == pytest.approx(opened[0], rel=1e-12)
    assert float(rows[0]["airspeed_min_mps"]) == pytest.approx(49.0 + 0, abs=0.01)   # 50 + idx + sin(t)
    assert (out / "figures" / "closed_vs_open.png").stat().st_size > 5000
    assert (out / "figures" / "miss_vs_heading_offset.png").stat().st_size > 5000


def _write_text(p: Path, text: str) -> Path:
    p.write_text(text)
    return p


def test_cli_runs_subset_belief_and_refusals_exit_0(tmp_path, standin):
    cmd, log, beh = standin
    spec = _spec(tmp_path, runs=6)
    text = spec.path.read_text().replace("[fly]\n", '[fly]\nbelief = "nominal"\n')
    p = _write_text(tmp_path / "belief.toml", text)
    beh.write_text(json.dumps({"1": "refuse:cable cannot hang clear of the ground"}))
    out = tmp_path / "out"
    env = dict(os.environ, **{FLY_COMMAND_ENV: json.dumps(cmd)}, PYTHONPATH=str(REPO))
    argv = [sys.executable, "-m", "companion", "campaign", str(p), "--out", str(out), "--workers", "1",
            "--runs", "3", "--no-progress"]
    r = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr                  # a refused draw is no failure
    assert "1 refused" in r.stdout and "cable cannot hang clear of the ground" in r.stdout
    summ = json.loads((out / "summary.json").read_text())
    assert summ["runs"] == 3 and summ["counts"]["refused"] == 1 and summ["counts"]["ok"] == 2
    # the first 3 draws of the 6-run spec, flown with the companion's own belief file
    full = D.sample_table(spec.seed, 6, spec.distributions)
    assert [json.loads((out / "campaign.json").read_text())["table"][i]["ws"] for i in range(3)] == \
        [full[i]["ws"] for i in range(3)]
    for i, name, a in _argvs(log):
        belief = Path(a[a.index("--belief") + 1])
        assert belief == out.resolve() / "runs" / f"{i:04d}" / "belief" / "scenario.toml" and belief.is_file()
    assert sorted({i for i, _, _ in _argvs(log)}) == [0, 1, 2]
    bad = subprocess.run(argv[:-3] + ["--runs", "7"], cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--runs: must be in 1..6" in bad.stderr
