"""Point-mass kinematics: the model's (gamma, chi, alpha, mu) <-> the vehicle's body attitude.

Plain numbers only; the MAVLink message is built at the edge (companion/link.py).

Angles (radians):
  gamma  flight-path angle of the velocity, positive climbing
  chi    track of the velocity, from North towards East
  alpha  angle of attack: body x axis above the velocity, in the lift plane (no sideslip, paper §2)
  mu     velocity roll (bank) angle about the velocity, positive right wing down (turns East, eq 15)
  roll, pitch, yaw   body Euler angles (3-2-1, yaw first) of the body frame relative to NED,
                     exactly the ATTITUDE message's roll, pitch, yaw.

The attitude is that of the **air-relative** velocity (the model tilts lift by mu about v_air and
measures alpha from v_air: companion/model/aircraft.py); without wind it equals the inertial one.
``air_angles`` turns the model's inertial (V, gamma, chi) and the wind into the air-relative
(gamma_a, chi_a).

Kinematics (NED, direction cosine matrices C_ba taking components in a to components in b):

    C_body<-NED = R2(alpha) R1(mu) R2(gamma) R3(chi)         (no sideslip, beta = 0)

R1, R2, R3 the elementary frame rotations about x, y, z.  Multiplied out (``euler_from_path``):

    sin(pitch)            = cos a sin g + sin a cos g cos mu
    tan(roll)             = sin mu cos g / (cos a cos mu cos g - sin a sin g)
    tan(yaw)              = [cos a cos g sin chi - sin a (cos mu sin g sin chi - sin mu cos chi)]
                            / [cos a cos g cos chi - sin a (cos mu sin g cos chi + sin mu sin chi)]

The inverse (``path_from_euler``) takes the body attitude and the air-velocity direction and
returns (alpha, mu, beta): beta is the residual sideslip, which the model assumes zero.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["AttitudeSetpoint", "euler_from_path", "path_from_euler", "quaternion_from_euler",
           "euler_from_quaternion", "air_angles", "setpoint_from_model", "dcm_from_euler"]


@dataclass(frozen=True)
class AttitudeSetpoint:
    """What SET_ATTITUDE_TARGET carries: body attitude (NED) and throttle."""
    roll: float      # [rad]
    pitch: float     # [rad]
    yaw: float       # [rad]
    q: tuple         # quaternion (w, x, y, z), body relative to NED
    thrust: float    # throttle eta, 0..1


def euler_from_path(gamma, chi, alpha, mu):
    """Body (roll, pitch, yaw) [rad] from the velocity angles, alpha and mu (no sideslip)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    cg, sg = math.cos(gamma), math.sin(gamma)
    cm, sm = math.cos(mu), math.sin(mu)
    cc, sc = math.cos(chi), math.sin(chi)
    s_pitch = ca * sg + sa * cg * cm
    pitch = math.asin(max(-1.0, min(1.0, s_pitch)))
    roll = math.atan2(sm * cg, ca * cm * cg - sa * sg)
    c00 = ca * cg * cc - sa * (cm * sg * cc + sm * sc)
    c01 = ca * cg * sc - sa * (cm * sg * sc - sm * cc)
    yaw = math.atan2(c01, c00)
    return roll, pitch, yaw


def dcm_from_euler(roll, pitch, yaw):
    """C_body<-NED = R1(roll) R2(pitch) R3(yaw)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cp * cy, cp * sy, -sp],
        [sr * sp * cy - cr * sy, sr * sp * sy + cr * cy, sr * cp],
        [cr * sp * cy + sr * sy, cr * sp * sy - sr * cy, cr * cp],
    ])


def path_from_euler(roll, pitch, yaw, gamma_a, chi_a):
    """(alpha, mu, beta) [rad] from the body attitude and the air-velocity direction (gamma_a, chi_a).

    v_body = C_bn v_hat gives alpha = atan2(w, u), beta = asin(v); then the wind axes
    C_wn = C_wb C_bn (C_bw of alpha, beta) decomposed 3-2-1 gives mu as their roll.
    """
    C_bn = dcm_from_euler(roll, pitch, yaw)
    cg, sg, cc, sc = math.cos(gamma_a), math.sin(gamma_a), math.cos(chi_a), math.sin(chi_a)
    v_n = np.array([cg * cc, cg * sc, -sg])
    u, v, w = C_bn @ v_n
    alpha = math.atan2(w, u)
    beta = math.asin(max(-1.0, min(1.0, v)))
    ca_, sa_, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    C_bw = np.array([[ca_ * cb, -ca_ * sb, -sa_], [sb, cb, 0.0], [sa_ * cb, -sa_ * sb, ca_]])
    C_wn = C_bw.T @ C_bn
    mu = math.atan2(C_wn[1, 2], C_wn[2, 2])
    return alpha, mu, beta


def quaternion_from_euler(roll, pitch, yaw):
    """(w, x, y, z) of the 3-2-1 rotation (MAVLink's convention)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    if w < 0:  # one hemisphere, for readability of logs
        w, x, y, z = -w, -x, -y, -z
    return (w, x, y, z)


def euler_from_quaternion(q):
    """Inverse of :func:`quaternion_from_euler`: (roll, pitch, yaw) [rad]."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def air_angles(V, gamma, chi, wind_xyz_up):
    """Air-relative (V_a, gamma_a, chi_a) from the inertial (V, gamma, chi) [paper frame, z up] and
    the wind (velocity of the air, paper frame x N, y E, z up) [m/s]."""
    wx, wy, wz = (float(c) for c in wind_xyz_up)
    vx = V * math.cos(gamma) * math.cos(chi) - wx
    vy = V * math.cos(gamma) * math.sin(chi) - wy
    vz = V * math.sin(gamma) - wz
    h = math.hypot(vx, vy)
    return math.sqrt(vx * vx + vy * vy + vz * vz), math.atan2(vz, h), math.atan2(vy, vx)


def setpoint_from_model(V, gamma, chi, alpha, mu, eta, wind_xyz_up=(0.0, 0.0, 0.0),
                        eta_limits=(0.0, 1.0)) -> AttitudeSetpoint:
    """The attitude/throttle setpoint that realises the model's state (eqs 7-9, 13-15).

    ``V, gamma, chi`` inertial (states of eq 28), ``alpha, mu`` relative to the air velocity,
    ``eta`` the throttle control of eq 27 (clipped to ``eta_limits``)."""
    _, ga, ca_ = air_angles(V, gamma, chi, wind_xyz_up)
    roll, pitch, yaw = euler_from_path(ga, ca_, alpha, mu)
    thr = min(max(float(eta), eta_limits[0]), eta_limits[1])
    return AttitudeSetpoint(roll, pitch, yaw, quaternion_from_euler(roll, pitch, yaw), thr)
