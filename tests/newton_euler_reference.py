"""An independent Newton–Euler formulation of the towed system, in plain numpy, for the model tests
(tests/test_model_newton_euler.py, tests/test_equilibrium.py; its own check is in the former).

Nothing here comes from companion.model except the smoothing constant EPS (a definition, shared so
both sides smooth |v| identically).  The state layout is re-derived from eq 28; the aircraft's forces
are built in NED with cross products (the model writes the axes out in the left-handed paper
frame, without them); the cable's constraint forces are unknown link tensions:

    node 0 (aircraft):  m_0 a_0 = F_0 - T_1 e_1
    node j = 1..n:      m_j a_j = F_j + T_j e_j - T_{j+1} e_{j+1}        (T_{n+1} = 0)
    link j:             |d_j|^2 = l_j^2,  d_j = r_{j-1} - r_j = l_j e_j, differentiated twice:
                        l_j e_j . (a_{j-1} - a_j) = l_jdot^2 + l_j l_jddot - |d_jdot|^2

solved as one linear system of size 3(n+1) + n for the accelerations and tensions.
"""
from __future__ import annotations

import math

import numpy as np

from companion.model.cable import EPS
from towcable.constants import G0 as G


def unpack(zeta, n):
    z = np.asarray(zeta, float).ravel()
    th, ph = z[0:2 * n:2], z[1:2 * n:2]
    b = 2 * n
    r0, l1 = z[b:b + 3], z[b + 3]
    b += 4
    thd, phd = z[b:b + 2 * n:2], z[b + 1:b + 2 * n:2]
    b += 2 * n
    V, gam, chi, l1d, alpha, mu = z[b:b + 6]
    return dict(th=th, ph=ph, r0=r0, l1=l1, thd=thd, phd=phd, V=V, gam=gam, chi=chi, l1d=l1d, alpha=alpha, mu=mu)


def e_and_derivs(th, ph, thd, phd, thdd=0.0, phdd=0.0):
    """e = [sin th, cos th sin ph, cos th cos ph] and its first and second time derivatives."""
    s, c, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
    e = np.array([s, c * sp, c * cp])
    ed = np.array([c * thd, -s * sp * thd + c * cp * phd, -s * cp * thd - c * sp * phd])
    edd = np.array([
        -s * thd ** 2 + c * thdd,
        -c * sp * thd ** 2 - s * sp * thdd - 2 * s * cp * thd * phd + c * cp * phdd - c * sp * phd ** 2,
        -c * cp * thd ** 2 - s * cp * thdd + 2 * s * sp * thd * phd - c * sp * phdd - c * cp * phd ** 2,
    ])
    return e, ed, edd


def kinematics(scn, zeta, n, lower):
    """Positions, velocities, unit vectors, their rates, lengths and length rates of every link."""
    s = unpack(zeta, n)
    lengths = np.array([s["l1"]] + list(lower))
    ldots = np.zeros(n)
    ldots[0] = s["l1d"]
    V, g, c = s["V"], s["gam"], s["chi"]
    r = [s["r0"].copy()]
    v = [V * np.array([math.cos(g) * math.cos(c), math.cos(g) * math.sin(c), math.sin(g)])]   # eqs 7-9
    es, eds = [], []
    for j in range(n):
        e, ed, _ = e_and_derivs(s["th"][j], s["ph"][j], s["thd"][j], s["phd"][j])
        es.append(e)
        eds.append(ed)
        r.append(r[-1] - lengths[j] * e)
        v.append(v[-1] - (ldots[j] * e + lengths[j] * ed))
    return s, np.array(r), np.array(v), np.array(es), np.array(eds), lengths, ldots


def density(scn, z):
    a = scn.atmosphere
    if a.model == "vacuum":
        return 0.0
    h = a.ground_altitude_m + z
    return a.sea_level_density_kgpm3 * (1 - 0.0065 * h / a.sea_level_temperature_K) ** (G / (287.05287 * 0.0065) - 1)


def snorm(v):
    return math.sqrt(float(np.dot(v, v)) + EPS ** 2)


def aircraft_force_ned(scn, s, rho, wind):
    """Aero + thrust on the aircraft [paper frame], built in NED with cross products."""
    ac = scn.aircraft
    V, g, c = s["V"], s["gam"], s["chi"]
    v = V * np.array([math.cos(g) * math.cos(c), math.cos(g) * math.sin(c), math.sin(g)])
    va = v - wind
    va_ned = np.array([va[0], va[1], -va[2]])
    x_w = va_ned / np.linalg.norm(va_ned)
    y_w = np.cross([0.0, 0.0, 1.0], x_w)
    y_w /= np.linalg.norm(y_w)                       # right wing, horizontal
    z_w = np.cross(x_w, y_w)                         # "down" of the wind axes
    lift_dir = math.cos(s["mu"]) * (-z_w) + math.sin(s["mu"]) * y_w   # banked right by mu
    body = math.cos(s["alpha"]) * x_w + math.sin(s["alpha"]) * lift_dir
    q = 0.5 * rho * float(np.dot(va, va))
    cl = ac.cl_alpha_per_rad * s["alpha"]
    L = q * ac.wing_area_m2 * cl
    D = q * ac.wing_area_m2 * (ac.cd0 + ac.induced_drag_k * cl ** 2)
    T = ac.thrust_max_N * s["eta"]
    f_ned = -D * x_w + L * lift_dir + T * body
    return np.array([f_ned[0], f_ned[1], -f_ned[2]])


def external_forces(scn, zeta, u, n, lower):
    """F_j on every node [N], masses m_j [kg], and the kinematics."""
    s, r, v, es, eds, lengths, ldots = kinematics(scn, zeta, n, lower)
    s["eta"] = float(u[1])
    wind = np.array(scn.wind.velocity_mps, float)
    cb, pl = scn.cable, scn.payload
    mu_c = cb.density_kgpm3 * math.pi * cb.diameter_m ** 2 / 4
    m = np.full(n + 1, mu_c * lengths.sum() / n)
    m[0] = scn.aircraft.mass_kg
    m[n] += pl.mass_kg
    F = np.zeros((n + 1, 3))
    F[:, 2] -= m * G
    F[0] += aircraft_force_ned(scn, s, density(scn, r[0][2]), wind)
    for j in range(n):
        vm = 0.5 * (v[j] + v[j + 1]) - wind
        vt = np.dot(vm, es[j]) * es[j]
        vn = vm - vt
        rho = density(scn, 0.5 * (r[j][2] + r[j + 1][2]))
        fs = (-0.5 * rho * cb.cd_normal * cb.diameter_m * lengths[j] * snorm(vn) * vn
              - 0.5 * rho * cb.cd_tangential * math.pi * cb.diameter_m * lengths[j] * snorm(vt) * vt)
        F[j] += 0.5 * fs
        F[j + 1] += 0.5 * fs
    vp = v[n] - wind
    F[n] += -0.5 * density(scn, r[n][2]) * pl.cd * pl.area_m2 * snorm(vp) * vp
    return F, m, (s, r, v, es, eds, lengths, ldots)


def newton_euler(scn, zeta, u, n, lower):
    """Node accelerations (n+1) x 3 [m/s^2] and link tensions (n) [N] by the Newton–Euler system."""
    F, m, (s, r, v, es, eds, lengths, ldots) = external_forces(scn, zeta, u, n, lower)
    lddots = np.zeros(n)
    lddots[0] = u[0]
    N = 3 * (n + 1) + n
    A = np.zeros((N, N))
    b = np.zeros(N)
    for j in range(n + 1):
        A[3 * j:3 * j + 3, 3 * j:3 * j + 3] = m[j] * np.eye(3)
        b[3 * j:3 * j + 3] = F[j]
    for j in range(n):      # tension of link j+1 (index j): pulls node j+1 up along e, node j down
        col = 3 * (n + 1) + j
        A[3 * (j + 1):3 * (j + 1) + 3, col] = -es[j]
        A[3 * j:3 * j + 3, col] = es[j]
        row = 3 * (n + 1) + j
        d_dot = ldots[j] * es[j] + lengths[j] * eds[j]
        A[row, 3 * j:3 * j + 3] = lengths[j] * es[j]
        A[row, 3 * (j + 1):3 * (j + 1) + 3] = -lengths[j] * es[j]
        b[row] = ldots[j] ** 2 + lengths[j] * lddots[j] - float(np.dot(d_dot, d_dot))
    x = np.linalg.solve(A, b)
    return x[:3 * (n + 1)].reshape(n + 1, 3), x[3 * (n + 1):]


def accelerations_from_zeta_dot(zeta, zeta_dot, u, n, lower):
    """Node accelerations implied by a model's zeta_dot (eqs 10-12 forward, e'' for the links)."""
    s = unpack(zeta, n)
    zd = np.asarray(zeta_dot, float).ravel()
    b = 4 * n + 4
    thdd, phdd = zd[2 * n + 4:b:2], zd[2 * n + 5:b:2]
    Vd, gd, cd = zd[b], zd[b + 1], zd[b + 2]
    V, g, c = s["V"], s["gam"], s["chi"]
    a0 = np.array([
        Vd * math.cos(g) * math.cos(c) - V * gd * math.sin(g) * math.cos(c) - V * cd * math.sin(c) * math.cos(g),  # (10)
        Vd * math.cos(g) * math.sin(c) - V * gd * math.sin(g) * math.sin(c) + V * cd * math.cos(c) * math.cos(g),  # (11)
        Vd * math.sin(g) + V * gd * math.cos(g),                                                                 # (12)
    ])
    lengths = [s["l1"]] + list(lower)
    ld = [s["l1d"]] + [0.0] * (n - 1)
    ldd = [u[0]] + [0.0] * (n - 1)
    a = [a0]
    for j in range(n):
        e, ed, edd = e_and_derivs(s["th"][j], s["ph"][j], s["thd"][j], s["phd"][j], thdd[j], phdd[j])
        a.append(a[-1] - (ldd[j] * e + 2 * ld[j] * ed + lengths[j] * edd))
    return np.array(a)
