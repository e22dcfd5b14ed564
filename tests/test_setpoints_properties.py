"""Property-based tests (hypothesis) of the setpoint conversion in companion/setpoints.py over whole
input domains, each against an independent formulation:

* quaternion <-> Euler: unit norm, one hemisphere, the rotation matrix of the quaternion (Rodrigues'
  form, written here) equals C_body<-NED of the Euler angles, the round trip recovers the angles, and the
  inverse ignores the quaternion's sign and scale (what the vehicle receives may not be normalised);
* path angles <-> body attitude: the air velocity seen from the body has no sideslip and makes the angle
  alpha with the body x axis; the inverse recovers (alpha, mu);
* air angles: air velocity + wind = inertial velocity (vector sum, paper frame z up);
* the setpoint: thrust always inside the limits, q the quaternion of (roll, pitch, yaw).
Angles in radians; NED for the attitude, paper frame (x N, y E, z up) for the wind."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from companion import setpoints as sp

PI = math.pi
settings.register_profile("setpoints", max_examples=300, deadline=None, derandomize=True)
settings.load_profile("setpoints")


def angle(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def wrap(a):
    return (a + PI) % (2 * PI) - PI


def dcm_from_quaternion(q):
    """C_body<-NED of the unit quaternion (w, x, y, z) (body relative to NED): the transpose of the
    body->NED rotation matrix of Rodrigues' form."""
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return R.T


@given(angle(-PI, PI), angle(-PI / 2, PI / 2), angle(-PI, PI))
def test_quaternion_is_unit_one_hemisphere_and_the_same_rotation(roll, pitch, yaw):
    q = sp.quaternion_from_euler(roll, pitch, yaw)
    assert abs(math.fsum(c * c for c in q) - 1.0) < 1e-12
    assert q[0] >= 0.0
    assert np.allclose(dcm_from_quaternion(q), sp.dcm_from_euler(roll, pitch, yaw), atol=1e-12)


@given(angle(-PI, PI), angle(-PI / 2 + 1e-3, PI / 2 - 1e-3), angle(-PI, PI),
       st.floats(0.5, 1.5), st.sampled_from([1.0, -1.0]))
def test_euler_round_trip_ignores_sign_and_scale(roll, pitch, yaw, scale, sign):
    q = [sign * scale * c for c in sp.quaternion_from_euler(roll, pitch, yaw)]
    r2, p2, y2 = sp.euler_from_quaternion(q)
    assert abs(p2 - pitch) < 1e-7
    # near the poles roll and yaw trade off; compare the rotations there, the angles elsewhere
    if abs(pitch) < PI / 2 - 1e-2:
        assert abs(wrap(r2 - roll)) < 1e-7 and abs(wrap(y2 - yaw)) < 1e-7
    assert np.allclose(sp.dcm_from_euler(r2, p2, y2), sp.dcm_from_euler(roll, pitch, yaw), atol=1e-7)


@given(angle(-1.2, 1.2), angle(-PI, PI), angle(-0.5, 0.5), angle(-1.4, 1.4))
def test_body_sees_the_air_velocity_at_alpha_without_sideslip(gamma, chi, alpha, mu):
    roll, pitch, yaw = sp.euler_from_path(gamma, chi, alpha, mu)
    v_ned = np.array([math.cos(gamma) * math.cos(chi), math.cos(gamma) * math.sin(chi), -math.sin(gamma)])
    u, v, w = sp.dcm_from_euler(roll, pitch, yaw) @ v_ned
    assert abs(v) < 1e-9                              # no sideslip (paper §2)
    assert abs(math.atan2(w, u) - alpha) < 1e-9       # alpha between body x and the velocity


@given(angle(-1.2, 1.2), angle(-PI, PI), angle(-0.5, 0.5), angle(-1.4, 1.4))
def test_path_from_euler_inverts_euler_from_path(gamma, chi, alpha, mu):
    assume(abs(gamma) + abs(alpha) < 1.5)             # pitch away from +-90 deg
    roll, pitch, yaw = sp.euler_from_path(gamma, chi, alpha, mu)
    a2, m2, beta = sp.path_from_euler(roll, pitch, yaw, gamma, chi)
    assert abs(beta) < 1e-9 and abs(a2 - alpha) < 1e-8 and abs(wrap(m2 - mu)) < 1e-8


@given(st.floats(20.0, 120.0), angle(-0.8, 0.8), angle(-PI, PI),
       st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3))
def test_air_velocity_plus_wind_is_the_inertial_velocity(V, gamma, chi, wind):
    Va, ga, ca = sp.air_angles(V, gamma, chi, wind)
    air = Va * np.array([math.cos(ga) * math.cos(ca), math.cos(ga) * math.sin(ca), math.sin(ga)])
    inertial = V * np.array([math.cos(gamma) * math.cos(chi), math.cos(gamma) * math.sin(chi), math.sin(gamma)])
    assert np.allclose(air + np.asarray(wind), inertial, atol=1e-9)
    if not any(wind):
        assert abs(Va - V) < 1e-9 and abs(ga - gamma) < 1e-12 and abs(wrap(ca - chi)) < 1e-12


@given(st.floats(20.0, 120.0), angle(-0.8, 0.8), angle(-PI, PI), angle(-0.4, 0.4), angle(-1.2, 1.2),
       st.floats(-1e6, 1e6), st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
       st.tuples(st.floats(0.0, 0.5), st.floats(0.5, 1.0)))
def test_setpoint_thrust_in_limits_and_q_matches_the_angles(V, gamma, chi, alpha, mu, eta, wind, lim):
    s = sp.setpoint_from_model(V, gamma, chi, alpha, mu, eta, wind, eta_limits=lim)
    assert lim[0] <= s.thrust <= lim[1]
    if lim[0] <= eta <= lim[1]:
        assert s.thrust == eta
    assert np.allclose(dcm_from_quaternion(s.q), sp.dcm_from_euler(s.roll, s.pitch, s.yaw), atol=1e-12)
    # the attitude is that of the air-relative velocity
    _, ga, ca = sp.air_angles(V, gamma, chi, wind)
    assert np.allclose(sp.euler_from_path(ga, ca, alpha, mu), (s.roll, s.pitch, s.yaw), atol=1e-12)
