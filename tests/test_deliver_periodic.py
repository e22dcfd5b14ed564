"""The periodic extension of the declarative OCP (companion/planner/declare.py ``subject_to_periodic``,
``objective_per_time``; NaN entries of x0 left free in hermite_simpson.py), on problems with known answers.

* Van der Pol, x'' − μ(1 − x²)x' + x = 0 with μ = 1: the only periodic orbit is its limit cycle, of period
  T* = 6.6632868593 (a known value); with x(0) = 0 pinned (the phase) and T free, the transcription must
  find T* and an amplitude of 2.0086; the propagated lap (scipy DOP853) must close on itself.  Without the
  periodic rows the same NLP, from the same guess, leaves the cycle for the equilibrium x ≡ 0 (zero cost).
* The mean cost: ∫x² dt / T over the cycle equals an independent quadrature of the propagated cycle.
* A heading-like state θ' = 1 with θ(T) = θ(0) + 2π must give T = 2π.
"""
import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from companion.planner.declare import OCP
from companion.planner.hermite_simpson import HermiteSimpson

T_VDP = 6.6632868593     # period of the Van der Pol limit cycle for mu = 1


def _vdp(periodic=True):
    ocp = OCP()
    x, v = ocp.state("x"), ocp.state("v")
    ocp.set_der(x, v)
    ocp.set_der(v, (1 - x ** 2) * v - x)
    ocp.add_objective_integral(x ** 2)
    ocp.objective_per_time()
    if periodic:
        ocp.subject_to_periodic()
    ocp.free_time(4.0, 9.0, 6.0)
    return ocp


def _solve(ocp, N, x0, T_lb, T_ub, w0=None):
    tr = HermiteSimpson(ocp, N)
    nlp = tr.build()
    S = ca.nlpsol("s", "ipopt", nlp, {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10}})
    lbx, ubx = tr.bounds(x0, T_lb, T_ub)
    if w0 is None:
        w0 = np.zeros(tr.L.nw)
    sol = S(x0=np.clip(w0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=tr.lbg, ubg=tr.ubg, p=np.zeros(tr.np))
    return tr, S.stats()["success"], tr.unpack(np.array(sol["x"]).ravel()), float(sol["f"])


def _circle_guess(tr, T, amp=2.0):
    N = tr.N
    t = np.linspace(0, T, N + 1)
    tm = t[:-1] + 0.5 * T / N
    w = 2 * np.pi / T
    X = np.c_[amp * np.sin(w * t), amp * w * np.cos(w * t)]
    Xm = np.c_[amp * np.sin(w * tm), amp * w * np.cos(w * tm)]
    return tr.pack(6.0, X, np.zeros((N + 1, 0)), np.zeros((N + 1, 0)), Xm, np.zeros((N, 0)), np.zeros((N, 0)))


def test_van_der_pol_limit_cycle_period_and_closure():
    ocp = _vdp()
    tr = HermiteSimpson(ocp, 40)
    tr.build()
    trp, ok, out, J = _solve(ocp, 40, [0.0, np.nan], 4.0, 9.0, _circle_guess(tr, 6.0))
    assert ok
    assert out["T"] == pytest.approx(T_VDP, abs=2e-4)
    assert np.max(np.abs(out["X"][:, 0])) == pytest.approx(2.0086, abs=2e-3)
    # the propagated lap closes on itself (the collocated end equals the start by construction only)
    sol = solve_ivp(lambda t, y: [y[1], (1 - y[0] ** 2) * y[1] - y[0]], (0, out["T"]), out["X"][0],
                    method="DOP853", rtol=1e-11, atol=1e-11, dense_output=True)
    assert np.linalg.norm(sol.y[:, -1] - out["X"][0]) < 1e-3
    # the mean cost against an independent quadrature of the propagated cycle
    t = np.linspace(0, out["T"], 20001)
    assert J == pytest.approx(np.trapezoid(sol.sol(t)[0] ** 2, t) / out["T"], rel=1e-4)


def test_without_periodic_rows_the_period_is_not_found():
    ocp = _vdp(periodic=False)
    tr = HermiteSimpson(ocp, 40)
    tr.build()
    _, ok, out, J = _solve(ocp, 40, [0.0, np.nan], 4.0, 9.0, _circle_guess(tr, 6.0))
    assert ok
    assert np.max(np.abs(out["X"][:, 0])) < 1e-3 and J < 1e-6


def test_heading_offset_sets_the_period():
    ocp = OCP()
    th = ocp.state("theta")
    u = ocp.control("u", lb=-1, ub=1)
    ocp.set_der(th, 1.0 + 0 * u)
    ocp.add_objective_integral(u ** 2)
    ocp.subject_to_periodic(offsets={"theta": 2 * np.pi})
    ocp.free_time(1.0, 20.0, 5.0)
    _, ok, out, _ = _solve(ocp, 8, [np.nan], 1.0, 20.0)
    assert ok
    assert out["T"] == pytest.approx(2 * np.pi, rel=1e-8)
    with pytest.raises(KeyError):
        ocp.subject_to_periodic(offsets={"psi": 1.0})
