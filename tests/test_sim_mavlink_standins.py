"""Kinematic stand-ins for the sim's devices (aircraft, autopilot, winch, cable, wind, ground), with
the interfaces sim/vehicle.py calls, so the MAVLink endpoint can be tested without JSBSim or the
cable.  They are deliberately crude: a coordinated-turn point mass whose roll follows its command
with a first-order lag (tau 0.25 s), a rigid straight cable at 40 deg below the aircraft's back
direction, a rate-limited winch.  Used by the endpoint tests' fixtures; the real devices are
used by the CLI tests."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

G = 9.80665


class Aircraft:
    def __init__(self, aircraft_params, atmosphere_params, home_lat_deg, home_lon_deg, dt_s=1 / 120):
        self.dt_s = dt_s
        self.t_s = 0.0
        self.roll_cmd = 0.0
        self.throttle = 0.5

    def initialize(self, pos_ned, speed_mps, heading_deg, tow_force_ned):
        self.pos_ned = np.asarray(pos_ned, float).copy()
        self.speed = float(speed_mps)
        self.euler_rad = np.array([0.0, 0.0, math.radians(heading_deg)])
        self.body_rates = np.zeros(3)
        self._upd_vel()

    def _upd_vel(self):
        y = self.euler_rad[2]
        self.vel_ned = self.speed * np.array([math.cos(y), math.sin(y), 0.0])

    airspeed_mps = property(lambda self: self.speed)
    alpha_rad = 0.05

    def set_wind_ned(self, vec):
        self.wind = np.asarray(vec, float)

    def step(self, tow_force_ned):
        dt = self.dt_s
        r = self.euler_rad[0]
        dr = (self.roll_cmd - r) / 0.25
        yr = G * math.tan(r) / self.speed
        self.euler_rad[0] += dr * dt
        self.euler_rad[2] = (self.euler_rad[2] + yr * dt + math.pi) % (2 * math.pi) - math.pi
        self.body_rates = np.array([dr, 0.0, yr])
        self._upd_vel()
        self.pos_ned = self.pos_ned + self.vel_ned * dt
        self.t_s += dt

    def tow_point_ned(self):
        return self.pos_ned.copy()

    def tow_point_vel_ned(self):
        return self.vel_ned.copy()


class Autopilot:
    def __init__(self, aircraft_params, dt_s=1 / 120):
        self.mode = 7
        self.target_roll = 0.0
        self.gains = {"ROLL_KP": 1.0, "ROLL_KD": 0.1}
        self.armed = True

    def set_mode(self, mode, t_s=0.0, aircraft=None):
        self.mode = mode

    def set_attitude_target(self, roll, pitch, yaw, thrust, type_mask, t_s):
        if not type_mask & 0x80:
            self.target_roll = roll

    def update(self, dt, t_s, aircraft):
        aircraft.roll_cmd = {15: self.target_roll, 12: math.radians(20)}.get(self.mode, 0.0)


class Winch:
    def __init__(self, winch_params, initial_length_m, lower_links_m):
        self.params = winch_params
        self.length_m = float(initial_length_m)
        self.lower = float(sum(lower_links_m))
        self.rate_mps = 0.0
        self.cmd_rate = 0.0
        self.target = None
        self.mode = "hold"
        self.tension_N = 0.0

    @property
    def status_flags(self):
        return 1 | (2 if abs(self.rate_mps) < 1e-3 else 0) | (8 if self.rate_mps > 0 else 0) | (
            16 if self.rate_mps < 0 else 0)

    def command_rate(self, r):
        self.cmd_rate, self.target, self.mode = r, None, "rate"

    def command_length(self, d):
        self.target, self.mode = self.length_m + d, "length"

    def hold(self):
        self.cmd_rate, self.target, self.mode = 0.0, None, "hold"

    def relax(self):
        self.cmd_rate, self.target, self.mode = 0.0, None, "relaxed"

    def update(self, dt):
        p = self.params
        want = self.cmd_rate
        if self.target is not None:
            want = max(-p.rate_max_mps, min(p.rate_max_mps, (self.target - self.length_m) / 1.0))
        want = max(-p.rate_max_mps, min(p.rate_max_mps, want))
        dv = max(-p.accel_max_mps2 * dt, min(p.accel_max_mps2 * dt, want - self.rate_mps))
        self.rate_mps += dv
        l1 = self.length_m - self.lower
        l1n = min(max(l1 + self.rate_mps * dt, p.length_min_m), p.length_max_m)
        if l1n in (p.length_min_m, p.length_max_m):
            self.rate_mps = 0.0
        self.length_m = l1n + self.lower


class Cable:
    ANGLE = math.radians(40)

    def __init__(self, cable, payload, atmosphere, segments, length_m, segment_length_max_m, wind, ground,
                 ground_stiffness_Npm, ground_friction):
        self.n = segments
        self.length_m = length_m
        self.top_tension_N = 3000.0

    def _shape(self, p, v):
        vh = np.array([v[0], v[1], 0.0])
        vh = vh / (np.linalg.norm(vh) or 1.0)
        u = -vh * math.cos(self.ANGLE) + np.array([0, 0, 1.0]) * math.sin(self.ANGLE)
        s = np.linspace(0.0, self.length_m, self.n + 1)
        self.nodes_ned = p[None, :] + s[:, None] * u[None, :]
        self.vel_ned = np.repeat(np.asarray(v, float)[None, :], self.n + 1, axis=0)
        self.segment_tensions_N = np.full(self.n, self.top_tension_N)
        self._u = u

    def settle(self, p, v):
        self._shape(np.asarray(p, float), np.asarray(v, float))

    def step(self, dt, t_s, p, v, length_m, rate):
        self.length_m = length_m
        self._shape(np.asarray(p, float), np.asarray(v, float))
        return self.top_tension_N * self._u

    tip_pos_ned = property(lambda self: self.nodes_ned[-1])
    tip_vel_ned = property(lambda self: self.vel_ned[-1])

    def point_at_arc_from_tip(self, s):
        return self.nodes_ned[-1] - s * self._u


class Wind:
    def __init__(self, wind_params):
        self.mean = np.zeros(3)

    def velocity_ned(self, t, pos):
        return np.repeat(self.mean[None, :], len(pos), axis=0)

    def update(self, dt):
        pass

    def set_mean_ned(self, vec):
        self.mean = np.asarray(vec, float)


class Ground:
    def __init__(self, grid):
        pass

    def height_up(self, n, e):
        return 0.0


def devices():
    return SimpleNamespace(Aircraft=Aircraft, Autopilot=Autopilot, Winch=Winch, Cable=Cable, Wind=Wind,
                           Ground=Ground)


def test_standin_cable_length():
    """The stand-in's payload sits one cable length from the tow point (guards the fixture)."""
    c = Cable(None, None, None, 10, 600.0, 45, None, None, 0, 0)
    c.settle(np.zeros(3), np.array([50.0, 0, 0]))
    assert abs(np.linalg.norm(c.tip_pos_ned) - 600.0) < 1e-9
