"""The shadow cable (companion/observer.py) with the model itself as the truth: a manoeuvre of the
paper model (bank, pull, reel out and in) integrated by scipy's DOP853, sampled like telemetry at
50 Hz.  Driven by the measured aircraft states, the winch and the commanded throttle, the shadow
must reproduce the truth's cable (its tip bias stays near zero: the model is consistent with itself),
the low-passed bias must lag a step in the tip as a first-order filter, and during a payload position
loss the model-propagated tip must stay on the truth."""
import math

import casadi as ca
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


# ------------------------------------------------------------------ the cable filter (companion/cable_ekf.py)
from companion.cable_ekf import CableEKF, tip_force_dynamics  # noqa: E402

F_TRUE = np.array([-150.0, 80.0, 60.0])       # the tip force of the synthetic truth [N]
TIP_STD, VEL_STD = 0.5, 0.2                   # its payload fixes' noise [m], [m/s]
WALK = 2.0                                    # the filter's force random walk [N/sqrt(s)] (the truth's is constant)
RATE_WALK = 0.001                             # its rates' random walk [rad/s/sqrt(s)] (the truth has none)


def test_tip_force_does_the_work_of_a_force_on_the_tip():
    """f_F (Kane with (d r_tip/d q)^T F added) against an independent statement of the same physics:
    the force changes the rate of the model's energy by exactly its power F . v_tip (the other forces
    are the same; l1dot = 0 so the reel does no work); F = 0 is f_w."""
    m = build(load_scenario("params/scenarios/paper.toml"))
    eq = trim(m, 50.0, 500.0, 10.0, (-2000.0, -200.0))
    fF = tip_force_dynamics(m)
    rng = np.random.default_rng(3)
    z = np.asarray(eq.zeta, float).copy()
    ix = m.index
    z[ix["thetadot"] + ix["phidot"]] = 0.05 * rng.standard_normal(2 * m.n)
    z[ix["theta"] + ix["phi"]] += 0.05 * rng.standard_normal(2 * m.n)
    z[ix["l1dot"]] = 0.0
    u = np.array([0.4, eq.eta, 0.01, -0.02])
    wind = np.array([1.0, -2.0, 0.0])
    assert np.allclose(np.asarray(fF(z, u, wind, np.zeros(3))), np.asarray(m.f_w(z, u, wind)), rtol=0, atol=1e-12)
    zs = ca.SX.sym("z", m.nx)
    dE = ca.Function("dE", [zs], [ca.jacobian(m.energy(zs), zs)])
    v_tip = np.asarray(m.node_velocities(z))[:, m.n]
    F = np.array([120.0, -60.0, 200.0])
    extra = float(np.asarray(dE(z)).ravel() @ (np.asarray(fF(z, u, wind, F)) - np.asarray(m.f_w(z, u, wind))).ravel())
    print("energy rate added [W]:", extra, "F . v_tip:", float(F @ v_tip))
    assert abs(extra - F @ v_tip) < 1e-6 * abs(F @ v_tip)


@pytest.fixture(scope="module")
def forced_truth():
    """The paper model with the constant tip force F_TRUE (f_F), manoeuvred for 30 s from the trim
    of the model *without* it (so the filter starts wrong), by DOP853."""
    m = build(load_scenario("params/scenarios/paper.toml"))
    eq = trim(m, 50.0, 500.0, 10.0, (-2000.0, -200.0))
    fF = tip_force_dynamics(m)

    def u(t):
        return np.array([0.5 if 5 < t < 8 else -0.5 if 8 < t < 11 else 0.0, eq.eta + 0.05 * math.sin(0.5 * t),
                         0.01 * math.sin(0.6 * t), 0.05 * math.cos(0.4 * t)])
    sol = solve_ivp(lambda t, z: np.asarray(fF(z, u(t), m.wind_default, F_TRUE)).ravel(), (0.0, 30.0), eq.zeta,
                    method="DOP853", rtol=1e-9, atol=1e-9, dense_output=True)
    return m, eq, u, sol


def _fly_filter(forced_truth, obs, lost=(), t_end=30.0, seed=1):
    """Telemetry at 50 Hz, payload fixes (noisy: TIP_STD, VEL_STD) at 20 Hz; returns [(t, obs, truth z)]."""
    m, eq, u, sol = forced_truth
    rng = np.random.default_rng(seed)
    out = []
    fix = None
    for k in range(int(round(t_end / 0.02)) + 1):
        t = 0.02 * k
        z = sol.sol(t)
        tp = 0.05 * math.floor(t / 0.05 + 1e-9)
        if fix is None or fix[0] != tp:
            zp = sol.sol(tp)
            fix = (tp, np.asarray(m.tip(zp)).ravel() + TIP_STD * rng.standard_normal(3),
                   np.asarray(m.node_velocities(zp))[:, m.n] + VEL_STD * rng.standard_normal(3))
        fresh = not (lost and lost[0] <= t < lost[1])
        o = obs.update(t, z, fix[1], lambda tt: float(u(tt)[1]), tip_fresh=fresh, tip_vel=fix[2], tip_t=fix[0])
        out.append((t, o, z))
    return out


def test_filter_recovers_the_tip_force_and_the_link_angles(forced_truth):
    """Started in the force-free trim, the filter finds the truth's link angles (the shadow, open loop,
    does not) and the tip force's part across the lower link (a force along a rigid link only changes
    its tension: that part is not observable); no stretch is invented for a rigid truth, and the
    normalised innovations are consistent with their dimension (the noise is the filter's R)."""
    m, eq, u, sol = forced_truth
    ekf = CableEKF(m, eq, tip_std_m=TIP_STD, tip_vel_std_mps=VEL_STD, force_walk_N_per_sqrt_s=WALK,
                   rate_walk_rad_s_per_sqrt_s=RATE_WALK)
    res = _fly_filter(forced_truth, ekf)
    shadow = ShadowCable(m, eq)
    ang = m.index["theta"] + m.index["phi"]
    late = [(o, z) for t, o, z in res if t >= 20.0]
    err = max(np.max(np.abs(o.zeta_model[ang] - z[ang])) for o, z in late)
    sh = [shadow.update(t, z, None, lambda tt: float(u(tt)[1])) for t, _, z in res]
    err_sh = max(np.max(np.abs(s.zeta_model[ang] - z[ang])) for s, (t, _, z) in zip(sh, res) if t >= 20.0)
    print("largest link-angle error after 20 s [rad]: filter", err, "shadow", err_sh)
    assert err < 0.01 and err_sh > 3 * err
    z = res[-1][2]
    e = np.asarray(m.tip(z)).ravel() - np.asarray(m.nodes(z))[:, m.n - 1]
    e /= np.linalg.norm(e)                                    # the lower link's direction
    across = lambda F: F - (F @ e) * e                         # noqa: E731
    print("tip force [N]:", ekf.force_N, "+-", ekf.force_std_N(), "true", F_TRUE, "stretch [m]", ekf.stretch_m)
    print("across the lower link [N]:", across(ekf.force_N), "true", across(F_TRUE))
    assert np.linalg.norm(across(ekf.force_N) - across(F_TRUE)) < 0.3 * np.linalg.norm(across(F_TRUE))
    assert abs(ekf.stretch_m) < 0.5
    st = ekf.stats()
    print("innovation statistics:", st)
    assert st["nis_dim"] == 6 and st["count"] == 601
    assert 0.5 * 6 < st["nis_mean"] < 1.5 * 6
    assert st["nis_above_95"] < 0.1


def test_filter_nis_flags_a_wrong_noise_model(forced_truth):
    """The same flight to a filter told the fixes are 5x better than they are: its NIS is far above
    its dimension (the statistic the flight reports detects the mismatch)."""
    m, eq, _, _ = forced_truth
    ekf = CableEKF(m, eq, tip_std_m=TIP_STD / 5, tip_vel_std_mps=VEL_STD / 5, force_walk_N_per_sqrt_s=WALK,
                   rate_walk_rad_s_per_sqrt_s=RATE_WALK)
    _fly_filter(forced_truth, ekf, t_end=10.0)
    assert ekf.stats()["nis_mean"] > 3 * 6


def test_filter_propagates_the_tip_through_a_payload_loss(forced_truth):
    """A 3-s payload loss after the filter has converged: its model tip, the force held, stays on the
    truth far better than the shadow's model tip + held bias."""
    m, eq, u, _ = forced_truth
    ekf = CableEKF(m, eq, tip_std_m=TIP_STD, tip_vel_std_mps=VEL_STD, force_walk_N_per_sqrt_s=WALK,
                   rate_walk_rad_s_per_sqrt_s=RATE_WALK)
    res = _fly_filter(forced_truth, ekf, lost=(20.0, 23.0), t_end=23.0)
    shadow = ShadowCable(m, eq)
    sh = _fly_filter(forced_truth, shadow, lost=(20.0, 23.0), t_end=23.0)
    during = [(o, s, z) for (t, o, z), (_, s, _) in zip(res, sh) if 20.0 <= t < 23.0]
    assert all(o.tip_source == "model" and s.tip_source == "model" for o, s, _ in during)
    e_f = max(np.linalg.norm(o.tip - np.asarray(m.tip(z)).ravel()) for o, _, z in during)
    e_s = max(np.linalg.norm(s.tip - np.asarray(m.tip(z)).ravel()) for _, s, z in during)
    print("largest tip error over the loss [m]: filter", e_f, "shadow", e_s)
    assert e_f < 1.5 and e_s > 2 * e_f
