"""The aircraft: a point mass in velocity coordinates (paper §2, eqs 7-19).

States used here: V [m/s] inertial speed, gamma [rad] inertial flight-path angle (positive climbing),
chi [rad] inertial heading/track from North towards East, alpha [rad] angle of attack, mu [rad]
velocity roll (bank) angle, positive right wing down (turns towards +y = East, eq 15); control eta
[-] throttle.  Frame: paper frame x North, y East, z up [m] (:mod:`towcable.frames`); it is
left-handed, so no cross product is taken here: every axis is written out in components.

Modelling choices the paper leaves open (and why):
  * Thrust ``T = Tmax eta`` (eq 16) acts along the body x axis, which lies at angle alpha from the
    air-relative velocity, in the lift plane (no sideslip, paper §2).
  * ``L = q S CLa alpha``, ``D = q S (CD0 + k CL^2)`` with ``CL = CLa alpha`` (Table 1 gives CLa and
    CD0; the induced-drag factor k is ours, see params/aircraft/table1.toml), ``q = rho |v_a|^2 / 2``.
  * Wind: a constant air velocity w.  V, gamma, chi stay the *inertial* velocity of eqs 7-9 (they
    are what integrates to the position), while the aerodynamic forces use the air-relative velocity
    ``v_a = v - w``: drag along -v_a, lift perpendicular to v_a, tilted by mu about v_a from the
    vertical plane containing v_a.  With w = 0 this is exactly eqs 13-15.
  * Density: ISA at the aircraft height (towcable.isa; the "vacuum" atmosphere gives rho = 0).

The inverse of eqs 10-12 is a projection, because the path axes t, n_gamma, n_chi below are
orthonormal: ``Vdot = a.t``, ``gammadot = a.n_gamma / V``, ``chidot = a.n_chi / (V cos gamma)``.

Two misprints in the paper's §2, noted where they matter:
  * eq 15 reads ``m0 V chidot = (L + T sin alpha) sin mu``; the horizontal turn rate needs the
    horizontal speed, ``m0 V cos(gamma) chidot = ...``, and that is what the paper's own eqs 17-18
    (derived from 10-15) contain.  We use the cos(gamma) form (identical in level flight).
  * eq 18's first term has ``sin gamma sin chi``; substituting eq 11 gives ``cos gamma sin chi``
    (compare eq 17).  We do not use eqs 17-19 at all: the aircraft's force enters Kane's equations
    as a vector (eq 22) and the resulting (xdd, ydd, zdd) are projected back on the path axes.
"""
from __future__ import annotations

import casadi as ca

from .cable import G


def velocity(V, gamma, chi):
    """Inertial velocity of the aircraft, eqs 7-9."""
    return ca.vertcat(V * ca.cos(gamma) * ca.cos(chi), V * ca.cos(gamma) * ca.sin(chi), V * ca.sin(gamma))


def path_axes(gamma, chi):
    """Unit vectors (t, n_gamma, n_chi): along v, up in its vertical plane, horizontal to the right."""
    cg, sg, cc, sc = ca.cos(gamma), ca.sin(gamma), ca.cos(chi), ca.sin(chi)
    t = ca.vertcat(cg * cc, cg * sc, sg)
    n_gamma = ca.vertcat(-sg * cc, -sg * sc, cg)
    n_chi = ca.vertcat(-sc, cc, 0)
    return t, n_gamma, n_chi


def path_rates(a, V, gamma, chi):
    """(Vdot, gammadot, chidot) from the inertial acceleration a = (xdd, ydd, zdd): eqs 10-12 inverted."""
    t, n_gamma, n_chi = path_axes(gamma, chi)
    return ca.dot(a, t), ca.dot(a, n_gamma) / V, ca.dot(a, n_chi) / (V * ca.cos(gamma))


def air_axes(v_air):
    """(e_v, n_gamma_a, n_chi_a) of the air-relative velocity v_a (written without angles or cross products).

    e_v = v_a/|v_a|; n_chi_a horizontal, to the right of v_a; n_gamma_a perpendicular to v_a in its
    vertical plane, upward.  With v_a = V (cos g cos c, cos g sin c, sin g) these are path_axes(g, c).
    """
    vx, vy, vz = v_air[0], v_air[1], v_air[2]
    h = ca.sqrt(vx ** 2 + vy ** 2)
    va = ca.sqrt(vx ** 2 + vy ** 2 + vz ** 2)
    e_v = v_air / va
    n_chi = ca.vertcat(-vy / h, vx / h, 0)
    n_gamma = ca.vertcat(-vz * vx / (va * h), -vz * vy / (va * h), h / va)
    return va, e_v, n_gamma, n_chi


def force(ac, V, gamma, chi, alpha, mu, eta, rho, wind):
    """Total external force on the aircraft [N, paper frame]: aerodynamics + thrust + gravity.

    Returns (force, lift, drag, thrust) — the last three as scalars for reporting.
    """
    v_air = velocity(V, gamma, chi) - wind
    va, e_v, n_gamma, n_chi = air_axes(v_air)
    qbar = 0.5 * rho * va ** 2
    cl = ac.cl_alpha_per_rad * alpha
    lift = qbar * ac.wing_area_m2 * cl
    drag = qbar * ac.wing_area_m2 * (ac.cd0 + ac.induced_drag_k * cl ** 2)
    thrust = ac.thrust_max_N * eta                                   # eq 16
    e_lift = ca.cos(mu) * n_gamma + ca.sin(mu) * n_chi               # lift banked by mu about v_a
    e_body = ca.cos(alpha) * e_v + ca.sin(alpha) * e_lift            # body axis: alpha from v_a
    f = -drag * e_v + lift * e_lift + thrust * e_body + ca.vertcat(0, 0, -ac.mass_kg * G)
    return f, lift, drag, thrust
