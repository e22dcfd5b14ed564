"""The companion's reaction to the sim's injected faults (issue 6, items 2-3; the fault table in
docs/flight.md), end to end: each flight is a real `towcable fly` (sim + companion
processes, paper scenario, lockstep at full speed) with the sim's fault flags passed by --sim-arg;
two flights run at a time.  Then a sim restarted under a flying companion (real time).
Measured: ~140 s wall for the file on the shared 2-core host.

Every flight: report.json written, the exit reason the one the table defines, no process left behind,
and fly's exit code the verdict's (companion/verdict.py: 0 only when met; a flight flown to its end can
still break a limit -- these paper flights touch the ground at the target)."""
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from companion.cmd_fly import _Child, free_udp_port
from proc_tools import pids_with  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCN = ROOT / "params" / "scenarios" / "paper.toml"
ENV = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))

# TRACK runs from t ~ 4 s to the rendezvous at t ~ 31 s of sim time (paper scenario)
FLIGHTS = {
    "drop": ["--sim-arg=--tlm-drop", "--sim-arg=0.25", "--sim-arg=--seed", "--sim-arg=3"],
    "stall": ["--sim-arg=--winch-stall-at", "--sim-arg=15"],
    "gps_short_gust": ["--sim-arg=--payload-gps-loss", "--sim-arg=18,2.5", "--sim-arg=--gust", "--sim-arg=10,3,0,8,0"],
    "gps_long": ["--sim-arg=--payload-gps-loss", "--sim-arg=15,8"],
}


def _procs_with(text):
    return [pid for pid, _ in pids_with(text)]


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    base = tmp_path_factory.mktemp("faults")
    todo = list(FLIGHTS.items())
    running, done = {}, {}
    try:
        while todo or running:
            while todo and len(running) < 2:
                name, extra = todo.pop(0)
                out = base / name
                argv = [sys.executable, "-m", "companion", "fly", str(SCN), "--speed", "0", "--lockstep", "--quiet",
                        "--no-figures", "--out", str(out), *extra]
                running[name] = (subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                                  env=ENV, cwd=ROOT), out, time.monotonic())
            for name, (p, out, t0) in list(running.items()):
                if p.poll() is not None or time.monotonic() - t0 > 240:
                    if p.poll() is None:
                        p.kill()
                    text = p.communicate(timeout=30)[0]
                    time.sleep(0.3)
                    done[name] = {"out": out, "rc": p.returncode, "stdout": text, "wall": time.monotonic() - t0,
                                  "left": _procs_with(str(out))}
                    del running[name]
            time.sleep(0.2)
    finally:
        for p, _, _ in running.values():
            if p.poll() is None:
                p.kill()
    return done


def _report(f):
    assert (f["out"] / "report.json").is_file(), f["stdout"][-2000:]
    rep = json.loads((f["out"] / "report.json").read_text())
    print({k: rep.get(k) for k in ("exit_reason", "miss_m", "replan_count", "failsafes")}, "wall", round(f["wall"], 1))
    print("verdict:", rep["verdict"]["summary"])
    assert f["left"] == [], f"processes left behind: {f['left']}"
    assert "Traceback" not in f["stdout"], f["stdout"][-3000:]
    assert f["rc"] == (0 if rep["verdict"]["met"] else 1), (f["rc"], rep["verdict"]["summary"])
    assert f["stdout"].strip().splitlines()[-1].startswith("towcable fly: verdict: " + rep["verdict"]["summary"])
    return rep


def _assert_flown(f, rep):
    """Flown to its end: exit reason completed, a miss distance, the verdict "flown"."""
    assert rep["exit_reason"] == "completed" and rep["verdict"]["outcome"] == "flown"
    assert rep["miss_m"] is not None and rep["miss_m"] < 30.0


def _assert_aborted(f, rep, reason, t_pattern, t_lo, t_hi):
    """Exit code 1, exit reason starting with ``reason``, the abort time (``t_pattern`` in the reason)
    within [t_lo, t_hi) of sim time, the vehicle handed back to LOITER; the verdict "aborted" with that
    reason and no miss distance (the closest approach only, labelled not flown)."""
    assert f["rc"] == 1
    assert rep["exit_reason"].startswith(reason), rep["exit_reason"]
    assert rep["verdict"]["outcome"] == "aborted" and rep["verdict"]["summary"].startswith(reason)
    assert rep["miss_m"] is None and rep["closest_approach"]["flown"] is False
    assert "miss" not in f["stdout"].strip().splitlines()[-1]
    m = re.search(t_pattern, rep["exit_reason"])
    assert t_lo <= float(m.group(1)) < t_hi
    assert any("GUIDED->LOITER" in c for c in rep.get("mode_changes", [])), rep.get("mode_changes")


def test_telemetry_drop_degrades_but_completes(flights):
    """25 % of everything the vehicle sends dropped: the flight completes, the miss stays bounded
    (measured 1.1 and 8.2 m; no fault 0.9-1.0 m, tests/test_flight_sim.py).  Lost ACKs can delay the
    start (the sim runs in real time in CRUISE before GUIDED): GUIDED at t = 4.6 s instead of 1.5 s."""
    f = flights["drop"]
    rep = _report(f)
    _assert_flown(f, rep)
    assert rep["replan_count"] >= 5


def test_winch_stall_abandons_the_rendezvous(flights):
    """Drum frozen at t = 15 s (in TRACK): noticed (WINCH_STATUS HEALTHY cleared or DO_WINCH FAILED)
    within 0.5 s, the rendezvous abandoned, the exit pull-up flown, then LOITER; exit code 1."""
    f = flights["stall"]
    rep = _report(f)
    _assert_aborted(f, rep, "aborted: winch stalled", r"winch stalled at t=([\d.]+)", 15.0, 15.5)
    assert any("winch stalled" in s for s in rep["failsafes"])


def test_short_payload_gps_loss_and_gust_fly_through(flights):
    """A gust of 8 m/s across the track (t = 10-13 s) and 2.5 s without payload positions (t = 18-20.5 s,
    the tip propagated by the model meanwhile): the flight completes (measured miss 4.2 m);
    loss and regain recorded."""
    f = flights["gps_short_gust"]
    rep = _report(f)
    _assert_flown(f, rep)
    assert any("payload position lost (tip from the model)" in s for s in rep["failsafes"]), rep["failsafes"]
    assert any("payload position regained" in s for s in rep["failsafes"]), rep["failsafes"]
    # the tip the companion used meanwhile (propagated by its model) vs the sim's truth; for comparison the
    # last payload position moved on with its velocity (measured: 2.0 m vs 3.6 m at worst)
    import numpy as np
    from companion.report import read_truth
    fl = np.load(f["out"] / "companion" / "flown.npz")
    T = read_truth(f["out"] / "sim" / "truth.csv")
    t, tip = fl["t"], fl["tip"]
    truth = np.vstack([np.interp(t, T["t_s"], T["tip_n_m"]), np.interp(t, T["t_s"], T["tip_e_m"]),
                       -np.interp(t, T["t_s"], T["tip_d_m"])]).T
    lost = (t >= 18.0) & (t < 20.5)
    err = np.linalg.norm(tip - truth, axis=1)
    i = int(np.searchsorted(T["t_s"], 17.95))
    p0 = np.array([T["tip_n_m"][i], T["tip_e_m"][i], -T["tip_d_m"][i]])
    v0 = np.array([T["tip_vn_mps"][i], T["tip_ve_mps"][i], -T["tip_vd_mps"][i]])
    lin = np.linalg.norm(p0 + np.outer(t[lost] - T["t_s"][i], v0) - truth[lost], axis=1)
    print("tip error while lost [m]: model %.2f, linear extrapolation %.2f; before %.3f" %
          (err[lost].max(), lin.max(), err[(t > 10) & (t < 17.9)].max()))
    assert lost.sum() >= 15
    assert err[(t > 10) & (t < 17.9)].max() < 0.5          # measured positions: centimetres
    assert err[lost].max() < 5.0


def test_long_payload_gps_loss_aborts(flights):
    """8 s without payload positions from t = 15 s: after the 4 s limit (t ~ 19 s) the rendezvous is
    abandoned, exit pull-up, LOITER; exit code 1."""
    f = flights["gps_long"]
    rep = _report(f)
    _assert_aborted(f, rep, "aborted: payload position lost for > 4 s", r"at t=([\d.]+)", 18.8, 19.6)


def test_sim_restarted_mid_flight(tmp_path):
    """The sim SIGKILLed in TRACK and a new one started on the same port: the companion notices
    within 2 s (from its record: the failsafe's detection wall time minus the kill's), exits within
    a few seconds with its record, exit reason naming the loss/restart."""
    port = free_udp_port()
    comp = _Child("companion", [sys.executable, "-m", "companion", "companion", str(SCN), "--connect",
                                f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "c")], echo=False, env=ENV)
    sims = []

    def sim(d):
        s = _Child("sim", [sys.executable, "-m", "sim", str(SCN), "--port", str(port), "--log", str(tmp_path / d),
                           "--speed", "1"], echo=False, env=ENV)
        sims.append(s)
        return s
    try:
        assert comp.wait_line("planner ready", 120), comp.all
        assert sim("sim1").wait_line("ready", 60), sims[0].all
        assert comp.wait_line("phase TRACK", 60), comp.all
        time.sleep(1.0)
        t_kill = time.time()
        os.kill(sims[0].p.pid, signal.SIGKILL)
        sims[0].p.wait(5)
        sim("sim2")
        rc = comp.p.wait(20)
        t_exit = time.time()
    finally:
        comp.stop()
        for s in sims:
            s.stop()
    rec = json.loads((tmp_path / "c" / "companion.json").read_text())
    print("exit", rec["exit_reason"], "failsafes", rec["failsafes"], "exit after kill", round(t_exit - t_kill, 2))
    assert rc == 1
    assert "telemetry lost" in rec["exit_reason"] or "vehicle restarted" in rec["exit_reason"]
    det = [float(m.group(1)) for s in rec["failsafes"]
           for m in [re.search(r"(?:vehicle lost|vehicle restarted).*detected at unix ([\d.]+)", s)] if m]
    assert det, rec["failsafes"]
    print("detection after kill [s]:", round(det[0] - t_kill, 3))
    assert 0.0 < det[0] - t_kill < 2.0
    assert t_exit - t_kill < 10.0
