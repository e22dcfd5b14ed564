"""Helpers for the sim's MAVLink tests (a sim subprocess started through the CLI, a plain pymavlink
client) and the CLI's own input checks.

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

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mav = mavutil.mavlink

ROOT = Path(__file__).resolve().parent.parent


def _env():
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
        self.p = subprocess.Popen([sys.executable, "-m", "sim", *args], cwd=ROOT, env=_env(),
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

    def wait(self, mtype, cond=lambda m: True, sysid=1, timeout=10.0, on_msg=None):
        """The first message of ``mtype`` from ``sysid`` satisfying ``cond``; AssertionError on timeout."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.recv(0.1)
            if m is None:
                continue
            if on_msg is not None:
                on_msg(m)
            if m.get_type() == mtype and m.get_srcSystem() == sysid and cond(m):
                return m
        raise AssertionError(f"no {mtype} from system {sysid} within {timeout} s")

    def collect(self, sim_seconds, types, sysid=1, timeout=20.0, on_msg=None):
        """Messages of ``types`` from ``sysid`` over ``sim_seconds`` of the vehicle's sim time
        (measured on the messages' time_boot_ms)."""
        out, t0 = [], None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.recv(0.1)
            if m is None:
                continue
            if on_msg is not None:
                on_msg(m)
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

    def sim_time_s(self, timeout=5.0):
        m = self.wait("ATTITUDE", timeout=timeout)
        return m.time_boot_ms / 1000.0

    def setpoint(self, t_ms, roll, pitch, thrust, type_mask=0x07, yaw=0.0):
        from pymavlink.quaternion import QuaternionBase
        q = QuaternionBase([roll, pitch, yaw])
        self.c.mav.set_attitude_target_send(int(t_ms) & 0xFFFFFFFF, 1, 1, type_mask,
                                            [float(x) for x in q.q], 0, 0, 0, thrust)


def test_cli_bad_input_one_line_exit_2(tmp_path):
    """User mistakes: one line on stderr, exit code 2 (no traceback)."""
    cases = [["--speed", "-1"], ["--port", "70000"], ["--out", "tcp:1.2.3.4:5"], [str(tmp_path / "nope.toml")],
             ["--speed", "nan"], ["--bogus"]]
    for args in cases:
        p = subprocess.run([sys.executable, "-m", "sim", *args], cwd=ROOT, env=_env(), capture_output=True,
                           text=True, timeout=30)
        assert p.returncode == 2, (args, p.returncode, p.stderr)
        lines = [x for x in p.stderr.splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith("towcable-sim: error:"), (args, p.stderr)
        assert "Traceback" not in p.stderr


def test_cli_port_in_use_one_line():
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        p = subprocess.run([sys.executable, "-m", "sim", "--port", str(s.getsockname()[1]), "--speed", "0",
                            "--duration", "0.5"],
                           cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=60)
    finally:
        s.close()
    # SO_REUSEADDR lets UDP rebind on Linux; if it did, the sim runs and this is not an error case
    if p.returncode != 2:
        pytest.skip("the OS let the port be shared")
    assert len(p.stderr.strip().splitlines()) == 1


def test_speed_paces_sim_time_to_wall_time():
    """--speed 10: ten seconds of sim time per wall second (sim time read off the telemetry)."""
    sim = SimProc("--speed", "10", "--port", "0")
    c = Client(sim.port)
    try:
        c.wait("ATTITUDE")
        samples = []
        end = time.monotonic() + 2.5
        while time.monotonic() < end:
            m = c.recv(0.05)
            if m is not None and m.get_type() == "ATTITUDE" and m.get_srcSystem() == 1:
                samples.append((time.monotonic(), m.time_boot_ms / 1000.0))
        samples = [s for s in samples if s[0] > samples[0][0] + 0.5]     # past the backlog
        rate = (samples[-1][1] - samples[0][1]) / (samples[-1][0] - samples[0][0])
        print(f"\n--speed 10: {rate:.2f} s of sim time per wall second")
        assert 9.0 < rate < 11.0, rate
    finally:
        c.close()
        assert sim.stop() == 0


def test_killed_sim_loses_at_most_the_last_second(tmp_path):
    """SIGKILL (no clean-up at all): truth.csv still holds everything up to ~1 s before the kill."""
    sim = SimProc("--speed", "4", "--port", "0", "--log", str(tmp_path))
    c = Client(sim.port)
    try:
        end = time.monotonic() + 3.0
        t_seen = 0.0
        while time.monotonic() < end:
            m = c.recv(0.05)
            if m is not None and m.get_type() == "ATTITUDE" and m.get_srcSystem() == 1:
                t_seen = max(t_seen, m.time_boot_ms / 1000.0)
        os.kill(sim.p.pid, signal.SIGKILL)
        sim.p.wait(10)
    finally:
        c.close()
        sim.stop()
    rows = (tmp_path / "truth.csv").read_text().splitlines()
    t_last = float(rows[-1].split(",")[0])
    assert t_last >= t_seen - 1.0 - 0.05, (t_last, t_seen)
    assert (tmp_path / "sim.tlog").stat().st_size > 1000


def test_sigint_exits_0_and_flushes(tmp_path):
    sim = SimProc("--speed", "0", "--port", "0", "--log", str(tmp_path))
    time.sleep(0.5)
    os.kill(sim.p.pid, signal.SIGINT)
    sim.p.wait(15)
    assert sim.p.returncode == 0, sim.stderr()
    assert "Traceback" not in sim.stderr()
    rows = (tmp_path / "truth.csv").read_text().splitlines()
    assert len(rows) > 10 and rows[0].startswith("t_s,mode,n_m")
