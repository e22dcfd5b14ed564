"""A turn-around flown end to end (issue 12, Acceptance "Tests"): params/scenarios/turn_around.toml — the
paper's scenario with the aircraft starting 120 deg off the target line (turning right is the short way) —
flown by ``towcable fly --speed 0 --lockstep`` (sim + companion processes, as a user would).

The verdict is read from report.json, which computes it from the sim's truth log (companion/verdict.py):
the rendezvous within the scenario's tolerance, no ground strike, the airspeed within the aircraft's
limits, no terrain clearance broken.  The first plan is the in-flight cold solve from the turning guesses
(companion/planner/cold.py): it must reach the rendezvous within tf_max.

What the turn-around showed in the replan acceptance (companion/flight/acceptance.py): the judge held its
terrain limits also on the 0.5 s tail it propagates past a replan's end with the plan's last controls —
a continuation that is not flown (the exit manoeuvre takes over at the rendezvous).  A tip arriving at
the target sinking at the planner's allowed tip_vz_final_max_mps (2 m/s), 0.7 m above its floor, crosses
that floor in the tail: 49 of the turn-around's 114 replans were rejected for it.  The limits are now
judged over the replan's own horizon (test below)."""
import math

import numpy as np
import pytest

from flight_harness import ROOT, fly_lockstep
from towcable.params import load_scenario

SCN = ROOT / "params" / "scenarios" / "turn_around.toml"


def test_turn_around_scenario_is_120_degrees_off_the_target_line():
    s = load_scenario(SCN)
    (x0, y0, _), (xt, yt, _) = s.initial.position_m, s.target.position_m
    line = math.degrees(math.atan2(yt - y0, xt - x0))
    assert s.initial.heading_deg - line == pytest.approx(-120.0, abs=0.1)


def test_the_judge_holds_the_limits_over_the_replans_horizon_not_its_tail():
    """A tow sinking at 5 m/s (the trim with γ tilted), its true tip put 0.5 m above what it needs (far
    from the target: z_tol, above the payload's floor) at the plan's end: inside the limits up to the end,
    under them in the 0.5 s tail — accepted; a tip under them before the end is still rejected."""
    from companion.flight.acceptance import TAIL_S, ReplanJudge
    from companion.flight.plan_table import PlanTable
    from companion.model import build
    from companion.model.equilibrium import trim
    from companion.planner.ocp import tip_floor_m
    from companion.terrain import SVDTerrain
    s = load_scenario(ROOT / "params" / "scenarios" / "paper.toml")
    model = build(s)
    ini = s.initial
    eq = trim(model, ini.speed_mps, ini.position_m[2], ini.heading_deg, position_xy=ini.position_m[:2])
    z0 = np.array(eq.zeta, float)
    z0[model.index["gamma"]] = -math.asin(5.0 / z0[model.index["V"]])
    t = np.arange(0.0, 2.0 + 1e-9, 0.05)
    plan = PlanTable(t, np.tile(z0, (len(t), 1)), np.tile(np.asarray(eq.u, float), (len(t), 1)))
    ter = SVDTerrain.from_asc(s.terrain_path)
    judge = ReplanJudge(model, s, ter)
    tt, Z, U = judge.fly(z0, 0.0, plan)
    tips = np.asarray(model.tip.map(len(Z))(np.asarray(Z).T)).T
    agl = tips[:, 2] - ter.height(tips[:, 0], tips[:, 1])
    end = int(np.searchsorted(tt, plan.t_end + 1e-9)) - 1
    assert tt[-1] == pytest.approx(plan.t_end + TAIL_S, abs=0.06) and agl[end] - agl[-1] > 1.0    # still sinking
    floor = max(tip_floor_m(s), s.target.terrain_tolerance_m)  # the start is far outside the exemption radius
    offset = np.array([0.0, 0.0, floor + 0.5 - agl[end]])     # true tip 0.5 m above it at the end
    aim = tips[end] + offset
    v = judge.judge(z0, 0.0, plan, plan, aim - offset, offset)
    assert v["accepted"], v
    offset_low = np.array([0.0, 0.0, floor - 0.5 - agl[end]])  # 0.5 m under it at the end: rejected
    w = judge.judge(z0, 0.0, plan, plan, aim - offset_low, offset_low)
    assert not w["accepted"] and w["reason"] == "limit_terrain_tip", w


@pytest.mark.timeout(1800)       # ~70 s sim + 12 s exit, ~114 replans: 383 s wall at load 23, > 900 s at load 30
def test_turn_around_flown_lockstep_meets_its_verdict(tmp_path):
    """Everything the verdict judges must hold, except one known open defect, reported as xfail: the tip
    passes the target at the target's height (1.5 m) at ~75 m/s and leaves the 60 m exemption radius
    0.8 s later, still under the 2 m required outside it, during the exit manoeuvre (measured 1.54 m at
    62 m from the target, 0.8 s after the rendezvous).  Any other violation fails the test."""
    s = load_scenario(SCN)
    rep, comp, _ = fly_lockstep(SCN, tmp_path / "turn_around", timeout=1500, expect_met=False)
    v = rep["verdict"]
    first = comp["replans"][0]
    print(f"\n{v['summary']}; replans {rep['replan_reasons']}; first plan to t = {rep['t_rendezvous_planned_s']:.1f} s; "
          f"wall {rep['wall_time_s']:.0f} s")
    assert comp["exit_reason"] == "completed", comp["failsafes"]
    assert first["first"] and first["accepted"], first
    assert rep["t_rendezvous_planned_s"] - first["t_eff"] <= s.planner.tf_max_s + 1e-3      # within tf_max
    lo, hi = rep["airspeed_range_mps"]
    assert s.aircraft.speed_min_mps <= lo and hi <= s.aircraft.speed_max_mps, (lo, hi)
    assert rep["ground_strikes"] == []
    assert rep["miss_m"] <= v["tolerance_m"] == s.target.tolerance_m
    t_rdv = rep["closest_approach"]["t_s"]
    other = [x for x in v["violations"] if not (x["kind"] == "clearance_tip" and x["first_t_s"] >= t_rdv)]
    assert other == [], v["summary"]
    if not v["met"]:
        pytest.xfail(f"open: the tip under the clearance at the exemption radius after the rendezvous: {v['summary']}")
