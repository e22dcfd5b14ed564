"""Heartbeat gaps of a real-time ``towcable-sim`` while other flights load the host, in one run.

    python benchmarks/heartbeat_load.py [--flights 2] [--quiet-s 15] [--loaded-s 60]
                                        [--subject sim|fly|fly-lockstep] [--json FILE]

Subject ``sim`` (default): ``towcable-sim --speed 1`` (the paper scenario, CRUISE, no companion)
pushing to a pymavlink listener (``--out``), plus a pymavlink ground station on its companion port (a
GCS heartbeat each second, as MAVProxy sends).  Subject ``fly`` / ``fly-lockstep``: the sim of a
real-time ``towcable fly --speed 1 [--lockstep]`` (GUIDED, the companion replanning), seen on its
``--gcs`` link; the phases end with the flight.  It records, on each link, the wall time of every
vehicle HEARTBEAT and the sim time (``time_boot_ms``) of every ATTITUDE:

1. ``--quiet-s`` seconds with nothing else started by this script;
2. ``--loaded-s`` seconds while ``--flights`` lockstep flights (``towcable fly paper --speed 0
   --lockstep``, each restarted when it ends) load the host.

Printed per phase: the longest heartbeat gap [s wall] and its 99th percentile, the number of gaps over
1.2 s, the real-time factor (sim seconds per wall second, from ATTITUDE stamps), the load average;
and the loaded / quiet ratios.  Target (issue 15): longest gap <= 1.2 s with two flights running.
Every process started is stopped by its PID; only 127.0.0.1 is used.
"""
from __future__ import annotations

import argparse
import json
import os
import select
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _procs import ROOT, env, start_sim, stop  # noqa: E402

mavutil.set_dialect("ardupilotmega")


def start_subject_fly(tmp, out_port, lockstep):
    """A real-time ``towcable fly --speed 1`` (its sim and companion) streaming to ``--gcs``."""
    exe = Path(sys.executable).with_name("towcable")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "companion"]
    cmd += ["fly", "paper", "--speed", "1", "--out", str(Path(tmp) / "subject"), "--no-figures", "--quiet",
            "--gcs", f"udp:127.0.0.1:{out_port}"] + (["--lockstep"] if lockstep else [])
    return subprocess.Popen(cmd, cwd=ROOT, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


def start_flight(tmp, k):
    out = Path(tmp) / f"flight{k}-{time.monotonic_ns()}"
    exe = Path(sys.executable).with_name("towcable")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "companion"]
    return subprocess.Popen(cmd + ["fly", "paper", "--speed", "0", "--lockstep", "--out", str(out),
                                   "--no-figures", "--quiet"], cwd=ROOT, env=env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


class Recorder:
    """Both links' vehicle heartbeats (wall times) and ATTITUDE stamps (wall, sim)."""

    def __init__(self, conns):
        self.conns = conns
        self.hb = {name: [] for name in conns}
        self.att = {name: [] for name in conns}
        self._gcs_hb = 0.0

    def run(self, seconds, tick=None, alive=lambda: True):
        """Record for ``seconds`` (less if ``alive()`` turns False); returns the instant it stopped."""
        end = time.monotonic() + seconds
        fds = {c.port.fileno(): name for name, c in self.conns.items()}
        while time.monotonic() < end and alive():
            if tick is not None:
                tick()
            now = time.monotonic()
            if now - self._gcs_hb >= 1.0 and "companion" in self.conns:
                self.conns["companion"].mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                                           mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._gcs_hb = now
            r, _, _ = select.select(list(fds), [], [], 0.05)
            for fd in r:
                name = fds[fd]
                c = self.conns[name]
                while True:
                    m = c.recv_msg()
                    if m is None:
                        break
                    if m.get_srcSystem() != 1 or m.get_type() == "BAD_DATA":
                        continue
                    if m.get_type() == "HEARTBEAT":
                        self.hb[name].append(time.monotonic())
                    elif m.get_type() == "ATTITUDE":
                        self.att[name].append((time.monotonic(), m.time_boot_ms / 1000.0))
        return min(time.monotonic(), end)

    def summary(self, t0, t1):
        out = {}
        for name in self.conns:
            hb = [t for t in self.hb[name] if t0 <= t <= t1]
            gaps = np.diff([t0] + hb + [t1])
            att = [(w, s) for w, s in self.att[name] if t0 <= w <= t1]
            rtf = (att[-1][1] - att[0][1]) / (att[-1][0] - att[0][0]) if len(att) > 1 else float("nan")
            out[name] = {"heartbeats": len(hb), "gap_max_s": float(gaps.max()),
                         "gap_p99_s": float(np.percentile(gaps, 99)), "gaps_over_1.2s": int((gaps > 1.2).sum()),
                         "rtf": float(rtf)}
        return out


def measure(rec, sim, args, tmp):
    """The quiet and the loaded phase on recorder ``rec`` (the subject process ``sim``)."""
    names, flights, results = list(rec.conns), [], {}

    def alive():
        return sim.poll() is None

    def keep_loaded():
        for k, f in enumerate(flights):
            if f.poll() is not None:
                flights[k] = start_flight(tmp, k)
    try:
        rec.run(2.0)                       # start-up
        t0 = time.monotonic()
        results["quiet"] = rec.summary(t0, rec.run(args.quiet_s, alive=alive))
        results["quiet"]["load1"] = os.getloadavg()[0]
        flights += [start_flight(tmp, k) for k in range(args.flights)]
        rec.run(5.0, keep_loaded, alive)   # the flights' start-up (planning) is part of the load
        t1 = time.monotonic()
        t2 = rec.run(args.loaded_s, keep_loaded, alive)
        if not alive():                    # a fly subject ended: up to its last heartbeat
            t2 = max([t1] + [t for n in names for t in rec.hb[n]])
        results["loaded"] = rec.summary(t1, t2)
        results["loaded"]["seconds"] = t2 - t1
        results["loaded"]["load1"] = os.getloadavg()[0]
    finally:
        for f in flights:
            stop(f)
    return results


def report(results, names, flights):
    for phase in ("quiet", "loaded"):
        r = results[phase]
        for name in names:
            x = r[name]
            print(f"{phase:6s} {name:9s}: heartbeats {x['heartbeats']:4d}, longest gap {x['gap_max_s']:.2f} s, "
                  f"p99 {x['gap_p99_s']:.2f} s, gaps > 1.2 s: {x['gaps_over_1.2s']}, real-time factor {x['rtf']:.3f}")
        print(f"{phase:6s} load average (1 min) {r['load1']:.2f}"
              + (f", {r['seconds']:.0f} s recorded" if "seconds" in r else ""))
    for name in names:
        q, lo = results["quiet"][name], results["loaded"][name]
        print(f"loaded/quiet {name:9s}: longest gap x{lo['gap_max_s'] / q['gap_max_s']:.2f}, "
              f"real-time factor x{lo['rtf'] / q['rtf']:.3f}")
    worst = max(results["loaded"][n]["gap_max_s"] for n in names)
    print(f"target: longest heartbeat gap with {flights} flights <= 1.2 s: "
          f"{'met' if worst <= 1.2 else 'NOT met'} ({worst:.2f} s)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=2)
    ap.add_argument("--quiet-s", type=float, default=15.0)
    ap.add_argument("--loaded-s", type=float, default=60.0)
    ap.add_argument("--subject", choices=("sim", "fly", "fly-lockstep"), default="sim",
                    help="what is measured: a bare real-time towcable-sim (CRUISE), or the sim of a real-time "
                         "towcable fly (GUIDED, a companion replanning; seen on its --gcs link)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    listener = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=254, source_component=190)
    tmp = tempfile.mkdtemp(prefix="hb-load-")
    gcs = None
    try:
        if args.subject == "sim":
            sim, port = start_sim("--out", f"udp:127.0.0.1:{listener.port.getsockname()[1]}")
            gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
            rec = Recorder({"out": listener, "companion": gcs})
        else:
            sim = start_subject_fly(tmp, listener.port.getsockname()[1], args.subject == "fly-lockstep")
            rec = Recorder({"out": listener})
            rec.run(60.0, alive=lambda: not rec.hb["out"])   # the fly's start-up: until its sim's first heartbeat
            rec.run(15.0)                  # its first plan
        try:
            results = measure(rec, sim, args, tmp)
        finally:
            stop(sim)
    finally:
        listener.close()
        if gcs is not None:
            gcs.close()
    report(results, list(rec.conns), args.flights)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
