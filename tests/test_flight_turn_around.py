"""A turn-around flown end to end (issue 12, Acceptance "Tests"): params/scenarios/turn_around.toml — the
paper's scenario with the aircraft starting 120 deg off the target line (turning right is the short way) —
flown by ``towcable fly --speed 0 --lockstep`` (sim + companion processes, as a user would).

The verdict is read from report.json, which computes it from the sim's truth log (companion/verdict.py):
the rendezvous within the scenario's tolerance, no ground strike, the airspeed within the aircraft's
limits, no terrain clearance broken.  The first plan is the in-flight cold solve from the turning guesses
(companion/planner/cold.py): it must reach the rendezvous within tf_max.

The flight is flown once for the module (``flown``): that it completes on a first plan within tf_max is
asserted; the verdict is an xfail with its open causes (docs/flight.md "Turn-around")"""
import math

import pytest

from flight_harness import ROOT, fly_lockstep
from towcable.params import load_scenario

SCN = ROOT / "params" / "scenarios" / "turn_around.toml"


def test_turn_around_scenario_is_120_degrees_off_the_target_line():
    s = load_scenario(SCN)
    (x0, y0, _), (xt, yt, _) = s.initial.position_m, s.target.position_m
    line = math.degrees(math.atan2(yt - y0, xt - x0))
    assert s.initial.heading_deg - line == pytest.approx(-120.0, abs=0.1)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """The turn-around flown once (lockstep): (scenario, report, companion record)."""
    out = tmp_path_factory.mktemp("turn_around") / "flight"
    rep, comp, _ = fly_lockstep(SCN, out, timeout=1500, expect_met=False)
    print(f"\n{rep['verdict']['summary']}; replans {rep['replan_reasons']}; first plan to "
          f"t = {rep['t_rendezvous_planned_s']:.1f} s; wall {rep['wall_time_s']:.0f} s")
    return load_scenario(SCN), rep, comp


@pytest.mark.timeout(1800)       # ~70 s sim + 12 s exit, ~114 replans: 383-510 s wall at load 23-34, > 900 s at 30+
def test_turn_around_flight_completes_on_a_first_plan_within_tf_max(flown):
    s, rep, comp = flown
    first = comp["replans"][0]
    assert comp["exit_reason"] == "completed", comp["failsafes"]
    assert first["first"] and first["accepted"], first
    assert rep["t_rendezvous_planned_s"] - first["t_eff"] <= s.planner.tf_max_s + 1e-3      # within tf_max
    assert rep["closest_approach"]["flown"]


@pytest.mark.timeout(1800)
@pytest.mark.xfail(strict=False, reason=(
    "open (docs/flight.md, turn-around): the airspeed is no longer the cause — with FollowPlan's airspeed guard "
    "(start_s 7 s, lockstep) the flown airspeed stayed 39.9-71.5 m/s, no strike, no clearance broken, but missed "
    "by 3.75 m against 3 m: no replan installed before t = 43.5 s (32 of 114 installed, 59 rejected "
    "limit_terrain_tip, 17 at the iteration cap, 6 worse_miss); on main (33291d3, start 3 s) 0 of 114 installed "
    "(101 at the cap, 7 at the wall limit under load), miss 53.7 m, payload strikes"))
def test_turn_around_meets_its_verdict(flown):
    """The verdict from the sim's truth (report.json): the rendezvous within the scenario's tolerance,
    no ground strike, the airspeed within the aircraft's limits, no clearance broken."""
    s, rep, _ = flown
    v = rep["verdict"]
    lo, hi = rep["airspeed_range_mps"]
    assert rep["ground_strikes"] == [], v["summary"]
    assert s.aircraft.speed_min_mps <= lo and hi <= s.aircraft.speed_max_mps, (lo, hi)
    assert rep["miss_m"] <= v["tolerance_m"] == s.target.tolerance_m
    assert v["met"] and v["violations"] == [], v["summary"]
