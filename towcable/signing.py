"""MAVLink 2 message signing, shared by the sim (vehicle) and the companion: the key file and the
pymavlink signing set-up.  Bytes, hashes and checks are pymavlink's (``setup_signing``); this module
only loads the key, chooses the timestamp and closes one gap in pymavlink's receive check.

Key file, one of two forms, told apart by size alone:

* **raw**: exactly 32 bytes, the key itself (e.g. ``head -c 32 /dev/urandom > key.bin``); a 32-byte
  file made only of hex digits is refused (it is a hex key cut in half, not a key);
* **hex**: exactly 64 hexadecimal digits (either case), optionally followed by one newline
  (``\n`` or ``\r\n``), nothing else (e.g. ``python -c "import os; print(os.urandom(32).hex())" > key.hex``).

Any other size is refused from the file's size, before it is read.  The key is read from a file
only: never from the command line, never written to a log, a tlog or a STATUSTEXT.  Problems are one-line :class:`towcable.errors.UserError` messages; a key file that group
or others may read gives a one-line warning.

Timestamps (MAVLink signing spec): units of 10 µs since 2015-01-01 00:00 UTC.  The outgoing
timestamp starts at the wall clock, grows by 1 per signed message (pymavlink) and, before every send,
is raised to the wall clock if that is ahead (so a long-lived sender does not fall behind a peer that
restarts: a receiver accepts a new stream only if it is at most 60 s older than its own clock).  It
never decreases.  The receiver rejects any signed message whose timestamp is not newer than the last
one accepted on the same (link id, system, component) stream: replays fail.

Hardening: pymavlink 2.4.50's ``check_signature`` stores a stream's timestamp *before* it compares the
signature, so one forged packet (no key needed) with a huge timestamp would lock the genuine stream
out.  :func:`apply_signing` wraps it so the timestamp is committed only when the signature is good.
"""
from __future__ import annotations

import os
import stat
import time
from pathlib import Path

from .errors import UserError

__all__ = ["KEY_LEN", "load_key", "apply_signing", "signing_timestamp_now", "ALLOW_UNSIGNED_DEFAULT"]

KEY_LEN = 32
_HEX_DIGITS = frozenset(b"0123456789abcdefABCDEF")
_KEY_FILE_SIZES = (KEY_LEN, 2 * KEY_LEN, 2 * KEY_LEN + 1, 2 * KEY_LEN + 2)   # raw; hex (+ "\n" or "\r\n")
EPOCH_2015_S = 1420070400
# accepted without a signature when a key is set (as PX4 does for radio and heartbeat traffic)
ALLOW_UNSIGNED_DEFAULT = ("HEARTBEAT", "RADIO_STATUS")


def _key_from_bytes(data: bytes, path) -> bytes:
    """The key in the file's contents ``data`` (module docstring "Key file"), or UserError."""
    if len(data) == KEY_LEN:
        if all(c in _HEX_DIGITS for c in data):
            raise UserError(f"--signing-key {path}: {KEY_LEN} hex digits: a hex key must have {2 * KEY_LEN} "
                            f"(this looks like a cut one; a raw key is {KEY_LEN} binary bytes)")
        return bytes(data)
    text = data[:-2] if data.endswith(b"\r\n") else data[:-1] if data.endswith(b"\n") else data
    if len(text) == 2 * KEY_LEN and all(c in _HEX_DIGITS for c in text):
        return bytes.fromhex(text.decode("ascii"))
    raise UserError(f"--signing-key {path}: must hold exactly {KEY_LEN} raw bytes or {2 * KEY_LEN} hex digits "
                    f"(+ one newline), found {len(data)} bytes")


def load_key(path, warn=None) -> bytes:
    """The 32-byte key in ``path``.  ``warn(line)`` is called (one line) if group/others can read it.
    The file's size is checked before anything is read."""
    p = Path(path)
    try:
        st = p.stat()
        if not stat.S_ISREG(st.st_mode):
            raise UserError(f"--signing-key {path}: not a regular file")
        if st.st_size not in _KEY_FILE_SIZES:
            raise UserError(f"--signing-key {path}: must hold exactly {KEY_LEN} raw bytes or {2 * KEY_LEN} hex "
                            f"digits (+ one newline), found {st.st_size} bytes")
        with open(p, "rb") as f:
            data = f.read(max(_KEY_FILE_SIZES) + 1)      # the file may have grown since stat
    except UserError:
        raise
    except OSError as exc:
        raise UserError(f"--signing-key {path}: cannot read: {exc.strerror or exc}") from None
    key = _key_from_bytes(data, path)
    if not any(key):
        raise UserError(f"--signing-key {path}: an all-zero key disables signing; use a random key")
    if st.st_mode & (stat.S_IRGRP | stat.S_IROTH) and warn is not None:
        warn(f"--signing-key {path}: readable by group/others (chmod 600 it)")
    return key


def signing_timestamp_now() -> int:
    """The wall clock as a MAVLink signing timestamp [10 µs since 2015-01-01 UTC]."""
    return int((max(time.time(), EPOCH_2015_S) - EPOCH_2015_S) * 100_000)


def _harden_receive_check(mavobj) -> None:
    orig = mavobj.check_signature          # the bound pymavlink method
    missing = object()

    def check_signature(msgbuf, src_system, src_component):
        key = (msgbuf[-13], src_system, src_component)
        before = mavobj.signing.stream_timestamps.get(key, missing)
        ok = orig(msgbuf, src_system, src_component)
        if not ok:   # a forged packet must not move the genuine stream's timestamp
            if before is missing:
                mavobj.signing.stream_timestamps.pop(key, None)
            else:
                mavobj.signing.stream_timestamps[key] = before
        return ok
    mavobj.check_signature = check_signature


def _monotonic_wall_sends(mavobj) -> None:
    orig = mavobj.send

    def send(mavmsg, force_mavlink1=False):
        now = signing_timestamp_now()
        if now > mavobj.signing.timestamp:
            mavobj.signing.timestamp = now
        return orig(mavmsg, force_mavlink1=force_mavlink1)
    mavobj.send = send


def apply_signing(conn, key: bytes, link_id: int, sign_outgoing: bool = True,
                  allow_unsigned=ALLOW_UNSIGNED_DEFAULT, mavobj=None):
    """Sign on ``conn`` (a mavutil connection; or ``mavobj``, a bare pymavlink ``MAVLink`` encoder,
    when ``conn`` is None) with pymavlink's ``setup_signing``.

    ``allow_unsigned``: message names accepted without a valid signature (default HEARTBEAT and
    RADIO_STATUS); everything else that is unsigned, wrongly signed or replayed comes out of
    ``recv_msg`` as ``BAD_DATA`` with reason ``"Invalid signature"``.  Returns the MAVLink object.
    """
    if len(key) != KEY_LEN:
        raise UserError(f"signing key must be {KEY_LEN} bytes (got {len(key)})")
    if not 0 <= int(link_id) <= 255:
        raise UserError(f"signing link id must be in 0..255 (got {link_id})")
    m = conn.mav if conn is not None else mavobj
    allowed_ids = set()
    for name in allow_unsigned:
        allowed_ids.add(_msg_id(name))

    def allow_unsigned_callback(_mav, msg_id):
        return msg_id in allowed_ids

    if conn is not None:
        conn.setup_signing(bytes(key), sign_outgoing=sign_outgoing,
                           allow_unsigned_callback=allow_unsigned_callback,
                           initial_timestamp=signing_timestamp_now(), link_id=int(link_id))
    else:   # the same assignments mavutil's setup_signing makes, on a bare encoder
        m.signing.secret_key = bytes(key)
        m.signing.sign_outgoing = sign_outgoing
        m.signing.allow_unsigned_callback = allow_unsigned_callback
        m.signing.link_id = int(link_id)
        m.signing.timestamp = signing_timestamp_now()
    _harden_receive_check(m)
    _monotonic_wall_sends(m)
    return m


def _msg_id(name: str) -> int:
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as d
    mid = getattr(d, f"MAVLINK_MSG_ID_{name}", None)
    if mid is None:
        raise UserError(f"unknown MAVLink message {name!r}")
    return int(mid)
