"""Speed of the sim's cable step alone (sim/cable.py), as a real-time factor at the JSBSim frame rate.

    python benchmarks/sim_cable.py [SCENARIO] [--seconds S] [--explicit]

For 10, 20 and 40 segments: the paper scenario's cable and payload, settled in steady tow at the initial
state, then S seconds (default 20) of flight at dt = 1 / sim.frame_rate_hz with a 3 deg/s turn from t = 2 s,
the winch paying out at 5 m/s from 5 s to 12 s and reeling in at 5 m/s from 12 s to 19 s (through
sim.winch.Winch, so nodes are inserted and removed).  Prints sim seconds per wall second.  The whole sim must
reach 20x with 20 segments and JSBSim takes ~1/3 of the budget, so the cable alone should reach >= 60x.
The machine is shared: besides wall-clock time the CPU time of this process is reported (sim seconds per
CPU second), which is what an unloaded core would give.
``--explicit`` also times the fully explicit (symplectic Euler) integrator for comparison, and a run with
turbulence (intensity 0.2 of a 10 m/s crosswind) is timed for 20 segments.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from towcable.frames import paper_to_ned  # noqa: E402
from towcable.params import load_scenario  # noqa: E402
from towcable.terrain_io import read_asc  # noqa: E402
from sim.cable import TowCable  # noqa: E402
from sim.ground import Ground  # noqa: E402
from sim.winch import Winch  # noqa: E402
from sim.wind import Wind  # noqa: E402


def run(s, ground, segments, seconds, integrator="implicit", wind_params=None):
    dt = 1.0 / s.sim.frame_rate_hz
    length = s.initial.cable_length_m
    wind = Wind(wind_params or s.wind)
    c = TowCable(s.cable, s.payload, s.atmosphere, segments, length, s.sim.segment_length_max_m, wind, ground,
                 s.sim.ground_stiffness_Npm, s.sim.ground_friction, integrator=integrator)
    winch = Winch(s.winch, length, lower_links_m=sum(s.initial.link_lengths_m[1:]))
    chi = math.radians(s.initial.heading_deg)
    V = s.initial.speed_mps
    p = paper_to_ned(np.array(s.initial.position_m))
    v = V * np.array([math.cos(chi), math.sin(chi), 0.0])
    c.settle(p, v)
    n = int(round(seconds / dt))
    subs = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(n):
        t = i * dt
        if abs(t - 5.0) < dt / 2:
            winch.command_rate(5.0)
        elif abs(t - 12.0) < dt / 2:
            winch.command_rate(-5.0)
        elif abs(t - 19.0) < dt / 2:
            winch.hold()
        winch.tension_N = c.top_tension_N
        L = winch.update(dt)
        c.step(dt, t, p, v, L, winch.rate_mps)
        wind.update(dt)
        subs += c.substeps_last
        if t >= 2.0:
            chi += math.radians(3.0) * dt
        p = p + v * dt
        v = V * np.array([math.cos(chi), math.sin(chi), 0.0])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    assert np.all(np.isfinite(c.nodes_ned))
    return seconds / wall, seconds / cpu, subs / n, c.segments


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=None)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--explicit", action="store_true")
    a = ap.parse_args(argv)
    s = load_scenario(a.scenario)
    ground = Ground(read_asc(s.terrain_path))
    print(f"cable step alone, {s.name}: dt = 1/{s.sim.frame_rate_hz:g} s, {a.seconds:g} s of turning tow "
          f"with pay-out and reel-in")
    integrators = ["implicit"] + (["explicit"] if a.explicit else [])
    for integ in integrators:
        for n in (10, 20, 40):
            rtf, rtf_cpu, subs, segs_end = run(s, ground, n, a.seconds, integ)
            print(f"  {integ:8s} {n:3d} segments: {rtf:7.1f}x real time (wall), {rtf_cpu:7.1f}x per CPU second  "
                  f"({subs:.2f} sub-steps per frame, {segs_end} segments at the end)")
    turb = dataclasses.replace(s.wind, velocity_mps=[0.0, 10.0, 0.0], turbulence_intensity=0.2)
    rtf, rtf_cpu, subs, _ = run(s, ground, 20, a.seconds, "implicit", turb)
    print(f"  implicit  20 segments, turbulent crosswind: {rtf:7.1f}x real time (wall), {rtf_cpu:7.1f}x per CPU "
          f"second ({subs:.2f} sub-steps per frame)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
