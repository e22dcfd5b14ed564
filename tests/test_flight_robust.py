"""Guidance that holds across the envelope (issue 12 items 1, 2, 4): the tip's floor (payload radius),
the approach from level, airspeed (not inertial speed) limits when the flight's state is clipped into
the planner's envelope, and the replan acceptance rule (companion/flight/acceptance.py).

Physics checked against physics: airspeeds by the vector triangle |V e − w| computed independently;
the judge's predicted misses against the steady tow's own closed form (a trimmed tow flown with its
trim controls keeps its tip on a straight line at the tow speed); terrain breaks against a target
placed under the tip's straight path.
"""
import math
import types

import numpy as np
import pytest


@pytest.fixture(scope="module")
def paper(paper_scenario):
    """The paper scenario (conftest's ``paper_scenario``)."""
    return paper_scenario


@pytest.fixture(scope="module")
def model(paper_model):
    """Its model (conftest's ``paper_model``, built once per session)."""
    return paper_model


# ---------------------------------------------------------------- airspeed limits (item 1)
def _airspeed(V, gamma, chi, w):
    e = np.array([math.cos(gamma) * math.cos(chi), math.cos(gamma) * math.sin(chi), math.sin(gamma)])
    return float(np.linalg.norm(V * e - np.asarray(w, float)))


@pytest.mark.parametrize("wind, V, expect", [
    ((-9.0, 0.0, 0.0), 80.0, 73.0),     # 9 m/s headwind (flying north): 80 m/s inertial is 89 m/s airspeed
    ((9.0, 0.0, 0.0), 40.0, 38.0),      # 9 m/s tailwind: 40 m/s inertial is 31 m/s airspeed
    ((0.0, 9.0, 0.0), 50.0, None),      # crosswind, inside the limits: unchanged
])
def test_clip_airspeed_moves_V_until_the_airspeed_is_inside(wind, V, expect):
    from companion.planner.backend import clip_airspeed
    Vc = clip_airspeed(V, 0.05, 0.0, np.array(wind), 38.0, 73.0)
    if expect is None:
        assert Vc == V
    else:
        assert _airspeed(Vc, 0.05, 0.0, wind) == pytest.approx(expect, abs=1e-9)


def test_clip_to_envelope_bounds_the_airspeed_in_the_wind_not_V(paper, model):
    """A tailwind flight at an inertial speed inside [speed_min, speed_max] but an airspeed below the
    minimum is moved up (the old clip kept V, since V itself was inside the inertial bounds)."""
    from companion.planner.backend import PlannerBackend
    fake = types.SimpleNamespace(model=model, eq=types.SimpleNamespace(u=[0.0, 0.5]), build_time_s=0.0,
                                 terrain=types.SimpleNamespace(svd=None), scenario=paper)
    be = PlannerBackend(paper, planner=fake)
    ix, ac, mg = model.index, paper.aircraft, paper.planner.airspeed_margin_mps
    z = np.zeros(model.nx)
    z[ix["V"]], z[ix["gamma"]], z[ix["chi"]], z[ix["l1"]] = 40.0, 0.0, 0.0, 300.0
    tail = np.array([9.0, 0.0, 0.0])
    zc = be.clip_to_envelope(z, wind=tail)
    va = _airspeed(zc[ix["V"]], 0.0, 0.0, tail)
    assert va == pytest.approx(ac.speed_min_mps + mg + 0.5, abs=1e-9)
    head = -tail
    z[ix["V"]] = ac.speed_max_mps - 5.0
    zc = be.clip_to_envelope(z, wind=head)
    assert _airspeed(zc[ix["V"]], 0.0, 0.0, head) == pytest.approx(ac.speed_max_mps - mg - 0.5, abs=1e-9)


# ---------------------------------------------------------------- the tip's floor and the approach
def test_tip_floor_is_the_payload_radius_plus_its_clearance_and_holds_at_the_target(paper):
    from companion.planner.ocp import smooth_requirement, tip_floor_m
    r = math.sqrt(paper.payload.area_m2 / math.pi)            # a sphere of that frontal area
    assert paper.payload.radius_m == pytest.approx(r)
    floor = tip_floor_m(paper)
    assert floor == pytest.approx(r + paper.target.payload_clearance_m)
    z_tol, R = paper.target.terrain_tolerance_m, paper.target.exemption_radius_m
    req = [float(smooth_requirement(z_tol, d * d, R, floor)) for d in np.linspace(0.0, 2 * R, 81)]
    assert req[0] == pytest.approx(floor)                      # at the target: the floor, not 0
    assert min(req) >= floor - 1e-12 and req[-1] == pytest.approx(z_tol)
    assert all(b >= a - 1e-12 for a, b in zip(req, req[1:]))   # rising with distance


def test_the_ocp_bounds_the_tip_sink_rate_inside_the_approach_radius(paper, model):
    """The OCP's approach row (v_tip_z + allowed(d) >= 0), evaluated on the trimmed tow put in a 5 m/s
    descent: violated with the tip over the target, satisfied 2 R_a from it (where the bound has relaxed)."""
    import casadi as ca
    from companion.model.equilibrium import trim
    from companion.planner import ocp as ocpmod
    from companion.planner.terrain_adapter import load_terrain
    eq = trim(model, paper.initial.speed_mps, paper.initial.position_m[2], paper.initial.heading_deg,
              position_xy=paper.initial.position_m[:2])
    terrain = load_terrain(paper)
    ocp, v = ocpmod.tow_ocp(model, paper, terrain, eq)
    row = [c for c in ocp.path if c.name == "tip_sink (approach)"]
    assert len(row) == 1 and row[0].lb == 0.0
    params = dict(ocp.params)
    f = ca.Function("row", [v["zeta"], params["target"]], [row[0].expr])
    ix = model.index
    z = np.array(eq.zeta, float)
    z[ix["gamma"]] = -math.asin(5.0 / z[ix["V"]])                 # the whole tow sinking at 5 m/s
    vz_tip = float(np.asarray(model.node_velocities(z))[2, model.n])
    assert vz_tip == pytest.approx(-5.0, abs=0.5)
    tip = np.asarray(model.tip(z)).ravel()
    Ra = paper.planner.approach_radius_m
    assert float(f(z, tip)) < 0                                   # over the target: too steep
    assert float(f(z, tip + np.array([2 * Ra, 0.0, 0.0]))) > 0     # 2 R_a away: allowed
    assert float(f(z, tip)) == pytest.approx(vz_tip + paper.planner.tip_vz_final_max_mps, abs=1e-9)


# ---------------------------------------------------------------- replan acceptance (item 4)
@pytest.fixture(scope="module")
def tow(paper, model):
    """The trimmed steady tow (paper start) and two plans from it: holding the trim controls, and
    paying out (l1dd = +1 m/s^2 for 4 s, then braking), which drops the tip below the straight path."""
    from companion.flight.plan_table import PlanTable
    from companion.model.equilibrium import trim
    eq = trim(model, paper.initial.speed_mps, paper.initial.position_m[2], paper.initial.heading_deg,
              position_xy=paper.initial.position_m[:2])
    t = np.arange(0.0, 10.0 + 1e-9, 0.05)
    U = np.tile(np.asarray(eq.u, float), (len(t), 1))
    steady = PlanTable(t, np.tile(eq.zeta, (len(t), 1)), U.copy())
    U2 = U.copy()
    U2[(t < 4.0), 0] = 1.0
    U2[(t >= 4.0) & (t < 8.0), 0] = -1.0
    payout = PlanTable(t, np.tile(eq.zeta, (len(t), 1)), U2)
    return eq, steady, payout


def test_the_judge_predicts_the_steady_tows_miss_in_closed_form(paper, model, tow):
    """Flown with its trim controls the tow is steady: its tip moves on a straight line at the tow
    speed, so an aim 3 m beside that line 5 s ahead is missed by 3 m (the closed form), and the
    paying-out plan (tip lower by metres) by more."""
    from companion.flight.acceptance import ReplanJudge
    from companion.terrain import SVDTerrain
    eq, steady, payout = tow
    judge = ReplanJudge(model, paper, SVDTerrain.from_asc(paper.terrain_path))
    tip0 = np.asarray(model.tip(eq.zeta)).ravel()
    ix = model.index
    chi, V = eq.zeta[ix["chi"]], eq.zeta[ix["V"]]
    ahead = tip0 + 5.0 * V * np.array([math.cos(chi), math.sin(chi), 0.0])
    side = np.array([-math.sin(chi), math.cos(chi), 0.0])
    aim = ahead + 3.0 * side
    _, Z, _ = judge.fly(eq.zeta, 0.0, steady)
    assert judge.miss(Z, aim) == pytest.approx(3.0, abs=0.05)
    v = judge.judge(eq.zeta, 0.0, steady, payout, aim, np.zeros(3))
    assert v["accepted"] and v["reason"] == "accepted"
    assert v["miss_pred_old_m"] > v["miss_pred_new_m"] + 1.0
    w = judge.judge(eq.zeta, 0.0, payout, steady, aim, np.zeros(3))
    assert not w["accepted"] and w["reason"] == "worse_miss"


def test_the_judge_rejects_a_replan_that_puts_the_payload_on_the_ground(paper, model, tow):
    """The same steady plan, with a tip offset that puts the true tip 0.5 m above the terrain (under
    the payload's radius + clearance): rejected for the terrain, whatever its miss."""
    from companion.flight.acceptance import ReplanJudge
    from companion.planner.ocp import tip_floor_m
    from companion.terrain import SVDTerrain
    eq, steady, _ = tow
    ter = SVDTerrain.from_asc(paper.terrain_path)
    judge = ReplanJudge(model, paper, ter)
    tip0 = np.asarray(model.tip(eq.zeta)).ravel()
    agl0 = tip0[2] - float(ter.height(tip0[0], tip0[1]))
    offset = np.array([0.0, 0.0, 0.5 - agl0])
    t, Z, U = judge.fly(eq.zeta, 0.0, steady)
    kinds = [k for k, _ in judge.limits(t, Z, U, offset)]
    assert "limit_terrain_tip" in kinds and 0.5 < tip_floor_m(paper)
    assert not any(k.startswith("limit_air") or k == "limit_load_factor" for k in kinds)   # the trim is inside
    v = judge.judge(eq.zeta, 0.0, steady, steady, tip0, offset)
    assert not v["accepted"] and v["reason"] == "limit_terrain_tip"
    assert judge.limits(t, Z, U, np.zeros(3)) == []             # the tow itself hangs clear


# ---------------------------------------------------------------- in-flight monitoring (item 1)
def test_the_envelope_monitor_sees_a_slow_airspeed_and_a_low_tip(paper, model, tow):
    """The monitor on estimates: the steady tow's airspeed is its speed (no wind in the paper); flown
    at 30 m/s (under the 36 m/s minimum) for 1 s it records ~1 s beyond the limit; the tip's height
    above its floor is the tip's height above the terrain less radius + payload_clearance_m."""
    from companion.flight.faults import EnvelopeMonitor
    from companion.planner.ocp import tip_floor_m
    from companion.terrain import SVDTerrain
    eq, _, _ = tow
    ter = SVDTerrain.from_asc(paper.terrain_path)
    mon = EnvelopeMonitor(model, paper, ter, dt_s=0.1)
    ix = model.index
    nodes = np.asarray(model.nodes(eq.zeta))
    est = types.SimpleNamespace(zeta=np.array(eq.zeta, float), nodes=nodes, tip=nodes[:, -1])
    mon.update(0.0, est, eq.u)
    ext = mon.summary()["extremes"]
    assert ext["airspeed_min_mps"]["value"] == pytest.approx(eq.zeta[ix["V"]], abs=1e-6)
    agl = nodes[2, -1] - float(ter.height(nodes[0, -1], nodes[1, -1]))
    assert ext["tip_above_floor_min_m"]["value"] == pytest.approx(agl - tip_floor_m(paper), abs=1e-6)
    slow = types.SimpleNamespace(zeta=est.zeta.copy(), nodes=nodes, tip=nodes[:, -1])
    slow.zeta[ix["V"]] = 30.0
    for k in range(1, 11):
        mon.update(0.1 * k, slow, eq.u)
    s = mon.summary()
    assert s["extremes"]["airspeed_min_mps"]["value"] == pytest.approx(30.0, abs=1e-6)
    assert s["seconds_beyond_limit"]["airspeed_min_mps"] == pytest.approx(1.0, abs=1e-9)
    assert "airspeed_max_mps" not in s["seconds_beyond_limit"]


def test_the_record_counts_replans_by_reason_and_the_plans_air_envelope():
    from companion.flight.record import FlightRecord
    from companion.report import record_summary
    rec = FlightRecord(target=[0.0, 0.0, 1.5])
    air = lambda lo, hi, n: {"airspeed_min_mps": lo, "airspeed_max_mps": hi, "load_factor_max": n}
    rec.replans = [{"first": True, "accepted": True, "t_launch": 0.0, "plan_air": air(40.0, 70.0, 1.5)},
                   {"t_launch": 1.0, "accepted": True, "reason": "accepted", "plan_air": air(38.0, 60.0, 1.2)},
                   {"t_launch": 2.0, "accepted": False, "reason": "worse_miss", "plan_air": air(30.0, 80.0, 3.0)},
                   {"t_launch": 3.0, "accepted": False, "reason": "limit_terrain_tip"},
                   {"t_launch": 4.0, "accepted": False, "reason": "worse_miss"}]
    s = record_summary(rec)
    assert s["replan_reasons"] == {"accepted": 1, "worse_miss": 2, "limit_terrain_tip": 1}
    assert s["plan_air"] == air(38.0, 70.0, 1.5)          # the rejected plan's envelope is not flown


@pytest.mark.parametrize("verdict, installed", [("accepted", True), ("worse_miss", False),
                                                ("limit_terrain_tip", False)])
def test_the_replanner_installs_only_what_the_judge_accepts(paper, model, tow, verdict, installed):
    """Replanner._replan with the real Schedule: a successful solve the judge rejects is not installed
    (the installed plan flies on), and every launch records its reason and predicted misses."""
    from companion.flight.record import FlightRecord
    from companion.flight.replanner import Replanner
    from companion.flight.schedule import Schedule
    eq, steady, payout = tow
    sch = Schedule()
    sch.install(0.0, steady)
    new = payout

    class Planner:
        def predict(self, z, t0, t1, plan):
            return np.array(z, float)

        def solve(self, *a, **k):
            return new

    class Judge:
        def judge(self, *a):
            return {"accepted": verdict == "accepted", "reason": verdict, "miss_pred_new_m": 1.0,
                    "miss_pred_old_m": 2.0, "limits": [] if verdict != "limit_terrain_tip" else ["tip 0.2 m"],
                    "air": {"airspeed_min_mps": 40.0, "airspeed_max_mps": 60.0, "load_factor_max": 1.3}}

    est = types.SimpleNamespace(t=0.5, zeta=np.array(eq.zeta, float), zeta_model=None, tip_bias=None,
                                index=model.index, wind=None)     # the estimator's wind (None: the scenario's)
    rec = FlightRecord(target=list(paper.target.position_m))
    rp = Replanner(Planner(), sch, est, types.SimpleNamespace(t_sim=0.5), rec, paper.companion,
                   paper.target.position_m, lambda: True, None, judge=Judge())
    rp._replan(0.5, est, 1.0)
    e = rec.replans[-1]
    assert e["reason"] == verdict and e["accepted"] is installed
    assert e["miss_pred_new_m"] == 1.0 and e["miss_pred_old_m"] == 2.0
    assert (sch.active(2.0) is new) is installed
    assert (rec.plans == [new]) is installed


@pytest.mark.parametrize("mode, newest_w, expect", [
    ("newest", 1.0, "cut"),             # the newest re-solve, cut at its cap: its iterate is the warm start
    ("newest", float("nan"), "flown"),  # a non-finite iterate is not a start: the plan being flown
    ("installed", 1.0, "flown"),        # the previous rule: always the plan being flown
])
def test_a_replan_starts_from_the_newest_iterate_or_the_flown_plan(paper, model, tow, mode, newest_w, expect):
    """Replanner._replan twice (``[companion] replan_warm``): the first re-solve fails at its iteration cap,
    and the second is warm-started from that failed result's iterate ('newest', a finite primal reaching
    past the launch) or from the plan being flown ('installed'); the failed one is never installed."""
    import dataclasses
    from companion.flight.plan_table import PlanTable
    from companion.flight.record import FlightRecord
    from companion.flight.replanner import Replanner
    from companion.flight.schedule import Schedule
    eq, steady, _ = tow
    sch = Schedule()
    sch.install(0.0, steady)
    cut = PlanTable(steady.t, steady.Z, steady.U, success=False, iterations=30,
                    status="Maximum_Iterations_Exceeded", raw=types.SimpleNamespace(w=np.full(4, newest_w), T=5.0))
    seen = []

    class Planner:
        def predict(self, z, t0, t1, plan):
            return np.array(z, float)

        def solve(self, zeta0, t0, warm, *a, **k):
            seen.append(warm)
            return cut

    est = types.SimpleNamespace(t=0.5, zeta=np.array(eq.zeta, float), zeta_model=None, tip_bias=None,
                                index=model.index, wind=None)
    rec = FlightRecord(target=list(paper.target.position_m))
    cfg = dataclasses.replace(paper.companion, replan_warm=mode)
    rp = Replanner(Planner(), sch, est, types.SimpleNamespace(t_sim=0.5), rec, cfg, paper.target.position_m,
                   lambda: True, None)
    rp._replan(0.5, est, 1.0)
    rp._replan(1.0, est, 1.5)
    assert seen[0] is steady
    assert seen[1] is (cut if expect == "cut" else steady)
    assert sch.active(2.0) is steady and [e["reason"] for e in rec.replans] == ["failed", "failed"]
