"""The companion's wind estimator (companion/wind.py) against synthetic air data with a known wind.

* straight level flight, white noise on the airspeed and on the yaw: the error of each horizontal
  component (along and across the air velocity) against the scalar filter's analytic steady state
  (constant wind: variance K R / (2 - K)); the filter's own covariance against P+ = K R;
* an initial error decays with the analytic time constant;
* a turn (the body axes sweep the wind direction) with noise-free data: exact to 1 mm/s;
* the vehicle's WIND_COV alone, and MAVLink messages end to end through ``feed``.
The sim's own wind scenario (10 s of straight flight, within 1 m/s of the truth mean) is in
tests/test_wind_sim.py."""
import math
import os

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import setpoints as sp
from companion.wind import WindEstimator, steady_state

WIND = np.array([-0.868, 4.924, 0.0])       # the wind scenario's: 5 m/s across a 10 deg track


def _fly(est, t, v_air, att, tas, wind=WIND):
    """One sample: ground velocity = air velocity + wind (paper frame), attitude, true airspeed."""
    est.set_attitude(t, *att)
    est.set_airspeed(t, tas)
    return est.update_air_data(t, np.asarray(v_air, float) + wind)


def _straight(est, n, dt, Va, psi, alpha, rng=None, s_V=0.0, s_yaw=0.0, t0=0.0, wind=WIND):
    """n samples of straight level flight along air heading psi at airspeed Va; returns the errors."""
    v_air = Va * np.array([math.cos(psi), math.sin(psi), 0.0])
    err = []
    for k in range(n):
        dV = rng.normal(0, s_V) if rng is not None else 0.0
        dy = rng.normal(0, s_yaw) if rng is not None else 0.0
        e = _fly(est, t0 + k * dt, v_air, (0.0, alpha, psi + dy), Va + dV, wind)
        err.append(np.asarray(e.wind[:2]) - wind[:2])
    return np.array(err)


def test_steady_state_error_matches_the_analytic_filter():
    """Constant wind, white noise: per axis (along / across the air velocity) the error variance is
    K R / (2 - K), the filter's variance P+ = K R (module docstring of companion/wind.py)."""
    q, dt, Va, s_V, s_yaw = 0.5, 0.05, 50.0, 1.0, 0.03
    psi = math.radians(10.0)
    est = WindEstimator(prior=(0, 0, 0), walk_mps_per_sqrt_s=q, airspeed_std_mps=s_V, sideslip_std_rad=s_yaw)
    err = _straight(est, 24000, dt, Va, psi, 0.06, np.random.default_rng(3), s_V, s_yaw)[4000:]
    along = err @ np.array([math.cos(psi), math.sin(psi)])
    across = err @ np.array([-math.sin(psi), math.cos(psi)])
    for e, R, axis in ((along, s_V ** 2, 0), (across, (Va * s_yaw) ** 2, 1)):
        K, P_plus, var_const, _ = steady_state(q, dt, R)
        assert np.var(e) == pytest.approx(var_const, rel=0.15)
        assert abs(np.mean(e)) < 4 * math.sqrt(var_const / (len(e) * K / 2))   # no bias
        u = np.array([math.cos(psi), math.sin(psi)]) if axis == 0 else np.array([-math.sin(psi), math.cos(psi)])
        assert u @ est.P @ u == pytest.approx(P_plus, rel=0.02)
    nis = np.array(est.nis)[4000:]
    assert np.mean(nis) < 2.0           # consistent filter: E[NIS] = 2 for a true random walk, less for a constant


def test_initial_error_decays_with_the_analytic_time_constant():
    """From a converged filter, a 3 m/s step of the wind along the track: the error after k samples
    is (1 - K)^k of the step (noise-free data), i.e. tau = -dt / ln(1 - K)."""
    q, dt, Va = 0.2, 0.05, 50.0
    est = WindEstimator(walk_mps_per_sqrt_s=q, airspeed_std_mps=1.0, sideslip_std_rad=0.03)
    _straight(est, 3000, dt, Va, 0.0, 0.05)             # converged, on the right wind
    w2 = WIND + np.array([3.0, 0.0, 0.0])               # along the air heading (psi = 0)
    err = _straight(est, 200, dt, Va, 0.0, 0.05, t0=3000 * dt, wind=w2)[:, 0]
    K, _, _, tau = steady_state(q, dt, 1.0)
    k = np.arange(1, 201)
    assert np.max(np.abs(err / -3.0 - (1 - K) ** k)) < 0.02
    assert tau == pytest.approx(-dt / math.log(1 - K))


def test_turn_with_noise_free_data_is_exact():
    """A 60 s orbit banked 30 deg (no sideslip, the body axes from companion/setpoints.py's
    kinematics): the estimate converges to the wind to 1 mm/s."""
    est = WindEstimator(prior=(0, 0, 0))
    Va, mu, alpha, dt = 50.0, math.radians(30.0), 0.07, 0.05
    rate = 9.80665 * math.tan(mu) / Va
    for k in range(1200):
        t = k * dt
        chi_a = rate * t
        att = sp.euler_from_path(0.0, chi_a, alpha, mu)
        e = _fly(est, t, Va * np.array([math.cos(chi_a), math.sin(chi_a), 0.0]), att, Va)
    assert np.linalg.norm(np.asarray(e.wind[:2]) - WIND[:2]) < 1e-3


def test_vehicle_estimate_alone_converges_to_it():
    est = WindEstimator(prior=(0, 0, 0), fuse_vehicle=True)
    for k in range(100):
        e = est.update_vehicle(0.1 * k, (3.0, -2.0), 0.5)
    assert np.allclose(e.wind[:2], (3.0, -2.0), atol=0.02)
    assert est.vehicle_samples == 100 and est.samples == 0


def test_feed_mavlink_messages_and_history():
    """ATTITUDE, VFR_HUD, LOCAL_POSITION_NED (NED) and WIND_COV through ``feed``; ``at`` answers the
    estimate made at or before a time (the prior before any)."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    other = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)

    def rt(m, link=mav):
        return link.decode(bytearray(m.pack(link)))
    est = WindEstimator(prior=(0, 0, 0), prior_std_mps=50.0, fuse_vehicle=True)   # a prior that leaves no residue
    Va, psi = 50.0, math.radians(10.0)
    va = Va * np.array([math.cos(psi), math.sin(psi), 0.0])
    vg = va + WIND
    for k in range(1, 400):
        ms = 50 * k
        est.feed(rt(mavlink.MAVLink_attitude_message(ms, 0.0, 0.05, psi, 0, 0, 0)))
        est.feed(rt(mavlink.MAVLink_vfr_hud_message(Va, 50.0, 10, 30, 500.0, 0.0)))
        est.feed(rt(mavlink.MAVLink_local_position_ned_message(ms, 0.0, 0.0, -500.0, 99.0, 99.0, 0.0), other))
        e = est.feed(rt(mavlink.MAVLink_local_position_ned_message(ms, 0.0, 0.0, -500.0, vg[0], vg[1], -vg[2])))
        assert e is not None and e.t == pytest.approx(ms * 1e-3)
    assert np.linalg.norm(np.asarray(e.wind[:2]) - WIND[:2]) < 1e-3
    e2 = est.feed(rt(mavlink.MAVLink_wind_cov_message(20_000_000, 1.0, 1.0, 0.0, 0.0, 0.0, 500.0, 0.5, 0.5)))
    assert e2 is not None and est.vehicle_samples == 1
    assert est.at(-1.0).samples == 0 and est.at(-1.0).wind == (0.0, 0.0, 0.0)
    assert est.at(10.0).t == pytest.approx(10.0)
    assert est.wind_at(1e9)[0] == pytest.approx(e2.wind[0])


def test_without_airspeed_or_too_slow_nothing_is_fused():
    est = WindEstimator()
    assert est.update_air_data(1.0, (50.0, 0.0, 0.0)) is None          # no airspeed, no attitude
    est.set_attitude(1.0, 0.0, 0.05, 0.0)
    est.set_airspeed(1.0, 5.0)                                           # below min_airspeed_mps
    assert est.update_air_data(1.0, (5.0, 0.0, 0.0)) is None
    est.set_airspeed(0.5, 50.0)                                          # older than max_age_s
    assert est.update_air_data(1.0, (50.0, 0.0, 0.0)) is None
    assert est.samples == 0


def _feed_stream(est, mav, ms_range, phase_ms=0, wind=WIND, noise=None):
    """ATTITUDE, VFR_HUD, LOCAL_POSITION_NED through ``feed`` every 50 ms (from ``phase_ms``); the
    airspeed perturbed by ``noise(ms)``; returns the estimates made."""
    def rt(m):
        return mav.decode(bytearray(m.pack(mav)))
    Va, psi = 50.0, math.radians(10.0)
    vg = Va * np.array([math.cos(psi), math.sin(psi), 0.0]) + wind
    out = []
    for ms in ms_range:
        ms += phase_ms
        est.feed(rt(mavlink.MAVLink_attitude_message(ms, 0.0, 0.05, psi, 0, 0, 0)))
        est.feed(rt(mavlink.MAVLink_vfr_hud_message(Va + (noise(ms) if noise else 0.0), 50.0, 10, 30, 500.0, 0.0)))
        e = est.feed(rt(mavlink.MAVLink_local_position_ned_message(ms, 0.0, 0.0, -500.0, vg[0], vg[1], -vg[2])))
        if e is not None:
            out.append(e)
    return out


def test_restart_forgets_what_came_before_and_ignores_old_stamps():
    """Lockstep determinism (issue 12 item 5): the telemetry before GUIDED comes on phases set by when
    the companion connected, so the flight restarts the filter at the re-phasing.  Two filters fed
    different histories (other phases, other noise), then restarted and fed the same stream, agree
    exactly; messages stamped at or before ``after_t`` (a latency's backlog) are ignored; the prior
    holds from the restart until the first fusion."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    rng = np.random.default_rng(1)
    a, b = WindEstimator(prior=(1.0, 0.0, 0.0)), WindEstimator(prior=(1.0, 0.0, 0.0))
    _feed_stream(a, mav, range(0, 2000, 50), phase_ms=7, noise=lambda ms: rng.normal(0, 1.0))
    _feed_stream(b, mav, range(0, 2400, 50), phase_ms=31, noise=lambda ms: rng.normal(0, 1.0))
    assert a.latest.wind != b.latest.wind and a.samples > 0
    for est in (a, b):
        est.restart(after_t=2.5)
        assert est.samples == 0 and est.latest.wind == (1.0, 0.0, 0.0) and est.latest.t >= 2.431
        assert est.wind_at(2.6)[0] == 1.0                    # the prior from the restart on
        assert _feed_stream(est, mav, range(2400, 2500, 50)) == []     # stamped <= 2.5 s: ignored
        assert est.samples == 0
    ea = _feed_stream(a, mav, range(2550, 6000, 50), noise=lambda ms: math.sin(ms))
    eb = _feed_stream(b, mav, range(2550, 6000, 50), noise=lambda ms: math.sin(ms))
    assert len(ea) == len(eb) > 60
    assert [e.wind for e in ea] == [e.wind for e in eb] and [e.std for e in ea] == [e.std for e in eb]
    assert a.at(3.0) == b.at(3.0)
    # an unrestarted filter fed the same stream does not agree (what the restart is for)
    c = WindEstimator(prior=(1.0, 0.0, 0.0))
    _feed_stream(c, mav, range(0, 2000, 50), phase_ms=7, noise=lambda ms: rng.normal(0, 1.0))
    ec = _feed_stream(c, mav, range(2550, 6000, 50), noise=lambda ms: math.sin(ms))
    assert ec[-1].wind != ea[-1].wind
