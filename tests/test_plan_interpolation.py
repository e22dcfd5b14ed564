"""The plan's interpolation (companion/planner/result.py) at a link through θ_j = 90°.

Link j's unit vector (sin θ, cos θ sin φ, cos θ cos φ) (companion/model/cable.py) loses φ_j there: the mass
matrix M of eq. (25) is singular and the explicit ζ̇ = f(ζ, u) = g(ζ, u, M⁻¹B) is unbounded, while the
implicit transcription's q̈ (M q̈ = B, any solution) and its slopes g(ζ, u, q̈) stay finite.  The node
slopes of the Hermite interpolation (the shift of a warm start, companion/planner/warm.py, and the flown
PlanTable) must be the collocation's own.  Checked against physics: away from the singularity the slopes
from q̈ equal the explicit f (two formulations of eq. 30); at it, the slopes and the interpolated link
angle stay physical (rad/s, not ~1e15).
"""
from types import SimpleNamespace

import numpy as np
import pytest

from companion.model import build
from companion.model.equilibrium import trim
from companion.planner.result import node_slopes, state_at
from towcable.params import load_scenario


@pytest.fixture(scope="module")
def model_eq():
    m = build(load_scenario("params/scenarios/paper.toml"))
    return m, trim(m, 50.0, 500.0, 10.0, (-2000.0, -200.0))


def _plan(m, X, U, wind, h):
    """A two-node plan whose q̈ solve M q̈ = B (least squares: M may be singular)."""
    Z = np.array([np.linalg.lstsq(np.array(m.mass_matrix(x, u)), np.array(m.rhs_w(x, u, wind)).ravel(),
                                  rcond=1e-12)[0] for x, u in zip(X, U)])
    return SimpleNamespace(X=np.array(X), U=np.array(U), Z=Z, T=h, wind=np.asarray(wind, float))


def test_slopes_from_qdd_equal_the_explicit_dynamics(model_eq):
    m, eq = model_eq
    wind = np.array([3.0, -2.0, 0.0])
    x1 = np.array(eq.zeta, float)
    x1[m.index["theta"][0]] += 0.2
    plan = _plan(m, [eq.zeta, x1], [eq.u, eq.u], wind, 2.0)
    F = node_slopes(m, plan)
    f = np.array([np.array(m.f_w(x, u, wind)).ravel() for x, u in zip(plan.X, plan.U)])
    assert np.allclose(F, f, rtol=1e-7, atol=1e-9)


def test_interpolation_stays_bounded_through_a_vertical_link_angle(model_eq):
    m, eq = model_eq
    wind = np.zeros(3)
    ix = m.index
    X = np.array([eq.zeta, eq.zeta], float)
    X[:, ix["theta"][0]] = np.pi / 2                   # link 1 along x: φ1 undefined, M singular
    X[1, ix["phi"][0]] += 0.05
    U = np.array([eq.u, eq.u], float)
    assert np.linalg.cond(np.array(m.mass_matrix(X[0], U[0]))) > 1e12
    h = 6.0
    plan = _plan(m, X, U, wind, h)
    F = node_slopes(m, plan)
    assert np.all(np.isfinite(F))
    Zt = state_at(m, plan, np.linspace(0.0, h, 13))
    assert np.all(np.isfinite(Zt))
    # φ1 and its rate physical: the explicit f gives ~1e15 rad/s here, the interpolated φ1 thousands of rad
    assert np.all(np.abs(F[:, ix["phidot"][0]]) < 10.0)
    assert np.all(np.abs(Zt[:, ix["phi"][0]] - X[0, ix["phi"][0]]) < 1.0)
