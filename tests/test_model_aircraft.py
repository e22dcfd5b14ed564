"""The aircraft part of companion.model against the paper's eqs (13)-(15) evaluated directly.

With no wind and no aerodynamic force on the cable (Cdn = Cdt = 0; the payload keeps its drag), the
only force the cable exerts on the aircraft is the tension of the top link, -T_1 e_1.  Taking T_1
from the model's own ``tensions`` function, the model's (Vdot, gammadot, chidot) must equal

    m0 Vdot            = T cos(alpha) - D - m0 g sin(gamma)          + F_c . t          (13)
    m0 V gammadot      = (L + T sin(alpha)) cos(mu) - m0 g cos(gamma) + F_c . n_gamma   (14)
    m0 V cos(gamma) chidot = (L + T sin(alpha)) sin(mu)              + F_c . n_chi      (15)

with L = q S CLa alpha, D = q S (CD0 + k CL^2), T = Tmax eta (16), q = rho V^2 / 2 and
t = (cg cc, cg sc, sg), n_gamma = (-sg cc, -sg sc, cg), n_chi = (-sc, cc, 0).  Eq (15) is printed
without the cos(gamma); the paper's eqs (17)-(18), derived from it, have it, and a horizontal turn
rate needs the horizontal speed V cos(gamma): we test the corrected form.  With the cable force
zero (T_1 = 0) this is exactly eqs 13-15.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from companion.model import build
from towcable.isa import density_fn
from towcable.params import default_scenario_path, load_scenario

G = 9.80665


def test_aircraft_equations_are_eqs_13_to_15():
    s = load_scenario(default_scenario_path())
    s = dataclasses.replace(s, cable=dataclasses.replace(s.cable, cd_normal=0.0, cd_tangential=0.0),
                            wind=dataclasses.replace(s.wind, velocity_mps=[0.0, 0.0, 0.0]))
    model = build(s)
    ac, ix, n = s.aircraft, model.index, model.n
    rho = density_fn(s.atmosphere)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(30):
        z = np.zeros(model.nx)
        z[ix["theta"]] = rng.uniform(-1, 1, n)
        z[ix["phi"]] = rng.uniform(-1, 1, n)
        z[ix["thetadot"]] = rng.uniform(-0.3, 0.3, n)
        z[ix["phidot"]] = rng.uniform(-0.3, 0.3, n)
        z[ix["z"]] = rng.uniform(100, 3000)
        z[ix["l1"]] = rng.uniform(100, 500)
        V, gam, chi = rng.uniform(35, 70), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3)
        alpha, mu = rng.uniform(-0.05, 0.2), rng.uniform(-0.8, 0.8)
        z[ix["V"]], z[ix["gamma"]], z[ix["chi"]] = V, gam, chi
        z[ix["alpha"]], z[ix["mu"]], z[ix["l1dot"]] = alpha, mu, rng.uniform(-5, 5)
        u = np.array([rng.uniform(-2, 2), rng.uniform(0, 1), 0.1, -0.1])
        zd = np.asarray(model.f(z, u)).ravel()

        T1 = float(np.asarray(model.tensions(z, u)).ravel()[0])
        th1, ph1 = z[ix["theta"][0]], z[ix["phi"][0]]
        e1 = np.array([math.sin(th1), math.cos(th1) * math.sin(ph1), math.cos(th1) * math.cos(ph1)])
        Fc = -T1 * e1
        cg, sg, cc, sc = math.cos(gam), math.sin(gam), math.cos(chi), math.sin(chi)
        t_ax, n_g, n_c = np.array([cg * cc, cg * sc, sg]), np.array([-sg * cc, -sg * sc, cg]), np.array([-sc, cc, 0.0])
        q = 0.5 * float(rho(z[ix["z"]])) * V ** 2
        CL = ac.cl_alpha_per_rad * alpha
        L = q * ac.wing_area_m2 * CL
        D = q * ac.wing_area_m2 * (ac.cd0 + ac.induced_drag_k * CL ** 2)
        T = ac.thrust_max_N * u[1]                                                   # (16)
        m0 = ac.mass_kg
        Vdot = (T * math.cos(alpha) - D - m0 * G * sg + Fc @ t_ax) / m0               # (13)
        gdot = ((L + T * math.sin(alpha)) * math.cos(mu) - m0 * G * cg + Fc @ n_g) / (m0 * V)   # (14)
        cdot = ((L + T * math.sin(alpha)) * math.sin(mu) + Fc @ n_c) / (m0 * V * cg)  # (15), with cos(gamma)
        got = zd[[ix["V"] + 0, ix["V"] + 1, ix["V"] + 2]]
        want = np.array([Vdot, gdot, cdot])
        worst = max(worst, np.abs(got - want).max() / (np.abs(want).max() + 1e-3))
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
    print(f"max relative difference to eqs 13-15: {worst:.1e}")


def test_positive_bank_turns_east():
    """Frame check (towcable/frames.py): heading North, mu > 0 gives chidot > 0 (towards East)."""
    s = load_scenario(default_scenario_path())
    model = build(s)
    ix = model.index
    z = np.zeros(model.nx)
    z[ix["theta"]] = [0.6, 0.5]
    z[ix["z"]], z[ix["l1"]], z[ix["V"]], z[ix["alpha"]], z[ix["mu"]] = 500, 300, 50, 0.1, 0.3
    zd = np.asarray(model.f(z, [0, 0.3, 0, 0])).ravel()
    assert zd[ix["chi"]] > 0.02
    z[ix["mu"]] = -0.3
    assert np.asarray(model.f(z, [0, 0.3, 0, 0])).ravel()[ix["chi"]] < -0.02
