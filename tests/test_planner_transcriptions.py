"""The planner over both transcriptions: Hermite–Simpson for IPOPT (hermite_simpson.py) and its stage-wise
rewrite for fatrop (fatrop_hs.py).

* Defects: for the same (arbitrary, non-optimal) trajectory the fatrop gap-closing rows are the exact
  linear combinations of the Hermite–Simpson defects that the rewrite implies.  With S the Simpson defect
  and H the Hermite defect of an interval (scaled states), and d_k = f(x_k, u_k) at the nodes:
      x-gap  x_{k+1} − x̂_{k+1},  x̂_{k+1} = 5x_k + h(d_k + 2 f_m) − 4x_m        =  3 S + 4 H
      d-gap  d_{k+1} − d_k − (4(x_k + x̂_{k+1}) − 8x_m)/h                     =  (12 S + 24 H) / h
  (solve H for f_{k+1} and substitute into S; the d-gap uses fatrop's x̂_{k+1}).  The path rows of the
  two are the same values.
* Optimum: on the paper scenario with N = 10 both solvers reach the same plan (t_f within 0.05 s, cost
  within 0.2 %, tip on the target, the same final state within tolerance).
* A failure names its binding constraint by the OCP's names in both (target 20 m under the ground).
"""
import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from towcable.params import load_scenario
from companion.planner import guess
from companion.planner.planner import Planner


@pytest.fixture(scope="module")
def pair():
    s = load_scenario("params/scenarios/paper.toml")
    hs = Planner(s, N=10, solver="ipopt", implicit=False, guess="turning")
    fa = Planner(s, N=10, solver="fatrop", guess="turning", model=hs.model, terrain=hs.terrain, eq=hs.eq)
    return s, hs, fa


def test_fatrop_gaps_are_the_hermite_simpson_defects(pair):
    s, hs, fa = pair
    N, nx = hs.N, hs.tr.L.nx
    w_hs, T = guess.turning(hs, hs.eq.zeta, np.asarray(s.target.position_m), +1, math.radians(30.0))
    u = hs.tr.unpack(w_hs)
    w_fa = fa.tr.pack(T, u["X"], u["U"], u["Z"], u["Xm"], u["Um"], u["Zm"])
    p = hs.p_default
    g_hs = np.array(ca.Function("g", [hs.nlp["x"], hs.nlp["p"]], [hs.nlp["g"]])(w_hs, p)).ravel()
    g_fa = np.array(ca.Function("g", [fa.nlp["x"], fa.nlp["p"]], [fa.nlp["g"]])(w_fa, fa.tr.p_value(p, hs.eq.zeta))).ravel()
    S = g_hs[:N * nx].reshape(N, nx)
    H = g_hs[N * nx:2 * N * nx].reshape(N, nx)
    assert np.abs(S).max() > 1e-2 and np.abs(H).max() > 1e-2          # a trajectory that is not a solution
    names = fa.tr.g_names
    h = T / N
    for k in range(N):
        rows = [i for i, n in enumerate(names) if n.startswith("gap[") and n.endswith(f" k={k}")]
        assert len(rows) == fa.tr.ns
        gap = g_fa[rows]
        assert np.allclose(gap[:nx], 3 * S[k] + 4 * H[k], rtol=1e-9, atol=1e-9)
        assert np.allclose(gap[nx:2 * nx], (12 * S[k] + 24 * H[k]) / h, rtol=1e-9, atol=1e-8)
        assert np.allclose(gap[2 * nx:], 0.0)                          # controls and T carried over
    # d_k = f(x_k, u_k) rows vanish (the guess packs d as f), and the path rows agree value by value
    assert np.abs(g_fa[[i for i, n in enumerate(names) if n.startswith("d=f[")]]).max() < 1e-12
    for c in hs.ocp.path[:3]:
        for pt in ("k=3", "k=3+1/2", f"k={N}"):
            a = g_hs[hs.tr.g_names.index(f"{c.name} {pt}")]
            b = g_fa[names.index(f"{c.name} {pt}")]
            assert a == pytest.approx(b, rel=1e-12, abs=1e-12)


def test_both_transcriptions_reach_the_same_optimum(pair):
    s, hs, fa = pair
    a, b = hs.solve(), fa.solve()
    assert a.success and b.success, (a.status, b.status)
    assert b.T == pytest.approx(a.T, abs=0.05)
    assert b.cost == pytest.approx(a.cost, rel=2e-3)
    target = np.asarray(s.target.position_m)
    for P, pl in ((hs, a), (fa, b)):
        assert np.linalg.norm(np.array(P.model.tip(pl.X[-1])).ravel() - target) < 0.01
    i = hs.model.index
    # the final state on a flat cost (costs within 2e-3, t_f within 0.05 s): since the planner's margins and
    # approach bound (2026-12-16) the two layouts' IPOPT paths end 0.08 m/s and 0.9 m apart in V and z
    for k, tol in (("V", 0.15), ("z", 1.5), ("l1", 0.5), ("gamma", 1e-3)):
        assert b.X[-1, i[k]] == pytest.approx(a.X[-1, i[k]], abs=tol), k


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_failure_names_the_binding_constraint(pair, solver):
    s, hs, _ = pair
    bad = dataclasses.replace(s, target=dataclasses.replace(s.target, position_m=[-1000.0, 0.0, -20.0]),
                              planner=dataclasses.replace(s.planner, max_iter=60))
    P = Planner(bad, N=10, solver=solver, implicit=False, guess="descent", model=hs.model, terrain=hs.terrain, eq=hs.eq)
    plan = P.solve()
    assert not plan.success
    fams = [b["constraint"] for b in plan.binding]
    assert fams and fams[0] in ("clearance_tip (eq 38)", "tip_z(tf)=target (eq 36)")
    top = plan.binding[0]
    assert top["unit"] == "m" and top["violation"] > 1.0 and top["t_s"] == pytest.approx(plan.T)
