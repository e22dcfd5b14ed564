"""Soak: consecutive flights against ONE long-running sim, with a steady hostile trickle, in one run.

    python benchmarks/soak.py [--flights 20] [--warmup 3] [--hostile-rate 20] [--scenario paper]
                              [--flight-timeout 150] [--json FILE] [--keep DIR]

One ``towcable-sim --speed 0 --lockstep`` process serves every flight.  Each flight is a new
``towcable companion --lockstep`` process (the companion restarted each time) that connects, plans,
flies to the end and exits; the vehicle is then rebooted in place (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
docs/protocol.md: back to the scenario's initial state) for the next one.  All the while a separate
process sends hostile datagrams (tests/hostile_traffic.py: random bytes, random well-formed frames from
spoofed systems, PARAM_VALUE with fresh names, damaged frames, HEARTBEATs), ``--hostile-rate`` per
second, one in five from a new source port.

Sampled every second: the sim's resident memory, open file descriptors and threads (psutil), and on
a listener on the sim's ``--out`` link every vehicle HEARTBEAT (wall time).  Printed: one line per
flight (companion exit code and reason, wall time, the sim's RSS / fds / threads at its end, the
longest heartbeat gap during it), then the growth after warm-up: the median of each figure over the
last three flights divided by its median over the three flights after ``--warmup`` (target, issue 15:
<= 5 % growth), and the longest heartbeat gap over the soak.

Every process started is stopped by its PID; only 127.0.0.1 is used.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _procs import ROOT, env, start_sim, stop  # noqa: E402

from hostile import MIX, NEW_PORT_EVERY, H  # noqa: E402  (benchmarks/hostile.py: the same mix of kinds)

mavutil, mav = H.mavutil, H.mav
CRUISE, LOITER, GUIDED = 7, 12, 15


def hostile_trickle(port, rate, stop_event, sent):
    """``rate`` hostile datagrams per second to 127.0.0.1:port until ``stop_event`` (own process)."""
    rng = random.Random(20261216)
    kinds, weights = list(MIX), list(MIX.values())
    socks, dest, k, t0 = [], ("127.0.0.1", port), 0, time.monotonic()
    while not stop_event.is_set():
        if k % NEW_PORT_EVERY == 0:
            socks.append(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
            if len(socks) > 16:
                socks.pop(0).close()
        try:
            socks[k % len(socks)].sendto(H.packet(rng, rng.choices(kinds, weights)[0], k), dest)
        except OSError:
            pass
        k += 1
        sent.value = k
        time.sleep(max(0.0, t0 + k / rate - time.monotonic()))
    for s in socks:
        s.close()


class Monitor:
    """The sim's ``--out`` link (a pinned ground-station peer): vehicle HEARTBEAT wall times, its mode,
    COMMAND_ACKs; and, every second, the sim process's RSS, fds and threads."""

    def __init__(self):
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=254, source_component=190)
        self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.port = self.conn.port.getsockname()[1]
        self.proc = None
        self.hb, self.samples, self.acks = [], [], []
        self.mode = None
        self.flight = 0
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=f, daemon=True) for f in (self._listen, self._sample)]

    def start(self, pid):
        self.proc = psutil.Process(pid)
        for t in self._threads:
            t.start()

    def _listen(self):
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.1)
            if m is None or m.get_srcSystem() != 1:
                continue
            if m.get_type() == "HEARTBEAT":
                self.hb.append((time.monotonic(), self.flight))
                self.mode = m.custom_mode
            elif m.get_type() == "COMMAND_ACK":
                self.acks.append((m.command, m.result))

    def _sample(self):
        while not self._stop.wait(1.0):
            try:
                with self.proc.oneshot():
                    self.samples.append((time.monotonic(), self.flight, self.proc.memory_info().rss,
                                         self.proc.num_fds(), self.proc.num_threads()))
            except psutil.Error:
                return

    def command(self, cmd, *params, timeout=10.0):
        """COMMAND_LONG to the vehicle over the --out link, resent until ACKed; the MAV_RESULT."""
        p = list(params) + [0.0] * (7 - len(params))
        deadline = time.monotonic() + timeout
        for k in range(100):
            n = len(self.acks)
            self.conn.mav.command_long_send(1, 1, cmd, k, *p)
            t_try = time.monotonic() + 1.0
            while time.monotonic() < min(t_try, deadline):
                got = [r for c, r in self.acks[n:] if c == cmd]
                if got:
                    return got[0]
                time.sleep(0.02)
            if time.monotonic() >= deadline:
                break
        raise SystemExit(f"no COMMAND_ACK for {cmd} within {timeout} s")

    def wait_mode(self, mode, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.mode == mode:
                return True
            time.sleep(0.05)
        return False

    def close(self):
        self._stop.set()
        for t in self._threads:
            if t.is_alive():
                t.join(2)
        self.conn.close()


def fly_once(args, port, out):
    """One ``towcable companion --lockstep`` flight; its exit code, wall time and exit reason."""
    exe = Path(sys.executable).with_name("towcable")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "companion"]
    cmd += ["companion", args.scenario, "--connect", f"udpout:127.0.0.1:{port}", "--lockstep", "--out", str(out),
            "--quiet"]
    t0 = time.monotonic()
    p = subprocess.Popen(cmd, cwd=ROOT, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _, err = p.communicate(timeout=args.flight_timeout)
    except subprocess.TimeoutExpired:
        stop(p)
        _, err = p.communicate()
    reason = ""
    try:
        reason = json.loads((Path(out) / "companion.json").read_text()).get("exit_reason", "")
    except (OSError, ValueError):
        reason = (err or "").strip().splitlines()[-1:] or ["no companion.json"]
        reason = reason[0]
    return {"exit_code": p.returncode, "wall_s": time.monotonic() - t0, "exit_reason": reason}


def next_flight(mon):
    """The vehicle out of GUIDED (LOITER), then rebooted to the initial state; the reboot's wall time."""
    if mon.mode == GUIDED and not mon.wait_mode(LOITER, 5.0):
        mon.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER)
    t0 = time.monotonic()
    result = mon.command(mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
    if result != mav.MAV_RESULT_ACCEPTED:
        raise SystemExit(f"reboot refused: MAV_RESULT {result}")
    mon.mode = None
    if not mon.wait_mode(CRUISE, 10.0):
        raise SystemExit("the vehicle did not come back in CRUISE after the reboot")
    return time.monotonic() - t0


def per_flight(mon, flights):
    """Each flight's last sample (RSS MB, fds, threads) and longest heartbeat gap [s]."""
    hb = np.array([t for t, _ in mon.hb])
    hbf = np.array([f for _, f in mon.hb])
    for i, f in enumerate(flights):
        s = [x for x in mon.samples if x[1] == i]
        f["rss_MB"], f["fds"], f["threads"] = (s[-1][2] / 1e6, s[-1][3], s[-1][4]) if s else (np.nan,) * 3
        ts = hb[hbf == i]
        f["hb_gap_max_s"] = float(np.diff(ts).max()) if len(ts) > 1 else float("nan")
    return flights


def growth(mon, flights, warmup):
    """Median of each figure over the last 3 flights / its median over flights warmup .. warmup+2."""
    n = len(flights)
    ref = [x for x in mon.samples if warmup <= x[1] < warmup + 3]
    end = [x for x in mon.samples if max(n - 3, 0) <= x[1] < n]
    out = {}
    for k, name in ((2, "rss"), (3, "fds"), (4, "threads")):
        a, b = np.median([x[k] for x in ref]), np.median([x[k] for x in end])
        out[name] = {"after_warmup": float(a), "end": float(b), "ratio": float(b / a)}
    return out


def report(flights, g, mon, hostile_sent, wall_s):
    for i, f in enumerate(flights):
        print(f"flight {i + 1:2d}: exit {f['exit_code']} {f['exit_reason'][:40]:40s} {f['wall_s']:6.1f} s  "
              f"reboot {f.get('reboot_s', 0.0):4.2f} s  RSS {f['rss_MB']:6.1f} MB  fds {f['fds']:3.0f}  "
              f"threads {f['threads']:2.0f}  longest heartbeat gap {f['hb_gap_max_s']:.2f} s")
    hb = np.array([t for t, _ in mon.hb])
    gap = float(np.diff(hb).max()) if len(hb) > 1 else float("nan")
    print(f"{len(flights)} flights in {wall_s / 60:.1f} min on one sim; {hostile_sent} hostile datagrams; "
          f"{len(hb)} heartbeats, longest gap {gap:.2f} s")
    for name, unit, scale in (("rss", "MB", 1e-6), ("fds", "", 1), ("threads", "", 1)):
        x = g[name]
        print(f"growth after warm-up, {name:7s}: {x['after_warmup'] * scale:8.1f} -> {x['end'] * scale:8.1f} {unit:2s}"
              f" ratio {x['ratio']:.3f} ({(x['ratio'] - 1) * 100:+.1f} %)")
    worst = max(g[k]["ratio"] for k in g)
    print(f"target: growth after warm-up <= 5 %: {'met' if worst <= 1.05 else 'NOT met'} "
          f"(worst {(worst - 1) * 100:+.1f} %)")
    return gap


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3, help="flights left out of the growth reference")
    ap.add_argument("--hostile-rate", type=float, default=20.0, help="hostile datagrams per second")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--flight-timeout", type=float, default=150.0, metavar="S",
                    help="a companion still running after S wall seconds is stopped (SIGTERM: it writes its "
                         "record and commands LOITER), its flight counted as aborted")
    ap.add_argument("--json", default=None)
    ap.add_argument("--keep", default=None, metavar="DIR", help="keep the companions' records here")
    args = ap.parse_args(argv)
    out = Path(args.keep or tempfile.mkdtemp(prefix="soak-"))
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))     # the finally below stops every child
    mon = Monitor()
    sim, port = start_sim("--lockstep", "--out", f"udp:127.0.0.1:{mon.port}", speed="0")
    ev, sent = multiprocessing.Event(), multiprocessing.Value("q", 0)
    trickle = multiprocessing.Process(target=hostile_trickle, args=(port, args.hostile_rate, ev, sent), daemon=True)
    flights, t0 = [], time.monotonic()
    try:
        mon.start(sim.pid)
        trickle.start()
        for i in range(args.flights):
            mon.flight = i
            reboot_s = next_flight(mon) if i else 0.0
            f = fly_once(args, port, out / f"flight{i + 1:02d}")
            f["reboot_s"] = reboot_s
            flights.append(f)
            last = mon.samples[-1] if mon.samples else (0, 0, 0, 0, 0)
            print(f"flight {i + 1:2d} done: exit {f['exit_code']} {f['exit_reason'][:50]}, {f['wall_s']:.0f} s, "
                  f"RSS {last[2] / 1e6:.1f} MB, fds {last[3]}, threads {last[4]}", flush=True)
            if sim.poll() is not None:
                raise SystemExit(f"the sim exited ({sim.returncode}) during flight {i + 1}")
        mon.flight = args.flights - 1
        time.sleep(1.5)                       # the last flight's closing sample
    finally:
        ev.set()
        if trickle.pid is not None:
            trickle.join(5)
        stop(sim)
        mon.close()
    flights = per_flight(mon, flights)
    g = growth(mon, flights, args.warmup)
    gap = report(flights, g, mon, sent.value, time.monotonic() - t0)
    if args.json:
        Path(args.json).write_text(json.dumps({"flights": flights, "growth": g, "heartbeat_gap_max_s": gap,
                                               "hostile_sent": sent.value,
                                               "samples": mon.samples}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
