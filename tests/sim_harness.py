"""Helpers for the tests that talk to the sim over MAVLink: a sim subprocess started through its CLI
(:class:`SimProc`), a plain pymavlink client (:class:`Client`), an ``all``-dialect connection and a
mission upload (:func:`mavlink_all`, :func:`mission_items`, :func:`upload_mission`).  tests/conftest.py wraps them in
fixtures (``sim``, ``gcs``, ``start_sim``).

Networking: 127.0.0.1 only; the sim binds port 0 (any free port) and prints it in its ready line;
every wait is bounded; every process started is stopped by its PID.
"""
from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mav = mavutil.mavlink

ROOT = Path(__file__).resolve().parent.parent


def sim_env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["MAVLINK20"] = "1"
    return env


def _big_rcvbuf(sock, size=1 << 22):
    """A deep receive buffer: at --speed 0 the sim streams faster than a Python client parses."""
    import socket
    for opt in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if opt is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, size)
            return
        except OSError:
            continue


class SimProc:
    """``python -m sim ARGS --port 0`` as a subprocess; ``port`` is the companion port it serves."""

    def __init__(self, *args, ready_timeout=60.0):
        self.errf = tempfile.TemporaryFile(mode="w+")
        self.p = subprocess.Popen([sys.executable, "-m", "sim", *args], cwd=ROOT, env=sim_env(),
                                  stdout=subprocess.PIPE, stderr=self.errf, text=True, bufsize=1)
        deadline = time.monotonic() + ready_timeout
        line = ""
        while time.monotonic() < deadline:
            r, _, _ = select.select([self.p.stdout], [], [], 0.2)
            if r:
                line = self.p.stdout.readline()
                break
            if self.p.poll() is not None:
                break
        m = re.search(r"companion udp:127\.0\.0\.1:(\d+)", line)
        if not m:
            self.stop()
            raise AssertionError(f"sim did not get ready: {line!r} / {self.stderr()[-2000:]}")
        self.ready_line = line.strip()
        self.port = int(m.group(1))

    def stderr(self):
        self.errf.seek(0)
        return self.errf.read()

    def stop(self, timeout=15.0) -> int:
        """SIGTERM by PID, then SIGKILL if it does not exit; returns the exit code."""
        if self.p.poll() is None:
            os.kill(self.p.pid, signal.SIGTERM)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                os.kill(self.p.pid, signal.SIGKILL)
                self.p.wait(5)
        return self.p.returncode


class Client:
    """A plain pymavlink ground station / companion on ``udpout:127.0.0.1:port``."""

    def __init__(self, port, sysid=255, compid=190):
        self.c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                            source_component=compid, dialect="ardupilotmega")
        self.last = {}          # (sysid, type) -> newest message
        _big_rcvbuf(self.c.port)
        self.hello()

    @classmethod
    def listening(cls, sysid=254, compid=190):
        """A client bound to a free port on 127.0.0.1 (``udpin``): the sim's ``--out`` target."""
        self = cls.__new__(cls)
        self.c = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=sysid, source_component=compid,
                                            dialect="ardupilotmega")
        self.port = self.c.port.getsockname()[1]
        self.last = {}
        _big_rcvbuf(self.c.port)
        return self

    def hello(self):
        self.c.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def close(self):
        self.c.close()

    def recv(self, timeout=0.2):
        m = self.c.recv_match(blocking=True, timeout=timeout)
        if m is not None and m.get_type() != "BAD_DATA":
            self.last[(m.get_srcSystem(), m.get_type())] = m
            return m
        return None

    def _messages(self, timeout, on_msg=None):
        """Every message received within ``timeout`` [s of wall time], each passed to ``on_msg`` first."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.recv(0.1)
            if m is None:
                continue
            if on_msg is not None:
                on_msg(m)
            yield m

    def wait(self, mtype, cond=lambda m: True, sysid=1, timeout=10.0, on_msg=None):
        """The first message of ``mtype`` from ``sysid`` satisfying ``cond``; AssertionError on timeout."""
        for m in self._messages(timeout, on_msg):
            if m.get_type() == mtype and m.get_srcSystem() == sysid and cond(m):
                return m
        raise AssertionError(f"no {mtype} from system {sysid} within {timeout} s")

    def collect(self, sim_seconds, types, sysid=1, timeout=20.0, on_msg=None):
        """Messages of ``types`` from ``sysid`` over ``sim_seconds`` of the vehicle's sim time
        (measured on the messages' time_boot_ms)."""
        out, t0 = [], None
        for m in self._messages(timeout, on_msg):
            if m.get_srcSystem() != sysid or m.get_type() not in types:
                continue
            out.append(m)
            tb = getattr(m, "time_boot_ms", None)
            if tb is None and hasattr(m, "time_usec"):
                tb = m.time_usec / 1000.0
            if tb is not None:
                t0 = tb if t0 is None else t0
                if tb - t0 >= sim_seconds * 1000:
                    return out
        raise AssertionError(f"did not see {sim_seconds} s of {types} within {timeout} s")

    def command(self, cmd, *params, target=1, timeout=10.0, tries=4):
        """COMMAND_LONG, resent (confirmation 1, 2, ...) until its COMMAND_ACK arrives, as ground
        stations do: at --speed 0 a busy host can drop a datagram."""
        p = list(params) + [0.0] * (7 - len(params))
        for k in range(tries):
            self.c.mav.command_long_send(target, 1, cmd, k, *p)
            try:
                return self.wait("COMMAND_ACK", lambda m: m.command == cmd, sysid=target, timeout=timeout / tries)
            except AssertionError:
                continue
        raise AssertionError(f"no COMMAND_ACK for {cmd} from system {target} after {tries} tries")

    def param(self, name, timeout=10.0):
        """The vehicle's value of parameter ``name`` (PARAM_REQUEST_READ, then its PARAM_VALUE)."""
        self.c.mav.param_request_read_send(1, 1, name.encode(), -1)
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name, timeout=timeout).param_value

    def sim_time_s(self, timeout=5.0):
        m = self.wait("ATTITUDE", timeout=timeout)
        return m.time_boot_ms / 1000.0

    def setpoint(self, t_ms, roll, pitch, thrust, type_mask=0x07, yaw=0.0):
        from pymavlink.quaternion import QuaternionBase
        q = QuaternionBase([roll, pitch, yaw])
        self.c.mav.set_attitude_target_send(int(t_ms) & 0xFFFFFFFF, 1, 1, type_mask,
                                            [float(x) for x in q.q], 0, 0, 0, thrust)


def csv_rows(path):
    """The rows of a CSV log (a sim's truth.csv, truth_nodes.csv, events.csv) as dicts of strings."""
    import csv
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# ---------------------------------------------------------------------------------- raw connections, missions
MISSION_HOME = (-35.0, 149.0)     # only for the test missions' coordinates (the vehicle does not fly them)


def mavlink_all(url, sysid, compid):
    """A pymavlink connection decoding the ``all`` dialect (AVAILABLE_MODES / CURRENT_MODE)."""
    return mavutil.mavlink_connection(url, source_system=sysid, source_component=compid, dialect="all")


def mission_items(n, home=MISSION_HOME):
    """``n`` mission items (seq, MAV_CMD, lat*1e7, lon*1e7, alt [m]): waypoints, the last a PAYLOAD_PLACE."""
    out = []
    for k in range(n):
        cmd = mav.MAV_CMD_NAV_PAYLOAD_PLACE if k == n - 1 else mav.MAV_CMD_NAV_WAYPOINT
        out.append((k, cmd, int((home[0] + 0.001 * k) * 1e7), int(home[1] * 1e7), 300.0 - k))
    return out


def upload_mission(c, items, target=1):
    """Upload ``items`` (as :func:`mission_items` makes them) over connection ``c``; the MISSION_ACK type."""
    c.mav.mission_count_send(target, 1, len(items), 0)
    end = time.monotonic() + 15.0
    while time.monotonic() < end:
        m = c.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=0.2)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            return m.type
        seq, cmd, x, y, z = items[m.seq]
        c.mav.mission_item_int_send(target, 1, seq, mav.MAV_FRAME_GLOBAL_INT, cmd, 0, 1, 0, 0, 0, 0, x, y, z, 0)
    raise AssertionError("upload did not end")
