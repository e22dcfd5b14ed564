"""Air-relative limits of the planner (companion/planner/ocp.py "Air-relative limits").

* In a 9 m/s headwind and a 9 m/s tailwind (along the initial track) the plan's airspeed |v − w| stays
  within [speed_min, speed_max] at every collocation point and along the trajectory integrated from the
  planned controls (result.propagate, in the same wind) — while the same problem with the speed limits put
  on the inertial V (``speed_bounds='inertial'``) leaves them by more than 5 m/s: above the maximum in the
  headwind, below the minimum in the tailwind.  The airspeed is recomputed here from the states (eqs 7-9),
  not taken from the OCP.
* The wind is a parameter: a planner built for calm air, solved with ``wind=w``, gives a plan that is a
  trajectory of the model in w (its propagation in w lands on the target; in calm air the same controls miss
  by far), with the airspeed in w within the limits, and without building another solver.
* The load-factor limit: with load_factor_max = 1.6 (and a 1.5 g pull-out) the paper plan keeps the load
  factor n = (L + T sin α)/(m0 g) — recomputed here from the model's lift and thrust — ≤ 1.6 at every
  collocation point and when propagated, and the limit binds; with the default 2.5 the plan pulls more
  than 1.6 (so the limit is what shapes it).
* Parameter checks: a pull-out load factor above the aircraft's limit is a one-line ParamsError.
"""
import dataclasses
import math

import numpy as np
import pytest

from towcable.errors import ParamsError
from towcable.params import load_scenario
from companion.planner.planner import Planner
from companion.planner.result import collocation_points, control_at, propagate

WIND = 9.0


def _windy(sign):
    """The paper scenario in a 9 m/s head- or tailwind, without the approach from level (ocp.py): that
    keeps the paper's dive to the speed limit, the case where inertial and air-relative bounds differ."""
    s = load_scenario("params/scenarios/paper.toml")
    chi = math.radians(s.initial.heading_deg)
    w = [sign * WIND * math.cos(chi), sign * WIND * math.sin(chi), 0.0]      # + tailwind, − headwind
    return dataclasses.replace(s, wind=dataclasses.replace(s.wind, velocity_mps=w),
                               planner=dataclasses.replace(s.planner, approach_radius_m=0.0))


def _airspeed(P, Z, wind):
    i = P.model.index
    V, g, c = Z[:, i["V"]], Z[:, i["gamma"]], Z[:, i["chi"]]
    v = np.column_stack([V * np.cos(g) * np.cos(c), V * np.cos(g) * np.sin(c), V * np.sin(g)])
    return np.linalg.norm(v - np.asarray(wind), axis=1)


def _ranges(P, plan, wind):
    """(min, max) airspeed at the collocation points after the fixed first one, and along the propagation."""
    _, X, _ = collocation_points(plan)
    va_c = _airspeed(P, X[1:], wind)
    _, zs, _, _ = propagate(P.model, plan)          # the model's f: the scenario's wind
    va_p = _airspeed(P, zs[1:], wind)
    return (va_c.min(), va_c.max()), (va_p.min(), va_p.max())


@pytest.mark.parametrize("sign, side", [(-1, "max"), (+1, "min")], ids=["headwind", "tailwind"])
def test_airspeed_within_limits_in_head_and_tailwind(sign, side):
    s = _windy(sign)
    ac = s.aircraft
    w = s.wind.velocity_mps
    P = Planner(s, N=40)
    plan = P.solve()
    assert plan.success, plan.status
    (cmin, cmax), (pmin, pmax) = _ranges(P, plan, w)
    mg = s.planner.airspeed_margin_mps                 # the plan keeps this inside the limits
    assert ac.speed_min_mps + mg - 1e-3 <= cmin and cmax <= ac.speed_max_mps - mg + 1e-3
    assert ac.speed_min_mps - 0.1 <= pmin and pmax <= ac.speed_max_mps + 0.1
    tip = np.array(P.model.tip(plan.X[-1])).ravel()
    assert np.linalg.norm(tip - s.target.position_m) < 0.01
    # plan.json's air_envelope says the same, and its stall margins are those of the lift and limits
    from companion.planner.air_envelope import plan_envelope
    env = plan_envelope(P, plan)
    c = env["collocation"]
    assert c["airspeed_min_mps"]["value"] == pytest.approx(cmin, abs=1e-6)
    assert c["airspeed_max_mps"]["value"] == pytest.approx(cmax, abs=1e-6)
    assert env["propagated"]["airspeed_max_mps"]["value"] == pytest.approx(pmax, abs=1e-6)
    _, X, U = collocation_points(plan)
    assert c["load_factor_max"]["value"] == pytest.approx(_load_factor(P, s, X[1:], U[1:]).max(), rel=1e-9)
    alpha = np.degrees(X[1:, P.model.index["alpha"]])
    assert c["alpha_margin_to_stall_min_deg"]["value"] == pytest.approx(ac.alpha_stall_deg - alpha.max())
    assert c["alpha_margin_to_stall_min_deg"]["value"] >= ac.stall_margin_deg - 1e-6
    assert c["airspeed_margin_to_stall_min_mps"]["value"] > 0.0
    assert env["violations"] == []

    old = Planner(s, N=40, speed_bounds="inertial", model=P.model, terrain=P.terrain, eq=P.eq)
    plan_old = old.solve()
    assert plan_old.success, plan_old.status
    (cmin, cmax), _ = _ranges(old, plan_old, w)
    if side == "max":
        assert cmax > ac.speed_max_mps + 5.0
    else:
        assert cmin < ac.speed_min_mps - 5.0


def test_wind_is_a_parameter_of_the_solve():
    calm = load_scenario("params/scenarios/paper.toml")
    windy = _windy(-1)
    w = np.asarray(windy.wind.velocity_mps)
    P = Planner(calm, N=20)
    solvers = dict(P._solvers)
    from companion.model.equilibrium import trim
    ini = windy.initial
    from companion.model import build
    eq_w = trim(build(windy), ini.speed_mps, ini.position_m[2], ini.heading_deg, ini.position_m[:2])
    plan = P.solve(eq_w.zeta, wind=w)
    assert plan.success, plan.status
    assert P._solvers == solvers                       # the same solver objects: nothing rebuilt
    assert np.allclose(plan.wind, w)
    target = np.asarray(calm.target.position_m)

    def miss(wind):
        z = eq_w.zeta
        t = np.linspace(0.0, plan.T, 400)
        from scipy.integrate import solve_ivp
        sol = solve_ivp(lambda tt, x: np.array(P.model.f_w(x, control_at(plan, tt)[0], wind)).ravel(),
                        (0.0, plan.T), z, method="DOP853", rtol=1e-8, atol=1e-8, t_eval=t)
        return np.linalg.norm(np.array(P.model.tip(sol.y[:, -1])).ravel() - target), sol.y.T
    m_w, Z = miss(w)
    m_calm, _ = miss([0.0, 0.0, 0.0])
    assert m_w < 1.0
    assert m_calm > 50.0
    va = _airspeed(P, Z[1:], w)
    ac = calm.aircraft
    assert ac.speed_min_mps - 0.1 <= va.min() and va.max() <= ac.speed_max_mps + 0.1


def _load_factor(P, s, Z, U):
    i = P.model.index
    n = []
    for z, u in zip(Z, U):
        L, _, T = (float(v) for v in P.model.extra["lift"](z, u))
        n.append((L + T * math.sin(z[i["alpha"]])) / (s.aircraft.mass_kg * 9.80665))
    return np.array(n)


def test_load_factor_limit_holds_and_binds():
    s = load_scenario("params/scenarios/paper.toml")
    tight = dataclasses.replace(s, aircraft=dataclasses.replace(s.aircraft, load_factor_max=1.6),
                                planner=dataclasses.replace(s.planner, pullup_load_factor=1.5))
    P = Planner(tight, N=40)
    plan = P.solve()
    assert plan.success, plan.status
    _, X, U = collocation_points(plan)
    n_c = _load_factor(P, tight, X[1:], U[1:])
    ts, zs, _, _ = propagate(P.model, plan)
    n_p = _load_factor(P, tight, zs[1:], control_at(plan, ts[1:]))
    assert n_c.max() <= 1.6 + 1e-4
    assert n_p.max() <= 1.6 + 0.02
    assert n_c.max() > 1.6 - 1e-3                       # it binds
    loose = Planner(dataclasses.replace(tight, aircraft=s.aircraft), N=40, model=P.model, terrain=P.terrain, eq=P.eq)
    plan_l = loose.solve()
    assert plan_l.success, plan_l.status
    _, X, U = collocation_points(plan_l)
    assert _load_factor(loose, tight, X[1:], U[1:]).max() > 1.7


def test_pullup_above_the_load_factor_limit_is_refused(tmp_path):
    src = load_scenario("params/scenarios/paper.toml").path.read_text()
    base = load_scenario("params/scenarios/paper.toml").path.parent
    for k in ("aircraft", "cable", "payload", "terrain"):
        src = src.replace(f'{k} = "../', f'{k} = "{base.parent}/')
    src = src.replace("pullup_load_factor = 2.0", "pullup_load_factor = 3.0")
    p = tmp_path / "s.toml"
    p.write_text(src)
    with pytest.raises(ParamsError) as e:
        load_scenario(p)
    msg = str(e.value)
    assert "planner.pullup_load_factor" in msg and "load_factor_max (2.5)" in msg and "\n" not in msg


@pytest.mark.parametrize("sign, limits", [(-1, (36.0, 65.0)), (+1, (39.0, 75.0))], ids=["headwind", "tailwind"])
def test_vehicle_airspeed_limits_narrow_the_air_relative_bound(sign, limits):
    """A vehicle's AIRSPEED_MIN/MAX narrower than the aircraft's (companion/vehicle_limits.py
    ``narrow_airspeed``, solve-time bounds of the same rows) bound the airspeed in the wind, not V: in the
    9 m/s headwind the plan's airspeed reaches 65 m/s less the margin and no more (the aircraft's 75 would
    allow 73) while V stays ~9 m/s below it; in the tailwind it keeps 39 m/s plus the margin (the start's 41 m/s)."""
    from companion.vehicle_limits import narrow_airspeed
    s = _windy(sign)
    w, mg = s.wind.velocity_mps, s.planner.airspeed_margin_mps
    P = Planner(s, N=40)
    assert narrow_airspeed(type("B", (), {"pl": P})(), *limits)
    plan = P.solve()
    assert plan.success, plan.status
    (cmin, cmax), (pmin, pmax) = _ranges(P, plan, w)
    _, X, _ = collocation_points(plan)
    V = X[1:, P.model.index["V"]]
    print(f"\nairspeed {cmin:.2f}..{cmax:.2f} (propagated {pmin:.2f}..{pmax:.2f}); V {V.min():.2f}..{V.max():.2f} m/s")
    lo, hi = limits[0] + mg, limits[1] - mg
    assert lo - 1e-3 <= cmin and cmax <= hi + 1e-3
    assert limits[0] - 0.1 <= pmin and pmax <= limits[1] + 0.1
    if sign < 0:
        assert cmax > hi - 0.05 and V.max() < hi - 5.0        # binds, on the airspeed (V is below it)
    else:
        assert cmin < lo + 0.05 and V.min() > lo + 5.0
