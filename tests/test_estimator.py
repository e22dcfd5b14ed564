"""Estimator: telemetry built from the model's own equilibria and trajectories (the truth here is
the model, so the unobserved joint has a known answer) -> eq-28 state.

Stated bounds (steady tow at a speed/heading other than the prior's): tip matched to 1 mm,
aircraft states exact to float precision, joint within 5 m and link angles within 1 deg of the
model's equilibrium; during a banked, pulling, reeling manoeuvre the joint stays within 10 m and
the theta rates within 0.02 rad/s.  (The sim-truth check of the same is in test_flight_sim.py.)"""
import math
import os

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import setpoints as sp
from companion.estimator import Estimator, place_nodes, state_index


@pytest.fixture(scope="module")
def model(paper_model):
    """The paper scenario's model (conftest's ``paper_model``, built once per session)."""
    return paper_model


def _telemetry(model, zeta, t):
    """(aircraft pos NED, vel NED, attitude, winch, tip NED, tip vel NED) of a model state."""
    ix = model.index
    x, y, z = zeta[ix["x"]], zeta[ix["y"]], zeta[ix["z"]]
    V, g, c = zeta[ix["V"]], zeta[ix["gamma"]], zeta[ix["chi"]]
    v = np.array([V * math.cos(g) * math.cos(c), V * math.cos(g) * math.sin(c), V * math.sin(g)])
    att = sp.euler_from_path(g, c, zeta[ix["alpha"]], zeta[ix["mu"]])
    nodes = np.asarray(model.nodes(zeta))
    vel = np.asarray(model.node_velocities(zeta))
    length = zeta[ix["l1"]] + sum(model.lower_lengths)
    ned = lambda p: (p[0], p[1], -p[2])  # noqa: E731
    return dict(pos=ned((x, y, z)), vel=ned(v), att=att, winch=(length, zeta[ix["l1dot"]], 100.0),
                tip=ned(nodes[:, -1]), tipv=ned(vel[:, -1]), nodes=nodes)


def _feed(est, tel, t):
    est.update_attitude(t, *tel["att"])
    est.update_winch(t, *tel["winch"])
    est.update_payload(t, tel["tip"], tel["tipv"])
    return est.update_aircraft(t, tel["pos"], tel["vel"])


def test_index_matches_model(model):
    assert state_index(model.n) == model.index


def test_place_nodes_matches_tip_and_prior_when_consistent(model):
    from companion.model.equilibrium import trim
    eq = trim(model, 50.0, 500.0, 10.0, (-2000.0, -200.0))
    n = eq.nodes
    lengths = [eq.zeta[model.index["l1"]]] + model.lower_lengths
    th, ph, used, res = place_nodes(n[:, 0], n[:, -1], lengths, np.radians(eq.theta_deg) + 0.1,
                                    np.radians(eq.phi_deg) - 0.1)
    assert res < 1e-4 and used == lengths


def test_steady_tow_other_speed_and_heading(model):
    from companion.model.equilibrium import trim
    prior = trim(model, 50.0, 500.0, 10.0, (-2000.0, -200.0))
    for V, h, chi_deg in ((45.0, 400.0, 60.0), (55.0, 600.0, -120.0), (50.0, 500.0, 10.0)):
        est = Estimator.from_model(model, prior)
        eq = trim(model, V, h, chi_deg, (0.0, 0.0))
        e = None
        for k in range(20):
            t = 100.0 * V + 0.02 * k
            z = eq.zeta.copy()
            z[model.index["x"]] += V * math.cos(math.radians(chi_deg)) * 0.02 * k
            z[model.index["y"]] += V * math.sin(math.radians(chi_deg)) * 0.02 * k
            e = _feed(est, _telemetry(model, z, t), t) or e
        assert e is not None and e.valid
        ix = model.index
        tip = np.asarray(model.tip(e.zeta)).ravel()
        assert np.linalg.norm(tip - e.tip) < 1e-3
        for k in ("x", "y", "z", "V", "gamma", "chi", "alpha", "mu", "l1", "l1dot"):
            assert e.zeta[ix[k]] == pytest.approx(z[ix[k]], abs=1e-6), k
        joint_true = np.asarray(model.nodes(z))[:, 1]
        assert np.linalg.norm(e.nodes[:, 1] - joint_true) < 5.0     # measured <= 0.33 m
        ang = np.degrees(e.zeta[ix["theta"] + ix["phi"]] - z[ix["theta"] + ix["phi"]])
        assert np.max(np.abs(ang)) < 1.0                           # measured <= 0.06 deg
        rates = e.zeta[ix["thetadot"] + ix["phidot"]]
        assert np.max(np.abs(rates)) < 1e-6


def test_manoeuvre_tracks_truth(model):
    """Model trajectory (bank and pull, reel out) sampled like telemetry: 50 Hz aircraft, 10 Hz payload."""
    from scipy.integrate import solve_ivp
    from companion.model.equilibrium import trim
    eq = trim(model, 50.0, 500.0, 10.0, (-2000.0, -200.0))
    est = Estimator.from_model(model, eq)

    def u_of(t):
        return np.array([0.5 if t < 3 else -0.5 if t < 6 else 0.0, eq.eta, 0.02 * math.sin(t), 0.1 * math.cos(0.7 * t)])

    sol = solve_ivp(lambda t, z: np.asarray(model.f(z, u_of(t))).ravel(), (0, 8), eq.zeta, max_step=0.05,
                    rtol=1e-8, atol=1e-8, dense_output=True)
    ix = model.index
    worst_joint = worst_rate = 0.0
    pay = None
    for k in range(0, 401):
        t = 0.02 * k
        z = sol.sol(t)
        tel = _telemetry(model, z, t)
        if k % 5 == 0:
            pay = (t, tel["tip"], tel["tipv"])
        est.update_attitude(t, *tel["att"])
        est.update_winch(t, *tel["winch"])
        est.update_payload(*pay)
        e = est.update_aircraft(t, tel["pos"], tel["vel"])
        if t > 1.0:
            assert np.linalg.norm(e.tip - tel["nodes"][:, -1]) < 0.05     # extrapolated 10 Hz tip
            worst_joint = max(worst_joint, np.linalg.norm(e.nodes[:, 1] - tel["nodes"][:, 1]))
            assert e.zeta[ix["alpha"]] == pytest.approx(z[ix["alpha"]], abs=1e-9)
            assert e.zeta[ix["mu"]] == pytest.approx(z[ix["mu"]], abs=1e-9)
            worst_rate = max(worst_rate, float(np.max(np.abs(e.zeta[ix["thetadot"]] - z[ix["thetadot"]]))))
    assert worst_joint < 10.0         # measured 5.7 m
    assert worst_rate < 0.02          # rad/s; measured 0.005


def test_feed_with_mavlink_messages():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    pay = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    est = Estimator(2, [300.0])

    def rt(m, link):
        return link.decode(bytearray(m.pack(link)))
    est.feed(rt(mavlink.MAVLink_attitude_message(1000, 0.0, 0.08, 0.0, 0, 0, 0), mav))
    est.feed(rt(mavlink.MAVLink_winch_status_message(1000000, 600.0, 0.0, 200.0, 0, 0, 0, 0), mav))
    est.feed(rt(mavlink.MAVLink_local_position_ned_message(1000, -250.0, 0.0, -100.0, 50.0, 0, 0), pay))
    e = est.feed(rt(mavlink.MAVLink_local_position_ned_message(1000, 0.0, 0.0, -500.0, 50.0, 0, 0), mav))
    assert e is not None
    assert e.zeta[est.index["alpha"]] == pytest.approx(0.08)
    assert e.zeta[est.index["z"]] == 500.0 and e.zeta[est.index["V"]] == 50.0
    assert np.linalg.norm(e.tip - [-250.0, 0.0, 100.0]) < 1e-9
    assert np.linalg.norm(e.nodes[:, -1] - e.tip) < 1e-3
    assert e.tension_N == pytest.approx(200.0 * 9.80665)


def test_restart_after_t_ignores_what_the_latency_still_delivers_from_before():
    """Restart at a held instant (the telemetry re-phased under a link latency): the messages stamped
    at or before it that arrive afterwards must not build an estimate, those after it must."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    pay = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    est = Estimator(2, [300.0])

    def rt(m, link):
        return link.decode(bytearray(m.pack(link)))

    def burst(ms, tip_x):
        est.feed(rt(mavlink.MAVLink_attitude_message(ms, 0.0, 0.08, 0.0, 0, 0, 0), mav))
        est.feed(rt(mavlink.MAVLink_winch_status_message(ms * 1000, 600.0, 0.0, 200.0, 0, 0, 0, 0), mav))
        est.feed(rt(mavlink.MAVLink_local_position_ned_message(ms, tip_x, 0.0, -100.0, 50.0, 0, 0), pay))
        return est.feed(rt(mavlink.MAVLink_local_position_ned_message(ms, 0.0, 0.0, -500.0, 50.0, 0, 0), mav))

    assert burst(1000, -250.0) is not None
    est.restart(after_t=1.1)
    assert burst(1050, -260.0) is None and burst(1100, -260.0) is None      # from before the held instant
    e = burst(1120, -270.0)
    assert e is not None and e.t == pytest.approx(1.12)
    assert np.linalg.norm(e.tip - [-270.0, 0.0, 100.0]) < 1e-9


def test_slow_tip_bias_is_a_first_order_lag_of_the_measured_one(model):
    """A tip offset appearing at once (the payload reported 5 m east of where the model's steady-tow
    cable puts it, from t1 on): the raw tip bias takes it at once, the slow one (what the flight aims
    with) follows d (1 - exp(-(t - t1) / bias_tau_s))."""
    from companion.model.equilibrium import trim
    eq = trim(model, 50.0, 500.0, 10.0, (-2000.0, -200.0))
    est = Estimator.from_model(model, eq, bias_tau_s=3.0)
    ix, V, chi = model.index, 50.0, math.radians(10.0)
    d = np.array([0.0, 5.0, 0.0])                      # paper frame: 5 m East
    t1, dt = 2.0, 0.05
    seen = []
    for k in range(int(8.0 / dt)):
        t = dt * k
        z = eq.zeta.copy()
        z[ix["x"]] += V * math.cos(chi) * t
        z[ix["y"]] += V * math.sin(chi) * t
        tel = _telemetry(model, z, t)
        if t >= t1:
            tel["tip"] = (tel["tip"][0] + d[0], tel["tip"][1] + d[1], tel["tip"][2] - d[2])
        e = _feed(est, tel, t)
        if e is not None and e.tip_bias is not None:
            seen.append((t, e.tip_bias.copy(), e.tip_bias_slow.copy()))
    for t, raw, slow in seen:
        if t < t1 - 1e-9:
            assert np.linalg.norm(raw) < 0.05 and np.linalg.norm(slow) < 0.05      # model-consistent
        else:
            assert np.linalg.norm(raw - d) < 0.05
            want = d * (1.0 - math.exp(-(t - t1) / 3.0))
            assert np.linalg.norm(slow - want) < 0.05 + 5.0 * dt / 3.0, (t, slow, want)


def test_chain_tip_and_jacobian_match_the_models_symbolic_geometry():
    """The numeric tip and Jacobian the node placement uses (companion/model/cable.py chain_tip_np)
    against CasADi's exact derivative of the symbolic eqs 1-3 (node_positions) at random angles."""
    import casadi as ca
    from companion.model.cable import chain_tip_np, node_positions
    n = 3
    r0, L, a = ca.SX.sym("r0", 3), ca.SX.sym("L", n), ca.SX.sym("a", 2 * n)
    tip = node_positions(r0, [L[j] for j in range(n)], [a[2 * j] for j in range(n)], [a[2 * j + 1] for j in range(n)])[-1]
    F = ca.Function("F", [r0, L, a], [tip, ca.jacobian(tip, a)])
    rng = np.random.default_rng(4)
    for _ in range(5):
        p0, lengths, ang = rng.normal(0, 100, 3), rng.uniform(50, 300, n), rng.uniform(-1.2, 1.2, 2 * n)
        t_np, J_np = chain_tip_np(p0, lengths, ang)
        t_ca, J_ca = (np.asarray(v) for v in F(p0, lengths, ang))
        assert np.allclose(t_np, t_ca.ravel(), rtol=0, atol=1e-9)
        assert np.allclose(J_np, J_ca, rtol=0, atol=1e-9)


def test_alpha_and_mu_about_the_wind_of_the_wind_source(model):
    """With a wind source (companion/wind.py's interface ``wind_at(t)``), alpha and mu are taken about
    the air velocity in the wind it gives at the estimate's time, and the estimate carries that wind:
    a crabbed, banked model state in a 5 m/s crosswind is recovered exactly; the constant (calm)
    wind gives a different alpha/mu (the check can fail)."""
    ix = model.index
    w = np.array([-0.868, 4.924, 0.0])

    class Source:
        def wind_at(self, t):
            return w if t >= 1.0 else np.zeros(3)
    z = np.zeros(model.nx)
    z[ix["x"]], z[ix["z"]], z[ix["V"]], z[ix["chi"]] = -2000.0, 500.0, 50.0, math.radians(10.0)
    z[ix["gamma"]], z[ix["alpha"]], z[ix["mu"]], z[ix["l1"]] = math.radians(-5.0), 0.09, math.radians(20.0), 300.0
    _, ga, ca_ = sp.air_angles(50.0, z[ix["gamma"]], z[ix["chi"]], w)
    att = sp.euler_from_path(ga, ca_, z[ix["alpha"]], z[ix["mu"]])
    V, g, c = 50.0, z[ix["gamma"]], z[ix["chi"]]
    vel = (V * math.cos(g) * math.cos(c), V * math.cos(g) * math.sin(c), -V * math.sin(g))
    got = {}
    for name, est in (("source", Estimator(2, [300.0], wind_source=Source())), ("calm", Estimator(2, [300.0]))):
        for t in (1.0, 1.02, 1.04):
            est.update_attitude(t, *att)
            est.update_winch(t, 600.0, 0.0, 100.0)
            est.update_payload(t, (-2250.0, 0.0, -350.0), (50.0, 0.0, 0.0))
            e = est.update_aircraft(t, (-2000.0, 0.0, -500.0), vel)
        got[name] = e
    e = got["source"]
    assert np.array_equal(e.wind, w)
    assert e.zeta[ix["alpha"]] == pytest.approx(0.09, abs=1e-9)
    assert e.zeta[ix["mu"]] == pytest.approx(math.radians(20.0), abs=1e-9)
    assert abs(e.beta) < 1e-9
    assert abs(got["calm"].zeta[ix["alpha"]] - 0.09) + abs(got["calm"].zeta[ix["mu"]] - math.radians(20)) > 1e-3


def test_cable_filter_takes_each_payload_fix_once(model):
    """With the cable filter (observer "ekf"), the 50 Hz aircraft updates between 10 Hz payload fixes
    are predictions only: one innovation per fix (a fix reused at every aircraft update would be
    counted five times and make the filter overconfident); its tip velocity is used (6-dim NIS); the
    record's summary names the filter.  An unknown observer is a clear error."""
    from scipy.integrate import solve_ivp
    from companion.cable_ekf import CableEKF
    from companion.model.equilibrium import trim
    eq = trim(model, 50.0, 500.0, 10.0, (-2000.0, -200.0))
    est = Estimator.from_model(model, eq, observer="ekf")
    assert isinstance(est.observer, CableEKF)
    sol = solve_ivp(lambda t, z: np.asarray(model.f(z, np.array([0.0, eq.eta, 0.0, 0.05]))).ravel(), (0, 2),
                    eq.zeta, rtol=1e-8, atol=1e-8, dense_output=True)
    fixes = 0
    for k in range(0, 101):
        t = 0.02 * k
        tel = _telemetry(model, sol.sol(t), t)
        if k % 5 == 0:
            pay = (t, tel["tip"], tel["tipv"])
            fixes += 1
        est.update_attitude(t, *tel["att"])
        est.update_winch(t, *tel["winch"])
        est.update_payload(*pay)
        e = est.update_aircraft(t, tel["pos"], tel["vel"])
        assert np.linalg.norm(e.tip_bias) < 0.5        # the model is the truth: no offset to aim with
    s = est.observer_summary()
    assert s["kind"] == "CableEKF" and s["count"] == fixes and s["nis_dim"] == 6
    assert Estimator.from_model(model, eq).observer_summary() == {"kind": "ShadowCable"}
    with pytest.raises(ValueError, match="unknown cable observer 'kalman'"):
        Estimator.from_model(model, eq, observer="kalman")


def test_restart_forgets_the_attitude_and_winch_of_before():
    """Restart (the telemetry re-phased under lockstep, issue 12 item 5): the attitude and the winch
    of before are forgotten with the payload position: which of them came last before the restart
    depends on the phases of the connection (wall time).  The next estimate waits for new ones."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    pay = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    est = Estimator(2, [300.0])

    def rt(m, link):
        return link.decode(bytearray(m.pack(link)))

    def pos(ms):
        est.feed(rt(mavlink.MAVLink_local_position_ned_message(ms, -250.0, 0.0, -100.0, 50.0, 0, 0), pay))
        return est.feed(rt(mavlink.MAVLink_local_position_ned_message(ms, 0.0, 0.0, -500.0, 50.0, 0, 0), mav))

    est.feed(rt(mavlink.MAVLink_attitude_message(1000, 0.0, 0.08, 0.0, 0, 0, 0), mav))
    est.feed(rt(mavlink.MAVLink_winch_status_message(1000000, 600.0, 0.0, 200.0, 0, 0, 0, 0), mav))
    assert pos(1000) is not None
    est.restart(after_t=1.0)
    assert pos(1020) is None                                  # no attitude nor winch since the restart
    est.feed(rt(mavlink.MAVLink_attitude_message(1040, 0.0, 0.05, 0.0, 0, 0, 0), mav))
    assert pos(1040) is None                                  # still no winch
    est.feed(rt(mavlink.MAVLink_winch_status_message(1060000, 600.0, 0.0, 200.0, 0, 0, 0, 0), mav))
    e = pos(1060)
    assert e is not None and e.zeta[est.index["alpha"]] == pytest.approx(0.05)
