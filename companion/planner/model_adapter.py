"""What the planner needs from a tow model, on top of the ``companion.model`` API.

``companion.model.build(scenario)`` gives f(ζ,u) (eq. 30, explicit: it contains the solve of M q̈ = B) and
the separate M(ζ,u), B(ζ,u) of eq. (25).  For the *implicit* transcription the planner needs

    ζ̇ = g(ζ, u, q̈)       linear in q̈ (kinematics, eqs 7-12 inverted, reel and attitude rates)

which the model API does not expose; it is rebuilt here from ``model.index`` and the order of q in M, B,
which is discovered numerically (solve M q̈ = B at a sample state and match it against f).
``load_model`` uses ``companion.model`` when importable and the planner's stand-in otherwise.
"""
from __future__ import annotations

import casadi as ca
import numpy as np


def load_model(scenario, prefer="auto"):
    """(model, trim function, source name).  prefer: 'auto' | 'model' | 'standin'."""
    if prefer in ("auto", "model"):
        try:
            import companion.model as cm
            from companion.model import equilibrium as ceq
            model = cm.build(scenario)
            return model, ceq.trim, "companion.model"
        except ImportError:
            if prefer == "model":
                raise
    from . import standin_model as sm
    return sm.build(scenario), sm.trim, "planner.standin_model"


def qdd_to_zdot(model, zeta_sample, u_sample):
    """A Function g(ζ, u, q̈) -> ζ̇ with ζ̇ = f(ζ,u) when M q̈ = B."""
    if getattr(model, "qdd_to_zdot", None) is not None:
        return model.qdd_to_zdot
    n, idx = model.n, model.index
    nq = 2 * n + 3
    z = np.asarray(zeta_sample, float).copy()
    rng = np.random.default_rng(1)
    z[idx["thetadot"]] = rng.normal(0, 0.05, n)
    z[idx["phidot"]] = rng.normal(0, 0.05, n)
    z[idx["gamma"]] = 0.05
    z[idx["mu"]] = 0.2
    u = np.asarray(u_sample, float)
    qdd = np.linalg.solve(np.array(model.mass_matrix(z, u)), np.array(model.rhs(z, u)).ravel())
    fz = np.array(model.f(z, u)).ravel()
    # angles' second derivatives sit at the thetadot/phidot slots of zeta_dot
    ang_dd = np.empty(2 * n)
    ang_dd[0::2] = fz[idx["thetadot"]]
    ang_dd[1::2] = fz[idx["phidot"]]
    # find where the angle accelerations sit in q
    if np.allclose(qdd[:2 * n], ang_dd, rtol=1e-6, atol=1e-9):
        ang_slice, acc_slice = slice(0, 2 * n), slice(2 * n, nq)
    elif np.allclose(qdd[3:], ang_dd, rtol=1e-6, atol=1e-9):
        ang_slice, acc_slice = slice(3, nq), slice(0, 3)
    else:
        raise RuntimeError("planner: cannot match the q order of mass_matrix/rhs against f")

    zeta = ca.SX.sym("zeta", model.nx)
    uu = ca.SX.sym("u", model.nu)
    q = ca.SX.sym("qdd", nq)
    V, gam, chi = zeta[idx["V"]], zeta[idx["gamma"]], zeta[idx["chi"]]
    ev = ca.vertcat(ca.cos(gam) * ca.cos(chi), ca.cos(gam) * ca.sin(chi), ca.sin(gam))
    en = ca.vertcat(-ca.sin(gam) * ca.cos(chi), -ca.sin(gam) * ca.sin(chi), ca.cos(gam))
    el = ca.vertcat(-ca.sin(chi), ca.cos(chi), 0)
    a0 = q[acc_slice]
    ang = q[ang_slice]
    zd = ca.SX.zeros(model.nx)
    for j in range(n):
        zd[2 * j] = zeta[idx["thetadot"][j]]
        zd[2 * j + 1] = zeta[idx["phidot"][j]]
        zd[idx["thetadot"][j]] = ang[2 * j]
        zd[idx["phidot"][j]] = ang[2 * j + 1]
    vel = V * ev                                                           # eqs 7-9
    zd[idx["x"]], zd[idx["y"]], zd[idx["z"]] = vel[0], vel[1], vel[2]
    zd[idx["l1"]] = zeta[idx["l1dot"]]
    zd[idx["V"]] = ca.dot(ev, a0)                                          # eqs 10-12 inverted
    zd[idx["gamma"]] = ca.dot(en, a0) / V
    zd[idx["chi"]] = ca.dot(el, a0) / (V * ca.cos(gam))
    zd[idx["l1dot"]] = uu[0]
    zd[idx["alpha"]] = uu[2]
    zd[idx["mu"]] = uu[3]
    g = ca.Function("qdd_to_zdot", [zeta, uu, q], [zd])
    check = np.array(g(z, u, qdd)).ravel()
    if not np.allclose(check, fz, rtol=1e-6, atol=1e-8):
        raise RuntimeError("planner: implicit zeta_dot does not reproduce model.f "
                           f"(max diff {np.max(np.abs(check - fz)):.3g})")
    return g
