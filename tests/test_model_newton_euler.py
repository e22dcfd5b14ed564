"""Kane's equations of companion.model against an independent Newton–Euler formulation.

At random states and controls, with air on (ISA density, a 3-D wind), for 2 and 5 links, and with
the cable being reeled (l1dot, l1ddot nonzero): the node accelerations implied by the model's
zeta_dot equal those of tests/newton_euler_reference.py (node Newton's laws with the link tensions as
unknowns plus the twice-differentiated link-length constraints, one numpy linear system), and the
model's ``tensions`` equal the Newton–Euler tensions.
"""
from __future__ import annotations

import dataclasses
import sys

from pathlib import Path

import numpy as np
import pytest

from companion.model import build
from towcable.params import default_scenario_path, load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))   # the reference sits beside this file
import newton_euler_reference as ref  # noqa: E402


def windy_scenario():
    s = load_scenario(default_scenario_path())
    return dataclasses.replace(s, wind=dataclasses.replace(s.wind, velocity_mps=[6.0, -9.0, 1.5]))


def random_state(rng, model):
    n, ix = model.n, model.index
    z = np.zeros(model.nx)
    z[ix["theta"]] = rng.uniform(-1.0, 1.0, n)
    z[ix["phi"]] = rng.uniform(-1.0, 1.0, n)
    z[ix["x"]], z[ix["y"]], z[ix["z"]] = rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3), rng.uniform(200, 2000)
    z[ix["l1"]] = rng.uniform(60, 500)
    z[ix["thetadot"]] = rng.uniform(-0.4, 0.4, n)
    z[ix["phidot"]] = rng.uniform(-0.4, 0.4, n)
    z[ix["V"]] = rng.uniform(35, 70)
    z[ix["gamma"]] = rng.uniform(-0.4, 0.4)
    z[ix["chi"]] = rng.uniform(-np.pi, np.pi)
    z[ix["l1dot"]] = rng.uniform(-6, 6)
    z[ix["alpha"]] = rng.uniform(-0.05, 0.2)
    z[ix["mu"]] = rng.uniform(-0.7, 0.7)
    u = np.array([rng.uniform(-2, 2), rng.uniform(0, 1), rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3)])
    return z, u


@pytest.mark.parametrize("n_links", [2, 5])
def test_kane_equals_newton_euler(n_links):
    scn = windy_scenario()
    model = build(scn, n_links)
    assert model.n == n_links and model.nx == 4 * n_links + 10
    rng = np.random.default_rng(100 + n_links)
    worst_a = worst_T = 0.0
    for _ in range(20):
        zeta, u = random_state(rng, model)
        zd = np.asarray(model.f(zeta, u)).ravel()
        a_kane = ref.accelerations_from_zeta_dot(zeta, zd, u, model.n, model.lower_lengths)
        a_ne, T_ne = ref.newton_euler(scn, zeta, u, model.n, model.lower_lengths)
        scale_a = np.abs(a_ne).max() + 1.0
        worst_a = max(worst_a, np.abs(a_kane - a_ne).max() / scale_a)
        T = np.asarray(model.tensions(zeta, u)).ravel()
        worst_T = max(worst_T, np.abs(T - T_ne).max() / (np.abs(T_ne).max() + 1.0))
        # the kinematic half of zeta_dot: eqs 7-9 and the rates
        ix = model.index
        assert zd[ix["l1"]] == zeta[ix["l1dot"]] and zd[ix["l1dot"]] == u[0]
        assert zd[ix["alpha"]] == u[2] and zd[ix["mu"]] == u[3]
        np.testing.assert_array_equal(zd[ix["theta"]], zeta[ix["thetadot"]])
        _, r, v, *_ = ref.kinematics(scn, zeta, model.n, model.lower_lengths)
        np.testing.assert_allclose(zd[[ix["x"], ix["y"], ix["z"]]], v[0], rtol=1e-14, atol=1e-12)
        np.testing.assert_allclose(np.asarray(model.nodes(zeta)).T, r, rtol=1e-13, atol=1e-9)
        np.testing.assert_allclose(np.asarray(model.node_velocities(zeta)).T, v, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(np.asarray(model.tip(zeta)).ravel(), r[-1], rtol=1e-13, atol=1e-9)
    print(f"n={n_links}: max relative difference accelerations {worst_a:.2e}, tensions {worst_T:.2e}")
    assert worst_a < 1e-9
    assert worst_T < 1e-9


def test_mass_matrix_is_symmetric_positive_definite_and_solves():
    """M qdd = B holds for the qdd inside f (so the planner may use the implicit form)."""
    scn = windy_scenario()
    model = build(scn, 3)
    rng = np.random.default_rng(7)
    for _ in range(5):
        zeta, u = random_state(rng, model)
        M = np.asarray(model.mass_matrix(zeta, u))
        B = np.asarray(model.rhs(zeta, u)).ravel()
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-9 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0
        zd = np.asarray(model.f(zeta, u)).ravel()
        ix = model.index
        rates = np.empty(2 * model.n)
        rates[0::2], rates[1::2] = zd[ix["thetadot"]], zd[ix["phidot"]]
        a0 = ref.accelerations_from_zeta_dot(zeta, zd, u, model.n, model.lower_lengths)[0]
        qdd = np.concatenate([a0, rates])
        np.testing.assert_allclose(M @ qdd, B, rtol=0, atol=1e-9 * (np.abs(B).max() + np.abs(M).max()))
        # the implicit form: zeta_dot from (zeta, u, qdd) with qdd solved from M, B is f
        qdd_solved = np.linalg.solve(M, B)
        np.testing.assert_allclose(np.asarray(model.qdd_to_zdot(zeta, u, qdd_solved)).ravel(), zd,
                                   rtol=1e-10, atol=1e-10)
        assert model.q_names[:5] == ["x", "y", "z", "theta1", "phi1"]


def test_reference_satisfies_its_constraints():
    """The reference itself: its accelerations keep every link length's second derivative as prescribed."""
    scn = load_scenario(default_scenario_path())
    scn = dataclasses.replace(scn, wind=dataclasses.replace(scn.wind, velocity_mps=[3.0, -4.0, 0.5]))
    rng = np.random.default_rng(1)
    n, lower = 3, [150.0, 150.0]
    zeta = np.zeros(4 * n + 10)
    zeta[0:2 * n] = rng.uniform(-0.8, 0.8, 2 * n)
    zeta[2 * n:2 * n + 4] = [0, 0, 500, 250]
    zeta[2 * n + 4:4 * n + 4] = rng.uniform(-0.3, 0.3, 2 * n)
    zeta[4 * n + 4:] = [50, 0.1, 0.4, 2.0, 0.07, 0.2]
    u = [1.5, 0.4, 0, 0]
    a, T = ref.newton_euler(scn, zeta, u, n, lower)
    # total momentum balance: sum m a = sum F (tensions are internal)
    F, m, _ = ref.external_forces(scn, zeta, u, n, lower)
    np.testing.assert_allclose((m[:, None] * a).sum(0), F.sum(0), rtol=0, atol=1e-8 * np.abs(F).max())
    # the solved accelerations keep every link's (|d_j|^2)'' = (l_j^2)'': 2(d'.d' + d.d'') = 2(l'^2 + l l'')
    _, r, v, es, eds, lengths, ldots = ref.kinematics(scn, zeta, n, lower)
    for j in range(n):
        d, dd, ddd = r[j] - r[j + 1], v[j] - v[j + 1], a[j] - a[j + 1]
        assert abs(np.linalg.norm(d) - lengths[j]) < 1e-9 * lengths[j]
        lhs = np.dot(dd, dd) + np.dot(d, ddd)
        rhs = ldots[j] ** 2 + lengths[j] * (u[0] if j == 0 else 0.0)
        assert abs(lhs - rhs) < 1e-9 * (abs(rhs) + np.dot(dd, dd))
    assert np.all(T > 0)     # a towed cable pulls
