"""The campaign's derived geometry keys (companion/campaign/scenario_writer.py) and the envelope spec.

Each derived key is rendered into a run scenario, read back through the params loader, and its geometry
is measured here with formulas of this file (bearings by atan2, offsets by projection onto the target line
and its normal, heights above the terrain from the sim's own truth terrain, sim/ground.py), not with the
writer's helpers.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from companion.campaign.executor import plan_runs
from companion.campaign.scenario_writer import render_run, write_files
from companion.campaign.spec import load_spec
from sim.ground import Ground
from towcable.params import ParamsError, load_scenario
from towcable.terrain_io import read_asc

from campaign_harness import render, uniform, write_spec

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "params" / "scenarios" / "paper.toml"
ENVELOPE = REPO / "params" / "campaigns" / "envelope.toml"


def _spec(tmp_path, dispersions: str, fly: str = ""):
    return write_spec(tmp_path, f"{fly}\n{dispersions}", name="g", scenario=PAPER, seed=11)


_uniform = uniform


def _render(tmp_path, spec, i):
    v, d = render(tmp_path, spec, i)
    return v, load_scenario(d / "scenario.toml")


def _angle_diff(a, b):
    return (a - b + 180.0) % 360.0 - 180.0


def _truth_height(s):
    return Ground(read_asc(s.terrain_path)).height_up


def test_target_offsets_along_and_across_the_base_line_follow_the_terrain(tmp_path):
    spec = _spec(tmp_path, _uniform("a", "target.along_m", -500, 800) + _uniform("c", "target.across_m", -500, 500))
    base = spec.base
    S0, T0 = np.array(base.initial.position_m[:2]), np.array(base.target.position_m[:2])
    u = (T0 - S0) / np.linalg.norm(T0 - S0)
    h = _truth_height(base)
    agl0 = base.target.position_m[2] - h(*T0)
    for i in range(6):
        v, s = _render(tmp_path, spec, i)
        T = np.array(s.target.position_m[:2])
        assert np.dot(T - T0, u) == pytest.approx(v["a"], abs=1e-9)
        # right of the line (seen from the start) is positive: 2-D cross product u x (T - T0)
        assert u[0] * (T - T0)[1] - u[1] * (T - T0)[0] == pytest.approx(v["c"], abs=1e-9)
        assert s.target.position_m[2] - h(*T) == pytest.approx(agl0, abs=1e-9)      # on the truth terrain
        assert s.initial == base.initial
    # the paper's line bears 11.3 deg: a target to the right lies East of the line
    v = {"a": 0.0, "c": 300.0}
    d = tmp_path / "right"
    write_files(d, render_run(spec, 0, v))
    s = load_scenario(d / "scenario.toml")
    assert s.target.position_m[1] > T0[1] + 250 and s.target.position_m[0] < T0[0]


def test_target_height_above_terrain(tmp_path):
    spec = _spec(tmp_path, _uniform("c", "target.across_m", -400, 400) + _uniform("h", "target.height_agl_m", 0.5, 30))
    g = read_asc(spec.base.terrain_path)
    h = _truth_height(spec.base)
    for i in range(6):
        v, s = _render(tmp_path, spec, i)
        x, y, z = s.target.position_m
        assert z - h(x, y) == pytest.approx(v["h"], abs=1e-9)
        # the truth terrain passes through the grid: within the heights of the cell around (x, y)
        ix, iy = np.searchsorted(g.x_m, x) - 1, np.searchsorted(g.y_m, y) - 1
        cell = g.h_m[ix:ix + 2, iy:iy + 2]
        spread = np.ptp(g.h_m[max(ix - 1, 0):ix + 3, max(iy - 1, 0):iy + 3])
        slack = 0.25 * spread + 0.01                 # a cubic spline's overshoot
        assert cell.min() - slack <= z - v["h"] <= cell.max() + slack


def test_heading_offset_from_the_runs_own_bearing(tmp_path):
    # the start moved East and the target moved across: the offset is from the bearing of THIS run's start
    # to THIS run's target
    spec = _spec(tmp_path, _uniform("d", "initial.heading_offset_deg", -120, 120)
                 + _uniform("e", "initial.position_m[1]", -300, 300, how="add")
                 + _uniform("c", "target.across_m", -500, 500))
    for i in range(6):
        v, s = _render(tmp_path, spec, i)
        S, T = s.initial.position_m, s.target.position_m
        assert S[1] == pytest.approx(spec.base.initial.position_m[1] + v["e"])
        brg = math.degrees(math.atan2(T[1] - S[1], T[0] - S[0]))
        assert _angle_diff(s.initial.heading_deg, brg) == pytest.approx(v["d"], abs=1e-9)
        assert -180.0 < s.initial.heading_deg <= 180.0


def test_heading_offset_add_is_relative_to_the_base_offset(tmp_path):
    spec = _spec(tmp_path, _uniform("d", "initial.heading_offset_deg", 90, 91, how="add"))
    b = spec.base
    base_off = _angle_diff(b.initial.heading_deg, math.degrees(math.atan2(
        b.target.position_m[1] - b.initial.position_m[1], b.target.position_m[0] - b.initial.position_m[0])))
    v, s = _render(tmp_path, spec, 0)
    brg = math.degrees(math.atan2(s.target.position_m[1] - s.initial.position_m[1],
                                  s.target.position_m[0] - s.initial.position_m[0]))
    assert _angle_diff(s.initial.heading_deg, brg) == pytest.approx(base_off + v["d"], abs=1e-9)
    assert s.initial.heading_deg == pytest.approx(b.initial.heading_deg + v["d"], abs=1e-9)


def test_cable_length_split_as_the_base_with_the_winch_window_around_the_start(tmp_path):
    spec = _spec(tmp_path, _uniform("L", "cable.length_m", 150, 2000))
    b = spec.base
    for i in range(6):
        v, s = _render(tmp_path, spec, i)
        links = np.array(s.initial.link_lengths_m)
        assert links.sum() == pytest.approx(v["L"], rel=1e-12)
        assert links / links.sum() == pytest.approx(np.array(b.initial.link_lengths_m) / b.initial.cable_length_m)
        l1, w = links[0], s.winch
        assert w.length_min_m < l1 < w.length_max_m
        # the window keeps its proportions to the start length
        assert (w.length_min_m / l1, w.length_max_m / l1) == pytest.approx(
            (b.winch.length_min_m / b.initial.link_lengths_m[0], b.winch.length_max_m / b.initial.link_lengths_m[0]))


def test_altitude_and_airspeed_in_the_wind(tmp_path):
    spec = _spec(tmp_path, _uniform("z", "initial.altitude_m", 350, 700) + _uniform("A", "initial.airspeed_mps", 45, 60)
                 + _uniform("ws", "wind.speed_mps", 0, 10) + _uniform("wf", "wind.from_deg", 0, 360)
                 + _uniform("d", "initial.heading_offset_deg", -120, 120))
    speeds = []
    for i in range(8):
        v, s = _render(tmp_path, spec, i)
        assert s.initial.position_m[2] == v["z"] and s.initial.position_m[:2] == spec.base.initial.position_m[:2]
        chi = math.radians(s.initial.heading_deg)
        ground = s.initial.speed_mps * np.array([math.cos(chi), math.sin(chi), 0.0])
        air = ground - np.array(s.wind.velocity_mps)         # velocity relative to the air
        assert np.linalg.norm(air) == pytest.approx(v["A"], abs=1e-9)
        speeds.append(s.initial.speed_mps - v["A"])
    assert max(np.abs(speeds)) > 2.0          # the wind made the ground speed differ from the airspeed


def test_airspeed_below_the_crosswind_is_an_invalid_draw(tmp_path):
    spec = _spec(tmp_path, '[dispersions.A]\nparam = "initial.airspeed_mps"\ndist = "constant"\nvalue = 5.0\n'
                           '[dispersions.ws]\nparam = "wind.speed_mps"\ndist = "constant"\nvalue = 9.0\n'
                           '[dispersions.wf]\nparam = "wind.from_deg"\ndist = "constant"\nvalue = 100.0\n')
    with pytest.raises(ParamsError, match="airspeed 5 m/s cannot be flown"):
        render_run(spec, 0, {"A": 5.0, "ws": 9.0, "wf": 100.0})
    table, tasks, done = plan_runs(spec, tmp_path / "out")
    assert not tasks and all(r["status"] == "invalid" and "cannot be flown" in r["reason"] for r in done.values())


@pytest.mark.parametrize("derived,concrete", [
    ("target.along_m", "target.position_m[0]"), ("target.across_m", "target.position_m[2]"),
    ("target.height_agl_m", "target.position_m[2]"), ("initial.heading_offset_deg", "initial.heading_deg"),
    ("initial.altitude_m", "initial.position_m[2]"), ("initial.airspeed_mps", "initial.speed_mps"),
    ("cable.length_m", "initial.link_lengths_m[1]"), ("cable.length_m", "winch.length_max_m"),
])
def test_a_derived_key_owns_what_it_writes(tmp_path, derived, concrete):
    text = (f'[dispersions.a]\nparam = "{derived}"\ndist = "constant"\nvalue = 1.0\n'
            f'[dispersions.b]\nparam = "{concrete}"\ndist = "constant"\nvalue = 2.0\n')
    with pytest.raises(ParamsError) as ei:
        _spec(tmp_path, text)
    msg = str(ei.value)
    assert "\n" not in msg and ": dispersions.b.param: " in msg and derived in msg


def test_derived_and_plain_keys_that_do_not_overlap_combine(tmp_path):
    _spec(tmp_path, _uniform("a", "target.along_m", 0, 1) + _uniform("n", "initial.position_m[0]", 0, 1, how="add")
          + _uniform("h", "target.height_agl_m", 1, 2))


def test_envelope_spec_ranges_and_every_draw_flies_on_the_grid(tmp_path):
    spec = load_spec(ENVELOPE)
    assert spec.runs >= 100 and spec.fly.compare_open_loop and not spec.fly.open_loop
    want = {"initial.heading_offset_deg": (-120, 120), "target.across_m": (-500, 500), "target.along_m": (-500, 800),
            "payload.mass_kg": (80, 250), "cable.length_m": (400, 900), "initial.altitude_m": (350, 700),
            "initial.airspeed_mps": (45, 60), "wind.speed_mps": (0, 10), "wind.from_deg": (0, 360),
            "wind.turbulence_intensity": (0, 0.15), "sim.telemetry_latency_s": (0, 0.04)}
    by_param = {d.param: d for d in spec.dispersions.values()}
    for p, (lo, hi) in want.items():
        assert by_param[p].dist.support() == (lo, hi) and by_param[p].how == "set", p
    for p in ("sim.noise_position_m", "sim.noise_velocity_mps", "sim.noise_attitude_deg", "sim.noise_seed"):
        assert p in by_param
    assert by_param["planner.tf_max_s"].dist.params["value"] > spec.base.planner.tf_max_s
    table, tasks, done = plan_runs(spec, tmp_path / "out")
    assert not done, [r["reason"] for r in done.values()]        # every draw is a valid scenario
    g = read_asc(spec.base.terrain_path)
    offs = []
    for t in tasks:
        x, y, _ = t["target"]
        assert g.x_m[0] <= x <= g.x_m[-1] and g.y_m[0] <= y <= g.y_m[-1]
        offs.append(t["geometry"]["heading_offset_deg"])
    assert min(offs) < -100 and max(offs) > 100
