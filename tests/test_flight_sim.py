"""The companion against the real SITL vehicle (python -m sim: JSBSim aircraft, truth cable):
the estimator against the sim's truth in steady tow, the scripted end-to-end flight, and a killed
companion.  Each runs the sim (and the companion) as separate processes, at accelerated time."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from companion.cmd_fly import _Child, free_udp_port
from companion.report import read_truth
from towcable.params import load_scenario
from proc_tools import pids_with  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCN = ROOT / "params" / "scenarios" / "paper.toml"
ENV = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _sim(port, log_dir, speed, extra=()):
    return _Child("sim", [sys.executable, "-m", "sim", str(SCN), "--port", str(port), "--log", str(log_dir),
                          "--speed", str(speed), *extra], echo=False, env=ENV)


def test_estimator_recovers_sim_truth_in_steady_tow(tmp_path):
    """Steady tow (CRUISE) of the truth cable: the eq-28 estimate vs the sim's truth.csv.

    Bounds: aircraft position < 0.05 m, V < 0.05 m/s, gamma < 0.2 deg, chi < 0.2 deg, alpha vs
    JSBSim's < 0.3 deg, l1 exact (< 1 mm), tip (10 Hz payload, extrapolated) < 0.3 m, the joint vs
    the sim's 2-link-equivalent joint (the cable point 300 m of arc from the tip) < 8 m."""
    from companion.estimator import Estimator
    from companion.link import Link
    from companion.model import build
    from companion.model.equilibrium import trim
    s = load_scenario(SCN)
    model = build(s)
    ini = s.initial
    eq = trim(model, ini.speed_mps, ini.position_m[2], ini.heading_deg, ini.position_m[:2])
    port = free_udp_port()
    sim = _sim(port, tmp_path, 2.0, ("--duration", "12"))
    ests = []
    try:
        assert sim.wait_line("ready", 60), sim.all
        link = Link(f"udpout:127.0.0.1:{port}").open()
        est = Estimator.from_model(model, eq, shadow=False)
        link.subscribers.append(lambda m: (lambda e: e is not None and ests.append(e))(est.feed(m)))
        link.wait_for_systems(10)
        from companion.link import mavlink as M
        for mid, hz in ((M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50), (M.MAVLINK_MSG_ID_ATTITUDE, 50),
                        (M.MAVLINK_MSG_ID_WINCH_STATUS, 20)):
            link.set_message_interval(mid, hz)
        link.set_message_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10, target=(2, 0))
        t_end = time.monotonic() + 20
        while (link.t_sim or 0) < 10.0 and time.monotonic() < t_end:
            time.sleep(0.05)
        link.close()
        sim.p.wait(20)
    finally:
        sim.stop()
    T = read_truth(tmp_path / "truth.csv")
    assert T is not None and len(ests) > 50
    ix = model.index
    worst = {}
    tt = T["t_s"]
    for e in ests:
        if e.t < 2.0 or e.t > tt[-1] or not e.valid:
            continue
        Ti = {k: np.interp(e.t, tt, v_) for k, v_ in T.items() if k != "mode"}
        j = None
        z = e.zeta
        v = np.array([Ti["vn_mps"], Ti["ve_mps"], -Ti["vd_mps"]])
        V = np.linalg.norm(v)
        errs = {
            "pos": np.linalg.norm([z[ix["x"]] - Ti["n_m"], z[ix["y"]] - Ti["e_m"], z[ix["z"]] + Ti["d_m"]]),
            "V": abs(z[ix["V"]] - V),
            "gamma": abs(math.degrees(z[ix["gamma"]] - math.asin(v[2] / V))),
            "chi": abs(math.degrees(z[ix["chi"]] - math.atan2(v[1], v[0]))),
            "alpha": abs(math.degrees(z[ix["alpha"]] - Ti["alpha_rad"])),
            "l1": abs(z[ix["l1"]] - e.stretch_m - (Ti["winch_length_m"] - sum(model.lower_lengths))),
            "tip": np.linalg.norm(e.tip - [Ti["tip_n_m"], Ti["tip_e_m"], -Ti["tip_d_m"]]),
            "joint": np.linalg.norm(e.nodes[:, 1] - [Ti["joint_n_m"], Ti["joint_e_m"], -Ti["joint_d_m"]]),
        }
        for k, v_ in errs.items():
            worst[k] = max(worst.get(k, 0.0), float(v_))
    print("worst estimator errors vs sim truth:", worst)
    assert worst, "no estimate matched a truth row"
    # measured: pos 0.005 m, V 5e-5 m/s, gamma 1e-10 deg, chi 2e-5 deg, alpha 3e-6 deg, l1 0, tip 0.02 m,
    # joint 6.5 m (the model's equilibrium shape vs the continuous elastic cable)
    bounds = {"pos": 0.05, "V": 0.05, "gamma": 0.2, "chi": 0.2, "alpha": 0.3, "l1": 1e-3, "tip": 0.3, "joint": 8.0}
    for k, b in bounds.items():
        assert worst[k] < b, (k, worst[k], b)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    out = tmp_path_factory.mktemp("fly")
    key = out.parent / (out.name + ".key")      # the flight is signed end to end (issue 6)
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "companion", "fly", str(SCN), "--out", str(out), "--speed", "0",
                        "--lockstep", "--quiet", "--signing-key", str(key)],
                       capture_output=True, text=True, timeout=170, env=ENV, cwd=ROOT)
    return out, r, time.monotonic() - t0


def test_scripted_flight_end_to_end(flown):
    """Paper scenario, closed loop, lockstep at full speed: the acceptance miss of issue 5 (<= 3 m,
    the scenario's target.tolerance_m).  Tip clearance outside the exemption radius >= 1.5 m up to
    the rendezvous.  fly's exit code is the verdict's (0 only when met with no limit broken: the
    payload touching the ground at the target is a broken limit, companion/verdict.py)."""
    out, r, wall = flown
    rep = json.loads((out / "report.json").read_text())
    print("verdict:", rep["verdict"]["summary"])
    assert r.returncode == (0 if rep["verdict"]["met"] else 1), r.stdout[-2000:] + r.stderr[-2000:]
    last = r.stdout.splitlines()[-1]
    assert last.startswith("towcable fly: verdict: ") and "missed by" in last and "closest approach at t =" in last
    assert rep["verdict"]["outcome"] == "flown" and not any(v["kind"] == "miss" for v in rep["verdict"]["violations"])
    print("report:", {k: rep.get(k) for k in ("miss_m", "tip_speed_mps", "min_clearance_m", "replan_count",
                                            "solve_time_median_s", "solve_time_p99_s", "setpoint_rate_hz",
                                            "exit_reason", "wall_time_s")})
    assert rep["exit_reason"] == "completed"
    assert rep["miss_m"] is not None and rep["miss_m"] <= 3.0
    # the planned part keeps the tip's clearance; after the rendezvous the tip can still sink
    # (measured 0.08-7 m over the last runs: an open item of the exit manoeuvre, reported)
    assert rep["min_clearance_to_rendezvous_m"]["tip"] >= 2.0 - 0.5
    assert rep["min_clearance_m"]["tip"] is not None
    assert rep["setpoint_rate_hz"] >= 20.0
    assert rep["replan_count"] >= 10 and rep["replan_rate_hz"] >= 1.0        # launches per sim second
    assert (out / "sim" / "sim.tlog").stat().st_size > 10000
    assert (out / "sim" / "truth.csv").is_file()
    for f in ("tip_path.png", "cable_xz.png", "cable_yz.png", "controls.png"):
        assert (out / f).stat().st_size > 5000, f
    assert wall < 170      # ~30 s on an idle host, 60-90 s when the 2 cores are shared


def test_fly_with_a_bad_signing_key_is_one_line_exit_2(tmp_path):
    bad = tmp_path / "short.key"
    bad.write_bytes(b"too short")
    for key in (bad, tmp_path / "missing.key"):
        r = subprocess.run([sys.executable, "-m", "companion", "fly", str(SCN), "--out", str(tmp_path / "o"),
                            "--signing-key", str(key)], capture_output=True, text=True, timeout=60, env=ENV, cwd=ROOT)
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr


def test_report_written_when_the_sim_is_gone(tmp_path):
    """A failing run still writes report.json (no truth, no companion record)."""
    from companion.report import build_report
    rep = build_report(tmp_path, load_scenario(SCN), tmp_path / "nope.json", tmp_path / "nope.csv")
    assert (tmp_path / "report.json").is_file()
    assert rep["miss_m"] is None and rep["exit_reason"] == "companion wrote no record"
    assert rep["verdict"]["outcome"] == "aborted" and not rep["verdict"]["met"]


def test_killed_companion_leaves_sim_in_loiter(tmp_path):
    from pymavlink import mavutil
    port, mon_port = free_udp_port(), free_udp_port()
    comp = _Child("companion", [sys.executable, "-m", "companion", "companion", str(SCN), "--connect",
                                f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "c")], echo=False, env=ENV)
    sim = None
    mon = mavutil.mavlink_connection(f"udpin:127.0.0.1:{mon_port}", source_system=255, source_component=190)
    try:
        assert comp.wait_line("planner ready", 120), comp.all
        sim = _sim(port, tmp_path / "sim", 2.0, ("--out", f"udp:127.0.0.1:{mon_port}"))
        assert sim.wait_line("ready", 60), sim.all
        assert comp.wait_line("phase TRACK", 60), comp.all
        # it is flying in GUIDED: kill it without a chance to say goodbye
        os.kill(comp.p.pid, signal.SIGKILL)
        comp.p.wait(5)
        t_end = time.monotonic() + 15
        modes, texts = [], []
        while time.monotonic() < t_end:
            m = mon.recv_match(type=["HEARTBEAT", "STATUSTEXT"], blocking=True, timeout=0.5)
            if m is None or m.get_srcSystem() != 1:
                continue
            if m.get_type() == "STATUSTEXT":
                texts.append(m.text)
            else:
                modes.append(m.custom_mode)
                if m.custom_mode == 12:
                    break
        assert modes and modes[-1] == 12, (modes, texts)
        time.sleep(1.0)          # a few more truth rows in LOITER
    finally:
        comp.stop()
        if sim is not None:
            sim.stop()
        mon.close()
    T = read_truth(tmp_path / "sim" / "truth.csv")
    seq = [m for i, m in enumerate(T["mode"]) if i == 0 or m != T["mode"][i - 1]]
    assert seq[-2:] == ["GUIDED", "LOITER"], seq
    t_kill_guided = T["t_s"][T["mode"].index("GUIDED")]
    t_loiter = T["t_s"][T["mode"].index("LOITER")]
    print("modes", seq, "statustexts", texts, "GUIDED at", t_kill_guided, "LOITER at", t_loiter)


_procs_with = pids_with


def test_fly_interrupted_leaves_no_child(tmp_path):
    """Ctrl-C (SIGINT) on `towcable fly` mid-flight: both children stopped, report still written."""
    out = tmp_path / "flyint"
    p = subprocess.Popen([sys.executable, "-m", "companion", "fly", str(SCN), "--out", str(out), "--speed", "1",
                          "--no-figures"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV,
                         cwd=ROOT)
    try:
        t_end = time.monotonic() + 120
        for line in p.stdout:
            if "sim: towcable-sim ready" in line or time.monotonic() > t_end:
                break
        time.sleep(1.0)
        assert len(_procs_with(str(out))) >= 3        # fly, companion, sim
        p.send_signal(signal.SIGINT)
        rest = p.communicate(timeout=60)[0]
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, rest[-1500:]                       # aborted (README "Exit codes")
    assert rest.strip().splitlines()[-1].startswith("towcable fly: verdict: aborted: interrupted (SIGINT)")
    time.sleep(0.5)
    assert _procs_with(str(out)) == []
    assert (out / "report.json").is_file()
    assert json.loads((out / "report.json").read_text())["exit_reason"].startswith("interrupted")
