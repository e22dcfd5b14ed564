"""LOITER accuracy with the truth cable, with and without the hook load cell's feed-forward, in one run.

    python benchmarks/loiter.py [--segments 20] [--json FILE]

The paper scenario (150 kg payload on 600 m of line, calm air) started at 900 m: the vehicle enters
LOITER at radius R and airspeed V and flies 200 s; the radius error (distance of the aircraft from
the autopilot's centre - R) and the height error are taken over the settled part (t > 120 s), for
R = 400 m and 250 m at 50 m/s and R = 150 m at 40 m/s (45 deg bank limit), with LOIT_TOW_FF = 1 and
0.  Then, in each settled orbit, MAV_CMD_DO_CHANGE_ALTITUDE +50 m and -50 m: time to 90 %,
overshoot, the radius error during the change.  Prints a table (and JSON with --json).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim.hold_commands import CMD_DO_CHANGE_ALTITUDE  # noqa: E402
from sim.vehicle import LOITER, Vehicle  # noqa: E402
from towcable.params import load_scenario  # noqa: E402

ALT0 = 900.0
CASES = [(400.0, 50.0), (250.0, 50.0), (150.0, 40.0)]


def fly(radius, speed, ff, segments, step_m=None, t_end=200.0, t_step=150.0):
    s = load_scenario("params/scenarios/paper.toml")
    ini = dataclasses.replace(s.initial, position_m=[-2000.0, -200.0, ALT0], speed_mps=speed)
    v = Vehicle(dataclasses.replace(s, initial=ini), segments=segments)
    v.autopilot.gains.update(WP_LOITER_RAD=radius, LOIT_TOW_FF=ff)
    v.set_mode(LOITER)
    rows = []
    for i in range(int(round(t_end / v.dt_s))):
        if step_m is not None and i == int(round(t_step / v.dt_s)):
            v.hold_command(CMD_DO_CHANGE_ALTITUDE, [ALT0 + step_m, 6, 0, 0, math.nan, math.nan, math.nan, 0])
        v.step()
        if i % 12 == 0:
            cn, ce = v.autopilot.loiter_center_ne
            p = v.aircraft.pos_ned
            rows.append((v.t_s, math.hypot(p[0] - cn, p[1] - ce), -p[2], math.degrees(v.aircraft.alpha_rad)))
    return np.array(rows)


def settled(radius, speed, ff, segments):
    t, r, h, a = fly(radius, speed, ff, segments).T
    k = t > 120.0
    return {"radius_err_m": float(np.mean(r[k] - radius)), "radius_err_max_m": float(np.abs(r[k] - radius).max()),
            "height_err_max_m": float(np.abs(h[k] - ALT0).max()), "alpha_max_deg": float(a.max())}


def altitude_step(radius, speed, ff, segments, step_m):
    t, r, h, a = fly(radius, speed, ff, segments, step_m, t_end=230.0).T
    k = t >= 150.0
    tt, dh = t[k] - 150.0, (h[k] - ALT0) * math.copysign(1.0, step_m)
    mag = abs(step_m)
    return {"t90_s": float(tt[np.argmax(dh >= 0.9 * mag)]), "overshoot_m": float(max(dh.max() - mag, 0.0)),
            "err_after_60s_m": float(np.abs(dh[tt > 60.0] - mag).max()),
            "radius_err_min_m": float((r[k] - radius).min()), "radius_err_max_m": float((r[k] - radius).max()),
            "alpha_max_deg": float(a[k].max())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, default=20)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    out = []
    print(f"{'R m':>5} {'V m/s':>5} {'ff':>3} {'radius err m':>12} {'height err m':>12} "
          f"{'+50 m: t90 s':>12} {'R err m':>13} {'-50 m: t90 s':>12} {'R err m':>13}")
    for radius, speed in CASES:
        for ff in (0.0, 1.0):
            row = {"R_m": radius, "V_mps": speed, "ff": ff, "settled": settled(radius, speed, ff, args.segments),
                   "up": altitude_step(radius, speed, ff, args.segments, 50.0),
                   "down": altitude_step(radius, speed, ff, args.segments, -50.0)}
            out.append(row)
            s, u, d = row["settled"], row["up"], row["down"]
            print(f"{radius:5.0f} {speed:5.0f} {ff:3.0f} {s['radius_err_m']:+12.1f} {s['height_err_max_m']:12.2f} "
                  f"{u['t90_s']:12.1f} {u['radius_err_min_m']:+6.1f}/{u['radius_err_max_m']:+5.1f} "
                  f"{d['t90_s']:12.1f} {d['radius_err_min_m']:+6.1f}/{d['radius_err_max_m']:+5.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
