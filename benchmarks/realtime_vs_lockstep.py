"""Real time against lockstep: the same scripted flight flown twice, ``--speed 1`` (free-running, the
vehicle's clock on the wall's) and ``--speed 0 --lockstep`` (the sim waits for the companion), and how
far apart their misses and planned rendezvous times are (issue 5's claim: the flight runs on the
vehicle's clock, so the host's speed does not change it; issue 12 records that since the tip-dive winch
feedback the final dive is sensitive to which replans are installed, and real time installs fewer).

    python benchmarks/realtime_vs_lockstep.py [SCENARIO] [--out DIR]

Printed: each flight's miss [m], replans installed / launched, late replans and planned rendezvous time
[s]; the differences, and the ratio of the miss difference to the 0.5 m once asserted (<= 1: within).
It was a test until 2026-12-25 (an xfail at 0.67-0.97 m: a test that cannot fail); a benchmark because
it measures the host as much as the code (two ~45 s flights, one in real time).

Measured 2026-12-25 at cd93821, idle 2-core host: lockstep 1.640 m, real time 1.055 m: 0.585 m apart (ratio 1.17),
planned rendezvous 31.3784 / 31.3789 s; replans 37/44 and 38/44 installed (1 late in real time).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("miss_m", "t_rendezvous_planned_s", "replan_count", "replans_attempted", "replans_late")


def fly(scenario, out, *args):
    r = subprocess.run([sys.executable, "-m", "companion", "fly", scenario, "--out", str(out), "--quiet",
                        "--no-figures", *args], capture_output=True, text=True, timeout=600, cwd=ROOT)
    rep = out / "report.json"
    if not rep.is_file():
        sys.exit(f"realtime_vs_lockstep: no report in {out} (exit {r.returncode}): {r.stderr.strip()[-300:]}")
    return json.loads(rep.read_text())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="paper")
    ap.add_argument("--out", type=Path, default=None, help="keep the two flights here (default: a temporary folder)")
    a = ap.parse_args(argv)
    base = a.out or Path(tempfile.mkdtemp(prefix="rt_vs_ls_"))
    ls = fly(a.scenario, base / "lockstep", "--speed", "0", "--lockstep")
    rt = fly(a.scenario, base / "realtime", "--speed", "1")
    for name, r in (("lockstep", ls), ("real time", rt)):
        print(f"{name:10s} " + "  ".join(f"{k} {r.get(k)}" for k in KEYS))
    dm = abs(rt["miss_m"] - ls["miss_m"])
    dt = abs(rt["t_rendezvous_planned_s"] - ls["t_rendezvous_planned_s"])
    print(f"miss difference {dm:.3f} m (ratio to 0.5 m: {dm / 0.5:.2f}); rendezvous time difference {dt:.3f} s")
    print(f"flights in {base}")


if __name__ == "__main__":
    main()
