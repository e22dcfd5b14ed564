"""A real MAVProxy (headless, stdin-less, driven by --cmd) connects to the sim's --out link, sees
system 1 and the payload (system 2), names the mode, downloads every param and switches the
vehicle to LOITER.  Checked on MAVProxy's output and on its own tlog."""
from __future__ import annotations

import importlib.util
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from sim_harness import SimProc, mavutil

pytestmark = pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None,
                                reason="MAVProxy not installed (pip install --no-deps mavproxy)")


from companion.cmd_fly import free_udp_port as _free_udp_port  # noqa: E402


def test_mavproxy_sees_both_systems_downloads_params_and_sets_loiter(tmp_path):
    q = _free_udp_port()
    sim = SimProc("--speed", "2", "--port", "0", "--out", f"udp:127.0.0.1:{q}")
    out = open(tmp_path / "mavproxy.out", "w+")
    mp = subprocess.Popen(
        [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{q}", "--daemon",
         f"--state-basedir={tmp_path}", "--aircraft=tow",
         "--default-modules=log,param,mode,arm,cmdlong,misc,wp", "--cmd=repeat add 2 mode LOITER"],
        cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT)
    text = ""
    try:
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline:
            time.sleep(0.5)
            out.seek(0)
            text = out.read()
            if re.search(r"Received \d+ parameters", text) and "Mode LOITER" in text \
                    and "Detected vehicle 2:35" in text:
                time.sleep(1.0)     # one more heartbeat into the tlog
                break
            assert mp.poll() is None, text
    finally:
        if mp.poll() is None:
            os.kill(mp.pid, signal.SIGTERM)
            try:
                mp.wait(10)
            except subprocess.TimeoutExpired:
                os.kill(mp.pid, signal.SIGKILL)
                mp.wait(5)
        rc = sim.stop()
        out.seek(0)
        text = out.read()
        out.close()
    assert rc == 0
    assert "Detected vehicle 1:1" in text and "Detected vehicle 2:35" in text, text
    # honest SYS_STATUS: no fence alarm (issue 14); the payload tracker is not an autopilot
    assert "fence breach" not in text.lower(), text
    assert "Mode CRUISE" in text, "MAVProxy names the start mode"
    # MAVProxy's own mode-change line (from the heartbeat), not the vehicle's STATUSTEXT ("AP: ...")
    assert any(ln.endswith("Mode LOITER") and "AP:" not in ln for ln in text.splitlines()), text
    n_params = int(re.search(r"Received (\d+) parameters", text).group(1))

    tlogs = list(tmp_path.glob("tow/logs/*/flight*/flight.tlog"))
    assert len(tlogs) == 1, tlogs
    log = mavutil.mavlink_connection(str(tlogs[0]), dialect="ardupilotmega")
    hb = {1: [], 2: []}
    params = {}
    while True:
        m = log.recv_match()
        if m is None:
            break
        if m.get_type() == "HEARTBEAT" and m.get_srcSystem() in hb:
            hb[m.get_srcSystem()].append(m)
        elif m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == 1:
            params[m.param_id] = m
    assert hb[2] and hb[2][-1].type == mavutil.mavlink.MAV_TYPE_GPS and hb[2][-1].get_srcComponent() == 35
    assert mavutil.mode_string_v10(hb[1][0]) == "CRUISE"
    assert mavutil.mode_string_v10(hb[1][-1]) == "LOITER"
    count = next(iter(params.values())).param_count
    assert len(params) == count == n_params
    assert "FS_TIMEOUT" in params
