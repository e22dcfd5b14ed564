"""Process faults on the sim side.

* A companion process (a real subprocess written here: pymavlink, system 1 component 191, as the
  companion is) puts the vehicle in GUIDED, pays the winch out and streams SET_ATTITUDE_TARGET; it is
  SIGKILLed by PID mid-flight.  The vehicle must be in LOITER within FS_TIMEOUT + 0.5 s of sim time of
  the last setpoint it received (both instants read from the sim's own tlog), with the winch braked
  and locked.
* An unwritable ``--log`` directory: one error line before the flight starts, exit 2.
"""
from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
import time

from sim_harness import ROOT, Client, SimProc, sim_env, mav, mavutil

LOCKED = 16
FS_TIMEOUT = 1.0

COMPANION = textwrap.dedent("""
    import os, sys, time
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil
    from pymavlink.quaternion import QuaternionBase
    mavutil.set_dialect("ardupilotmega")
    mav = mavutil.mavlink
    c = mavutil.mavlink_connection("udpout:127.0.0.1:" + sys.argv[1], source_system=1, source_component=191,
                                   dialect="ardupilotmega")
    c.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def command(cmd, *p):
        p = list(p) + [0.0] * (7 - len(p))
        for k in range(20):
            c.mav.command_long_send(1, 1, cmd, k, *p)
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                m = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05)
                if m is not None and m.command == cmd:
                    return m.result
        sys.exit("companion: no COMMAND_ACK")

    att = c.recv_match(type="ATTITUDE", blocking=True, timeout=20)
    thr = c.recv_match(type="VFR_HUD", blocking=True, timeout=20).throttle / 100.0
    assert command(mav.MAV_CMD_DO_WINCH, 1, 2, 0, 1.0) == 0          # pay out 1 m/s
    assert command(mav.MAV_CMD_DO_SET_MODE, 1, 15) == 0               # GUIDED
    q = [float(x) for x in QuaternionBase([0.0, att.pitch, 0.0]).q]
    t0, told = None, False
    while True:
        m = c.recv_match(type="ATTITUDE", blocking=True, timeout=1.0)
        if m is None or m.get_srcSystem() != 1:
            continue
        c.mav.set_attitude_target_send(m.time_boot_ms, 1, 1, 0x07, q, 0, 0, 0, thr)
        t0 = m.time_boot_ms if t0 is None else t0
        if not told and m.time_boot_ms - t0 > 1500:
            print("streaming", flush=True)
            told = True
""")


def _tlog_times(path):
    """(sim time of the last SET_ATTITUDE_TARGET received from 1:191, of the first LOITER HEARTBEAT sent
    after it, number of setpoints received) from the sim's tlog (stamps = wall epoch + sim time)."""
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    t_first = None
    t_sp, n_sp, t_loiter, guided = None, 0, None, False
    while True:
        m = log.recv_match()
        if m is None:
            break
        t = m._timestamp
        t_first = t if t_first is None else t_first
        if m.get_type() == "SET_ATTITUDE_TARGET" and m.get_srcSystem() == 1 and m.get_srcComponent() == 191:
            t_sp, n_sp, t_loiter = t, n_sp + 1, None
        elif m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
            guided |= m.custom_mode == 15
            if m.custom_mode == 12 and t_sp is not None and t_loiter is None:
                t_loiter = t
    assert guided and t_sp is not None and t_loiter is not None, (guided, t_sp, t_loiter)
    return t_sp - t_first, t_loiter - t_first, n_sp


def test_sigkilled_companion_loiter_within_timeout_winch_held(tmp_path):
    watcher = Client.listening()
    sim = SimProc("--speed", "2", "--port", "0", "--log", str(tmp_path), "--out", f"udp:127.0.0.1:{watcher.port}")
    comp = subprocess.Popen([sys.executable, "-c", COMPANION, str(sim.port)], cwd=ROOT, env=sim_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        watcher.wait("HEARTBEAT")
        r, _, _ = select.select([comp.stdout], [], [], 30.0)
        assert r and comp.stdout.readline().strip() == "streaming", comp.stderr.read() if comp.poll() else ""
        hb = watcher.wait("HEARTBEAT", lambda m: m.custom_mode == 15, timeout=5.0)
        assert hb.custom_mode == 15
        watcher.wait("WINCH_STATUS", lambda m: m.speed > 0.9)
        os.kill(comp.pid, signal.SIGKILL)                            # mid-flight, by PID
        comp.wait(10)
        assert comp.returncode == -signal.SIGKILL
        txt = watcher.wait("STATUSTEXT", lambda m: "no setpoint" in m.text, timeout=20.0)
        lo = watcher.wait("HEARTBEAT", lambda m: m.custom_mode == 12)
        assert lo.system_status == mav.MAV_STATE_CRITICAL
        ws = watcher.collect(2.5, {"WINCH_STATUS"})
        assert watcher.command(mav.MAV_CMD_DO_WINCH, 1, 2, 0, 1.0).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    finally:
        if comp.poll() is None:
            os.kill(comp.pid, signal.SIGKILL)
            comp.wait(10)
        watcher.close()
        assert sim.stop() == 0, sim.stderr()[-2000:]
    t_sp, t_loiter, n_sp = _tlog_times(tmp_path / "sim.tlog")
    reaction = t_loiter - t_sp
    print(f"\nSIGKILLed companion: {n_sp} setpoints received; LOITER {reaction:.3f} s of sim time after the last "
          f"one (FS_TIMEOUT {FS_TIMEOUT} s); {txt.text!r}")
    assert FS_TIMEOUT < reaction <= FS_TIMEOUT + 0.5, reaction
    assert n_sp > 20
    # winch: it brakes (1 m/s at 2 m/s^2: 0.5 s) and locks; the length then stays put
    settled = [m for m in ws if m.time_usec * 1e-6 > t_loiter + 0.6]
    assert settled and all(abs(m.speed) < 1e-3 and m.status & LOCKED for m in settled)
    assert max(m.line_length for m in settled) - min(m.line_length for m in settled) < 1e-6


def test_unwritable_log_dir_one_error_before_the_flight(tmp_path):
    afile = tmp_path / "a_file"
    afile.write_text("x")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    cases = ["/proc/forbidden", str(afile), str(afile / "sub")]
    if os.geteuid() != 0:          # root writes into a mode-0500 directory anyway
        cases.append(str(ro))
    for d in cases:
        t0 = time.monotonic()
        p = subprocess.run([sys.executable, "-m", "sim", "--speed", "0", "--port", "0", "--log", d],
                           cwd=ROOT, env=sim_env(), capture_output=True, text=True, timeout=60)
        lines = [x for x in p.stderr.splitlines() if x.strip()]
        assert p.returncode == 2 and len(lines) == 1, (d, p.returncode, p.stderr)
        assert lines[0].startswith(f"towcable-sim: error: --log {d}:"), lines
        assert "ready" not in p.stdout, "no flight started"
        print(f"\n--log {d}: {lines[0]!r} after {time.monotonic() - t0:.2f} s")
