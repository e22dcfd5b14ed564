"""Real-time factor of the SITL vehicle at ``--speed 0`` with 10, 20 and 40 cable segments, in one run.

    python benchmarks/sim.py [--duration S] [--segments 10,20,40] [--json FILE]

Each case builds the full sim the CLI builds (JSBSim aircraft, autopilot, winch, cable, wind,
terrain, the MAVLink endpoint with its companion link open and an ``--out`` link streaming at the default
rates to a ground station that never reads),
flies ``S`` seconds of sim time in CRUISE as fast as the host allows and reports
sim time / wall time (start-up — settling and trimming — excluded, reported separately), and
sim time / CPU time of the process (the figure a free core would give on a shared host).
Target (issue 4): >= 20x real time with 20 segments on the 2-core machine.

With 10 segments of the 600 m paper cable (60 m each), ``sim.segment_length_max_m`` is raised
to 1.5x the segment length for that case (the winch would otherwise insert nodes at once).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import socket
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim.cli import SimRunner  # noqa: E402
from towcable.params import load_scenario  # noqa: E402


def run_case(scenario, segments, duration_s):
    L = scenario.initial.cable_length_m
    simset = scenario.sim
    if L / segments >= simset.segment_length_max_m:
        simset = dataclasses.replace(simset, segment_length_max_m=1.5 * L / segments)
    scn = dataclasses.replace(scenario, sim=dataclasses.replace(simset, segments=segments))
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)   # a ground station that never reads
    sink.bind(("127.0.0.1", 0))
    t0 = time.perf_counter()
    r = SimRunner(scn, speed=0.0, port=0, duration_s=duration_s, outs=[f"udpout:127.0.0.1:{sink.getsockname()[1]}"])
    t_build = time.perf_counter() - t0
    t1, c1 = time.perf_counter(), time.process_time()
    r.run()
    wall, cpu = time.perf_counter() - t1, time.process_time() - c1
    sink.close()
    v = r.vehicle
    return {"segments": segments, "sim_s": v.t_s, "wall_s": wall, "rtf": v.t_s / wall, "cpu_s": cpu,
            "rtf_cpu": v.t_s / cpu, "startup_s": t_build,
            "frames": v.frame, "cable_substeps_last": int(getattr(v.cable, "substeps_last", 0)),
            "nodes_end": int(len(v.cable.nodes_ned)), "messages_sent": sum(lk.sent for lk in r.links)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0, help="sim seconds per case (default 30)")
    ap.add_argument("--segments", default="10,20,40", help="comma-separated segment counts")
    ap.add_argument("--scenario", default=None)
    ap.add_argument("--json", default=None, help="also write the results here")
    a = ap.parse_args(argv)
    scn = load_scenario(a.scenario)
    rows = []
    print(f"towcable-sim real-time factor at --speed 0 ({scn.name}, {a.duration:g} s of sim time per case, "
          f"{os.cpu_count()} CPUs, frame {1 / scn.sim.frame_rate_hz * 1000:.2f} ms)")
    print(f"(host load average {os.getloadavg()[0]:.1f}; RTF = sim s / wall s; CPU RTF = sim s / CPU s of this "
          "process, what one free core gives)")
    print(f"{'segments':>8} {'RTF':>7} {'CPU RTF':>8} {'wall s':>7} {'startup s':>9} {'substeps':>8} {'msgs':>7}")
    for n in [int(x) for x in a.segments.split(",")]:
        r = run_case(scn, n, a.duration)
        rows.append(r)
        print(f"{r['segments']:>8} {r['rtf']:>6.1f}x {r['rtf_cpu']:>7.1f}x {r['wall_s']:>7.2f} {r['startup_s']:>9.2f} "
              f"{r['cable_substeps_last']:>8} {r['messages_sent']:>7}", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    ok = next((r["rtf"] >= 20.0 for r in rows if r["segments"] == 20), None)
    if ok is not None:
        print("target >= 20x with 20 segments:", "met" if ok else "NOT met")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
