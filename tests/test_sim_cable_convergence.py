"""Steady straight tow: the discrete lumped cable (sim/cable.py, settled exactly by sim/cable_equilibrium.py)
converges at second order in the segment length to the continuous heavy, elastic towed-cable solution.

Continuous model (arc length s from the payload up, unstretched; phi above the horizontal; z up; the tow
point moves forward at V, no wind), integrated with scipy:
    dT/ds   = w sin(phi) + F (1+eps) cos^2(phi)
    T dphi/ds = w cos(phi) - R (1+eps) sin^2(phi)
    dx/ds   = (1+eps) cos(phi),   dz/ds = (1+eps) sin(phi),    eps = T/EA
    R = 1/2 rho(z) V^2 d Cdn,  F = 1/2 rho(z) V^2 pi d Cdt  (per stretched length, hence the 1+eps)
    payload end: T0 = sqrt(Dp^2 + Wp^2), tan(phi0) = Wp/Dp,  Dp = 1/2 rho V^2 Cd A, Wp = m_p g.
Signs: the tangential equation balances d(T t)/ds against gravity (0, -w) and the drag of the air coming
from ahead, u = (-V, 0), whose normal part pushes along +n = (-sin phi, cos phi) with R sin^2(phi) and
whose tangential part pushes along -t with F cos^2(phi) (derived in the test docstring of the project
note; checked here by the discrete model, which knows nothing of these equations).
"""
import math

import numpy as np
from scipy.integrate import solve_ivp

from towcable.isa import G0, density_fn
from towcable.params import Atmosphere, Cable, Payload
from sim.cable import TowCable

CABLE = Cable(name="steel", diameter_m=0.0025, density_kgpm3=7850.0, cd_normal=1.2, cd_tangential=0.01,
              youngs_modulus_Pa=1.0e11, damping_ratio=1.0)
PAYLOAD = Payload(name="sphere", mass_kg=150.0, area_m2=0.75, cd=1.0)
ATM = Atmosphere()
LENGTH, V, ALT = 600.0, 50.0, 500.0


def continuous_solution(length=LENGTH, V=V, alt_tow=ALT):
    """Tow force on the aircraft (NED, towing North) and tow-minus-tip offset (NED) of the continuous cable."""
    rho = density_fn(ATM)
    w = CABLE.mass_per_length_kgpm * G0
    EA = CABLE.youngs_modulus_Pa * CABLE.area_m2
    d = CABLE.diameter_m
    z_tip = alt_tow - 0.5 * length
    for _ in range(30):
        def rhs(s, y):
            T, phi, x, z = y
            r = rho(z_tip + z)
            R = 0.5 * r * V * V * d * CABLE.cd_normal
            F = 0.5 * r * V * V * math.pi * d * CABLE.cd_tangential
            st = 1.0 + T / EA
            return [w * math.sin(phi) + F * st * math.cos(phi) ** 2,
                    (w * math.cos(phi) - R * st * math.sin(phi) ** 2) / T,
                    st * math.cos(phi), st * math.sin(phi)]
        Dp = 0.5 * rho(z_tip) * V * V * PAYLOAD.cd * PAYLOAD.area_m2
        Wp = PAYLOAD.mass_kg * G0
        sol = solve_ivp(rhs, (0.0, length), [math.hypot(Dp, Wp), math.atan2(Wp, Dp), 0.0, 0.0],
                        method="DOP853", rtol=1e-12, atol=1e-10)
        T, phi, x, z = sol.y[:, -1]
        z_new = alt_tow - z
        if abs(z_new - z_tip) < 1e-9:
            break
        z_tip = z_new
    force = np.array([-T * math.cos(phi), 0.0, T * math.sin(phi)])
    offset = np.array([x, 0.0, -z])
    return force, offset


def discrete_solution(n):
    c = TowCable(CABLE, PAYLOAD, ATM, n, LENGTH, 1e6)
    tow = np.array([0.0, 0.0, -ALT])
    F = c.settle(tow, np.array([V, 0.0, 0.0]))
    return F, tow - c.tip_pos_ned


def test_steady_tow_converges_at_second_order():
    Fc, dc = continuous_solution()
    ns = np.array([5, 10, 20, 40])
    eF, ed = [], []
    for n in ns:
        F, dx = discrete_solution(n)
        eF.append(np.linalg.norm(F - Fc))
        ed.append(np.linalg.norm(dx - dc))
    eF, ed = np.array(eF), np.array(ed)
    pF = -np.polyfit(np.log(ns), np.log(eF), 1)[0]
    pd = -np.polyfit(np.log(ns), np.log(ed), 1)[0]
    print(f"\ntow force |F_c| = {np.linalg.norm(Fc):.2f} N, tip offset |d_c| = {np.linalg.norm(dc):.3f} m")
    for n, a, b in zip(ns, eF, ed):
        print(f"  N = {n:3d}: |dF| = {a:.4e} N   |d tip offset| = {b:.4e} m")
    print(f"  fitted order: force {pF:.3f}, tip offset {pd:.3f}")
    assert pF >= 1.7 and pd >= 1.7
    assert pF <= 2.5 and pd <= 2.5          # second order, not an accident of cancellation
    # and the finest discretisation is close in absolute terms
    assert eF[-1] < 1e-3 * np.linalg.norm(Fc)
    assert ed[-1] < 1e-3 * np.linalg.norm(dc)
