"""The shadow cable (companion/observer.py) with the model itself as the truth: a manoeuvre of the
paper model (bank, pull, reel out and in) integrated by scipy's DOP853, sampled like telemetry at
50 Hz.  Driven by the measured aircraft states, the winch and the commanded throttle, the shadow
must reproduce the truth's cable (its tip bias stays near zero: the model is consistent with itself),
the low-passed bias must lag a step in the tip as a first-order filter, and during a payload position
loss the model-propagated tip must stay on the truth."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from companion.model import build
from companion.model.equilibrium import trim
from companion.observer import ShadowCable
from towcable.params import load_scenario


@pytest.fixture(scope="module")
def truth():
    m = build(load_scenario("params/scenarios/paper.toml"))
    eq = trim(m, 50.0, 500.0, 10.0, (-2000.0, -200.0))

    def u(t):
        return np.array([1.0 if t < 2 else -1.0 if t < 4 else 0.0, eq.eta + 0.05 * math.sin(t),
                         0.02 * math.sin(t), 0.08 * math.cos(0.7 * t)])
    sol = solve_ivp(lambda t, z: np.asarray(m.f(z, u(t))).ravel(), (0.0, 6.0), eq.zeta, method="DOP853",
                    rtol=1e-10, atol=1e-10, dense_output=True)
    return m, eq, u, sol


def _run(truth, lost=(), step=np.zeros(3), t_step=None, tau=3.0):
    m, eq, u, sol = truth
    obs = ShadowCable(m, eq, bias_tau_s=tau)
    out = []
    for k in range(301):
        t = 0.02 * k
        z = sol.sol(t)
        tip = np.asarray(m.tip(z)).ravel() + (step if t_step is not None and t >= t_step else 0.0)
        fresh = not (lost and lost[0] <= t < lost[1])
        o = obs.update(t, z, tip, lambda tt: float(u(tt)[1]), tip_fresh=fresh)
        out.append((t, o, np.asarray(m.tip(z)).ravel()))
    return out


def test_shadow_reproduces_the_model_through_a_manoeuvre(truth):
    worst = max(np.linalg.norm(o.tip_bias) for _, o, _ in _run(truth))
    print("largest tip bias with the model as truth [m]:", worst)
    assert worst < 0.5
    assert all(o.tip_source == "given" for _, o, _ in _run(truth)[:3])


def test_model_propagated_tip_during_a_payload_loss(truth):
    res = _run(truth, lost=(2.0, 4.0))
    during = [(o, tip) for t, o, tip in res if 2.0 <= t < 4.0]
    assert all(o.tip_source == "model" for o, _ in during)
    err = max(np.linalg.norm(o.tip - tip) for o, tip in during)
    print("model-propagated tip vs truth during the loss [m]:", err)
    assert err < 0.5
    held = during[0][0].tip_bias
    assert all(np.array_equal(o.tip_bias, held) for o, _ in during)      # the bias is held meanwhile


def test_slow_bias_is_a_first_order_lag(truth):
    d = np.array([0.0, 5.0, 0.0])
    res = _run(truth, step=d, t_step=1.0, tau=2.0)
    for t, o, _ in res:
        if t >= 1.0:
            assert np.linalg.norm(o.tip_bias - d) < 0.5
            want = d * (1.0 - math.exp(-(t - 1.0) / 2.0))
            assert np.linalg.norm(o.tip_bias_slow - want) < 0.5 + 5.0 * 0.02 / 2.0, t


def test_shadow_flies_in_the_wind_it_is_given():
    """The truth is the model built with the wind scenario's 5 m/s crosswind (trimmed and manoeuvred
    in it); the shadow is the *calm* model given that wind (``wind=``, f_w): it reproduces the truth's
    cable from its start (the trim at the air-relative velocity) on.  Without the wind it does not
    (the check can fail)."""
    wind = np.array([-0.868, 4.924, 0.0])
    mw = build(load_scenario("params/scenarios/wind.toml"))
    calm = build(load_scenario("params/scenarios/paper.toml"))
    eqw = trim(mw, 50.0, 500.0, 10.0, (-2000.0, -200.0))
    eqc = trim(calm, 50.0, 500.0, 10.0, (-2000.0, -200.0))

    def u(t):
        return np.array([0.0, eqw.eta + 0.05 * math.sin(t), 0.02 * math.sin(t), 0.06 * math.cos(0.7 * t)])
    sol = solve_ivp(lambda t, z: np.asarray(mw.f(z, u(t))).ravel(), (0.0, 5.0), eqw.zeta, method="DOP853",
                    rtol=1e-10, atol=1e-10, dense_output=True)
    worst = {}
    for given in (wind, None):
        obs = ShadowCable(calm, eqc)
        w = 0.0
        for k in range(251):
            t = 0.02 * k
            z = sol.sol(t)
            o = obs.update(t, z, np.asarray(mw.tip(z)).ravel(), lambda tt: float(u(tt)[1]), wind=given)
            w = max(w, float(np.linalg.norm(o.tip_bias)))
        worst["given" if given is not None else "none"] = w
    print("largest tip bias, calm shadow in the truth's wind / without it [m]:", worst)
    assert worst["given"] < 0.5
    assert worst["none"] > 5.0
