"""A stand-in of the ``companion.model`` API (aircraft point mass + n rigid cable links), written by the
planner so that the transcription can be developed, tested and benchmarked independently of the real
model.  The planner uses ``companion.model`` when it is importable; this module is the fallback and an
independent formulation the tests can compare against.

Physics (paper §2, written as Lagrange/Kane with generalised speeds q̇ of eq. 24):

    q     = [θ1, φ1, …, θn, φn, x, y, z]           (rad, rad, …, m; paper frame x N, y E, z up)
    nodes   r0 = (x, y, z) aircraft, r_j = r_{j-1} − l_j e_j,  e_j = (sinθj, cosθj sinφj, cosθj cosφj)   (eqs 1-3)
    masses  aircraft m0; each cable node j ≥ 1 carries (cable mass)/n; the tip also the payload (eq. 23)
    M(q, l1) q̈ = B(q, q̇, l1, l̇1, l̈1, α, μ, η)     M = Σ m_j J_jᵀJ_j,  B = Σ J_jᵀ(F_j − m_j c_j)      (eq. 25)

with J_j = ∂r_j/∂q and c_j the velocity-product (and reel) part of the node acceleration.  Forces:
aircraft thrust/lift/drag/gravity (eqs 13-19), cable links as inclined cylinders (normal and tangential
drag at the link midpoint velocity, lumped half to each end node), payload drag and weight at the tip.
Zero wind, ISA density at each node's height.

State (eq. 28 generalised), 4n+10 entries:
    [θ1, φ1, …, θn, φn, x, y, z, l1, θ̇1, φ̇1, …, θ̇n, φ̇n, V, γ, χ, l̇1, α, μ]
    (rad, m, m/s, rad/s, V [m/s] inertial speed, γ flight-path angle, χ heading from North, α, μ [rad])
Control u = [l̈1 (m/s²), η (throttle, −), α̇ (rad/s), μ̇ (rad/s)] (eq. 27).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from towcable.isa import G0, density_fn


@dataclass
class StandInModel:
    n: int
    nx: int
    nu: int
    index: dict
    f: ca.Function
    tip: ca.Function
    nodes: ca.Function
    tensions: ca.Function
    mass_matrix: ca.Function
    rhs: ca.Function
    scenario: object = None
    link_lengths: list = field(default_factory=list)
    # implicit pieces: zeta_dot = f_impl(zeta, u, qdd) (linear in qdd), M qdd - B = 0
    qdd_to_zdot: ca.Function = None


def _index(n):
    idx = {"theta": [2 * j for j in range(n)], "phi": [2 * j + 1 for j in range(n)]}
    k = 2 * n
    for name in ("x", "y", "z", "l1"):
        idx[name] = k
        k += 1
    idx["thetadot"] = [k + 2 * j for j in range(n)]
    idx["phidot"] = [k + 2 * j + 1 for j in range(n)]
    k += 2 * n
    for name in ("V", "gamma", "chi", "l1dot", "alpha", "mu"):
        idx[name] = k
        k += 1
    return idx


def build(scenario) -> StandInModel:
    """Build the stand-in model of ``scenario`` (a :class:`towcable.params.Scenario`)."""
    ac, cb, pl = scenario.aircraft, scenario.cable, scenario.payload
    lengths = list(scenario.initial.link_lengths_m)
    n = len(lengths)
    nq = 2 * n + 3
    nx, nu = 4 * n + 10, 4
    idx = _index(n)
    rho = density_fn(scenario.atmosphere)

    zeta = ca.SX.sym("zeta", nx)
    u = ca.SX.sym("u", nu)
    l1ddot, eta, alphadot, mudot = u[0], u[1], u[2], u[3]
    ang = zeta[0:2 * n]
    pos = zeta[2 * n:2 * n + 3]
    l1 = zeta[idx["l1"]]
    angdot = zeta[2 * n + 4:4 * n + 4]
    V, gam, chi = zeta[idx["V"]], zeta[idx["gamma"]], zeta[idx["chi"]]
    l1dot, alpha, mu = zeta[idx["l1dot"]], zeta[idx["alpha"]], zeta[idx["mu"]]

    ev = ca.vertcat(ca.cos(gam) * ca.cos(chi), ca.cos(gam) * ca.sin(chi), ca.sin(gam))
    en = ca.vertcat(-ca.sin(gam) * ca.cos(chi), -ca.sin(gam) * ca.sin(chi), ca.cos(gam))
    el = ca.vertcat(-ca.sin(chi), ca.cos(chi), 0)
    q = ca.vertcat(ang, pos)
    qdot = ca.vertcat(angdot, V * ev)                                    # eqs 7-9

    ls = [l1] + [float(v) for v in lengths[1:]]
    es, rs = [], [pos]
    for j in range(n):
        th, ph = ang[2 * j], ang[2 * j + 1]
        e = ca.vertcat(ca.sin(th), ca.cos(th) * ca.sin(ph), ca.cos(th) * ca.cos(ph))
        es.append(e)
        rs.append(rs[-1] - ls[j] * e)                                    # eqs 2-3
    m_cable = cb.mass_per_length_kgpm * (l1 + sum(ls[1:]))
    masses = [ac.mass_kg] + [m_cable / n] * n
    masses[-1] = masses[-1] + pl.mass_kg                                 # eq 23

    # velocities and accelerations of the nodes: v = J qdot + r_l1 l1dot
    s = ca.vertcat(q, l1)
    sdot = ca.vertcat(qdot, l1dot)
    Js, vs, cs = [], [], []
    for r in rs:
        J = ca.jacobian(r, q)
        v = ca.mtimes(J, qdot) + ca.jacobian(r, l1) * l1dot
        # c = dv/dq qdot + dv/dl1 l1dot + r_l1 l1ddot  (the part of dv/dt that is not J qdd)
        c = ca.mtimes(ca.jacobian(v, s), sdot) + ca.jacobian(r, l1) * l1ddot
        Js.append(J)
        vs.append(v)
        cs.append(c)

    # forces
    Fs = [ca.vertcat(0, 0, -m * G0) for m in masses]
    rho0 = rho(pos[2])
    qbar = 0.5 * rho0 * V ** 2 * ac.wing_area_m2
    CL = ac.cl_alpha_per_rad * alpha
    L = qbar * CL
    D = qbar * (ac.cd0 + ac.induced_drag_k * CL ** 2)
    T = ac.thrust_max_N * eta                                            # eq 16
    Fs[0] = Fs[0] + (T * ca.cos(alpha) - D) * ev + (L + T * ca.sin(alpha)) * (ca.sin(mu) * el + ca.cos(mu) * en)
    eps = 1e-6
    for j in range(n):
        vm = 0.5 * (vs[j] + vs[j + 1])
        e = es[j]
        vt = ca.dot(vm, e) * e
        vn = vm - vt
        rhom = rho(0.5 * (rs[j][2] + rs[j + 1][2]))
        Fn = -0.5 * rhom * cb.cd_normal * cb.diameter_m * ls[j] * ca.sqrt(ca.dot(vn, vn) + eps) * vn
        Ft = -0.5 * rhom * cb.cd_tangential * np.pi * cb.diameter_m * ls[j] * ca.sqrt(ca.dot(vt, vt) + eps) * vt
        Fs[j] = Fs[j] + 0.5 * (Fn + Ft)
        Fs[j + 1] = Fs[j + 1] + 0.5 * (Fn + Ft)
    vtip = vs[-1]
    Fs[-1] = Fs[-1] - 0.5 * rho(rs[-1][2]) * pl.cd * pl.area_m2 * ca.sqrt(ca.dot(vtip, vtip) + eps) * vtip

    M = sum(m * ca.mtimes(J.T, J) for m, J in zip(masses, Js))
    B = sum(ca.mtimes(J.T, F - m * c) for m, J, F, c in zip(masses, Js, Fs, cs))

    # state derivative from qdd (linear in qdd): aircraft accel -> Vdot, gammadot, chidot (eqs 10-12 inverted)
    qdd = ca.SX.sym("qdd", nq)
    a0 = qdd[2 * n:]
    Vdot = ca.dot(ev, a0)
    gamdot = ca.dot(en, a0) / V
    chidot = ca.dot(el, a0) / (V * ca.cos(gam))
    zdot = ca.vertcat(angdot, V * ev, l1dot, qdd[:2 * n], Vdot, gamdot, chidot, l1ddot, alphadot, mudot)
    qdd_to_zdot = ca.Function("qdd_to_zdot", [zeta, u, qdd], [zdot])
    Mf = ca.Function("mass_matrix", [zeta, u], [M])
    Bf = ca.Function("rhs", [zeta, u], [B])
    qdd_sol = ca.solve(M, B)
    f = ca.Function("f", [zeta, u], [qdd_to_zdot(zeta, u, qdd_sol)], ["zeta", "u"], ["zeta_dot"])

    # tensions: T_j = e_j . sum_{i>=j} (m_i a_i - F_i), a_i = J_i qdd + c_i
    accs = [ca.mtimes(J, qdd_sol) + c for J, c in zip(Js, cs)]
    tens = []
    for j in range(1, n + 1):
        tot = sum(masses[i] * accs[i] - Fs[i] for i in range(j, n + 1))
        tens.append(ca.dot(es[j - 1], tot))
    tensions = ca.Function("tensions", [zeta, u], [ca.vertcat(*tens)])
    tip = ca.Function("tip", [zeta], [rs[-1]])
    nodes = ca.Function("nodes", [zeta], [ca.horzcat(*rs)])
    return StandInModel(n=n, nx=nx, nu=nu, index=idx, f=f, tip=tip, nodes=nodes, tensions=tensions,
                        mass_matrix=Mf, rhs=Bf, scenario=scenario, link_lengths=lengths,
                        qdd_to_zdot=qdd_to_zdot)


@dataclass
class Equilibrium:
    zeta: np.ndarray
    u: np.ndarray
    alpha_deg: float
    eta: float
    mu_deg: float
    theta_deg: list
    phi_deg: list
    residual: float


def trim(model, speed_mps, altitude_m, heading_deg, position_xy, l1=None):
    """Level, straight, steady tow at ``speed_mps``: solve for link angles, α, η, μ so that every
    acceleration of eq. (25) vanishes (scipy least squares, exact CasADi Jacobian)."""
    n, idx = model.n, model.index
    z = np.zeros(model.nx)
    z[idx["x"]], z[idx["y"]], z[idx["z"]] = position_xy[0], position_xy[1], altitude_m
    z[idx["l1"]] = model.link_lengths[0] if l1 is None else l1
    z[idx["V"]], z[idx["chi"]] = speed_mps, np.radians(heading_deg)
    free = list(range(2 * n)) + [idx["alpha"], idx["mu"]]
    zs = ca.SX.sym("p", 2 * n + 3)
    zz = ca.SX(z)
    for k, i in enumerate(free):
        zz[i] = zs[k]
    uu = ca.vertcat(0, zs[-1], 0, 0)
    fz = model.f(zz, uu)
    res = ca.vertcat(fz[idx["thetadot"][0]:idx["thetadot"][0] + 2 * n], fz[idx["V"]], fz[idx["gamma"]], fz[idx["chi"]])
    F = ca.Function("F", [zs], [res, ca.jacobian(res, zs)])
    x0 = np.zeros(2 * n + 3)
    x0[0:2 * n:2] = 0.5
    x0[2 * n] = np.radians(4.0)
    x0[-1] = 0.3
    sol = least_squares(lambda p: np.array(F(p)[0]).ravel(), x0, jac=lambda p: np.array(F(p)[1]), xtol=1e-14,
                        ftol=1e-14, gtol=1e-14)
    p = sol.x
    for k, i in enumerate(free):
        z[i] = p[k]
    uvec = np.array([0.0, p[-1], 0.0, 0.0])
    return Equilibrium(zeta=z, u=uvec, alpha_deg=float(np.degrees(z[idx["alpha"]])), eta=float(p[-1]),
                       mu_deg=float(np.degrees(z[idx["mu"]])),
                       theta_deg=[float(np.degrees(z[i])) for i in idx["theta"]],
                       phi_deg=[float(np.degrees(z[i])) for i in idx["phi"]],
                       residual=float(np.max(np.abs(sol.fun))))
