"""Envelope campaign benchmark (issue 12, items 4 and 8): fly params/campaigns/envelope.toml (or its first
--runs draws) and print its figures against the issue's acceptance targets, one row each with the measured
value, the target and whether it is met.

    python benchmarks/campaign_envelope.py [--runs N] [--workers 2] [--out DIR] [--spec FILE] [--json FILE]
    python benchmarks/campaign_envelope.py --summary DIR      # only the table, from a flown campaign folder

A campaign folder resumes: running it again flies only the draws without a result (the draws are those of
the full spec: draw i depends on the seed and i only).  The flights are lockstep at --speed 0, closed loop
and --open-loop per draw; the wall time and the machine's load average are printed with the table (2 shared
cores: wall times depend on what else runs).  Measured figures: benchmarks/campaign_envelope.md.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# (name, summary getter, target, comparison): issue 12 "Acceptance"
TARGETS = [
    ("completed % of the feasible draws", lambda s: s["completed_pct"], 98.0, ">="),
    ("miss p50 [m]", lambda s: s["miss_m"]["median"], 2.0, "<="),
    ("miss p95 [m]", lambda s: s["miss_m"]["p95"], 5.0, "<="),
    ("verdicts not met", lambda s: s["verdicts"]["not_met"], 0, "<="),
    ("closed <= open loop [% of pairs]", lambda s: None if s["closed_vs_open"]["fraction_closed_le_open"] is None
     else 100.0 * s["closed_vs_open"]["fraction_closed_le_open"], 95.0, ">="),
    ("worst closed - open [m]", lambda s: s["closed_vs_open"]["worst_excess_m"], 1.0, "<="),
    ("tip below z_tol outside the exemption radius [flights]",
     lambda s: len(s["clearance"]["tip"]["runs_below_limit"]), 0, "<="),
    ("joint below z_tol outside the exemption radius [flights]",
     lambda s: len(s["clearance"]["joint"]["runs_below_limit"]), 0, "<="),
    ("aircraft below its clearance [flights]", lambda s: len(s["clearance"]["aircraft"]["runs_below_limit"]), 0, "<="),
    ("airspeed outside the aircraft's range [flights]",
     lambda s: len(set(s["airspeed"]["runs_below_min"]) | set(s["airspeed"]["runs_above_max"])), 0, "<="),
]


def acceptance_rows(summ) -> list[tuple]:
    rows = []
    for name, get, target, op in TARGETS:
        v = get(summ)
        ok = None if v is None else (v >= target if op == ">=" else v <= target)
        rows.append((name, v, f"{op} {target:g}", ok))
    return rows


def print_table(summ, wall_s=None):
    from companion.campaign.results import format_table
    print(format_table(summ))
    print()
    print("| acceptance (issue 12) | measured | target | met |\n|---|---:|---:|---|")
    for name, v, target, ok in acceptance_rows(summ):
        shown = "-" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))
        print(f"| {name} | {shown} | {target} | {'-' if ok is None else ('yes' if ok else 'NO')} |")
    extra = f"; campaign wall {wall_s:.0f} s" if wall_s is not None else ""
    print(f"\n{summ['runs']} draws, {summ.get('workers') or '?'} workers{extra}; load average "
          f"{os.getloadavg()[0]:.1f} now")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "params" / "campaigns" / "envelope.toml"))
    ap.add_argument("--runs", type=int, default=None, help="the spec's first N draws (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="campaign folder (default out/campaign-envelope)")
    ap.add_argument("--summary", default=None, metavar="DIR", help="print the table of a flown campaign folder")
    ap.add_argument("--json", default=None, help="also write the acceptance rows here")
    a = ap.parse_args(argv)
    if a.summary:
        summ = json.loads((Path(a.summary) / "summary.json").read_text())
        print_table(summ, summ.get("campaign_wall_s"))
        return 0
    from companion.campaign.executor import run_campaign
    from companion.campaign.spec import load_spec
    spec = load_spec(a.spec)
    if a.runs is not None:
        spec = dataclasses.replace(spec, runs=a.runs)
    out = Path(a.out) if a.out else ROOT / "out" / f"campaign-{spec.name}"
    t0 = time.monotonic()
    summ = run_campaign(spec, out, workers=a.workers)
    wall = time.monotonic() - t0
    print_table(summ, wall)
    if a.json:
        Path(a.json).write_text(json.dumps([list(r) for r in acceptance_rows(summ)], indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
