"""MAVLink 2 signing on the vehicle (``towcable-sim --signing-key FILE``), through the CLI-started sim:
signed commands work; unsigned, wrongly signed and replayed ones change nothing and are counted
(SYS_STATUS.errors_count2, a STATUSTEXT); unsigned HEARTBEATs are accepted; everything the vehicle sends
is signed; a forged packet with a huge timestamp cannot lock the genuine stream out; the key never
appears in the logs; bad key files are one-line errors.

The tests of this module share one sim process and run in file order."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from sim_harness import ROOT, Client, SimProc, sim_env, mav, mavutil
from companion import signing as companion_signing
from towcable.signing import apply_signing

SIGNED = 0x01   # MAVLINK_IFLAG_SIGNED


@pytest.fixture(scope="module")
def keyfile(tmp_path_factory):
    p = tmp_path_factory.mktemp("key") / "link.key"
    p.write_bytes(os.urandom(32))
    p.chmod(0o600)
    return p


@pytest.fixture(scope="module")
def sim(keyfile, logdir):
    s = SimProc("--speed", "0", "--port", "0", "--signing-key", str(keyfile), "--log", str(logdir))
    yield s
    s.stop()


def _signed_client(port, key, sysid=255, compid=190, link_id=1):
    c = Client.__new__(Client)
    c.c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid,
                                     dialect="ardupilotmega")
    c.last = {}
    apply_signing(c.c, key, link_id)
    c.hello()
    return c


@pytest.fixture(scope="module")
def gcs(sim, keyfile):
    """Signed through the companion's glue (companion/signing.py), as `towcable companion` will be."""
    c = Client.__new__(Client)
    c.c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{sim.port}", source_system=255, source_component=190,
                                     dialect="ardupilotmega")
    c.last = {}
    assert companion_signing.sign(c.c, companion_signing.load(str(keyfile))) is c.c.mav
    assert companion_signing.sim_args(str(keyfile)) == ["--signing-key", str(keyfile.resolve())]
    assert companion_signing.load(None) is None and companion_signing.sign(c.c, None) is None
    c.hello()
    yield c
    c.close()


def _status(c):
    return c.wait("SYS_STATUS")


def _count_after(c, n0, n_more, timeout=10.0, texts=None):
    """The first SYS_STATUS whose errors_count2 is >= n0 + n_more (AssertionError if none); the
    STATUSTEXTs seen meanwhile are appended to ``texts``."""
    def keep(m):
        if texts is not None and m.get_type() == "STATUSTEXT":
            texts.append(m.text)
    return c.wait("SYS_STATUS", lambda m: m.errors_count2 >= n0 + n_more, timeout=timeout, on_msg=keep)


def test_signed_commands_work_and_telemetry_is_signed(gcs):
    r = gcs.command(mav.MAV_CMD_GET_HOME_POSITION)
    assert r.result == mav.MAV_RESULT_ACCEPTED
    for mtype in ("HEARTBEAT", "ATTITUDE", "WINCH_STATUS", "SYS_STATUS"):
        m = gcs.wait(mtype)
        assert m._header.incompat_flags & SIGNED, mtype
    assert gcs.wait("HEARTBEAT", sysid=2)._header.incompat_flags & SIGNED   # the payload tracker too
    assert gcs.c.mav.signing.goodsig_count > 10 and gcs.c.mav.signing.badsig_count == 0


def test_a_client_with_another_key_gets_nothing_through(sim):
    other = _signed_client(sim.port, os.urandom(32), sysid=250)
    try:
        other.c.mav.command_long_send(1, 1, mav.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
        deadline, types = time.monotonic() + 2.0, set()
        while time.monotonic() < deadline:
            m = other.c.recv_match(blocking=True, timeout=0.1)
            if m is not None:
                types.add(m.get_type())
        # only what is accepted unsigned gets through to it: the vehicle's data fail its signature check
        assert "COMMAND_ACK" not in types and "ATTITUDE" not in types, types
        assert other.c.mav.signing.badsig_count > 0
    finally:
        other.close()


def test_unsigned_and_wrongly_signed_commands_change_nothing(sim, gcs):
    hb0 = gcs.wait("HEARTBEAT")
    fs0 = gcs.param("FS_TIMEOUT")
    n0 = _status(gcs).errors_count2
    plain = Client(sim.port, sysid=254, compid=190)              # no key at all
    forger = _signed_client(sim.port, os.urandom(32), sysid=253)  # the wrong key
    try:
        for c in (plain, forger):
            c.c.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0)
            c.c.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
            c.c.mav.command_long_send(1, 1, mav.MAV_CMD_DO_WINCH, 0, 1, 2, 0, 3.0, 0, 0, 0)
            c.c.mav.param_set_send(1, 1, b"FS_TIMEOUT", 7.0, mav.MAV_PARAM_TYPE_REAL32)
            c.c.mav.set_mode_send(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
            c.setpoint(0, 0.3, 0.0, 1.0)
        texts = []
        st = _count_after(gcs, n0, 12, texts=texts)
        txt = [t for t in texts if t.startswith("Signing:")]
        if not txt:
            txt = [gcs.wait("STATUSTEXT", lambda m: m.text.startswith("Signing:")).text]
        print(f"\nsigning: SYS_STATUS.errors_count2 {n0} -> {st.errors_count2}; {txt[-1]!r}")
        # nothing of it happened
        hb = gcs.wait("HEARTBEAT")
        assert hb.custom_mode == hb0.custom_mode == 7
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        assert gcs.param("FS_TIMEOUT") == fs0
        assert abs(gcs.wait("WINCH_STATUS").speed) < 1e-3
        # neither got an answer
        for c in (plain, forger):
            assert c.c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3) is None
    finally:
        plain.close()
        forger.close()


def test_unsigned_heartbeat_is_accepted(sim, gcs):
    plain = Client(sim.port, sysid=252, compid=190)
    try:
        n0 = _status(gcs).errors_count2
        for _ in range(5):
            plain.hello()
        plain.c.mav.command_long_send(1, 1, mav.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
        # exactly the command is refused: the 6 heartbeats (hello + 5) are not counted
        st = _count_after(gcs, n0, 1)
        time.sleep(0.3)
        st = _status(gcs)
        assert st.errors_count2 == n0 + 1, (n0, st.errors_count2)
    finally:
        plain.close()


def test_replayed_signed_command_is_rejected(sim, gcs):
    disarm = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
    gcs.c.mav.send(disarm)
    captured = bytes(disarm.get_msgbuf())           # exactly the bytes that went on the wire
    assert captured[2] & SIGNED
    assert gcs.wait("COMMAND_ACK", lambda m: m.command == 400).result == mav.MAV_RESULT_ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav.MAV_RESULT_ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    n0 = _status(gcs).errors_count2
    for _ in range(3):                              # an attacker replays the captured disarm
        gcs.c.port.sendto(captured, gcs.c.destination_addr)
    st = _count_after(gcs, n0, 3)
    print(f"\nreplay: 3 replays of a captured signed DISARM rejected (errors_count2 {n0} -> {st.errors_count2})")
    assert gcs.c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3) is None
    for _ in range(3):
        assert gcs.wait("HEARTBEAT").base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED


def test_forged_huge_timestamp_does_not_lock_the_genuine_stream_out(sim, gcs):
    """pymavlink stores a stream's timestamp before checking the signature; towcable.signing undoes
    that for bad signatures, so a forger claiming the genuine stream with a far-future timestamp
    changes nothing."""
    forger = mav.MAVLink(None, srcSystem=255, srcComponent=190)      # the genuine client's ids
    forger.signing.secret_key = os.urandom(32)
    forger.signing.sign_outgoing = True
    forger.signing.link_id = 1                                       # and its link id
    forger.signing.timestamp = 2**47
    buf = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0
                                           ).pack(forger)
    gcs.c.port.sendto(buf, gcs.c.destination_addr)
    time.sleep(0.2)
    assert gcs.command(mav.MAV_CMD_GET_HOME_POSITION).result == mav.MAV_RESULT_ACCEPTED
    assert gcs.wait("HEARTBEAT").base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED



def test_the_companion_link_class_signed_through_companion_signing(sim, keyfile):
    """companion/link.py's Link as it is, signed by the wiring proposed for it (companion.signing.sign
    on link.conn right after open()): it commands the vehicle; the same Link unsigned gets no ACK."""
    from companion.link import CommandRefused, Link
    link = Link(f"udpout:127.0.0.1:{sim.port}").open()
    try:
        companion_signing.sign(link.conn, companion_signing.load(str(keyfile)))
        link.wait_for_systems(10.0)
        assert link.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED and link.wait_mode(15)
        assert link.set_mode("CRUISE") == mav.MAV_RESULT_ACCEPTED and link.wait_mode(7)
    finally:
        link.close()
    plain = Link(f"udpout:127.0.0.1:{sim.port}", source_component=192).open()
    try:
        plain.wait_for_systems(10.0)      # it reads the signed telemetry (no encryption); its heartbeat is let in...
        with pytest.raises(CommandRefused, match="no COMMAND_ACK"):
            plain.set_mode("GUIDED", retries=1, timeout_s=0.5)     # ...but not its commands
    finally:
        plain.close()


def test_key_never_in_logs_or_output(sim, keyfile, logdir):
    key = keyfile.read_bytes()
    assert sim.stop() == 0
    out = sim.stderr().encode() + sim.ready_line.encode()
    for blob, what in [(out, "stdout/stderr")] + [(p.read_bytes(), p.name) for p in logdir.iterdir()]:
        assert key not in blob and key.hex().encode() not in blob, what
    assert (logdir / "sim.tlog").stat().st_size > 1000


def _run(*args):
    return subprocess.run([sys.executable, "-m", "sim", *args], cwd=ROOT, env=sim_env(), capture_output=True,
                          text=True, timeout=60)


def test_bad_key_files_one_line_exit_2(tmp_path):
    short = tmp_path / "short.key"
    short.write_bytes(b"0123456789")
    zero = tmp_path / "zero.key"
    zero.write_bytes(bytes(32))
    for path, what in [(short, "32 raw bytes"), (tmp_path / "missing.key", "cannot read"), (tmp_path, "regular file"),
                       (zero, "all-zero")]:
        p = _run("--signing-key", str(path), "--speed", "0", "--port", "0", "--duration", "0.1")
        lines = [x for x in p.stderr.splitlines() if x.strip()]
        assert p.returncode == 2 and len(lines) == 1 and what in lines[0], (path, p.stderr)
        assert lines[0].startswith("towcable-sim: error: --signing-key")


def _raw_key():
    """32 random bytes that are not all hex digits (a raw key; all-hex has probability ~1e-34)."""
    k = bytearray(os.urandom(32))
    k[0] = 0xFF
    return bytes(k)


def test_key_file_format_is_unambiguous(tmp_path):
    """towcable.signing.load_key: exactly 32 raw bytes, or exactly 64 hex digits + at most one newline;
    a hex key cut to 32 characters is an error (it used to be taken as a raw key: a different key)."""
    import tracemalloc

    from towcable.errors import UserError
    from towcable.signing import load_key
    raw, hexkey = _raw_key(), os.urandom(32)
    good = {"raw.key": (raw, raw), "hex.key": (hexkey.hex().encode(), hexkey),
            "hex_nl.key": (hexkey.hex().encode() + b"\n", hexkey), "hex_crlf.key": (hexkey.hex().encode() + b"\r\n", hexkey),
            "HEX.key": (hexkey.hex().upper().encode() + b"\n", hexkey)}
    bad = {"cut_hex.key": hexkey.hex()[:32].encode(),              # 32 hex characters: not a raw key
           "cut_hex_nl.key": hexkey.hex()[:32].encode() + b"\n",
           "raw_nl.key": raw + b"\n", "hex_2nl.key": hexkey.hex().encode() + b"\n\n",
           "hex_space.key": b" " + hexkey.hex().encode(), "hex_63.key": hexkey.hex()[:63].encode() + b"g",
           "empty.key": b""}
    for name, (content, key) in good.items():
        f = tmp_path / name
        f.write_bytes(content)
        f.chmod(0o600)
        assert load_key(f) == key, name
    for name, content in bad.items():
        f = tmp_path / name
        f.write_bytes(content)
        f.chmod(0o600)
        with pytest.raises(UserError) as e:
            load_key(f)
        assert "\n" not in str(e.value) and name in str(e.value), (name, str(e.value))
    # a 200 MB file (sparse: no disk used) is refused from its size, without being read
    big = tmp_path / "big.key"
    with open(big, "wb") as f:
        f.truncate(200_000_000)
    big.chmod(0o600)
    tracemalloc.start()
    try:
        with pytest.raises(UserError):
            load_key(big)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000, f"load_key allocated {peak / 1e6:.0f} MB for a 200 MB key file"


def test_group_readable_key_warns_and_runs(tmp_path):
    k = tmp_path / "hex.key"
    k.write_text(os.urandom(32).hex() + "\n")        # the 64-hex-character form
    k.chmod(0o644)
    p = _run("--signing-key", str(k), "--speed", "0", "--port", "0", "--duration", "0.2")
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert p.returncode == 0, p.stderr
    assert len(lines) == 1 and "warning" in lines[0] and "chmod 600" in lines[0], p.stderr


def test_timestamps_monotonic_and_never_behind_the_wall_clock():
    """towcable.signing: +1 per signed message (pymavlink), raised to the wall clock before a send when
    that is ahead, never decreasing; forged packets leave no stream state behind."""
    from towcable.signing import signing_timestamp_now
    m = mav.MAVLink(None, srcSystem=1, srcComponent=191)
    m.file = type("Sink", (), {"write": lambda self, b: None})()
    apply_signing(None, os.urandom(32), 1, mavobj=m)
    stamps = []
    for _ in range(200):
        m.heartbeat_send(0, 0, 0, 0, 0)
        stamps.append(m.signing.timestamp)
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    m.signing.timestamp -= 10**9                     # a sender that fell 10^4 s behind the wall clock
    m.heartbeat_send(0, 0, 0, 0, 0)
    assert m.signing.timestamp >= signing_timestamp_now() - 100_000
    future = m.signing.timestamp = signing_timestamp_now() + 10**9   # ahead (e.g. after a peer's stamp)
    m.heartbeat_send(0, 0, 0, 0, 0)
    assert m.signing.timestamp == future + 1         # never moved back
    # a receiver keeps no state for forged packets from made-up streams
    rx = mav.MAVLink(None)
    rx.robust_parsing = True
    apply_signing(None, os.urandom(32), 0, mavobj=rx)
    forger = mav.MAVLink(None, srcSystem=9, srcComponent=9)
    apply_signing(None, os.urandom(32), 0, mavobj=forger)
    for link_id in range(50):
        forger.signing.link_id = link_id
        buf = mav.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(forger)
        assert rx.parse_char(buf).get_type() == "BAD_DATA"
    assert rx.signing.stream_timestamps == {}
