"""Closed-loop autopilot on the JSBSim aircraft: CRUISE hold, GUIDED attitude steps, LOITER circle.

Cases "free" (no cable force) and "tow" (a ~2 kN force backwards-down along the ground track,
1600 N back + 1200 N down, as a towed cable pulls; it follows the track as the aircraft turns).
Figures measured here (paper state, 50 m/s at 500 m):
    roll 0 -> 30 deg: 90 % in ~1.0 s, overshoot ~4 % (free) / ~7 % (tow), |beta| < 1 deg
    pitch +5 deg:     90 % in ~0.8 s, overshoot ~10 %, within 0.5 deg of the target after 3 s
"""
import math

import numpy as np
import pytest

from sim.aircraft import JSBSimAircraft
from sim.autopilot import CRUISE, DEFAULT_GAINS, GUIDED, LOITER, MODE_NAMES, Autopilot
from towcable.params import load_scenario

HOME = (-37.8, 144.96)
POS = (-2000.0, -200.0, -500.0)
HEADING = 10.0
SPEED = 50.0


def tow_force(ac):
    """1600 N against the horizontal ground velocity, 1200 N down."""
    vn, ve = ac.vel_ned[0], ac.vel_ned[1]
    vh = math.hypot(vn, ve)
    return np.array([-1600.0 * vn / vh, -1600.0 * ve / vh, 1200.0])


def no_force(ac):
    return np.zeros(3)


FORCES = {"free": no_force, "tow": tow_force}


@pytest.fixture(scope="module")
def ac():
    s = load_scenario("params/scenarios/paper.toml")
    return JSBSimAircraft(s.aircraft, s.atmosphere, *HOME)


def _init(ac, force_fn):
    h = math.radians(HEADING)
    f0 = force_fn(type("S", (), {"vel_ned": np.array([math.cos(h), math.sin(h), 0.0])})())
    return ac.initialize(POS, SPEED, HEADING, f0)


def _fly(ac, ap, force_fn, seconds, record):
    out = []
    for _ in range(int(round(seconds / ac.dt_s))):
        ap.update(ac.dt_s, ac.t_s, ac)
        ac.step(force_fn(ac))
        out.append(record(ac))
    return np.array(out)


@pytest.mark.parametrize("case", ["free", "tow", "tow switched on", "tow switched off"])
def test_cruise_holds_altitude_speed_track(ac, case):
    """Trimmed, then CRUISE for 20 s; the switched cases trim with one load and fly with the other
    (a 2 kN step disturbance the loops must reject)."""
    trim_fn = {"tow switched on": no_force, "tow switched off": tow_force}.get(case, FORCES.get(case))
    fly_fn = {"tow switched on": tow_force, "tow switched off": no_force}.get(case, FORCES.get(case))
    _init(ac, trim_fn)
    ap = Autopilot()
    ap.set_mode(CRUISE, ac)
    d = _fly(ac, ap, fly_fn, 20.0, lambda a: (-a.pos_ned[2], a.airspeed_mps, a.chi_rad))
    assert np.abs(d[:, 0] - 500.0).max() < 2.0
    assert np.abs(d[:, 1] - SPEED).max() < 1.0
    assert np.degrees(np.abs(d[:, 2] - math.radians(HEADING))).max() < 1.0
    assert abs(d[-1, 0] - 500.0) < 0.5 and abs(d[-1, 1] - SPEED) < 0.3     # and it settles


@pytest.mark.parametrize("case", ["free", "tow"])
def test_guided_roll_step(ac, case):
    tr = _init(ac, FORCES[case])
    ap = Autopilot()
    ap.set_mode(GUIDED, ac)
    ap.set_attitude_target(math.radians(30.0), tr.theta_rad, 0.0, tr.throttle, 0, 0.0)
    d = _fly(ac, ap, FORCES[case], 8.0, lambda a: (a.t_s, math.degrees(a.euler_rad[0]), math.degrees(a.beta_rad)))
    t, phi, beta = d.T
    t90 = t[np.argmax(phi >= 27.0)]
    assert phi.max() >= 27.0 and t90 <= 1.5, f"90 % at {t90:.2f} s"
    assert phi.max() < 33.0, f"overshoot {phi.max() / 30 - 1:.1%}"
    assert np.abs(beta).max() < 2.0
    assert np.abs(phi[t > 3.0] - 30.0).max() < 2.0


@pytest.mark.parametrize("case", ["free", "tow"])
@pytest.mark.parametrize("step_deg", [5.0, -5.0])
def test_guided_pitch_step(ac, case, step_deg):
    tr = _init(ac, FORCES[case])
    th0 = math.degrees(tr.theta_rad)
    ap = Autopilot()
    ap.set_mode(GUIDED, ac)
    ap.set_attitude_target(0.0, tr.theta_rad + math.radians(step_deg), 0.0, tr.throttle, 0, 0.0)
    d = _fly(ac, ap, FORCES[case], 6.0, lambda a: (a.t_s, math.degrees(a.euler_rad[1]) - th0, math.degrees(a.euler_rad[0])))
    t, dth, phi = d.T
    x = dth / step_deg                        # normalised response
    t90 = t[np.argmax(x >= 0.9)]
    assert x.max() >= 0.9 and t90 <= 1.2, f"90 % at {t90:.2f} s"
    assert x.max() < 1.15, f"overshoot {x.max() - 1:.1%}"
    assert np.abs(x[t > 3.0] - 1.0).max() < 0.1
    assert np.abs(phi).max() < 1.0           # wings stay level


@pytest.mark.parametrize("case", ["free", "tow"])
@pytest.mark.parametrize("radius", [400.0, -250.0])
def test_loiter_circles_at_commanded_radius(ac, case, radius):
    _init(ac, FORCES[case])
    ap = Autopilot({"WP_LOITER_RAD": radius})
    text = ap.enter_loiter(ac, "GUIDED setpoint timeout")
    assert text == "Mode LOITER: GUIDED setpoint timeout" and ap.mode == LOITER
    d = _fly(ac, ap, FORCES[case], 90.0, lambda a: (a.t_s, a.pos_ned[0], a.pos_ned[1], -a.pos_ned[2],
                                                     a.airspeed_mps, a.chi_rad))
    t, n, e, h, v, chi = d.T
    k = t > 30.0
    # least-squares circle through the track (independent of the autopilot's own centre)
    A = np.c_[2 * n[k], 2 * e[k], np.ones(k.sum())]
    cn, ce, c = np.linalg.lstsq(A, n[k] ** 2 + e[k] ** 2, rcond=None)[0]
    r_fit = math.sqrt(c + cn ** 2 + ce ** 2)
    assert r_fit == pytest.approx(abs(radius), rel=0.2)
    assert np.abs(np.hypot(n[k] - cn, e[k] - ce) - r_fit).max() < 0.2 * abs(radius)
    assert np.abs(h[k] - 500.0).max() < 5.0
    assert np.abs(v[k] - SPEED).max() < 3.0
    turn = np.unwrap(chi)[-1] - np.unwrap(chi)[0]
    assert np.sign(turn) == np.sign(radius) and abs(turn) > 2 * math.pi   # direction, > one lap


def test_guided_type_mask_and_entry(ac):
    tr = _init(ac, no_force)
    ap = Autopilot()
    ap.set_mode(GUIDED, ac)
    # entry: hold the present attitude and throttle until a setpoint arrives
    assert ap.target_roll == pytest.approx(ac.euler_rad[0]) and ap.target_thrust == pytest.approx(tr.throttle)
    ap.set_attitude_target(0.2, 0.05, 1.0, 0.7, 0, 1.0)
    ap.set_attitude_target(0.5, 0.3, 0.0, 0.1, 64, 2.0)            # thrust ignored
    assert (ap.target_roll, ap.target_pitch, ap.target_thrust) == (0.5, 0.3, 0.7)
    ap.set_attitude_target(0.0, 0.0, 0.0, 0.4, 128 | 4, 3.0, body_rates=(0.1, -0.02, 0.0))  # attitude ignored
    assert (ap.target_roll, ap.target_pitch, ap.target_thrust) == (0.5, 0.3, 0.4)
    for _ in range(120):                                            # rates move the target for 1 s
        ap.update(ac.dt_s, ac.t_s, ac)
        ac.step()
    assert ap.target_roll == pytest.approx(0.6) and ap.target_pitch == pytest.approx(0.28)
    assert ac.throttle == pytest.approx(0.4)                        # thrust passes straight through
    assert ap.last_setpoint_t_s == 3.0


def test_modes_and_gains(ac):
    _init(ac, no_force)
    seen = []
    ap = Autopilot(on_mode_change=lambda old, new, text: seen.append((old, new, text)))
    assert ap.mode == CRUISE and MODE_NAMES == {7: "CRUISE", 12: "LOITER", 15: "GUIDED"}
    assert ap.set_mode(GUIDED, ac) == "Mode GUIDED"
    assert seen == [(CRUISE, GUIDED, "Mode GUIDED")]
    with pytest.raises(ValueError):
        ap.set_mode(10, ac)
    assert all(len(k) <= 16 and isinstance(v, float) for k, v in ap.gains.items())
    assert set(ap.gains) == set(DEFAULT_GAINS)
    with pytest.raises(ValueError):
        Autopilot({"NOT_A_GAIN": 1.0})
