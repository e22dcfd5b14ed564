"""A real-time-iteration (RTI) re-solve: one SQP step from the shifted previous solution.

``rti_solver(planner, qpsol)`` is CasADi's ``sqpmethod`` on the planner's own Hermite–Simpson NLP
(``hermite_simpson.py``) with ``max_iter`` SQP steps (1: the real-time iteration), the exact
Lagrangian Hessian (regularised to be positive definite on the QP) and the structured first and
second derivatives the IPOPT solver uses (``HermiteSimpson.structured_derivatives``: sqpmethod takes
them as one ``jac_fg`` Function and a full, symmetric Hessian).  ``use_rti(planner, qpsol)`` installs it
as the planner's warm solver, so ``Planner.solve(zeta0, warm=plan, t_now=...)`` takes one step from
the plan shifted onto the new horizon (``warm.py``: primal and duals).

QP solvers: any CasADi conic plugin (``casadi.has_conic``), e.g. 'osqp', 'qrqp', 'qpoases', 'hpipm'
(without a stage structure given, hpipm sees one dense stage).
"""
from __future__ import annotations

import casadi as ca

QP_OPTIONS = {
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 4000, "polish": True},
             "error_on_fail": False},
    "qrqp": {"print_iter": False, "print_header": False, "error_on_fail": False},
    "qpoases": {"printLevel": "none", "sparse": True, "error_on_fail": False},
    "hpipm": {"error_on_fail": False},
}


def rti_solver(planner, qpsol="osqp", max_iter=1):
    """sqpmethod on ``planner``'s NLP: ``max_iter`` SQP steps with QP solver ``qpsol`` (module docstring)."""
    if planner._der is None:
        raise ValueError("rti_solver needs the planner's structured derivatives (IPOPT, derivatives='structured*')")
    if not ca.has_conic(qpsol):
        raise ValueError(f"CasADi has no QP solver {qpsol!r}")
    d, tr = planner._der, planner.tr
    x = ca.MX.sym("x", tr.L.nw)
    p = ca.MX.sym("p", tr.np)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", len(tr.lbg))
    f, grad = d["grad_f"](x, p)
    g, jac = d["jac_g"](x, p)
    jac_fg = ca.Function("nlp_jac_fg", [x, p], [f, grad, g, jac], ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])
    H = d["hess_lag"](x, p, lam_f, lam_g)                  # upper triangle (IPOPT's form)
    hess = ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [H + H.T - ca.diag(ca.diag(H))],
                       ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
    opts = {"jac_fg": jac_fg, "hess_lag": hess, "qpsol": qpsol, "qpsol_options": QP_OPTIONS.get(qpsol, {}),
            "max_iter": int(max_iter), "convexify_strategy": "regularize", "convexify_margin": 1e-7,
            "print_header": False, "print_iteration": False, "print_status": False, "print_time": False,
            "error_on_fail": False}
    return ca.nlpsol(f"rti_{qpsol}", "sqpmethod", planner.nlp, opts)


def use_rti(planner, qpsol="osqp", max_iter=1):
    """Install ``rti_solver`` as ``planner``'s warm solver (the one ``Planner.run`` uses with duals)."""
    planner._solvers["warm"] = (rti_solver(planner, qpsol, max_iter), None)
    return planner
