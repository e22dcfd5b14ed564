"""A flight watched and ended from a real ground station (issue 14 acceptance), started as a user
would: ``towcable fly paper --speed 0 --gcs udp:127.0.0.1:Q`` (lockstep by default) with MAVProxy
(headless, commands on its stdin) listening on Q.  MAVProxy shows the companion's STATUSTEXTs and the
mode names, lists the mission (the planned aircraft path and the target), and switches the vehicle to
LOITER in TRACK; the companion aborts within 0.1 s of sim time (its last setpoint, in the sim's
companion-link tlog) and hands the vehicle back with every parameter at its value before the flight.
Every process is stopped by PID; ports are picked at run time.
"""
from __future__ import annotations

import csv
import importlib.util
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from companion.cmd_fly import free_udp_port
from proc_tools import stop_by_pid

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None,
                                reason="MAVProxy not installed (pip install --no-deps mavproxy)")
ENV = dict(os.environ, PYTHONUNBUFFERED="1", MAVLINK20="1")


def _tlog(path):
    f = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    while True:
        m = f.recv_match()
        if m is None:
            return
        yield m


class _MAVProxy:
    def __init__(self, port, tmp):
        self.out = open(tmp / "mavproxy.out", "w+")
        self.p = subprocess.Popen(
            # --target-component=0: MAVProxy shows every component of system 1, the companion's
            # texts too (it otherwise follows the first autopilot component only)
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{port}",
             "--target-system=1", "--target-component=0", f"--state-basedir={tmp}", "--aircraft=tow", "--default-modules=log,param,mode,arm,cmdlong,misc,wp"],
            cwd=tmp, stdin=subprocess.PIPE, stdout=self.out, stderr=subprocess.STDOUT, text=True, env=ENV)

    def text(self):
        self.out.seek(0)
        return self.out.read()

    def send(self, line):
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def wait_for(self, pattern, timeout, alive=()):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            t = self.text()
            if re.search(pattern, t):
                return t
            for q in alive:
                assert q.poll() is None, f"{q.args[:4]} ended: {t[-3000:]}"
            time.sleep(0.2)
        raise AssertionError(f"MAVProxy never showed {pattern!r}: {self.text()[-3000:]}")


def test_mavproxy_watches_the_flight_and_aborts_it(tmp_path):
    q = free_udp_port()
    out = tmp_path / "fly"
    fly = subprocess.Popen([sys.executable, "-m", "companion", "fly", "paper", "--speed", "0", "--no-figures",
                            "--out", str(out), "--gcs", f"udp:127.0.0.1:{q}"], cwd=ROOT, env=ENV,
                           stdout=open(tmp_path / "fly.out", "w"), stderr=subprocess.STDOUT)
    mp = _MAVProxy(q, tmp_path)
    try:
        mp.wait_for(r"replan ok: miss", 300.0, alive=(fly, mp.p))
        mp.send("wp list")
        listing = mp.wait_for(r"Saved \d+ waypoints", 30.0, alive=(fly, mp.p))
        mp.send("mode LOITER")
        rc = fly.wait(120)
        mp.wait_for(r"AP: verdict: aborted", 15.0)
        text = mp.text()
    finally:
        stop_by_pid(fly, 15.0)
        mp.send("exit") if mp.p.poll() is None else None
        time.sleep(1.0)
        stop_by_pid(mp.p, 15.0)
        mp.out.close()
    fly_out = (tmp_path / "fly.out").read_text()
    assert "flies lockstep" in fly_out, fly_out[:2000]           # --speed 0: lockstep by default, said so
    assert rc == 1, fly_out[-2000:]                               # aborted: not a verdict met
    # the companion's texts and the mode names, as MAVProxy prints them
    for said in ("phase PLAN", "phase TRACK", "plan accepted: miss", "rendezvous aborted: ground station set LOITER"):
        assert said in text, (said, text[-4000:])
    assert "Mode GUIDED" in text and "Mode LOITER" in text
    n = int(re.search(r"Saved (\d+) waypoints", listing).group(1))
    assert n >= 3
    report = json.loads((out / "report.json").read_text())
    comp = report.get("companion") or report
    assert "aborted by the ground station" in json.dumps(report)

    # the abort: the vehicle's mode change (truth.csv) and the companion's last setpoint stamp (the
    # sim's companion-link tlog: what it received)
    rows = list(csv.DictReader(open(out / "sim" / "truth.csv")))
    t_guided = next(float(r["t_s"]) for r in rows if r["mode"] == "GUIDED")
    t_loiter = next(float(r["t_s"]) for r in rows if r["mode"] == "LOITER" and float(r["t_s"]) > t_guided)
    stamps = [m.time_boot_ms / 1000.0 for m in _tlog(out / "sim" / "companion.tlog")
              if m.get_type() == "SET_ATTITUDE_TARGET" and m.get_srcComponent() == 191]
    assert stamps and max(stamps) <= t_loiter + 0.1 + 1e-6, (t_loiter, max(stamps))
    print(f"\nGCS LOITER at t={t_loiter:.3f} s; last companion setpoint stamped {max(stamps):.3f} s "
          f"(+{max(stamps) - t_loiter:.3f} s)")

    # the mission MAVProxy listed: the target (PAYLOAD_PLACE) last, waypoints before it
    items = [m for m in _tlog(out / "sim" / "gcs.tlog") if m.get_type() == "MISSION_ITEM_INT"]
    cmds = [m.command for m in items]
    assert mavutil.mavlink.MAV_CMD_NAV_PAYLOAD_PLACE in cmds and mavutil.mavlink.MAV_CMD_NAV_WAYPOINT in cmds

    # hand-back: every parameter the vehicle reported on the companion link ends at its value before
    _params_restored(out / "sim" / "companion.tlog", comp)


def _params_restored(tlog, comp):
    """Every PARAM_VALUE name on the companion link: its last value equals a fresh vehicle's value."""
    from sim.params_table import build_table
    from sim.vehicle import Vehicle
    from towcable.params import load_scenario
    last = {}
    for m in _tlog(tlog):
        if m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == 1:
            last[m.param_id] = m.param_value
    assert {"LIM_PITCH_MIN", "LIM_PITCH_MAX"} <= set(last), sorted(last)
    from sim.clock import LockstepGate
    table = build_table(Vehicle(load_scenario("paper")), LockstepGate())     # a vehicle nobody has touched
    fresh = {n: float(table.by_index(table.index(n)).get()) for n in table.names}
    changed = {n: (v, fresh[n]) for n, v in last.items() if n in fresh and abs(v - fresh[n]) > 1e-4}
    assert changed == {}, changed
