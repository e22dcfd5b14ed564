"""`towcable companion` stopped by a signal keeps its record (issue 15 item 2): SIGTERM in TRACK against
the real sim -- exit 1, companion.json "aborted: stopped by SIGTERM", plans.npz and flown.npz written,
the vehicle handed to LOITER by the companion itself (before the sim's 1 s setpoint failsafe would);
SIGTERM before any vehicle was found -- the record still written."""
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from companion.fly_procs import Child, free_udp_port
from companion.report import read_truth

ROOT = Path(__file__).resolve().parent.parent
SCN = ROOT / "params" / "scenarios" / "paper.toml"
ENV = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _statustexts(tlog):
    from pymavlink import mavutil
    m = mavutil.mavlink_connection(str(tlog))
    out = []
    while True:
        x = m.recv_match(type="STATUSTEXT")
        if x is None:
            break
        if x.get_srcSystem() == 1:
            out.append(x.text)
    m.close()
    return out


def test_sigterm_in_flight_keeps_the_record_and_hands_over(tmp_path):
    port = free_udp_port()
    comp = Child("companion", [sys.executable, "-m", "companion", "companion", str(SCN), "--connect",
                               f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "c")], echo=False, env=ENV)
    sim = None
    try:
        assert comp.wait_line("planner ready", 150), comp.all
        sim = Child("sim", [sys.executable, "-m", "sim", str(SCN), "--port", str(port), "--log", str(tmp_path / "sim"),
                            "--speed", "1"], echo=False, env=ENV)
        assert sim.wait_line("ready", 60), sim.all
        assert comp.wait_line("phase TRACK", 90), comp.all
        time.sleep(1.0)
        os.kill(comp.pid, signal.SIGTERM)
        rc = comp.p.wait(30)
        time.sleep(2.0)                            # truth rows after the hand-over
    finally:
        comp.stop()
        if sim is not None:
            sim.stop()
    rec = json.loads((tmp_path / "c" / "companion.json").read_text())
    print("exit", rc, rec["exit_reason"], "phases", rec["phases"])
    assert rc == 1 and rec["exit_code"] == 1
    assert rec["exit_reason"] == "aborted: stopped by SIGTERM"
    flown = np.load(tmp_path / "c" / "flown.npz")
    assert len(flown["t"]) >= 5 and len(flown["setpoints"]) >= 20     # 10 Hz estimates, 50 Hz setpoints, ~1 s
    assert (tmp_path / "c" / "plans.npz").is_file()
    T = read_truth(tmp_path / "sim" / "truth.csv")
    modes = T["mode"]
    i_loiter = modes.index("LOITER")
    t_last_guided = T["t_s"][i_loiter - 1]
    assert modes[i_loiter - 1] == "GUIDED"
    # the companion's own LOITER command, not the sim's failsafe ("Mode LOITER: no setpoint for 1.0 s")
    texts = _statustexts(tmp_path / "sim" / "sim.tlog")
    print("GUIDED until", t_last_guided, "LOITER from", T["t_s"][i_loiter], "vehicle said", texts)
    assert "Mode LOITER" in texts and not any("no setpoint" in x for x in texts), texts


def test_sigterm_before_the_vehicle_is_found_keeps_the_record(tmp_path):
    comp = Child("companion", [sys.executable, "-m", "companion", "companion", str(SCN), "--connect",
                               f"udpout:127.0.0.1:{free_udp_port()}", "--connect-timeout", "120",
                               "--out", str(tmp_path / "c")], echo=False, env=ENV)
    try:
        assert comp.wait_line("connecting to", 150), comp.all
        time.sleep(0.5)
        os.kill(comp.pid, signal.SIGTERM)
        rc = comp.p.wait(30)
    finally:
        comp.stop()
    rec = json.loads((tmp_path / "c" / "companion.json").read_text())
    assert rc == 1 and rec["exit_reason"] == "aborted: stopped by SIGTERM" and rec["guided_t0_s"] is None
    assert (tmp_path / "c" / "flown.npz").is_file()
    assert "Traceback" not in "\n".join(comp.all), comp.all
