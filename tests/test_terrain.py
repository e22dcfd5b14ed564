"""SVD terrain interpolation (companion/terrain.py; paper §3 eq. 38, Long & Long 2001).

Each test compares against something independent of the code under test: the grid data itself,
an analytic surface, the truncation error of a plain numpy SVD, finite differences, or the
convergence order of cubic splines.
"""
from __future__ import annotations

import filecmp
import importlib.util
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from companion.terrain import SVDTerrain
from towcable.terrain_io import TerrainGrid

ROOT = Path(__file__).resolve().parent.parent
PAPER_ASC = ROOT / "params" / "terrain" / "paper_ridge.asc"


def grid_of(f, x, y):
    X, Y = np.meshgrid(x, y, indexing="ij")
    return TerrainGrid(x_m=x, y_m=y, h_m=f(X, Y))


def hilly(X, Y):
    """A few oblique waves and a bump: not separable, moderately low rank."""
    return (3 * np.sin((X * 0.8 + Y * 0.6) / 150.0) + 2 * np.cos((X * 0.3 - Y * 0.95) / 90.0 + 1.0)
            + 12 * np.exp(-(((X - 200) / 120.0) ** 2 + ((Y + 100) / 200.0) ** 2)))


X_AX = np.arange(0.0, 1000.0 + 1e-9, 25.0)     # 41 rows (North)
Y_AX = np.arange(-500.0, 300.0 + 1e-9, 25.0)   # 33 columns (East)


@pytest.fixture(scope="module")
def paper():
    return SVDTerrain.from_asc(PAPER_ASC)


def test_exact_at_nodes_full_rank():
    rng = np.random.default_rng(3)
    g = TerrainGrid(x_m=X_AX, y_m=Y_AX, h_m=rng.normal(0.0, 5.0, (len(X_AX), len(Y_AX))))  # full rank data
    t = SVDTerrain(g, tol_m=0.0)
    assert t.rank == min(g.h_m.shape)
    X, Y = np.meshgrid(X_AX, Y_AX, indexing="ij")
    assert np.max(np.abs(t.height(X, Y) - g.h_m)) < 1e-9
    assert t.node_error_m < 1e-9


def test_truncated_meets_tolerance_and_rank_is_minimal():
    g = grid_of(hilly, X_AX, Y_AX)
    tol = 0.05
    t = SVDTerrain(g, tol_m=tol)
    X, Y = np.meshgrid(X_AX, Y_AX, indexing="ij")
    err = np.max(np.abs(t.height(X, Y) - g.h_m))   # the spline surface evaluated at the nodes
    assert 1 < t.rank < min(g.h_m.shape)
    assert err <= tol + 1e-12
    assert abs(err - t.node_error_m) < 1e-9
    fewer = SVDTerrain(g, rank=t.rank - 1)
    assert np.max(np.abs(fewer.height(X, Y) - g.h_m)) > tol
    # and by an independent truncated SVD (Eckart-Young rank r-1 approximation)
    U, s, Vt = np.linalg.svd(g.h_m)
    r = t.rank - 1
    assert np.max(np.abs(g.h_m - (U[:, :r] * s[:r]) @ Vt[:r])) > tol


def test_separable_surface_is_rank_one():
    g = grid_of(lambda X, Y: (2 + np.sin(X / 170.0)) * np.exp(-(Y / 300.0) ** 2), X_AX, Y_AX)
    t = SVDTerrain(g, tol_m=1e-9)
    assert t.rank == 1
    assert t.singular_values[1] < 1e-10 * t.singular_values[0]
    # between the nodes h equals the product of two 1-D cubic splines: compare with scipy's
    from scipy.interpolate import make_interp_spline
    fx = make_interp_spline(X_AX, 2 + np.sin(X_AX / 170.0), k=3)
    gy = make_interp_spline(Y_AX, np.exp(-(Y_AX / 300.0) ** 2), k=3)
    xs, ys = np.linspace(0, 1000, 37), np.linspace(-500, 300, 29)
    Xs, Ys = np.meshgrid(xs, ys, indexing="ij")
    assert np.max(np.abs(t.height(Xs, Ys) - fx(Xs) * gy(Ys))) < 1e-9


def test_interpolation_converges_at_fourth_order():
    def f(X, Y):
        return np.sin(1.3 * X + 0.4) * np.cos(0.7 * Y) + np.exp(-((X - 0.3) ** 2 + 2 * (Y + 0.2) ** 2))

    rng = np.random.default_rng(1)
    xe, ye = rng.uniform(-2, 2, 4000), rng.uniform(-2, 2, 4000)
    errs = []
    for n in (10, 20, 40, 80):
        ax = np.linspace(-2, 2, n + 1)
        t = SVDTerrain(grid_of(f, ax, ax), tol_m=0.0)
        errs.append(np.max(np.abs(t.height(xe, ye) - f(xe, ye))))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    print("max errors", errs, "orders", orders)
    assert np.all(orders[1:] >= 3.5), orders


def test_casadi_matches_numpy_and_finite_differences():
    t = SVDTerrain(grid_of(hilly, X_AX, Y_AX), tol_m=0.01)
    rng = np.random.default_rng(2)
    xs = np.r_[rng.uniform(0, 1000, 300), X_AX[[0, -1]], 500.0, 0.0]
    ys = np.r_[rng.uniform(-500, 300, 300), -100.0, 0.0, Y_AX[[0, -1]]]
    f = t.casadi_function()
    h_ca = np.array(f.map(len(xs))(xs, ys)).ravel()
    assert np.max(np.abs(h_ca - t.height(xs, ys))) < 1e-9

    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    h = t.height_ca(x, y)
    H, g = ca.hessian(h, ca.vertcat(x, y))
    G = ca.Function("G", [x, y], [g, H])
    gx_np, gy_np = t.gradient(xs, ys)
    d = 1e-3  # central differences: error ~ d^2 h''' ~ 1e-9
    for k in range(0, 300, 7):
        xk, yk = xs[k], ys[k]
        gk, Hk = (np.array(v) for v in G(xk, yk))
        fd_x = (t.height(xk + d, yk) - t.height(xk - d, yk)) / (2 * d)
        fd_y = (t.height(xk, yk + d) - t.height(xk, yk - d)) / (2 * d)
        assert np.allclose(gk.ravel(), [fd_x, fd_y], rtol=0, atol=1e-7)
        assert np.allclose(gk.ravel(), [gx_np[k], gy_np[k]], rtol=0, atol=1e-11)
        # Hessian against central differences of the numpy gradient
        gxp, gyp = t.gradient(xk + d, yk)
        gxm, gym = t.gradient(xk - d, yk)
        gxq, gyq = t.gradient(xk, yk + d)
        gxn, gyn = t.gradient(xk, yk - d)
        H_fd = np.array([[(gxp - gxm) / (2 * d), (gxq - gxn) / (2 * d)],
                         [(gyp - gym) / (2 * d), (gyq - gyn) / (2 * d)]])
        assert np.allclose(Hk, H_fd, rtol=0, atol=1e-7)
        assert abs(Hk[0, 1] - Hk[1, 0]) < 1e-12


def test_clamped_outside_the_grid():
    t = SVDTerrain(grid_of(hilly, X_AX, Y_AX), tol_m=0.01)
    f = t.casadi_function()
    for (xo, yo), (xb, yb) in [((-300, 100), (0, 100)), ((1500, -900), (1000, -500)), ((400, 900), (400, 300))]:
        assert t.height(xo, yo) == pytest.approx(float(t.height(xb, yb)), abs=1e-12)
        assert float(f(xo, yo)) == pytest.approx(float(t.height(xb, yb)), abs=1e-9)
    gx, gy = t.gradient(-300.0, 100.0)
    assert gx == 0.0 and gy != 0.0
    # gradients agree outside and on the edge itself (one-sided inner derivative there)
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    G = ca.Function("G", [x, y], [ca.gradient(f(x, y), ca.vertcat(x, y))])
    for xo, yo in [(-300.0, 100.0), (0.0, 100.0), (1000.0, -500.0), (400.0, 300.0), (1200.0, 350.0)]:
        assert np.allclose(np.array(G(xo, yo)).ravel(), t.gradient(xo, yo), rtol=0, atol=1e-11)


def test_clearance_numpy_and_casadi():
    t = SVDTerrain(grid_of(hilly, X_AX, Y_AX), tol_m=0.01)
    assert t.clearance(200.0, -100.0, 50.0) == pytest.approx(50.0 - float(t.height(200.0, -100.0)), abs=1e-12)
    x, y, z = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("z")
    c = ca.Function("c", [x, y, z], [t.clearance(x, y, z)])
    assert float(c(200.0, -100.0, 50.0)) == pytest.approx(float(t.clearance(200.0, -100.0, 50.0)), abs=1e-9)
    assert float(ca.Function("j", [x, y, z], [ca.jacobian(t.clearance(x, y, z), z)])(1, 2, 3)) == 1.0


def test_usable_in_an_expanded_sx_nlp():
    """The planner's use: an IPOPT problem with expand=True (SX graph) and the terrain in a constraint.

    Lowest point z subject to z >= h(x, y) + 2 with x, y fixed: the answer is h + 2 exactly."""
    t = SVDTerrain(grid_of(hilly, X_AX, Y_AX), tol_m=0.01)
    o = ca.Opti()
    x, y, z = o.variable(), o.variable(), o.variable()
    o.minimize(z)
    o.subject_to(t.clearance(x, y, z) >= 2.0)
    o.subject_to(x == 210.0)
    o.subject_to(y == -90.0)
    o.set_initial(z, 100.0)
    o.solver("ipopt", {"expand": True, "print_time": False}, {"print_level": 0, "sb": "yes"})
    sol = o.solve()
    assert sol.value(z) == pytest.approx(float(t.height(210.0, -90.0)) + 2.0, abs=1e-6)


# ---------------------------------------------------------------- the shipped paper terrain
def test_paper_terrain_rank(paper):
    print(paper.summary())
    assert paper.tol_m == 0.05
    assert paper.rank <= 25
    assert paper.node_error_m <= 0.05


def test_paper_terrain_flat_at_target(paper):
    r, a = np.meshgrid(np.linspace(0, 150, 61), np.linspace(0, 2 * np.pi, 181))
    h = paper.height(-1000 + r * np.cos(a), r * np.sin(a))
    assert np.max(np.abs(h)) < 0.05


def test_paper_terrain_ridge_across_tip_path(paper):
    s = np.linspace(0, 1, 4001)
    x, y = -2400 + 1400 * s, -280 + 280 * s
    m = (x >= -1800) & (x <= -1200)
    h = paper.height(x[m], y[m])
    k = int(np.argmax(h))
    assert h[k] >= 20.0
    assert -1800 < x[m][k] < -1200          # a crest (interior maximum), not just rising ground
    assert h[0] < h[k] - 10 and h[-1] < h[k] - 10


def test_make_terrain_is_reproducible(tmp_path):
    spec = importlib.util.spec_from_file_location("make_terrain", ROOT / "tools" / "make_terrain.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "ridge.asc"
    mod.main(["--out", str(out)])
    assert filecmp.cmp(out, PAPER_ASC, shallow=False)
