"""Bounded state in the vehicle's MAVLink endpoint (issue 15 items 1, 4, 5), in-process and fast:

* memory does not grow with traffic: PARAM_VALUE with fresh names and well-formed frames of random
  types from spoofed systems, through a real UDP link into the endpoint (tracemalloc);
* the peer table: a spoofed-port flood cannot fill it, a signed peer always gets in, an established
  peer keeps its place, idle peers leave (sim/mavlink_peers.py, on a fake clock);
* every parameter has a documented range; a negative limit is not a limit.

The end-to-end checks of the same defects, through the CLI-started sim, are in
tests/test_sim_mavlink_limits.py; the full-size measurements in benchmarks/hostile.py.
"""
from __future__ import annotations

import gc
import random
import socket
import tracemalloc
from types import SimpleNamespace

import pytest

import hostile_traffic as H
from sim.mavlink_dialect import mav
from sim.mavlink_peers import ESTABLISH_S, MAX_PEERS, PEER_IDLE_S, PeerTable
from sim.params_table import DOES_NOT_EXIST, GAIN_RANGES, OK, OUT_OF_RANGE, READ_ONLY, build_table


@pytest.fixture(scope="module")
def vehicle():
    from sim.vehicle import Vehicle
    from towcable.params import load_scenario
    return Vehicle(load_scenario(None))


def _growth(vehicle, kinds, n, warm=2000):
    """Bytes the Python heap holds more after ``n`` datagrams of ``kinds`` than after ``warm`` of them,
    all through a real UDP link into the endpoint (polled as the sim loop polls it)."""
    from sim.mavlink_endpoint import MavlinkEndpoint
    from sim.mavlink_link import Link
    link = Link("companion", "udpin:127.0.0.1:0")
    ep = MavlinkEndpoint(vehicle, [link], build_table(vehicle))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(15)
    k = 0

    def feed(count):
        nonlocal k
        for _ in range(count):
            tx.sendto(H.packet(rng, kinds[k % len(kinds)], k), ("127.0.0.1", link.port))
            k += 1
            if k % 100 == 0:
                ep.poll()
                ep.send_due()
        ep.poll()
        ep.send_due()
    try:
        feed(warm)
        gc.collect()
        tracemalloc.start()
        try:
            base = tracemalloc.get_traced_memory()[0]
            feed(n)
            gc.collect()
            grown = tracemalloc.get_traced_memory()[0] - base
        finally:
            tracemalloc.stop()
        assert link.received > 0.5 * (warm + n), "the datagrams reached the endpoint"
        return grown
    finally:
        tx.close()
        link.close()


def test_fresh_parameter_names_do_not_grow_memory(vehicle):
    grown = _growth(vehicle, ["fresh_param"], 10_000)
    print(f"\n10 000 PARAM_VALUE with fresh names: heap +{grown / 1e3:.0f} kB")
    assert grown < 100_000, f"+{grown / 1e6:.2f} MB"


def test_random_valid_frames_do_not_grow_memory(vehicle):
    grown = _growth(vehicle, ["random_frame", "random_frame", "bit_flip", "random_bytes"], 10_000)
    print(f"\n10 000 random valid frames / damaged / garbage: heap +{grown / 1e3:.0f} kB")
    assert grown < 100_000, f"+{grown / 1e6:.2f} MB"


class _Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_spoofed_port_flood_cannot_fill_the_peer_table():
    clk = _Clock()
    t = PeerTable(clock=clk)
    gcs = ("127.0.0.1", 5000)
    assert t.heard(gcs, False, 0.0) is not None
    clk.t += ESTABLISH_S
    t.heard(gcs, False, 0.0)                          # established: two messages a heartbeat apart
    for port in range(20000, 20000 + 50 * MAX_PEERS):  # one datagram each from fresh ports
        clk.t += 1e-4
        t.heard(("127.0.0.1", port), False, 0.0)
    assert len(t) == MAX_PEERS and t.get(gcs) is not None, "the flood only displaced itself"
    newcomer = ("127.0.0.1", 6000)                    # an unsigned newcomer still gets a place
    assert t.heard(newcomer, False, 0.0) is not None
    signed = ("127.0.0.1", 7000)                      # and a signed one always does
    assert t.heard(signed, True, 0.0) is not None and t.get(gcs) is not None


def test_a_signed_peer_always_wins_and_idle_peers_leave():
    clk = _Clock()
    t = PeerTable(clock=clk)
    squatters = [("127.0.0.1", 30000 + i) for i in range(MAX_PEERS)]
    for a in squatters:                               # unsigned peers that keep talking: established
        t.heard(a, False, 0.0)
    clk.t += ESTABLISH_S
    for a in squatters:
        t.heard(a, False, 0.0)
    assert t.heard(("127.0.0.1", 1), False, 0.0) is None, "a full table of established unsigned peers"
    key_holders = [("127.0.0.1", 40000 + i) for i in range(MAX_PEERS)]
    for a in key_holders:
        assert t.heard(a, True, 0.0) is not None, "a signed newcomer evicts an unsigned peer"
    assert all(t.get(a) is not None for a in key_holders) and all(t.get(a) is None for a in squatters)
    assert t.heard(("127.0.0.1", 2), False, 0.0) is None, "no unsigned peer displaces a signed one"
    clk.t += PEER_IDLE_S + 1
    t.expire()
    assert len(t) == 0
    pinned = t.pin(("127.0.0.1", 14550))
    clk.t += 10 * PEER_IDLE_S
    t.expire()
    assert t.get(("127.0.0.1", 14550)) is pinned, "an --out destination is never dropped"


def _table(extra_gains=None):
    from sim.autopilot import DEFAULT_GAINS
    gains = dict(DEFAULT_GAINS, **(extra_gains or {}))
    v = SimpleNamespace(autopilot=SimpleNamespace(gains=gains), failsafe_timeout_s=1.0, wind_mean_ned=[0.0] * 3)
    return build_table(v), gains


def test_every_parameter_has_a_documented_range_and_a_negative_limit_is_refused():
    table, gains = _table({"NEW_GAIN": 1.0})
    for name in table.names:
        p = table.by_name(name)
        assert p.readonly or (p.lo > -float("inf") and p.hi < float("inf")), f"{name} has no range"
        if name in GAIN_RANGES:
            assert p.lo <= p.get() <= p.hi, (name, p.get(), p.lo, p.hi)
    assert table.set_checked("NEW_GAIN", 2.0)[0] == READ_ONLY, "a gain without a documented range is read only"
    for name, value in [("LIM_ROLL_DEG", -45.0), ("LIM_ROLL_DEG", 0.0), ("LIM_PITCH_MAX", -5.0),
                        ("LIM_PITCH_MIN", 5.0), ("RLL2SRV_P", -1.0), ("RLL2SRV_IMAX", -0.3), ("THR_MAX", 0.0),
                        ("THR_MIN", 1.0), ("WP_LOITER_RAD", 0.5), ("LOIT_TOW_FF", -1.0), ("SCALING_SPEED", 0.0), ("CLMB_MAX", -1.0),
                        ("LIM_ROLL_DEG", float("nan")), ("FS_TIMEOUT", -1.0), ("WIND_N", 1e9)]:
        before = table.value(name)
        code, why = table.set_checked(name, value)
        assert code == OUT_OF_RANGE and name in why and table.value(name) == before, (name, value, code, why)
    assert table.set_checked("NO_SUCH", 1.0)[0] == DOES_NOT_EXIST
    assert table.set_checked("SYSID_THISMAV", 2.0)[0] == READ_ONLY
    for name, value in [("LIM_ROLL_DEG", 30.0), ("LIM_PITCH_MIN", -45.0), ("LIM_PITCH_MAX", 40.0),
                        ("WP_LOITER_RAD", -400.0), ("THR_MIN", 0.1)]:
        assert table.set_checked(name, value) == (OK, "") and gains[name] == value, name


def test_param_error_is_in_the_dialect():
    """PARAM_ERROR (345) exists in pymavlink's ardupilotmega dialect: the vehicle answers with it."""
    m = mav.MAVLink_param_error_message(255, 190, b"LIM_ROLL_DEG", 7, mav.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
    back = mav.MAVLink(None).decode(bytearray(m.pack(mav.MAVLink(None, 1, 1))))
    assert back.get_type() == "PARAM_ERROR" and back.param_id == "LIM_ROLL_DEG" and back.error == OUT_OF_RANGE


def test_a_flood_does_not_grow_the_tlog_at_its_rate(vehicle, tmp_path):
    """At most TLOG_RX_PER_S received messages per second of sim time go into sim.tlog; the excess is
    counted and announced by STATUSTEXT once the second is over."""
    from sim.mavlink_endpoint import TLOG_RX_PER_S, MavlinkEndpoint
    from sim.mavlink_link import Link
    from sim.truth_log import Tlog
    tlog = Tlog(tmp_path / "sim.tlog", 0.0)
    link = Link("companion", "udpin:127.0.0.1:0")
    ep = MavlinkEndpoint(vehicle, [link], build_table(vehicle), tlog=tlog)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n = 2 * TLOG_RX_PER_S + 500
    try:
        for k in range(n):                  # valid messages, all within one second of sim time
            tx.sendto(H.heartbeat(200, 190), ("127.0.0.1", link.port))
            if k % 100 == 0:
                ep.poll()
        while ep.poll():
            pass
        received = link.received
        vehicle.t_s += 1.0                  # the next sim second: the excess is announced
        vehicle.events.clear()
        tx.sendto(H.heartbeat(200, 190), ("127.0.0.1", link.port))
        ep.poll()
    finally:
        tx.close()
        link.close()
        vehicle.t_s -= 1.0
        tlog.close()
    texts = [t for _, t in vehicle.events if t.startswith("tlog:")]
    print(f"\n{received} messages received in one sim second: {tlog.count} logged, {ep.rx_not_logged} left out; {texts}")
    assert received > TLOG_RX_PER_S + 100, "the flood reached the endpoint"
    assert tlog.count == TLOG_RX_PER_S + 1 and ep.rx_not_logged == received - TLOG_RX_PER_S
    assert texts == [f"tlog: {received - TLOG_RX_PER_S} received msgs not logged"]
