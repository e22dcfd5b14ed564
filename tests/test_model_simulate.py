"""The companion's one integrator (companion/model/simulate.py): fixed-step RK4 as a CasADi Function.

Checked against scipy's DOP853 at rtol = atol = 1e-11 on a manoeuvre of the paper model (reel out then
in, attitude rates, from the equilibrium): the error falls as h^4 (the observed order between
successive halvings is 4 within 0.3), and the step size the flight uses (0.05 s) is accurate to
well under a millimetre of tip position over 4 s.  One mapaccum call equals the same steps taken
one at a time."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from companion.model import build
from companion.model.equilibrium import trim
from companion.model.simulate import Simulator, steps_for
from towcable.params import load_scenario

T = 4.0


@pytest.fixture(scope="module")
def case():
    m = build(load_scenario("params/scenarios/paper.toml"))
    eq = trim(m, 50.0, 500.0, 10.0, (-2000.0, -200.0))

    def u(t):
        return np.array([1.0 * math.sin(1.3 * t), eq.eta + 0.1 * math.sin(0.5 * t), 0.03 * math.cos(t),
                         0.1 * math.sin(0.7 * t)])
    ref = solve_ivp(lambda t, z: np.asarray(m.f(z, u(t))).ravel(), (0.0, T), eq.zeta, method="DOP853",
                    rtol=1e-11, atol=1e-11)
    assert ref.success
    return m, eq, u, ref.y[:, -1]


def test_rk4_converges_at_fourth_order(case):
    m, eq, u, z_ref = case
    errs = []
    for n in (10, 20, 40, 80):
        z = m.simulate(eq.zeta, u, T / n, n)[-1]
        errs.append(float(np.max(np.abs(z - z_ref))))
    orders = [math.log2(a / b) for a, b in zip(errs, errs[1:])]
    print("max state errors", errs, "observed orders", orders)
    assert all(abs(p - 4.0) < 0.3 for p in orders), orders


def test_flight_step_size_is_accurate(case):
    m, eq, u, z_ref = case
    n, h = steps_for(T, 0.05)
    z = m.simulate(eq.zeta, u, h, n)[-1]
    tip_err = np.linalg.norm(np.asarray(m.tip(z)).ravel() - np.asarray(m.tip(z_ref)).ravel())
    print("tip error at h = 0.05 s over 4 s:", tip_err)
    assert tip_err < 1e-3


def test_one_call_equals_single_steps(case):
    m, eq, u, _ = case
    sim = Simulator(m.f)
    n, h = 12, 0.05
    Z = sim.simulate(eq.zeta, u, h, n, t0=0.3)
    z = eq.zeta.copy()
    for k in range(n):
        t = 0.3 + k * h
        z = np.asarray(sim.step(z, u(t), u(t + 0.5 * h), u(t + h), h)).ravel()
        assert np.allclose(Z[k + 1], z, rtol=1e-13, atol=1e-12)
    held = sim.simulate(eq.zeta, eq.u, h, 3)
    assert held.shape == (4, m.nx) and np.array_equal(held[0], eq.zeta)
    assert steps_for(1.0, 0.3) == (4, 0.25) and steps_for(0.0, 0.05) == (1, 0.0)
