"""Hostile MAVLink traffic for the vehicle's tests and ``benchmarks/hostile.py`` (not a test module).

Every frame is packed by pymavlink's encoder; ``rng`` is a seeded :class:`random.Random`, so a
stream of packets is reproducible.  Kinds of datagram (:func:`packet`):

    random_bytes   1..300 random bytes, half of them starting like a frame (0xFD / 0xFE)
    random_frame   a well-formed frame (valid CRC) of a random message type with a random payload,
                   from a random (spoofed) system / component
    fresh_param    PARAM_VALUE with a name never used before, from a random system
    bit_flip       a valid COMMAND_LONG / PARAM_SET frame with one bit flipped
    truncated      the same, cut short
    heartbeat      a valid (unsigned) GCS HEARTBEAT; sent from a new source port it is a "new peer"
"""
from __future__ import annotations

import os
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from towcable.signing import apply_signing  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mav = mavutil.mavlink

MESSAGE_CLASSES = sorted(mav.mavlink_map.values(), key=lambda c: c.id)
KINDS = ("random_bytes", "random_frame", "fresh_param", "bit_flip", "truncated", "heartbeat")


class Encoders:
    """An unsigned pymavlink encoder for any (system, component): one object, its ids set per call
    (so that generating traffic holds no memory of its own)."""

    def __init__(self):
        self._enc = mav.MAVLink(None)

    def __call__(self, sysid, compid):
        self._enc.srcSystem, self._enc.srcComponent = sysid, compid
        return self._enc


ENCODERS = Encoders()


def random_frame(rng) -> bytes:
    """A frame of a random message type, random payload bytes, random source ids (valid CRC)."""
    cls = MESSAGE_CLASSES[rng.randrange(len(MESSAGE_CLASSES))]
    enc = ENCODERS(rng.randrange(256), rng.randrange(256))
    m = mav.MAVLink_message(cls.id, cls.msgname)
    return m._pack(enc, cls.crc_extra, rng.randbytes(cls.unpacker.size))


def fresh_param(rng, k: int) -> bytes:
    """PARAM_VALUE number ``k`` (its name unique for each k) from a random system."""
    enc = ENCODERS(rng.randrange(3, 256), 1)
    name = f"P{k:x}".encode()[:16]
    return mav.MAVLink_param_value_message(name, rng.random(), mav.MAV_PARAM_TYPE_REAL32, 65535, k & 0xFFFF).pack(enc)


def heartbeat(sysid=250, compid=190) -> bytes:
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3).pack(
        ENCODERS(sysid, compid))


def damaged(rng, truncate: bool) -> bytes:
    enc = ENCODERS(77, 190)
    good = rng.choice([mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0),
                       mav.MAVLink_param_set_message(1, 1, b"FS_TIMEOUT", 5.0, mav.MAV_PARAM_TYPE_REAL32)])
    buf = bytearray(good.pack(enc))
    if truncate:
        return bytes(buf[:rng.randrange(1, len(buf))])
    buf[rng.randrange(len(buf))] ^= 1 << rng.randrange(8)
    return bytes(buf)


def packet(rng, kind: str, k: int) -> bytes:
    """Datagram number ``k`` of ``kind`` (one of :data:`KINDS`)."""
    if kind == "random_bytes":
        b = bytearray(rng.randbytes(rng.randrange(1, 300)))
        if rng.random() < 0.5:
            b[0] = rng.choice([0xFD, 0xFE])
        return bytes(b)
    if kind == "random_frame":
        return random_frame(rng)
    if kind == "fresh_param":
        return fresh_param(rng, k)
    if kind in ("bit_flip", "truncated"):
        return damaged(rng, kind == "truncated")
    if kind == "heartbeat":
        return heartbeat(rng.randrange(3, 250), 190)
    raise ValueError(kind)


def rss_bytes(pid) -> int:
    """Resident set size of process ``pid`` [bytes] (/proc/PID/status, Linux)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS")


def first_telemetry_s(port, key, sysid, timeout=5.0, resend_s=0.5):
    """Wall seconds from a new client's first HEARTBEAT (signed with ``key`` unless it is None; resent
    every ``resend_s``) to its first vehicle ATTITUDE on ``udpout:127.0.0.1:port``; inf after ``timeout``."""
    c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=190,
                                   dialect="ardupilotmega")
    if key is not None:
        apply_signing(c, key, link_id=3)
    try:
        t0, last_hb = time.monotonic(), -1e9
        while time.monotonic() - t0 < timeout:
            if time.monotonic() - last_hb >= resend_s:
                c.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                last_hb = time.monotonic()
            m = c.recv_match(type="ATTITUDE", blocking=True, timeout=0.05)
            if m is not None and m.get_srcSystem() == 1:
                return time.monotonic() - t0
        return float("inf")
    finally:
        c.close()
