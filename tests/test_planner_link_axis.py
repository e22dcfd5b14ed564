"""The links keep away from the x axis, where the spherical link angles of eqs (2)-(3) are singular
(ocp.py ``_link_axis``): at cos θ_j = 0 the mass matrix loses rank, the implicit dynamics M q̈ = B leave
q̈ free along φ_j, and an optimum could use that freedom (an envelope draw's first plan ran link 1 to
θ1 = 90° with φ1 jumping 80° between nodes)."""
import numpy as np
import pytest

import companion.planner.ocp as ocpmod
from towcable.params import load_scenario

S = load_scenario("paper")


def test_every_link_has_its_axis_row_with_the_stated_margin():
    from companion.model import build
    from companion.model.equilibrium import trim
    from companion.planner.terrain_adapter import load_terrain
    model = build(S)
    eq = trim(model, S.initial.speed_mps, S.initial.position_m[2], S.initial.heading_deg,
              position_xy=S.initial.position_m[:2])
    ocp, _ = ocpmod.tow_ocp(model, S, load_terrain(S), eq)
    rows = [c for c in ocp.path if "_axis" in c.name]
    assert len(rows) == model.n
    lb = np.sin(np.radians(ocpmod.LINK_AXIS_MARGIN_DEG))
    assert all(c.lb == pytest.approx(lb) and c.ub == np.inf for c in rows)
    assert 0.0 < ocpmod.LINK_AXIS_MARGIN_DEG < 45.0


def test_the_planned_link_angles_stay_within_the_bound(monkeypatch):
    """With the margin widened to 30° (|θ_j| ≤ 60°) the paper plan, whose link 1 reaches ~65° unbounded,
    keeps every collocation point inside the bound and still meets the target."""
    from companion.planner.planner import Planner
    monkeypatch.setattr(ocpmod, "LINK_AXIS_MARGIN_DEG", 30.0)
    P = Planner(S, N=20, progress=None)
    plan = P.solve()
    assert plan.success, plan.status
    ix = P.model.index
    th = np.abs(np.vstack([plan.X, plan.Xm])[:, ix["theta"]])
    print(f"max |theta| {np.degrees(th.max(0)).round(2)} deg")
    assert np.degrees(th.max()) <= 60.0 + 0.01
    assert np.degrees(th[:, 0].max()) > 59.0               # the bound is active: it shapes this plan
    tip = np.array(P.model.tip(plan.X[-1])).ravel()
    assert np.linalg.norm(tip - np.array(S.target.position_m)) < 0.05
