"""The vehicle under hostile MAVLink traffic: memory, heartbeat and a signed client's access, in one run.

    python benchmarks/hostile.py [--packets 300000] [--rate 5000] [--json FILE]

Phase 1 (an unsigned vehicle, ``towcable-sim --speed 1`` with a listener on ``--out``): ``--packets``
mixed hostile datagrams (tests/hostile_traffic.py: random bytes, well-formed frames of random types from
spoofed systems, PARAM_VALUE with fresh names, bit flips, truncations, HEARTBEATs) at ``--rate`` per
second, one in five from a brand-new source port (a flood of new peers).  The sim's resident memory
(/proc/PID/status) is sampled; printed: RSS after the first 10 000 packets, at the end and the growth
between them (target issue 15: <= 2 MB), the longest gap between the vehicle's heartbeats on the
``--out`` link.

Phase 2 (a signed vehicle, ``--signing-key``): a flood of valid unsigned HEARTBEATs, each from a new
source port (spoofed peers: unsigned heartbeats are accepted with signing on), and, during it, a
correctly signed client connecting ``--clients`` times from a new port each: printed, the wall time
from its first HEARTBEAT to its first ATTITUDE from the vehicle (target: <= 1 s), and the same for an
unsigned client (no target: without a key the vehicle cannot tell it from the flood).

Every process started is stopped by its PID; only 127.0.0.1 is used.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import random
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _procs import ROOT, start_sim, stop  # noqa: E402

sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
import hostile_traffic as H  # noqa: E402

mavutil, mav = H.mavutil, H.mav
MIX = {"random_bytes": 0.15, "random_frame": 0.35, "fresh_param": 0.25, "bit_flip": 0.08, "truncated": 0.07,
       "heartbeat": 0.10}
NEW_PORT_EVERY = 5


class Senders:
    """UDP sockets the flood is sent from; ``new()`` opens a new one (a new source port)."""

    def __init__(self, keep=64):
        self.socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(4)]
        self.keep = keep

    def new(self):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socks.append(s)
        if len(self.socks) > self.keep:
            self.socks.pop(0).close()
        return s

    def any(self, k):
        return self.socks[k % len(self.socks)]

    def close(self):
        for s in self.socks:
            s.close()


def drain_heartbeats(conn, out):
    while True:
        m = conn.recv_msg()
        if m is None:
            return
        if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
            out.append(time.monotonic())


def phase_memory(n, rate):
    rng = random.Random(20261215)
    kinds, weights = list(MIX), list(MIX.values())
    listener = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=254, source_component=190)
    sim, port = start_sim("--out", f"udp:127.0.0.1:{listener.port.getsockname()[1]}")
    dest = ("127.0.0.1", port)
    senders, hb, samples = Senders(), [], []
    try:
        time.sleep(1.0)
        t0 = time.monotonic()
        rss_10k = None
        for k in range(n):
            kind = rng.choices(kinds, weights)[0]
            s = senders.new() if k % NEW_PORT_EVERY == 0 else senders.any(k)
            try:
                s.sendto(H.packet(rng, kind, k), dest)
            except OSError:
                pass
            if k % 250 == 0:
                drain_heartbeats(listener, hb)
                time.sleep(max(0.0, t0 + k / rate - time.monotonic()))
            if k % 10_000 == 0 and k:
                time.sleep(0.2)     # let the sim drain its socket before sampling
                samples.append((k, H.rss_bytes(sim.pid)))
                if k == 10_000:
                    rss_10k = samples[-1][1]
        t_send = time.monotonic() - t0
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            drain_heartbeats(listener, hb)
            time.sleep(0.02)
        rss_end = H.rss_bytes(sim.pid)
        alive = sim.poll() is None
    finally:
        senders.close()
        stop(sim)
        listener.close()
    gaps = np.diff([t0] + [t for t in hb if t >= t0] + [t0 + t_send])
    return {"packets": n, "send_s": t_send, "rss_10k_MB": rss_10k / 1e6, "rss_end_MB": rss_end / 1e6,
            "rss_growth_MB": (rss_end - rss_10k) / 1e6, "samples": samples, "heartbeat_gap_max_s": float(gaps.max()),
            "sim_alive": alive}


def spoofed_port_flood(port, rate, stop_event, sent):
    """Valid unsigned HEARTBEATs to 127.0.0.1:port at ``rate`` per second, each from a new source port."""
    dest, frame = ("127.0.0.1", port), H.heartbeat(250, 190)
    t0 = time.monotonic()
    while not stop_event.is_set():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.sendto(frame, dest)
        except OSError:
            pass
        s.close()
        sent.value += 1
        time.sleep(max(0.0, t0 + sent.value / rate - time.monotonic()))


def phase_signed_client(clients, flood_rate):
    key = os.urandom(32)
    d = tempfile.mkdtemp(prefix="hostile-key-")
    kf = Path(d) / "key.hex"
    kf.write_text(key.hex() + "\n")
    kf.chmod(0o600)
    sim, port = start_sim("--signing-key", str(kf))
    stop_flood, sent = multiprocessing.Event(), multiprocessing.Value("q", 0)
    flooder = multiprocessing.Process(target=spoofed_port_flood, args=(port, flood_rate, stop_flood, sent), daemon=True)
    try:
        flooder.start()                 # its own process: the probe below is not slowed by it
        time.sleep(2.0)                 # the table is full of spoofed peers by now
        signed = [H.first_telemetry_s(port, key, 240 + i) for i in range(clients)]
        unsigned = [H.first_telemetry_s(port, None, 230 + i) for i in range(clients)]
    finally:
        stop_flood.set()
        flooder.join(5)
        if flooder.is_alive():
            flooder.kill()
        stop(sim)
        kf.unlink()
        os.rmdir(d)
    return {"flood_heartbeats": sent.value, "signed_first_attitude_s": signed, "unsigned_first_attitude_s": unsigned}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packets", type=int, default=300_000)
    ap.add_argument("--rate", type=float, default=5000.0, help="hostile packets per second")
    ap.add_argument("--clients", type=int, default=5)
    ap.add_argument("--flood-rate", type=float, default=2000.0, help="spoofed-port heartbeats per second")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    mem = phase_memory(args.packets, args.rate)
    print(f"phase 1: {mem['packets']} hostile packets in {mem['send_s']:.1f} s; sim RSS after 10 000 "
          f"{mem['rss_10k_MB']:.1f} MB, at the end {mem['rss_end_MB']:.1f} MB: growth {mem['rss_growth_MB']:+.2f} MB "
          f"(target <= 2 MB: {'met' if mem['rss_growth_MB'] <= 2.0 else 'NOT met'}); longest heartbeat gap "
          f"{mem['heartbeat_gap_max_s']:.2f} s; sim {'alive' if mem['sim_alive'] else 'DEAD'}")
    print("         RSS [MB] by packets sent: " + ", ".join(f"{k // 1000}k {r / 1e6:.1f}" for k, r in mem["samples"]))
    sig = phase_signed_client(args.clients, args.flood_rate)
    worst = max(sig["signed_first_attitude_s"])
    print(f"phase 2: {sig['flood_heartbeats']} spoofed-port heartbeats; a signed client's first telemetry after "
          + ", ".join(f"{x:.2f}" for x in sig["signed_first_attitude_s"])
          + f" s (worst {worst:.2f} s, target <= 1 s: {'met' if worst <= 1.0 else 'NOT met'}); an unsigned client's: "
          + ", ".join(f"{x:.2f}" for x in sig["unsigned_first_attitude_s"]) + " s")
    if args.json:
        Path(args.json).write_text(json.dumps({"memory": mem, "signed_client": sig}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
