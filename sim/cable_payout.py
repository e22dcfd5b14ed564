"""Winch coupling of the truth cable (sim/cable.py): pay-out into the top segment and the remeshing that
keeps the segments' lengths bounded.

``TowCable.step(..., length_m, ...)`` gives the total paid-out length at the end of the step; L_0 (the
top segment, from the tow point to node 1) moves linearly across the sub-steps and the masses m_0, m_1
follow (:func:`pay_out`: material entering node 1 brings the velocity it leaves the winch with,
v_exit = v_0 - Ldot_0 e_0).  At the end of a step (:func:`remesh`), while L_0 > L_max a node is inserted
on the chord at the unstretched distance L_nom above node 1 (equal strains in both halves, velocity
interpolated between v_exit and v_1: the material velocity), and while L_0 < L_short =
min((L_max - L_nom)/2, L_nom/2) segment 0 is merged into segment 1 (node 1 removed, its mass handed to
its neighbours with its momentum), so segment lengths stay in [L_short, L_max];
L_nom = initial length / segments, L_max = max(segment_length_max_m, 1.5 L_nom).

These functions change the cable's state arrays (``_x``, ``_v``, ``_L``, ``_T``, ``_contact_N``) in place.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["exit_velocity", "pay_out", "remesh"]


def exit_velocity(cable, Ldot0):
    """Velocity [m/s, NED] of the cable material leaving the winch: the tow point's plus the pay-out
    rate along the top segment, away from the tow point."""
    d = cable._x[0] - cable._x[1]
    return cable._v[0] - Ldot0 * d / math.sqrt(d @ d)


def pay_out(cable, L0_new, Ldot0):
    """Set the top segment's unstretched length to ``L0_new`` [m] (paid out at ``Ldot0`` [m/s]): material
    paid out into node 1 brings the velocity it leaves the winch with; m_0 and m_1 follow."""
    dm = 0.5 * cable.w * (L0_new - cable._L[0])
    if dm > 0.0:
        m1 = cable._m[1]
        cable._v[1] = (m1 * cable._v[1] + dm * exit_velocity(cable, Ldot0)) / (m1 + dm)
    cable._L[0] = L0_new
    cable._update_top_masses()


def remesh(cable, Ldot0=0.0) -> bool:
    """Insert / merge top segments until L_short <= L_0 <= L_max; True if the mesh changed."""
    changed = False
    while cable._L[0] > cable.L_max:
        _insert(cable, Ldot0)
        changed = True
    while cable._L[0] < cable.L_short and cable._L.size > 1:
        _remove(cable)
        changed = True
    return changed


def _insert(cable, Ldot0):
    L0 = cable._L[0]
    f = cable.L_nom / L0                      # fraction of segment 0 from node 1 up to the new node
    xn = cable._x[1] + f * (cable._x[0] - cable._x[1])
    # material velocity along the top segment: from the winch-exit velocity to node 1's
    vn = cable._v[1] + f * (exit_velocity(cable, Ldot0) - cable._v[1])
    cable._x = np.insert(cable._x, 1, xn, axis=0)
    cable._v = np.insert(cable._v, 1, vn, axis=0)
    cable._contact_N = np.insert(cable._contact_N, 1, 0.0)
    cable._L = np.concatenate([[L0 - cable.L_nom, cable.L_nom], cable._L[1:]])
    cable._T = np.concatenate([[cable._T[0]], cable._T])


def _remove(cable):
    L0, L1 = cable._L[0], cable._L[1]
    # node 1's mass w (L0 + L1)/2 goes: w L1/2 to the tow lump (at the tow velocity), w L0/2 to node 2
    m2_old = cable._m[2]
    dm = 0.5 * cable.w * L0
    v2 = (m2_old * cable._v[2] + dm * cable._v[1]) / (m2_old + dm)
    cable._x = np.delete(cable._x, 1, axis=0)
    cable._v = np.delete(cable._v, 1, axis=0)
    cable._v[1] = v2
    c = cable._contact_N
    cable._contact_N = np.concatenate([c[:1], [c[1] + c[2]], c[3:]])   # node 1's report goes to node 2
    cable._L = np.concatenate([[L0 + L1], cable._L[2:]])
    cable._T = np.concatenate([[cable._T[0]], cable._T[2:]])
