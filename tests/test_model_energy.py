"""Energy balances of companion.model in vacuum (no aerodynamic forces, throttle 0).

1. Constant cable length: gravity is the only active force and the hinges are ideal, so the energy
   E = sum_j (1/2 m_j |v_j|^2 + m_j g z_j) (aircraft + nodes) is conserved.
2. Reeling (l1 prescribed): derivation of the balance.  Kane's equations (20)-(22) state
   sum_j (F_j - m_j a_j) . dv_j/dqdot_k = 0 for every k.  Multiply by qdot_k and sum: the actual
   velocity is v_j = sum_k (dv_j/dqdot_k) qdot_k + (dr_j/dl1) l1dot, and dr_j/dl1 = -e_1 for every
   cable node j >= 1 (0 for the aircraft), so

       sum_j m_j a_j . v_j = sum_j F_j . v_j + l1dot e_1 . sum_{j>=1} (F_j - m_j a_j)
                           = sum_j F_j . v_j - T_1 l1dot,

   with T_1 e_1 = sum_{j>=1} (m_j a_j - F_j) the tension of the reeled link.  With F_j = -m_j g k
   the first term is -d/dt(sum m_j g z_j) at constant mass.  But eq (23) makes the node masses grow
   with l1: m_j = mu_c (l1 + l2 + ... + ln)/n (+ m_p at the tip), so dm_j/dt = mu_c l1dot / n for each
   of the n cable nodes, and

       dE/dt = -T_1 l1dot + (mu_c l1dot / n) sum_{j=1..n} (|v_j|^2 / 2 + g z_j).

   The first term is the work of the reel force on the cable (the winch brake absorbs T_1 l1dot
   while paying out); the second is the energy the added cable mass carries: Kane's form uses
   m_j a_j rather than d(m_j v_j)/dt, which is the same as saying the new mass appears already at
   its node's position with its node's velocity, bringing its kinetic and potential energy with it.
   The test integrates both terms beside the state and checks the balance, and that it does *not*
   close without the mass term (so the term is real, not noise).
"""
from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from companion.model import build
from towcable.params import default_scenario_path, load_scenario

G = 9.80665


def vacuum_scenario():
    s = load_scenario(default_scenario_path())
    return dataclasses.replace(s, atmosphere=dataclasses.replace(s.atmosphere, model="vacuum"))


def disturbed_state(model):
    ix = model.index
    z = np.zeros(model.nx)
    z[ix["theta"]] = [0.5, 0.3]
    z[ix["phi"]] = [0.15, -0.2]
    z[ix["thetadot"]] = [0.2, -0.15]
    z[ix["phidot"]] = [0.1, 0.25]
    z[ix["x"]], z[ix["y"]], z[ix["z"]] = -2000.0, -200.0, 500.0
    z[ix["l1"]] = 300.0
    z[ix["V"]], z[ix["gamma"]], z[ix["chi"]] = 50.0, 0.1, 0.17
    z[ix["alpha"]], z[ix["mu"]] = 0.08, 0.1
    return z


def test_energy_conserved_in_vacuum():
    model = build(vacuum_scenario())
    z0 = disturbed_state(model)
    u = np.zeros(4)
    f = lambda t, z: np.asarray(model.f(z, u)).ravel()  # noqa: E731
    sol = solve_ivp(f, (0.0, 20.0), z0, method="DOP853", rtol=1e-12, atol=1e-10, dense_output=False,
                    t_eval=np.linspace(0, 20, 201))
    assert sol.success
    E = np.array([float(model.energy(z)) for z in sol.y.T])
    drift = np.abs(E - E[0]).max() / abs(E[0])
    # scale independent of the potential's datum: the kinetic energy at the start
    ke0 = E[0] - sum(float(m) * G * zz for m, zz in zip(np.asarray(model.node_masses(z0)).ravel(),
                                                       np.asarray(model.nodes(z0))[2]))
    print(f"vacuum, constant length: relative energy drift {drift:.2e} (of E0), "
          f"{np.abs(E - E[0]).max() / ke0:.2e} (of initial kinetic energy), {sol.nfev} f evaluations")
    assert drift < 1e-8
    # and the motion was not trivial: the cable swung relative to the aircraft
    ix = model.index
    assert np.ptp(sol.y[ix["theta"][1]]) > 0.5


def test_reeling_energy_balance_in_vacuum():
    scn = vacuum_scenario()
    model = build(scn)
    n = model.n
    ix = model.index
    mu_c = scn.cable.density_kgpm3 * math.pi * scn.cable.diameter_m ** 2 / 4
    # prescribed reel: l1ddot(t) = A sin(w t): pays out and stops, l1dot = A/w (1 - cos w t)
    A, w = 1.0, 2 * math.pi / 10.0

    zs, us = ca.SX.sym("z", model.nx), ca.SX.sym("u", 4)
    T1 = model.tensions(zs, us)[0]
    vel, nodes = model.node_velocities(zs), model.nodes(zs)
    l1d = zs[ix["l1dot"]]
    spec = sum(0.5 * ca.dot(vel[:, j], vel[:, j]) + G * nodes[2, j] for j in range(1, n + 1))
    aug = ca.Function("aug", [zs, us], [ca.vertcat(model.f(zs, us), -T1 * l1d, mu_c * l1d / n * spec)])

    def rhs(t, y):
        u = np.array([A * math.sin(w * t), 0.0, 0.0, 0.0])
        return np.asarray(aug(y[:model.nx], u)).ravel()

    z0 = disturbed_state(model)
    y0 = np.concatenate([z0, [0.0, 0.0]])
    sol = solve_ivp(rhs, (0.0, 15.0), y0, method="DOP853", rtol=1e-12, atol=1e-10, t_eval=np.linspace(0, 15, 151))
    assert sol.success
    E = np.array([float(model.energy(y[:model.nx])) for y in sol.y.T])
    W_reel, E_mass = sol.y[model.nx], sol.y[model.nx + 1]
    err = np.abs(E - E[0] - W_reel - E_mass).max() / abs(E[0])
    without = np.abs(E - E[0] - W_reel).max() / abs(E[0])
    paid_out = sol.y[ix["l1"], -1] - z0[ix["l1"]]
    print(f"reeling {paid_out:.1f} m in vacuum: energy balance error {err:.2e} of E0; "
          f"without the added-mass term {without:.2e}; reel work {W_reel[-1]:.4g} J, added-mass energy {E_mass[-1]:.4g} J")
    assert paid_out > 10.0
    assert err < 1e-8
    assert without > 1e3 * err
