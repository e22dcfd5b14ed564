"""Hostile input: a seeded stream of well-formed MAVLink messages with random and extreme field
values (NaN, +-inf, huge, negative), truncated frames and bit flips, on the companion link.  The sim
must keep running (sim time advancing, streams on an untouched --out link), answer every command,
and count what it refused."""
from __future__ import annotations

import math
import random
import time

import numpy as np

from sim_harness import Client, SimProc, mav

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


# ---------------------------------------------------------------------------------------------------------
# A flood of >= 100 000 invalid packets: zero crashes, zero state changes, the heartbeat keeps its rate.

N_FLOOD = 100_000
FLOOD_RATE = 5000.0     # packets per second offered (the vehicle handles what it can in its input time)
NAN, INF = float("nan"), float("inf")
BAD_FLOATS = [NAN, INF, -INF, 1e30, -1e30, 3.4e38]


def _q_ok():
    return [1.0, 0.0, 0.0, 0.0]


def _invalid_packets(rng, n):
    """``n`` UDP payloads (``rng``: a seeded random.Random), each invalid for the vehicle (the message itself, or its target, or its
    bytes), built with pymavlink's encoder; returns (payloads, counts per category)."""
    foreign = mav.MAVLink(None, srcSystem=66, srcComponent=1)         # a foreign ground station
    spoof = [mav.MAVLink(None, srcSystem=1, srcComponent=1), mav.MAVLink(None, srcSystem=2, srcComponent=1)]
    enc = mav.MAVLink(None, srcSystem=77, srcComponent=190)            # sends invalid content to us

    def pick(xs):
        return xs[rng.randrange(len(xs))]

    def bad_setpoint():
        k = rng.randrange(4)
        mask = pick([0, 0x07, 0x3F])          # attitude and thrust both used
        q, thrust = _q_ok(), 0.5
        if k == 0:
            q = [pick(BAD_FLOATS) if rng.random() < 0.5 else 0.0 for _ in range(4)]
            q[rng.randrange(4)] = pick(BAD_FLOATS)
        elif k == 1:                                      # |q| outside (0.5, 1.5)
            s = pick([0.0, 0.1, 0.49, 1.51, 10.0, 1e6])
            q = [s, 0.0, 0.0, 0.0]
        elif k == 2:
            thrust = pick([NAN, INF, -INF, -0.5, 1.5, 1e30, -1e-3])
        else:                                             # bad thrust with the attitude ignored
            mask, thrust = 0x80 | 0x07, pick([NAN, 2.0, -1.0])
        return mav.MAVLink_set_attitude_target_message(rng.getrandbits(32), 1, 1, mask, q, 0, 0, 0, thrust)

    def bad_command():
        A = mav
        k = rng.randrange(6)
        if k == 0:
            cmd, p = A.MAV_CMD_COMPONENT_ARM_DISARM, [pick([NAN, INF, 2.0, -1.0, 0.5, 1e30, 3.0])]
        elif k == 1:
            if rng.random() < 0.5:
                cmd, p = A.MAV_CMD_DO_SET_MODE, [pick([0.0, 4.0, NAN]), 12.0]          # no custom-mode flag
            else:
                cmd, p = A.MAV_CMD_DO_SET_MODE, [1.0, pick([NAN, INF, 3.0, 2.0**31, -1.0, 1e30, 99.0])]
        elif k == 2:
            j = rng.randrange(4)
            if j == 0:
                cmd, p = A.MAV_CMD_DO_WINCH, [pick([NAN, INF, 2.0, 5.0, -1.0, 1e30]), 2.0, 0.0, 1.0]
            elif j == 1:
                cmd, p = A.MAV_CMD_DO_WINCH, [1.0, pick([NAN, INF, 3.0, 7.0, -1.0, 1e30, 255.0]), 5.0, 1.0]
            elif j == 2:
                cmd, p = A.MAV_CMD_DO_WINCH, [1.0, 1.0, pick([NAN, INF, -INF]), 0.0]
            else:
                cmd, p = A.MAV_CMD_DO_WINCH, [0.0, 2.0, 0.0, pick([NAN, INF, -INF])]
        elif k == 3:
            cmd, p = A.MAV_CMD_SET_MESSAGE_INTERVAL, pick([[NAN, 1e5], [30.0, NAN], [9999.0, 1e5], [-5.0, 0.0]])
        elif k == 4:
            cmd, p = A.MAV_CMD_REQUEST_MESSAGE, [pick([NAN, INF, 9999.0, -1.0])]
        else:
            cmd, p = pick([0, 1, 31000, 65535, 16, 21, 22]), [pick(BAD_FLOATS)]
        p = p + [rng.gauss(0.0, 1e3) for _ in range(7 - len(p))]
        return mav.MAVLink_command_long_message(1, 1, int(cmd), 0, *p)

    bad_params = [(b"FS_TIMEOUT", NAN), (b"FS_TIMEOUT", INF), (b"FS_TIMEOUT", -1.0), (b"FS_TIMEOUT", 0.0),
                  (b"FS_TIMEOUT", 61.0), (b"FS_TIMEOUT", 1e30), (b"WIND_N", 100.0), (b"WIND_E", -61.0),
                  (b"WIND_D", NAN), (b"SYSID_THISMAV", 5.0), (b"WINCH_LEN_MIN", 1e5), (b"WINCH_LEN_MIN", 5000.0),
                  (b"WINCH_LEN_MAX", 0.5), (b"WINCH_LEN_MAX", 20.0), (b"WINCH_RATE_MAX", 0.0),
                  (b"WINCH_ACC_MAX", 1e9), (b"SIM_WINCH_STALL", 0.5), (b"SIM_WINCH_STALL", 2.0),
                  (b"SIM_TLM_DROP", 1.5), (b"SIM_TLM_LAT", 9.0), (b"NO_SUCH_PARAM", 1.0), (b"", 1.0),
                  (b"\xff\xfe\xfd", 1.0), (b"RLL2SRV_P", 1e5), (b"RLL2SRV_P", NAN)]

    def bad_param():
        name, val = pick(bad_params)
        return mav.MAVLink_param_set_message(1, 1, name, val, mav.MAV_PARAM_TYPE_REAL32)

    def foreign_target():
        """Valid messages that would change the vehicle, addressed to someone else (or broadcast where
        the vehicle does not take broadcasts)."""
        ts = rng.randrange(3, 256)
        k = rng.randrange(6)
        if k == 0:
            return mav.MAVLink_command_long_message(ts, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0)
        if k == 1:   # the vehicle's system, another component
            return mav.MAVLink_command_long_message(1, rng.randrange(2, 256), mav.MAV_CMD_COMPONENT_ARM_DISARM,
                                                    0, 0, 0, 0, 0, 0, 0, 0)
        if k == 2:
            return mav.MAVLink_set_attitude_target_message(0, pick([0, ts]), 1, 0, [0.96, 0.28, 0, 0], 0, 0, 0, 1.0)
        if k == 3:
            return mav.MAVLink_set_mode_message(ts, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
        if k == 4:
            return mav.MAVLink_param_set_message(ts, 1, b"FS_TIMEOUT", 5.0, mav.MAV_PARAM_TYPE_REAL32)
        return mav.MAVLink_command_long_message(ts, 0, mav.MAV_CMD_DO_WINCH, 0, 1, 2, 0, 5.0, 0, 0, 0)

    def valid_but_spoofed():
        """Valid commands for the vehicle, but claiming the vehicle's or the payload's own ids."""
        return pick([mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0),
                     mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0),
                     mav.MAVLink_param_set_message(1, 1, b"FS_TIMEOUT", 5.0, mav.MAV_PARAM_TYPE_REAL32),
                     mav.MAVLink_set_mode_message(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 7)])

    def bad_set_mode():
        if rng.random() < 0.5:
            return mav.MAVLink_set_mode_message(1, 0, 12)                       # no custom-mode flag
        return mav.MAVLink_set_mode_message(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                            int(pick([0, 3, 5, 99, 2**31, 2**32 - 1])))

    makers = [bad_setpoint, bad_command, bad_param, bad_set_mode]
    cats = {k: 0 for k in ("random_bytes", "foreign_target", "spoofed_ids", "bad_setpoint", "bad_command",
                           "bad_param", "bad_set_mode", "truncated", "bit_flip", "oversized", "mavlink1")}
    out = []
    while len(out) < n:
        u = rng.random()
        if u < 0.12:
            cats["random_bytes"] += 1
            b = bytearray(rng.randbytes(rng.randrange(1, 300)))
            if rng.random() < 0.5:
                b[0] = pick([0xFD, 0xFE])
            out.append(bytes(b))
        elif u < 0.24:
            cats["foreign_target"] += 1
            out.append(foreign_target().pack(foreign))
        elif u < 0.30:
            cats["spoofed_ids"] += 1
            out.append(valid_but_spoofed().pack(pick(spoof)))
        elif u < 0.72:
            mk = pick(makers)
            cats[mk.__name__] += 1
            mavlink1 = rng.random() < 0.1 and mk is not bad_setpoint
            cats["mavlink1"] += mavlink1
            out.append(mk().pack(enc, force_mavlink1=mavlink1))
        elif u < 0.84:   # a valid frame of a state-changing command, damaged
            good = pick([mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0),
                         mav.MAVLink_param_set_message(1, 1, b"FS_TIMEOUT", 5.0, mav.MAV_PARAM_TYPE_REAL32),
                         mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_WINCH, 0, 1, 2, 0, 3.0, 0, 0, 0)])
            buf = bytearray(good.pack(enc))
            if rng.random() < 0.5:
                cats["truncated"] += 1
                buf = buf[:rng.randrange(1, len(buf))]
            else:
                cats["bit_flip"] += 1
                buf[rng.randrange(len(buf))] ^= 1 << rng.randrange(8)
            out.append(bytes(buf))
        else:            # oversized: a length byte claiming more than is there, or a jumbo datagram
            cats["oversized"] += 1
            k = rng.random()
            if k < 0.8:
                b = bytearray(bad_command().pack(enc))
                b[1] = 255                                            # payload length 255, bytes missing
                out.append(bytes(b))
            elif k < 0.95:   # one datagram of invalid frames back to back plus junk
                frames = [pick(makers)().pack(enc) for _ in range(rng.randrange(5, 30))]
                out.append(b"".join(frames) + rng.randbytes(100))
            else:            # a jumbo datagram of random bytes starting like a frame
                b = bytearray(rng.randbytes(rng.randrange(2000, 20000)))
                b[0] = 0xFD
                out.append(bytes(b))
    return out, cats


def _snapshot(c):
    """The vehicle's state as seen through MAVLink: mode, armed, every param, winch, attitude target."""
    hb = c.wait("HEARTBEAT")
    c.c.mav.param_request_list_send(1, 1)
    params, end = {}, time.monotonic() + 10.0
    total = None
    while time.monotonic() < end and (total is None or len(params) < total):
        m = c.recv(0.1)
        if m is not None and m.get_type() == "PARAM_VALUE":
            params[m.param_id] = m.param_value
            total = m.param_count
    assert total is not None and len(params) == total, "every param read"
    ws = c.wait("WINCH_STATUS")
    assert c.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_ATTITUDE_TARGET).result == 0
    at = c.wait("ATTITUDE_TARGET")
    return {"mode": hb.custom_mode, "armed": bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED),
            "params": params, "winch": (ws.line_length, ws.speed, ws.status),
            "target": (tuple(at.q), at.thrust, at.type_mask)}


def _udp_drops(port):
    """Kernel drops counted for the UDP socket bound to 127.0.0.1:port (/proc/net/udp), or None."""
    try:
        for line in open("/proc/net/udp").read().splitlines()[1:]:
            f = line.split()
            if f[1].endswith(f":{port:04X}"):
                return int(f[-1])
    except OSError:
        return None
    return None


def test_flood_of_100k_invalid_packets_changes_nothing():
    import socket
    rng = random.Random(20261214)
    t_gen = time.monotonic()
    packets, cats = _invalid_packets(rng, N_FLOOD)
    t_gen = time.monotonic() - t_gen
    watcher = Client.listening()
    sim = SimProc("--speed", "1", "--port", "0", "--out", f"udp:127.0.0.1:{watcher.port}")
    gcs = Client(sim.port)
    attackers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(8)]
    try:
        watcher.wait("HEARTBEAT")
        # a state worth protecting: GUIDED on one held setpoint (FS_TIMEOUT 60 s outlasts the flood), the
        # winch holding a length
        gcs.c.mav.param_set_send(1, 1, b"FS_TIMEOUT", 60.0, mav.MAV_PARAM_TYPE_REAL32)
        gcs.wait("PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT" and m.param_value == 60.0)
        assert gcs.command(mav.MAV_CMD_DO_WINCH, 1, 1, 0.0).result == 0
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, 15).result == 0
        att = gcs.wait("ATTITUDE")
        gcs.setpoint(att.time_boot_ms, 0.1, att.pitch, 0.55, type_mask=0x07)
        gcs.wait("WINCH_STATUS", lambda m: m.status & 16)      # LOCKED
        before = _snapshot(gcs)
        assert before["mode"] == 15 and abs(before["target"][1] - 0.55) < 1e-6
        st0 = watcher.wait("SYS_STATUS")
        drops0 = _udp_drops(sim.port)

        # the flood, in bursts, while the watcher (the --out link) counts heartbeats
        dest = ("127.0.0.1", sim.port)
        hb_wall = []
        t0 = time.monotonic()
        burst = 250
        for i in range(0, len(packets), burst):
            a = attackers[(i // burst) % len(attackers)]
            for b in packets[i:i + burst]:
                try:
                    a.sendto(b, dest)
                except OSError:       # EMSGSIZE / ENOBUFS on a jumbo datagram: the kernel refused it
                    pass
            while True:            # drain the watcher without blocking
                m = watcher.c.recv_msg()
                if m is None:
                    break
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                    hb_wall.append(time.monotonic())
            time.sleep(max(0.0, t0 + (i + burst) / FLOOD_RATE - time.monotonic()))
        t_flood = time.monotonic() - t0
        end = time.monotonic() + 1.5            # let the sim drain its socket
        while time.monotonic() < end:
            m = watcher.recv(0.05)
            if m is not None and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                hb_wall.append(time.monotonic())
        drops = None if drops0 is None else _udp_drops(sim.port) - drops0

        assert sim.p.poll() is None, sim.stderr()[-3000:]
        st1 = watcher.wait("SYS_STATUS")
        gcs.close()                  # its socket holds a backlog of the flood's replies; read with a new one
        gcs = Client(sim.port)
        after = _snapshot(gcs)
        gaps = np.diff([t0] + [t for t in hb_wall if t0 <= t <= t0 + t_flood] + [t0 + t_flood])
        n_hb = sum(1 for t in hb_wall if t0 <= t <= t0 + t_flood)
        print(f"\nflood: {len(packets)} invalid packets ({cats}) generated in {t_gen:.1f} s, sent in {t_flood:.1f} s "
              f"({len(packets) / t_flood:.0f}/s), kernel drops at the sim {drops}; heartbeats during the flood "
              f"{n_hb} ({n_hb / t_flood:.2f} Hz, longest gap {gaps.max():.2f} s); SYS_STATUS deltas: errors_comm "
              f"{st1.errors_comm - st0.errors_comm}, rejected {st1.errors_count1 - st0.errors_count1}, ignored "
              f"{st1.errors_count2 - st0.errors_count2}, handler errors {st1.errors_count3}")
        assert after == before, {k: (before[k], after[k]) for k in before if before[k] != after[k]}
        assert st1.errors_count3 == 0
        assert st1.errors_comm > st0.errors_comm and st1.errors_count1 > st0.errors_count1
        assert st1.errors_count2 > st0.errors_count2
        assert n_hb >= 0.9 * t_flood - 1 and gaps.max() < 1.6, (n_hb, t_flood, gaps.max())
        # and the vehicle still does what a valid client asks
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, 7).result == 0
        gcs.wait("HEARTBEAT", lambda m: m.custom_mode == 7)
    finally:
        for a in attackers:
            a.close()
        gcs.close()
        watcher.close()
        assert sim.stop() == 0, sim.stderr()[-3000:]
