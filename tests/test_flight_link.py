"""The companion's link and flight state machine against the real vehicle endpoint on kinematic
devices (tests/kinematic_devices.py, in this process, on loopback) with a stand-in planner: no JSBSim,
no NLP, a few seconds of wall time."""
import dataclasses
import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from companion.estimator import Estimator
from companion.flight import Flight, FlightOptions, PlanTable, straight_prediction
from companion.link import CommandRefused, Link
from towcable.errors import UserError
from towcable.params import load_scenario
from companion.cmd_fly import free_udp_port
from kinematic_devices import KinematicSim
from towcable.modes import GUIDED, LOITER

SCN = load_scenario("params/scenarios/paper.toml")


class StraightPlanner:
    """Plans straight level flight at the current state until a fixed rendezvous time."""

    def __init__(self, horizon_s=6.0, delay_s=0.0, fail_after=None):
        self.horizon, self.delay, self.fail_after = horizon_s, delay_s, fail_after
        self.calls = 0
        self.ix = Estimator(2, [300.0]).index

    def solve(self, zeta0, t0, warm, t_end, target=None, tip_offset=None, terminal_weight=None, wind=None):
        self.calls += 1
        time.sleep(self.delay)
        T = self.horizon if t_end is None else t_end - t0
        tt = np.linspace(0, T, 100)
        Z = np.array([straight_prediction(zeta0, s, self.ix) for s in tt])
        Z[:, self.ix["gamma"]] = 0.0
        U = np.tile([0.0, 0.4, 0.0, 0.0], (len(tt), 1))
        ok = self.fail_after is None or self.calls <= self.fail_after
        return PlanTable(t0 + tt, Z, U, success=ok, solve_wall_s=self.delay, iterations=3,
                         status="ok" if ok else "Infeasible")

    def predict(self, zeta, t_from, t_to, plan):
        return straight_prediction(zeta, t_to - t_from, self.ix)


class Vehicle:
    """The kinematic sim with what the tests watch: the modes it went through, the winch commands it
    took, its setpoints; ``refuse_guided``: the vehicle refuses GUIDED (its DO_SET_MODE is answered
    UNSUPPORTED); ``silent = True`` drops everything it sends to the companion (telemetry loss)."""

    def __init__(self, speed=4.0, refuse_guided=False):
        self.sim = KinematicSim(SCN, speed)
        v = self.v = self.sim.vehicle
        self.modes_seen, self.winch_cmds = [v.mode], 0
        set_mode, winch_command = v.set_mode, v.winch_command

        def spy_mode(mode, reason=""):
            if refuse_guided and mode == GUIDED:
                return False
            ok = set_mode(mode, reason)
            if ok and self.modes_seen[-1] != mode:
                self.modes_seen.append(mode)
            return ok

        def spy_winch(*a):
            self.winch_cmds += 1
            return winch_command(*a)
        v.set_mode, v.winch_command = spy_mode, spy_winch

    def url(self):
        return self.sim.url()

    def start(self):
        self.sim.start()
        return self

    def stop(self):
        self.sim.stop()

    @property
    def mode(self):
        return self.v.mode

    @property
    def sp_count(self):
        return self.v.setpoint_count

    @property
    def silent(self):
        return self.sim.runner.links[0].drop >= 1.0

    @silent.setter
    def silent(self, yes):
        self.sim.runner.links[0].drop = 1.0 if yes else 0.0


def _fly(fv, planner, **cfg):
    link = Link(fv.url()).open()
    try:
        link.wait_for_systems(5.0)
        est = Estimator(2, [300.0])
        link.subscribers.append(est.feed)
        kw = dict(exit_duration_s=1.0, first_latency_s=1.0, latency_s=0.5, replan_period_s=0.5,
                  min_horizon_s=1.0)
        kw.update(cfg)
        c = dataclasses.replace(SCN.companion, **kw)
        rec = Flight(link, est, planner, SCN, FlightOptions(progress=False), settings=c, log=lambda m: None).run()
    finally:
        link.close()
    return rec


def test_connect_timeout_names_url():
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    link = Link(url).open()
    try:
        with pytest.raises(UserError, match=url.replace(".", r"\.")):
            link.wait_for_systems(0.5)
    finally:
        link.close()


def test_cli_connect_timeout_exits_2_with_one_line(tmp_path):
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    r = subprocess.run([sys.executable, "-m", "companion", "companion", "--connect", url, "--connect-timeout", "0.5",
                        "--out", str(tmp_path), "--quiet", "--nodes", "4"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and url in lines[0] and "Traceback" not in r.stderr


def test_missing_payload_tracker_is_named():
    """An autopilot (system 1 heartbeats, answering on the port it is reached at) and no tracker."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil
    ap = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1)
    done = threading.Event()

    def beat():
        while not done.wait(0.2):
            ap.recv_match(blocking=False)                 # learns the companion's address
            if ap.last_address:
                ap.mav.heartbeat_send(1, 0, 0, 0, 0)
    th = threading.Thread(target=beat, daemon=True)
    th.start()
    link = Link(f"udpout:127.0.0.1:{ap.port.getsockname()[1]}").open()
    try:
        with pytest.raises(UserError, match="payload tracker"):
            link.wait_for_systems(1.5)
    finally:
        link.close()
        done.set()
        th.join(2)
        ap.close()


def test_command_ack_and_refusal():
    fv = Vehicle(refuse_guided=True).start()
    link = Link(fv.url()).open()
    try:
        link.wait_for_systems(5.0)
        assert link.set_mode("LOITER") == 0
        assert link.wait_mode(LOITER, 3.0)
        with pytest.raises(CommandRefused, match="refused DO_SET_MODE GUIDED"):
            link.set_mode("GUIDED")
        assert link.t_sim is not None and link.t_sim > 0
    finally:
        link.close()
        fv.stop()


SPEED = 2.0


def test_flight_state_machine_completes_with_replans():
    fv = Vehicle(speed=SPEED).start()
    try:
        rec = _fly(fv, StraightPlanner(horizon_s=6.0))
    finally:
        fv.stop()
    assert rec.exit_reason == "completed" and rec.exit_code == 0
    assert fv.modes_seen[-2:] == [GUIDED, LOITER]
    dur = rec.guided_t1 - rec.guided_t0
    stamps = sorted(set(round(s[0], 4) for s in rec.setpoints))
    assert len(stamps) / (dur / SPEED) >= 20.0            # >= 20 Hz of wall time (the vehicle runs SPEED x)
    assert np.max(np.diff(stamps)) < 0.2                  # never stalled
    accepted = [r for r in rec.replans if r["accepted"] and not r.get("first")]
    span = accepted[-1]["t_launch"] - accepted[0]["t_launch"]
    assert len(accepted) >= 4 and (len(accepted) - 1) / span >= 1.0   # >= 1 Hz (asked: 2 Hz) of sim time
    assert all(r["t_eff"] - r["t_launch"] == pytest.approx(0.5) for r in accepted)
    assert fv.winch_cmds > 0


def test_failed_replans_keep_last_plan():
    fv = Vehicle(speed=4.0).start()
    try:
        rec = _fly(fv, StraightPlanner(horizon_s=5.0, fail_after=1))
    finally:
        fv.stop()
    assert rec.exit_reason == "completed"
    assert len(rec.plans) == 1
    assert sum(1 for r in rec.replans if not r["success"]) >= 3


def test_slow_replans_are_discarded():
    fv = Vehicle(speed=4.0).start()
    try:
        # 0.3 s wall = 1.2 s sim > the 0.5 s latency budget
        rec = _fly(fv, StraightPlanner(horizon_s=5.0, delay_s=0.3), first_latency_s=4.0)
    finally:
        fv.stop()
    assert rec.exit_reason == "completed"
    later = [r for r in rec.replans if not r.get("first")]
    assert later and all(r["late"] and not r["accepted"] for r in later)


def test_refused_guided_exits_cleanly():
    fv = Vehicle(speed=4.0, refuse_guided=True).start()
    try:
        rec = _fly(fv, StraightPlanner())
    finally:
        fv.stop()
    assert rec.exit_code == 3 and "refused" in rec.exit_reason and "GUIDED" in rec.exit_reason
    assert fv.mode == LOITER


def test_telemetry_loss_holds_then_loiter():
    fv = Vehicle(speed=4.0).start()
    try:
        link = Link(fv.url()).open()
        link.wait_for_systems(5.0)
        est = Estimator(2, [300.0])
        link.subscribers.append(est.feed)
        cfg = dataclasses.replace(SCN.companion, first_latency_s=1.0, latency_s=0.5, replan_period_s=0.5)
        fl = Flight(link, est, StraightPlanner(horizon_s=30.0), SCN, FlightOptions(progress=False), settings=cfg,
                    log=lambda m: None)
        th = threading.Thread(target=lambda: setattr(fl, "out", fl.run()))
        th.start()
        t_end = time.monotonic() + 10
        while fl.phase != "TRACK" and time.monotonic() < t_end:
            time.sleep(0.02)
        time.sleep(0.5)
        n0 = fv.sp_count
        fv.silent = True
        th.join(10)
        link.close()
    finally:
        fv.stop()
    rec = fl.out
    assert rec.exit_reason == "telemetry lost"
    assert any("telemetry lost" in f for f in rec.failsafes)
    assert fv.sp_count > n0            # it kept sending (holding) while the vehicle was silent
    assert fv.mode == LOITER           # the LOITER command got through the one-way link
