"""Hermite–Simpson (companion/planner/hermite_simpson.py) converges at 4th order.

Problems with known solutions, solved through the same transcription the planner uses:
* the harmonic oscillator x1' = x2, x2' = −x1 (explicit form) together with the same oscillator in the
  implicit form y1' = y2, y2' = a, a + y1 = 0 (an algebraic variable, as the planner's M q̈ = B);
  x(t) = (cos t, −sin t).  Global error at t = T must fall ~16× per halving of h.
* the linear-quadratic problem min ½∫(x² + u²) dt, x' = u, x(0) = 1, x(T) free: J* = ½ tanh T,
  u*(t) = −sinh(T − t)/cosh T.  The cost error must also fall at (at least) 4th order.
"""
import casadi as ca
import numpy as np

from companion.planner.declare import OCP
from companion.planner.hermite_simpson import HermiteSimpson


def _solve(ocp, N, x0, T):
    tr = HermiteSimpson(ocp, N)
    nlp = tr.build()
    S = ca.nlpsol("s", "ipopt", nlp, {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-13}})
    lbx, ubx = tr.bounds(x0, T, T)
    sol = S(x0=np.clip(np.zeros(tr.L.nw), lbx, ubx), lbx=lbx, ubx=ubx, lbg=tr.lbg, ubg=tr.ubg, p=np.zeros(tr.np))
    assert S.stats()["success"]
    return tr.unpack(np.array(sol["x"]).ravel()), float(sol["f"])


def test_oscillator_explicit_and_implicit_fourth_order():
    T = 3.0
    errs = []
    for N in (4, 8, 16, 32):
        ocp = OCP()
        x1, x2, y1, y2 = (ocp.state(n) for n in ("x1", "x2", "y1", "y2"))
        a = ocp.algebraic("a")
        ocp.set_der(x1, x2)
        ocp.set_der(x2, -x1)
        ocp.set_der(y1, y2)
        ocp.set_der(y2, a)
        ocp.add_alg(a + y1)
        ocp.free_time(T, T, T)
        out, _ = _solve(ocp, N, [1.0, 0.0, 1.0, 0.0], T)
        exact = np.array([np.cos(T), -np.sin(T)])
        errs.append((np.linalg.norm(out["X"][-1, :2] - exact), np.linalg.norm(out["X"][-1, 2:] - exact)))
        # the midpoint states are the Hermite interpolant: they too approximate the solution
        tm = out["tm"]
        assert np.max(np.abs(out["Xm"][:, 0] - np.cos(tm))) < 10 * (T / N) ** 3
    errs = np.array(errs)
    ratios = errs[:-1] / errs[1:]
    assert np.all(ratios > 12) and np.all(ratios < 20), ratios
    assert np.allclose(errs[:, 0], errs[:, 1], rtol=1e-6)   # implicit form == explicit form


def test_linear_quadratic_cost_fourth_order():
    T = 2.0
    Jstar = 0.5 * np.tanh(T)
    errs = []
    for N in (4, 8, 16):
        ocp = OCP()
        x = ocp.state("x")
        u = ocp.control("u")
        ocp.set_der(x, u)
        ocp.add_objective_integral(0.5 * (x ** 2 + u ** 2))
        ocp.free_time(T, T, T)
        out, J = _solve(ocp, N, [1.0], T)
        errs.append(abs(J - Jstar))
        u_exact = -np.sinh(T - out["t"]) / np.cosh(T)
        assert np.max(np.abs(out["U"][:, 0] - u_exact)) < 0.05 * (8 / N) ** 2
    errs = np.array(errs)
    assert np.all(errs[:-1] / errs[1:] > 12), errs
