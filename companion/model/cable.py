"""The cable: n rigid links with lumped masses at their lower ends (paper §2, eqs 1-3, 23).

Frame: paper frame, x North, y East, z up [m] (see :mod:`towcable.frames`).  Everything here is
plain arithmetic on CasADi SX (or numbers), so derivatives taken of it are exact.

Kinematics (eqs 1-3, generalised from 2 to n links)::

    r_0 = [x, y, z]                                    aircraft (eq 1)
    r_j = r_{j-1} - l_j e_j,  e_j = [sin th_j, cos th_j sin ph_j, cos th_j cos ph_j]   (eqs 2-3)

``e_j`` is the unit vector along link j pointing *up* the cable, from node j to node j-1.
th_j is the in-plane angle (a positive th_j puts node j behind, -x, the node above it) and ph_j the
out-of-plane angle (a positive ph_j puts node j to the West, -y).  Only l_1 varies with time (the
reel, prescribed through l1ddot); l_2..l_n are fixed.  The parametrisation is singular at
cos th_j = 0 (a link horizontal along x), which a towed cable never approaches.

Masses (eq 23 generalised): each of the n cable nodes carries the total cable mass divided by n,
``rho_c pi d^2/4 * (l_1 + l_2 + ... + l_n) / n``, and the tip node also the payload mass.  For n = 2
this is exactly eq. 23.  As in the paper, the node masses follow l_1 as it is reeled (mass grows
when cable is paid out).  Kane's equations (21) use m_j a_j, not d(m_j v_j)/dt, so the cable that
is added appears already moving with its node: the system's energy then changes by the specific
energy of the nodes times the added mass (see tests/test_model_energy.py), not only by the reel
force's work.

Aerodynamics (paper §2, "each cable segment is treated as an inclined cylinder"; details the paper
defers to its ref. [5], so these choices are ours):
  * the air-relative velocity of segment j is taken at its mid-point, the mean of its end nodes'
    velocities minus the wind: ``v = (v_{j-1} + v_j)/2 - w``;
  * it is split into its tangential part ``v_t = (v.e_j) e_j`` and normal part ``v_n = v - v_t``;
  * normal (cross-flow) drag ``-1/2 rho Cdn d l_j |v_n| v_n`` on the projected area d*l_j, and
    tangential (skin-friction) drag ``-1/2 rho Cdt (pi d l_j) |v_t| v_t`` on the wetted area;
  * the density is that at the segment mid-point height;
  * half the segment's force is lumped at each end node (the aircraft receives half of the top
    segment's force);
  * the payload is a sphere at the tip: ``-1/2 rho CD A |v| v`` with v its air-relative velocity,
    density at the tip height;
  * |v| is smoothed, ``|v| = sqrt(v.v + EPS^2)`` with EPS = 1e-3 m/s, so that the force is C-infinity
    (a plain norm has an undefined derivative where a velocity component vanishes, e.g. a link
    exactly normal to the flow has v_t = 0, and the optimiser needs second derivatives).  The
    relative change of a force is EPS^2 / (2 |v|^2): 5e-9 at 10 m/s, 5e-7 at 1 m/s.
Gravity: ``-m_j g k`` on every node, g = 9.80665 m/s^2 constant with altitude (paper §2).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from towcable.constants import G0

G = G0            # standard gravity [m/s^2], constant (paper §2; towcable.constants)
EPS = 1e-3        # velocity smoothing of |v| [m/s] (module docstring)


def _unit_components(theta, phi, sin, cos):
    """The components of e_j (eqs 2-3), with the sine and cosine of the caller's kind (CasADi or numpy)."""
    return sin(theta), cos(theta) * sin(phi), cos(theta) * cos(phi)


def unit_vector(theta, phi):
    """e_j of eqs 2-3: unit vector along a link, pointing up the cable (from node j to node j-1)."""
    return ca.vertcat(*_unit_components(theta, phi, ca.sin, ca.cos))


def unit_vector_np(theta, phi):
    """e_j of eqs 2-3 for numbers: element-wise for arrays of angles (3 x K for K samples)."""
    return np.array(_unit_components(theta, phi, np.sin, np.cos))


def node_positions(r0, lengths, thetas, phis, unit=unit_vector):
    """[r_0, r_1, ..., r_n] by eqs 1-3 generalised; ``lengths`` = [l_1, ..., l_n]."""
    out = [r0]
    for l, th, ph in zip(lengths, thetas, phis):
        out.append(out[-1] - l * unit(th, ph))
    return out


def node_positions_np(r0, lengths, thetas, phis):
    """Node positions [r_0, ..., r_n] as a 3 x (n+1) array [m, paper frame] (eqs 1-3, numbers)."""
    return np.array(node_positions(np.asarray(r0, float), lengths, thetas, phis, unit_vector_np)).T


def tip_np(r0, lengths, thetas, phis):
    """The tip r_n [m] (3, or 3 x K for arrays of K samples of r0, lengths and angles): eqs 1-3, numbers."""
    return node_positions(np.asarray(r0, float), lengths, thetas, phis, unit_vector_np)[-1]


def _unit_partials(theta, phi, sin, cos):
    """d e_j / d theta_j and d e_j / d phi_j (the derivatives of eqs 2-3's components)."""
    return ((cos(theta), -sin(theta) * sin(phi), -sin(theta) * cos(phi)),
            (0.0, cos(theta) * cos(phi), -cos(theta) * sin(phi)))


def chain_tip_np(r0, lengths, angles):
    """(tip [3], d tip / d angles [3 x 2n]) for numbers: eqs 1-3 and their exact derivative with
    respect to angles = [th_1, ph_1, ..., th_n, ph_n] [rad] (for fitting link angles to a measured tip)."""
    tip = np.array(r0, float)
    n = len(lengths)
    J = np.empty((3, 2 * n))
    for j in range(n):
        th, ph, l = float(angles[2 * j]), float(angles[2 * j + 1]), float(lengths[j])
        tip -= l * np.array(_unit_components(th, ph, math.sin, math.cos))
        d_th, d_ph = _unit_partials(th, ph, math.sin, math.cos)
        J[:, 2 * j] = [-l * v for v in d_th]
        J[:, 2 * j + 1] = [-l * v for v in d_ph]
    return tip, J


def mass_per_length(cable):
    """rho_c * pi d^2 / 4 [kg/m]."""
    return cable.density_kgpm3 * math.pi * cable.diameter_m ** 2 / 4.0


def node_masses(cable, payload, total_length, n):
    """Masses of the n cable nodes (eq 23 generalised): total cable mass / n each, + payload at the tip."""
    m = mass_per_length(cable) * total_length / n
    return [m] * (n - 1) + [m + payload.mass_kg]


def smooth_norm(v):
    """|v| smoothed: sqrt(v.v + EPS^2)."""
    return ca.sqrt(ca.dot(v, v) + EPS ** 2)


def segment_force(v_top, v_bottom, e, length, rho, cable, wind):
    """Aerodynamic force [N] on one segment as an inclined cylinder (whole segment; lump half to each end).

    v_top, v_bottom: inertial velocities of its end nodes; e: unit vector along it; wind: air velocity.
    """
    v = 0.5 * (v_top + v_bottom) - wind
    vt_scalar = ca.dot(v, e)
    v_t = vt_scalar * e
    v_n = v - v_t
    d = cable.diameter_m
    f_n = -0.5 * rho * cable.cd_normal * d * length * smooth_norm(v_n) * v_n
    f_t = -0.5 * rho * cable.cd_tangential * math.pi * d * length * ca.sqrt(vt_scalar ** 2 + EPS ** 2) * v_t
    return f_n + f_t


def payload_force(v_tip, rho, payload, wind):
    """Sphere drag on the payload [N]: -1/2 rho CD A |v| v, v air-relative."""
    v = v_tip - wind
    return -0.5 * rho * payload.cd * payload.area_m2 * smooth_norm(v) * v
