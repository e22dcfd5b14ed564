"""Hostile input: a seeded stream of well-formed MAVLink messages with random and extreme field
values (NaN, +-inf, huge, negative), truncated frames and bit flips, on the companion link.  The sim
must keep running (sim time advancing, streams on an untouched --out link), answer every command,
and count what it refused."""
from __future__ import annotations

import math
import time

import numpy as np

from test_sim_mavlink_support import Client, SimProc, mav

SPECIAL = [float("nan"), float("inf"), float("-inf"), 0.0, 1.0, -1.0, 1e30, -1e30, 2.0, 15.0, 12.0, 7.0]
COMMANDS = [mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_CMD_DO_SET_MODE, mav.MAV_CMD_DO_WINCH,
            mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_GET_HOME_POSITION,
            mav.MAV_CMD_REQUEST_PROTOCOL_VERSION, 0, 65535]
SAFE_PARAMS = [b"FS_TIMEOUT", b"WINCH_RATE_MAX", b"WINCH_ACC_MAX", b"WINCH_LEN_MIN", b"WINCH_LEN_MAX",
               b"SYSID_THISMAV", b"NO_SUCH_PARAM", b"", b"\xff\xfe"]


def _val(rng):
    return SPECIAL[rng.integers(len(SPECIAL))] if rng.random() < 0.6 else float(rng.normal(0, 1e3))


def test_random_and_extreme_fields_never_stop_the_sim():
    watcher = Client.listening()
    sim = SimProc("--speed", "0", "--port", "0", "--out", f"udp:127.0.0.1:{watcher.port}")
    c = Client(sim.port, sysid=66, compid=1)
    rng = np.random.default_rng(7)
    try:
        watcher.wait("HEARTBEAT")
        t_before = watcher.wait("ATTITUDE").time_boot_ms
        sent_cmds = 0
        for i in range(400):
            k = rng.integers(6)
            if k == 0:
                q = [_val(rng) for _ in range(4)]
                c.c.mav.set_attitude_target_send(int(rng.integers(0, 2**32)), 1, 1, int(rng.integers(0, 256)),
                                                 q, _val(rng), _val(rng), _val(rng), _val(rng))
            elif k == 1:
                cmd = int(COMMANDS[rng.integers(len(COMMANDS))])
                c.c.mav.command_long_send(int(rng.choice([0, 1, 2, 3])), int(rng.choice([0, 1, 9])), cmd, 0,
                                          *[_val(rng) for _ in range(7)])
                sent_cmds += 1
            elif k == 2:
                c.c.mav.param_set_send(1, 1, SAFE_PARAMS[rng.integers(len(SAFE_PARAMS))], _val(rng), 9)
            elif k == 3:
                c.c.mav.set_mode_send(int(rng.choice([0, 1, 2])), int(rng.integers(0, 256)),
                                      int(rng.choice([7, 12, 15, 3, 2**31])))
            elif k == 4:
                c.c.mav.request_data_stream_send(1, 1, int(rng.integers(0, 14)), int(rng.integers(0, 65536)),
                                                 int(rng.integers(0, 2)))
            else:   # a valid frame, then damaged: truncated or a flipped bit
                m = mav.MAVLink_param_request_read_message(1, 1, b"FS_TIMEOUT", -1)
                buf = bytearray(m.pack(c.c.mav))
                if rng.random() < 0.5:
                    buf = buf[:int(rng.integers(1, len(buf)))]
                else:
                    j = int(rng.integers(len(buf)))
                    buf[j] ^= 1 << int(rng.integers(8))
                c.c.port.sendto(bytes(buf), c.c.destination_addr)
            if i % 50 == 0:
                c.recv(0.01)
        # the vehicle is alive: sim time advances on the untouched link, commands are answered
        t_after = None
        end = time.monotonic() + 10.0
        while time.monotonic() < end:
            m = watcher.recv(0.1)
            if m is not None and m.get_type() == "ATTITUDE" and m.get_srcSystem() == 1:
                t_after = m.time_boot_ms
                if t_after > t_before + 5000:
                    break
        assert t_after is not None and t_after > t_before + 5000
        assert watcher.command(mav.MAV_CMD_GET_HOME_POSITION).result == mav.MAV_RESULT_ACCEPTED
        st = watcher.wait("SYS_STATUS")
        print(f"\nhostile: {sent_cmds} random commands; SYS_STATUS errors_comm {st.errors_comm}, "
              f"rejected {st.errors_count1}, ignored {st.errors_count2}, handler errors {st.errors_count3}")
        assert st.errors_comm > 0 and st.errors_count1 > 0
        assert st.errors_count3 == 0, "every malformed field is caught by a check, not by luck"
        assert sim.p.poll() is None
        hb = watcher.wait("HEARTBEAT")
        assert hb.type == mav.MAV_TYPE_FIXED_WING and not math.isnan(watcher.wait("ATTITUDE").roll)
    finally:
        c.close()
        watcher.close()
        assert sim.stop() == 0, sim.stderr()[-3000:]
