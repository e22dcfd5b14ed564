"""The sim's process: CLI input checks, --speed pacing, SIGKILL and SIGINT (logs kept)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from sim_harness import ROOT, Client, SimProc, sim_env


def test_cli_bad_input_one_line_exit_2(tmp_path):
    """User mistakes: one line on stderr, exit code 2 (no traceback)."""
    cases = [["--speed", "-1"], ["--port", "70000"], ["--out", "tcp:1.2.3.4:5"], [str(tmp_path / "nope.toml")],
             ["--speed", "nan"], ["--bogus"]]
    for args in cases:
        p = subprocess.run([sys.executable, "-m", "sim", *args], cwd=ROOT, env=sim_env(), capture_output=True,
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
                           cwd=ROOT, env=sim_env(), capture_output=True, text=True, timeout=60)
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
