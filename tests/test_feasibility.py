"""Feasibility before flight (companion/feasibility.py): one test per cause, through the command line
(``python -m companion plan|trim|fly`` on a scenario written here), each with its one-line message, the
number in it, and exit code 2; and the time lower bound against its closed form.

Paper scenario (start (-2000, -200, 500) m, 50 m/s, target (-1000, 0, 1.5), 1.5 m above the terrain),
changed one value at a time:
  target 20 m under the ground; start at 50 m (under the 60 m clearance); start at 250 m (the trimmed
  cable's tip under the ridge's foot); a 16 m/s tailwind (airspeed 34 m/s < 36); 36 m/s at 5000 m (no trim
  below the stall margin); an aircraft that must keep 1200 m of clearance (a 1000 m cable cannot reach the
  target); a target 3.8 km away with tf_max 30 s; a start outside the terrain grid.
"""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
PARAMS = ROOT / "params"


def _scenario(tmp_path, replace=(), aircraft_replace=()):
    """The paper scenario with lines replaced ((old, new) pairs), component paths made absolute."""
    src = (PARAMS / "scenarios/paper.toml").read_text()
    for k, rel in (("aircraft", "../aircraft/table1.toml"), ("cable", "../cable/steel_2p5mm.toml"),
                   ("payload", "../payload/table1_sphere.toml"), ("terrain", "../terrain/paper_ridge.asc")):
        src = src.replace(f'"{rel}"', f'"{(PARAMS / "scenarios" / rel).resolve()}"')
    if aircraft_replace:
        ac = (PARAMS / "aircraft/table1.toml").read_text()
        for old, new in aircraft_replace:
            assert old in ac
            ac = ac.replace(old, new)
        (tmp_path / "aircraft.toml").write_text(ac)
        src = src.replace(f'"{(PARAMS / "aircraft/table1.toml").resolve()}"', f'"{tmp_path / "aircraft.toml"}"')
    for old, new in replace:
        assert old in src, old
        src = src.replace(old, new)
    p = tmp_path / "scenario.toml"
    p.write_text(src)
    return p


def _run(tmp_path, command, scn, *extra):
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "companion", command, str(scn)]
    if command in ("plan", "fly"):
        argv += ["--out", str(out), "--quiet"]
    r = subprocess.run(argv + list(extra), cwd=tmp_path, capture_output=True, text=True, timeout=200)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, (r.returncode, r.stdout[-500:], r.stderr[-500:])
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0], out


def _number(line, before):
    """The number just before ``before`` in ``line``."""
    head = line[:line.index(before)].split()
    return float(head[-1])


def test_target_below_the_terrain(tmp_path):
    scn = _scenario(tmp_path, [("position_m = [-1000.0, 0.0, 1.5]", "position_m = [-1000.0, 0.0, -20.0]")])
    line, out = _run(tmp_path, "plan", scn)
    assert "target is 20.0 m below the terrain at (-1000.0, 0.0)" in line
    assert not (out / "plan.json").exists()                      # refused before the planner was built


def test_target_lower_than_the_payload_can_pass(tmp_path):
    """A target 0.3 m above the ground: the payload's centre (radius sqrt(area/pi)) cannot be there."""
    import towcable.params as tp
    scn = _scenario(tmp_path, [("position_m = [-1000.0, 0.0, 1.5]", "position_m = [-1000.0, 0.0, 0.3]")])
    line, out = _run(tmp_path, "plan", scn)
    s = tp.load_scenario(scn)
    floor = s.payload.radius_m + s.target.payload_clearance_m
    assert "target is 0.30 m above the terrain at (-1000.0, 0.0)" in line
    assert f"({floor:.2f} m: payload radius {math.sqrt(s.payload.area_m2 / math.pi):.2f} m" in line
    assert not (out / "plan.json").exists()


def test_start_below_the_aircraft_clearance(tmp_path):
    scn = _scenario(tmp_path, [("position_m = [-2000.0, -200.0, 500.0]", "position_m = [-2000.0, -200.0, 50.0]")])
    line, _ = _run(tmp_path, "plan", scn)
    assert line.split("error: ")[1].startswith("start altitude 50.0 m is ")
    short = _number(line, "m below the terrain plus the aircraft's clearance")
    h = float(line.split("(")[1].split(" +")[0])
    assert short == pytest.approx(h + 60.0 - 50.0, abs=0.05)


@pytest.mark.parametrize("command", ["plan", "trim"])
def test_cable_on_the_ground_at_the_start(tmp_path, command):
    scn = _scenario(tmp_path, [("position_m = [-2000.0, -200.0, 500.0]", "position_m = [-2000.0, -200.0, 250.0]")])
    line, _ = _run(tmp_path, command, scn)
    assert "cable tip hangs" in line and "below the terrain at the start" in line
    depth = _number(line, "m below the terrain at the start")
    # the trimmed tip hangs ~370 m under the aircraft: at 250 m it is > 100 m under the ~5 m terrain
    assert 100.0 < depth < 130.0


def test_start_airspeed_outside_the_limits(tmp_path):
    scn = _scenario(tmp_path, [("velocity_mps = [0.0, 0.0, 0.0]", "velocity_mps = [16.0, 0.0, 0.0]")])
    line, _ = _run(tmp_path, "plan", scn)
    va = _number(line, "m/s (speed 50 m/s")
    assert va == pytest.approx(math.hypot(50 * math.cos(math.radians(10)) - 16, 50 * math.sin(math.radians(10))), abs=0.05)
    assert "below the minimum 36 m/s" in line


def test_no_steady_tow_at_the_start(tmp_path):
    scn = _scenario(tmp_path, [("position_m = [-2000.0, -200.0, 500.0]", "position_m = [-2000.0, -200.0, 5000.0]"),
                               ("speed_mps = 50.0", "speed_mps = 36.0")])
    line, _ = _run(tmp_path, "plan", scn)
    assert "no steady tow at the start" in line and "alpha = " in line
    assert _number(line, "deg, outside") > 12.0


def test_target_out_of_the_payloads_reach(tmp_path):
    scn = _scenario(tmp_path, [("position_m = [-2000.0, -200.0, 500.0]", "position_m = [-2000.0, -200.0, 1500.0]")],
                    aircraft_replace=[("clearance_m = 60.0 ", "clearance_m = 1200.0 ")])
    line, _ = _run(tmp_path, "plan", scn)
    assert "out of the payload's reach" in line and "within 1000 m of cable" in line
    excess = _number(line, "m too high")
    # terrain 0-37 m: the aircraft is >= 1200 m up, the tip at most 1000 m below it, the target at 1.5 m
    assert 160.0 < excess < 240.0


def test_target_too_far_for_tf_max(tmp_path):
    scn = _scenario(tmp_path, [("position_m = [-2000.0, -200.0, 500.0]", "position_m = [-3100.0, -1000.0, 500.0]"),
                               ("heading_deg = 10.0", "heading_deg = 0.0"),
                               ("position_m = [-1000.0, 0.0, 1.5]", "position_m = [100.0, 1000.0, 20.0]"),
                               ("tf_max_s = 60.0", "tf_max_s = 30.0")])
    line, _ = _run(tmp_path, "plan", scn)
    assert "target needs at least" in line and "more than planner.tf_max_s = 30 s" in line
    assert _number(line, "s to reach") > 30.0


def test_start_outside_the_terrain_grid(tmp_path):
    scn = _scenario(tmp_path, [("position_m = [-2000.0, -200.0, 500.0]", "position_m = [-5000.0, -200.0, 500.0]")])
    line, _ = _run(tmp_path, "plan", scn)
    assert "initial.position_m: (-5000.0, -200.0) is outside the terrain grid" in line
    # the same check in companion/feasibility.py, for scenarios made in code (campaign draws)
    import dataclasses
    from towcable.params import load_scenario
    from companion.feasibility import check
    s = load_scenario(PARAMS / "scenarios/paper.toml")
    s = dataclasses.replace(s, initial=dataclasses.replace(s.initial, position_m=[-5000.0, -200.0, 500.0]))
    fails = check(s)
    assert [f.cause for f in fails] == ["start_outside_terrain"] and fails[0].value == pytest.approx(1800.0)


def test_fly_refuses_before_any_process_starts(tmp_path):
    scn = _scenario(tmp_path, [("position_m = [-1000.0, 0.0, 1.5]", "position_m = [-1000.0, 0.0, -20.0]")])
    line, out = _run(tmp_path, "fly", scn)
    assert "target is 20.0 m below the terrain" in line
    assert not out.exists()                                     # no output folder: nothing was started


def test_paper_scenario_is_feasible_and_the_time_bound_has_its_closed_form():
    """Heading straight at a target far ahead in calm air, the bound solves D − (L0 + r t) = V_max t:
    t = (D − L0)/(V_max + r); heading away from it, the bound is longer by at least the half turn."""
    import dataclasses
    from towcable.params import load_scenario
    from companion.feasibility import check, max_cable_m, time_lower_bound, TIME_STEP_S, turn_radius_m
    s = load_scenario(PARAMS / "scenarios/paper.toml")
    assert check(s) == []
    start, target = np.array([-3100.0, 0.0]), np.array([100.0, 0.0])
    s = dataclasses.replace(s, initial=dataclasses.replace(s.initial, position_m=[*start, 500.0], heading_deg=0.0),
                            target=dataclasses.replace(s.target, position_m=[*target, 20.0]),
                            planner=dataclasses.replace(s.planner, tf_max_s=60.0))
    D, L0, r, V = 3200.0, s.initial.cable_length_m, s.winch.rate_max_mps, s.aircraft.speed_max_mps
    t_ahead = time_lower_bound(s, max_cable_m(s))
    assert t_ahead == pytest.approx((D - L0) / (V + r), abs=TIME_STEP_S)
    behind = dataclasses.replace(s, initial=dataclasses.replace(s.initial, heading_deg=180.0))
    t_behind = time_lower_bound(behind, max_cable_m(s))
    assert t_behind >= t_ahead + math.pi * turn_radius_m(s) / V - 2 * TIME_STEP_S - 2 * turn_radius_m(s) / V
    assert t_behind > t_ahead + 2.0

