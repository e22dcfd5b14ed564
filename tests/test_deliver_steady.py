"""The steady circular orbit of the companion's model (companion/deliver/steady.py) against the orbits
measured in the SITL (issue 16 / notes.md, hand-flown, calm air, aircraft at about L + 150 m) and against
the model's own dynamics.

* With the link count the delivery uses (``links_for_line``: none longer than 300 m), the model's steady
  orbit at the measured aircraft radius and airspeed reproduces each measured tip circle radius and tip
  speed within 20 %, and the bank and α the SITL needed within 2°; with two links the 1200 m line is
  more than 20 % off (why the delivery takes more links for long lines).
* The root finder's orbit is a solution of the model: integrating ζ̇ = f(ζ, u) (scipy DOP853) from it for
  one period comes back to the same state (a full turn of the rotating solution).
"""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import companion.model as cm
from companion.deliver.plan import links_for_line
from companion.deliver.steady import SteadyOrbitSolver, pendulum_estimate
from towcable.params import load_scenario

# aircraft radius [m], airspeed [m/s], line [m] -> tip circle radius [m], tip speed [m/s], bank [deg], α [deg]
MEASURED = [(150, 40, 600, 52.0, 14.0, 43.0, 10.8), (150, 50, 600, 32.0, 10.5, 56.0, 9.0),
            (150, 50, 1000, 18.0, 5.9, 56.0, 9.4), (150, 50, 1200, 14.0, 4.7, 56.0, 9.6)]


def _model(L, n):
    s = load_scenario("params/scenarios/paper.toml")
    ini = dataclasses.replace(s.initial, link_lengths_m=[L / n] * n, position_m=[0.0, 0.0, L + 150.0])
    return cm.build(dataclasses.replace(s, initial=ini))


@pytest.mark.parametrize("R,V,L,r_tip,v_tip,bank,alpha", MEASURED)
def test_model_orbit_matches_sitl(R, V, L, r_tip, v_tip, bank, alpha):
    n = links_for_line(L)
    o = SteadyOrbitSolver(_model(L, n)).solve(V, R, L + 150.0, L / n)
    assert o.residual < 1e-8
    assert o.tip_radius_m == pytest.approx(r_tip, rel=0.2)
    assert o.tip_speed_mps == pytest.approx(v_tip, rel=0.2)
    assert abs(o.mu_deg - bank) < 2.0 and abs(o.alpha_deg - alpha) < 2.0


def test_two_links_are_too_few_for_1200m():
    o = SteadyOrbitSolver(_model(1200.0, 2)).solve(50.0, 150.0, 1350.0, 600.0)
    assert abs(o.tip_radius_m / 14.0 - 1) > 0.2 and abs(o.tip_speed_mps / 4.7 - 1) > 0.2


def test_steady_orbit_is_a_periodic_solution_of_the_model():
    m = _model(600.0, 2)
    o = SteadyOrbitSolver(m).solve(40.0, 150.0, 750.0, 300.0, direction=-1, center_xy=(100.0, -50.0))
    z0 = o.zeta(0.0)[0]
    sol = solve_ivp(lambda t, z: np.asarray(m.f(z, o.u)).ravel(), (0, o.period_s), z0, method="DOP853",
                    rtol=1e-10, atol=1e-10)
    z1 = sol.y[:, -1]
    z1[m.index["chi"]] += 2 * math.pi                             # a left turn loses 2π of heading per lap
    assert np.max(np.abs(z1 - z0)[:-2]) < 1e-4                    # every state (α, μ are held) back again
    assert np.linalg.norm(np.asarray(m.tip(z1)).ravel() - np.asarray(m.tip(z0)).ravel()) < 1e-3
    # the same orbit seen half a period on is the rotated one: the tip on the circle, same radius
    tip_half = np.asarray(m.tip(o.zeta(o.period_s / 2)[0])).ravel()
    assert math.hypot(tip_half[0] - 100.0, tip_half[1] + 50.0) == pytest.approx(o.tip_radius_m, rel=1e-9)


def test_pendulum_estimate_limits():
    r, v = pendulum_estimate(150.0, 50.0, 1200.0)
    om = 50.0 / 150.0
    assert r == pytest.approx(150.0 / (om * om * 1200.0 / 9.80665 - 1))
    assert v == pytest.approx(om * r)
    with pytest.raises(ValueError):
        pendulum_estimate(150.0, 10.0, 100.0)                     # below resonance: no such orbit
