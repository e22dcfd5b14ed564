"""Setpoint kinematics: closed forms vs a direct rotation-matrix product, Euler <-> quaternion
round trips, the inverse used by the estimator, and an independent quaternion (pymavlink's)."""
import math

import numpy as np
import pytest

from companion import setpoints as sp


def R1(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])


def R2(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])


def R3(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def _samples(n=300, seed=1):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(-0.6, 0.6), rng.uniform(-math.pi, math.pi), rng.uniform(-0.2, 0.3),
               rng.uniform(-1.0, 1.0))


def test_closed_form_equals_rotation_product():
    for g, c, a, m in _samples():
        C = R2(a) @ R1(m) @ R2(g) @ R3(c)           # body <- wind <- NED
        roll, pitch, yaw = sp.euler_from_path(g, c, a, m)
        C2 = R1(roll) @ R2(pitch) @ R3(yaw)
        assert np.allclose(C, C2, atol=1e-12)
        assert np.allclose(sp.dcm_from_euler(roll, pitch, yaw), C, atol=1e-12)


def test_velocity_seen_from_body_has_alpha_and_no_sideslip():
    for g, c, a, m in _samples(100, 2):
        roll, pitch, yaw = sp.euler_from_path(g, c, a, m)
        v_n = np.array([math.cos(g) * math.cos(c), math.cos(g) * math.sin(c), -math.sin(g)])
        u, v, w = sp.dcm_from_euler(roll, pitch, yaw) @ v_n
        assert abs(v) < 1e-12
        assert math.atan2(w, u) == pytest.approx(a, abs=1e-12)


def test_inverse_recovers_alpha_mu():
    for g, c, a, m in _samples(200, 3):
        roll, pitch, yaw = sp.euler_from_path(g, c, a, m)
        a2, m2, b2 = sp.path_from_euler(roll, pitch, yaw, g, c)
        assert a2 == pytest.approx(a, abs=1e-10)
        assert m2 == pytest.approx(m, abs=1e-10)
        assert abs(b2) < 1e-10


def test_level_flight_limits():
    # wings level, level flight: pitch = alpha, roll = 0, yaw = chi
    r, p, y = sp.euler_from_path(0.0, 0.3, 0.08, 0.0)
    assert (r, p, y) == pytest.approx((0.0, 0.08, 0.3), abs=1e-14)
    # bank in level flight with alpha = 0: roll = mu, pitch = 0
    r, p, y = sp.euler_from_path(0.0, -1.0, 0.0, 0.5)
    assert (r, p, y) == pytest.approx((0.5, 0.0, -1.0), abs=1e-14)


def test_quaternion_round_trip_and_pymavlink():
    from pymavlink.quaternion import QuaternionBase as Quaternion
    rng = np.random.default_rng(4)
    for _ in range(200):
        e = (rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3))
        q = sp.quaternion_from_euler(*e)
        assert math.isclose(sum(x * x for x in q), 1.0, rel_tol=1e-12)
        back = sp.euler_from_quaternion(q)
        assert np.allclose(sp.dcm_from_euler(*back), sp.dcm_from_euler(*e), atol=1e-9)
        # pymavlink's Quaternion holds the body->NED rotation; its dcm is C_NED<-body
        Q = Quaternion(list(q))
        assert np.allclose(np.array(Q.dcm), sp.dcm_from_euler(*e).T, atol=1e-9)
        assert np.allclose(Q.euler, back, atol=1e-9)


def test_wind_air_angles():
    # 50 m/s North over ground with 5 m/s wind blowing towards East: air velocity is (50, -5)
    Va, ga, ca_ = sp.air_angles(50.0, 0.0, 0.0, (0.0, 5.0, 0.0))
    assert Va == pytest.approx(math.hypot(50, 5))
    assert ga == pytest.approx(0.0)
    assert ca_ == pytest.approx(math.atan2(-5, 50))
    s = sp.setpoint_from_model(50.0, 0.0, 0.0, 0.05, 0.0, 1.3, (0.0, 5.0, 0.0))
    assert s.yaw == pytest.approx(ca_) and s.thrust == 1.0
