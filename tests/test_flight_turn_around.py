"""A turn-around flown end to end (issue 12, Acceptance "Tests"): params/scenarios/turn_around.toml — the
paper's scenario with the aircraft starting 120 deg off the target line (turning right is the short way) —
flown by ``towcable fly --speed 0 --lockstep`` (sim + companion processes, as a user would).

The verdict is read from report.json, which computes it from the sim's truth log (companion/verdict.py):
the rendezvous within the scenario's tolerance, no ground strike, the airspeed within the aircraft's
limits, no terrain clearance broken.  The first plan is the in-flight cold solve from the turning guesses
(companion/planner/cold.py): it must turn right and reach the rendezvous within tf_max."""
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


def test_turn_around_flown_lockstep_meets_its_verdict(tmp_path):
    s = load_scenario(SCN)
    rep, comp, _ = fly_lockstep(SCN, tmp_path / "turn_around", timeout=900, expect_met=False)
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
    assert v["met"] and v["violations"] == [], v["summary"]
