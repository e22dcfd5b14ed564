"""The vehicle's own wind estimate, what its autopilot reports as WIND_COV (a device stepped by
sim/vehicle.py after the sensors).

Made from the vehicle's sensor readings (sim/sensors.py: GPS velocity, attitude, the pitot's true
airspeed and the air-data vanes' angle of attack alpha and sideslip beta, each with the scenario's
noise), never from the truth wind.  Per frame the wind triangle (NED, m/s)

    w_raw = v_gps - C_nb(roll, pitch, yaw) V_a [cos alpha cos beta, sin beta, sin alpha cos beta]

(C_nb body -> NED) is low-passed, first order with time constant tau = ``sim.wind_estimate_tau_s``:

    w <- w + a (w_raw - w),   a = 1 - exp(-dt / tau)

so a steady wind is reached as 1 - exp(-t / tau) (the lag) and the sensors' white noise is
attenuated by sqrt(a / (2 - a)).  The spread of w_raw about w is low-passed the same way and
reported as WIND_COV's var_horiz / var_vert (1-sigma [m/s]) and horiz_accuracy / vert_accuracy
(that spread times sqrt(a / (2 - a))).  The turbulence the aircraft flies through is in w_raw:
the estimate is of the air at the aircraft over the last tau.  It starts at the first frame's w_raw.

State: ``wind_ned`` (3,) [m/s, velocity of the air, NED], ``spread`` (horizontal, vertical)
[m/s], ``t_s`` [s] (sim time of the last update).
"""
from __future__ import annotations

import math

import numpy as np
from pymavlink.quaternion import QuaternionBase


class WindSensor:
    """``sim``: the scenario's ``[sim]`` settings; ``sensors``: the vehicle's sim/sensors.py device."""

    def __init__(self, sim, sensors, dt_s=1.0 / 120.0):
        self.sensors = sensors
        self.tau_s = float(getattr(sim, "wind_estimate_tau_s", 5.0))
        self.dt_s = float(dt_s)
        self.wind_ned = None
        self.spread = np.zeros(2)
        self.t_s = 0.0

    def raw(self) -> np.ndarray:
        """This frame's wind triangle from the sensor readings [m/s, NED] (module docstring)."""
        _, vel = self.sensors.aircraft_pos_vel()
        roll, pitch, yaw = self.sensors.attitude()
        alpha, beta = self.sensors.vanes()
        va = self.sensors.airspeed_mps()
        v_body = va * np.array([math.cos(alpha) * math.cos(beta), math.sin(beta), math.sin(alpha) * math.cos(beta)])
        C_nb = np.asarray(QuaternionBase([roll, pitch, yaw]).dcm, float)
        return np.asarray(vel, float) - C_nb @ v_body

    def update(self, dt: float) -> None:
        """One frame: the raw triangle into the low-passed estimate and its spread."""
        w = self.raw()
        self.t_s += float(dt)
        if not np.all(np.isfinite(w)):
            return
        if self.wind_ned is None:
            self.wind_ned = w.copy()
            return
        a = 1.0 - math.exp(-float(dt) / self.tau_s)
        d = w - self.wind_ned
        self.wind_ned = self.wind_ned + a * d
        dev = np.array([math.hypot(d[0], d[1]) / math.sqrt(2.0), abs(d[2])])
        self.spread = np.sqrt((1.0 - a) * self.spread ** 2 + a * dev ** 2)

    @property
    def accuracy(self) -> np.ndarray:
        """1-sigma of the estimate's white-noise share (horizontal, vertical) [m/s] (module docstring)."""
        a = 1.0 - math.exp(-self.dt_s / self.tau_s)
        return self.spread * math.sqrt(a / (2.0 - a))
