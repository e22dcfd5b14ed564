"""Simple kinematic devices for the real vehicle (:class:`sim.vehicle.Vehicle` ``devices=``) and the
real MAVLink endpoint run in this process (:class:`KinematicSim`): the companion's tests that need
the protocol and a moving vehicle, but not a flight's physics (no JSBSim, no lumped-mass cable).

    KinematicAircraft   level flight at the initial speed along its heading [rad]; NED position [m],
                        velocity [m/s], euler angles (roll, pitch, yaw) [rad]; no forces
    KinematicAutopilot  the real autopilot's targets (attitude setpoint in GUIDED); its heading is
                        the setpoint's yaw in GUIDED, held in CRUISE, turning at LOITER_RATE in LOITER
    TrailingCable       the payload TRAIL_M behind the tow point and DROP_M below it, rigid; tension
                        the payload's weight [N]; no force on the aircraft

The winch, wind, ground and sensors (telemetry noise, payload tracker) are the real devices.
"""
from __future__ import annotations

import math
import threading
from types import SimpleNamespace

import numpy as np

from towcable.constants import G0
from towcable.modes import GUIDED, LOITER

TRAIL_M, DROP_M = 250.0, 350.0          # payload behind / below the tow point [m]
LOITER_RATE = 50.0 / 300.0              # heading rate in LOITER [rad/s]


class KinematicAircraft:
    def __init__(self, aircraft, atmosphere, home_lat_deg, home_lon_deg, dt_s):
        self.dt_s = dt_s
        self.pos_ned = np.zeros(3)
        self.speed_mps = self.yaw = self.throttle = 0.0
        self.tow_force_ned = np.zeros(3)
        self.body_rates = (0.0, 0.0, 0.0)

    def initialize(self, pos_ned, airspeed_mps, heading_deg, tow_force_ned):
        self.pos_ned = np.array(pos_ned, float)
        self.speed_mps, self.yaw = float(airspeed_mps), math.radians(heading_deg)

    def set_wind_ned(self, w):
        pass

    def set_controls(self, throttle=None, **kw):
        if throttle is not None:
            self.throttle = float(throttle)

    @property
    def vel_ned(self):
        return self.speed_mps * np.array([math.cos(self.yaw), math.sin(self.yaw), 0.0])

    @property
    def airspeed_mps(self):
        return self.speed_mps

    @property
    def euler_rad(self):
        return (0.0, 0.0, self.yaw)

    def tow_point_ned(self):
        return self.pos_ned.copy()

    def tow_point_vel_ned(self):
        return self.vel_ned

    def step(self, force_ned):
        self.tow_force_ned = np.asarray(force_ned, float)
        self.pos_ned = self.pos_ned + self.vel_ned * self.dt_s


class KinematicAutopilot:
    gains = {}

    def __init__(self):
        self.mode = None
        self.target_roll = self.target_pitch = self.target_yaw = 0.0
        self.target_thrust, self.target_type_mask = 0.0, 0

    def set_mode(self, mode, aircraft, reason=""):
        self.mode = mode
        self.target_yaw = aircraft.yaw
        return ""

    def set_attitude_target(self, roll_rad, pitch_rad, yaw_rad, thrust_0_1, type_mask=0, t_s=None, **kw):
        self.target_type_mask = int(type_mask)
        if not type_mask & 0x80:
            self.target_roll, self.target_pitch, self.target_yaw = roll_rad, pitch_rad, yaw_rad
        if not type_mask & 0x40:
            self.target_thrust = thrust_0_1

    def update(self, dt, t_s, ac):
        if self.mode == GUIDED:
            ac.yaw = self.target_yaw
            ac.throttle = self.target_thrust
        elif self.mode == LOITER:
            ac.yaw += LOITER_RATE * dt


class TrailingCable:
    def __init__(self, cable, payload, atmosphere, segments, length_m, segment_length_max_m, wind, ground,
                 ground_stiffness, ground_friction):
        self.top_tension_N = payload.mass_kg * G0
        self.r_p = 0.0
        self.nodes_ned = np.zeros((2, 3))
        self.vel_ned = np.zeros((2, 3))
        self.segment_lengths_m = np.array([math.hypot(TRAIL_M, DROP_M)])

    def settle(self, tow_p, tow_v):
        self._place(tow_p, tow_v)
        return np.zeros(3)

    def step(self, dt, t, tow_p, tow_v, length_m, rate_mps):
        self._place(tow_p, tow_v)
        return np.zeros(3)

    def _place(self, tow_p, tow_v):
        v = np.asarray(tow_v, float)
        h = v[:2] / max(np.linalg.norm(v[:2]), 1e-9)
        tip = np.asarray(tow_p, float) + np.array([-TRAIL_M * h[0], -TRAIL_M * h[1], DROP_M])
        self.nodes_ned = np.array([tow_p, tip], float)
        self.vel_ned = np.array([v, v])

    @property
    def tip_pos_ned(self):
        return self.nodes_ned[-1]

    @property
    def tip_vel_ned(self):
        return self.vel_ned[-1]

    def point_at_arc_from_tip(self, arc_m):
        f = min(max(arc_m / self.segment_lengths_m[0], 0.0), 1.0)
        return self.nodes_ned[-1] + f * (self.nodes_ned[0] - self.nodes_ned[-1])


def kinematic_devices():
    from sim import ground, sensors, winch, wind
    return SimpleNamespace(Aircraft=KinematicAircraft, Autopilot=KinematicAutopilot, Cable=TrailingCable,
                           Winch=winch.Winch, Wind=wind.Wind, Ground=ground.Ground, Sensors=sensors.Sensors)


class KinematicSim:
    """The real vehicle and MAVLink endpoint (sim/cli.py ``SimRunner``) on kinematic devices, run in a
    thread of this process at ``speed`` times real time; ``url()`` is the companion's connection."""

    def __init__(self, scenario, speed=4.0):
        from sim.cli import SimRunner
        self.runner = SimRunner(scenario, speed=speed, port=0, devices=kinematic_devices())
        self.vehicle = self.runner.vehicle
        self.port = self.runner.links[0].port
        self._thread = threading.Thread(target=self.runner.run, daemon=True)

    def url(self):
        return f"udpout:127.0.0.1:{self.port}"

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self.runner.stop()
        self._thread.join(10)
