"""The vehicle's sensors: what it *reports* of the truth (a device stepped by sim/vehicle.py).

Readings (NED, m, m/s, rad, N; frames of towcable/frames.py): the aircraft's position, velocity and
attitude, its true airspeed (the pitot's, relative to the air the aircraft is in: mean wind,
turbulence and gusts), its air-data vanes' angle of attack and sideslip, the tension at the tow point,
and the payload tracker's position and velocity.  Each is the truth plus white Gaussian noise of the
scenario's std (``sim.noise_position_m``, ``noise_velocity_mps``, ``noise_attitude_deg`` (attitude and
vanes), ``noise_tension_N``, ``noise_airspeed_mps``; 0 = none), the airspeed also times (1 +
``airspeed_scale_error``) (a pitot calibration error), one draw per frame and system: a PCG64 stream
seeded with (``noise_seed``, frame, sysid), so every message of a frame agrees and a run repeats.
The truth is never touched.

Fault (``sim.payload_gps_loss_at_s`` for ``payload_gps_loss_s``, sim time): while ``payload_gps_lost``
the payload tracker has no fix and :meth:`Sensors.payload` returns None; the loss and the regain are
announced by ``event(severity, text)``.

Propulsion energy (the battery monitor, BATTERY_STATUS.energy_consumed): ``propulsion_energy_J`` is the
work the thrust has done on the air, sum of T V_air dt over the frames stepped [J] (an ideal, lossless
drive's draw; the sim models no battery, so voltage, current and charge are not reported).

State: ``frame`` (frames stepped, the noise key) [-], ``t_s`` (sim time) [s], ``payload_gps_lost``,
``propulsion_energy_J`` [J].
"""
from __future__ import annotations

import math

import numpy as np

AIRCRAFT, PAYLOAD = 1, 2          # the MAVLink system ids whose readings are drawn separately
SEV_WARNING = 4


class Sensors:
    """``sim``: the scenario's ``[sim]`` settings; ``aircraft`` / ``cable``: the truth devices;
    ``event``: callable(severity, text) for STATUSTEXTs; ``dt_s``: frame length [s]."""

    def __init__(self, sim, aircraft, cable, event=None, dt_s=1.0 / 120.0):
        self.aircraft, self.cable = aircraft, cable
        self._event = event or (lambda sev, text: None)
        self.dt_s = float(dt_s)
        sig = [float(getattr(sim, k, 0.0) or 0.0) for k in
               ("noise_position_m", "noise_velocity_mps", "noise_attitude_deg", "noise_tension_N",
                "noise_airspeed_mps")]
        sig[2] = math.radians(sig[2])
        self.noise_std = sig if any(x > 0 for x in sig) else None   # pos m, vel m/s, att rad, tension N, TAS m/s
        self.airspeed_scale = 1.0 + float(getattr(sim, "airspeed_scale_error", 0.0) or 0.0)
        self.noise_seed = int(getattr(sim, "noise_seed", 0) or 0) & 0xFFFFFFFFFFFFFFFF
        self.gps_loss_at_s = float(getattr(sim, "payload_gps_loss_at_s", -1.0))
        self.gps_loss_s = float(getattr(sim, "payload_gps_loss_s", 0.0))
        self.frame = 0
        self.t_s = 0.0
        self.payload_gps_lost = False
        self.propulsion_energy_J = 0.0
        self._draws = {}
        self._update_fix()

    def update(self, dt: float) -> None:
        """The next frame: a new noise draw, the payload fix at the new time."""
        self.frame += 1
        self.t_s = self.frame * self.dt_s
        self._draws.clear()
        work = self._thrust_N() * float(self.aircraft.airspeed_mps) * dt
        if math.isfinite(work) and work > 0.0:
            self.propulsion_energy_J += work
        self._update_fix()

    def _thrust_N(self) -> float:
        ac = self.aircraft
        t = getattr(ac, "thrust_N", None)
        if t is None:
            t = float(getattr(ac, "throttle", 0.0)) * float(getattr(ac, "thrust_max_N", 0.0))
        t = float(t)
        return t if math.isfinite(t) else 0.0

    def _update_fix(self):
        if self.gps_loss_at_s < 0.0:
            return
        t = self.t_s
        lost = self.gps_loss_at_s <= t + 1e-9 < self.gps_loss_at_s + self.gps_loss_s
        if lost != self.payload_gps_lost:
            self.payload_gps_lost = lost
            self._event(SEV_WARNING, "Payload GPS lost" if lost else "Payload GPS regained")

    def noise(self, sysid):
        """This frame's draw for system ``sysid``: (dpos [m], dvel [m/s], datt [rad], dtension [N],
        dairspeed [m/s], dvanes (alpha, beta) [rad]), or None when the scenario has no noise."""
        if self.noise_std is None:
            return None
        n = self._draws.get(sysid)
        if n is None:
            z = np.random.Generator(np.random.PCG64([self.noise_seed, int(self.frame), int(sysid)])).standard_normal(13)
            sp, sv, sa, st, sV = self.noise_std
            n = self._draws[sysid] = (sp * z[0:3], sv * z[3:6], sa * z[6:9], st * z[9], sV * z[10], sa * z[11:13])
        return n

    def _pos_vel(self, sysid, pos, vel):
        n = self.noise(sysid)
        pos, vel = np.asarray(pos, float), np.asarray(vel, float)
        return (pos, vel) if n is None else (pos + n[0], vel + n[1])

    def aircraft_pos_vel(self):
        """Reported aircraft position and velocity (NED) [m, m/s]."""
        return self._pos_vel(AIRCRAFT, self.aircraft.pos_ned, self.aircraft.vel_ned)

    def attitude(self):
        """Reported roll, pitch, yaw [rad] (pitch within +-pi/2, yaw wrapped to [-pi, pi))."""
        r, p, y = (float(x) for x in self.aircraft.euler_rad)
        n = self.noise(AIRCRAFT)
        if n is not None:
            r, p = r + float(n[2][0]), max(-math.pi / 2, min(math.pi / 2, p + float(n[2][1])))
            y = (y + float(n[2][2]) + math.pi) % (2 * math.pi) - math.pi
        return r, p, y

    def airspeed_mps(self) -> float:
        """Reported true airspeed [m/s] (module docstring)."""
        n = self.noise(AIRCRAFT)
        return float(self.aircraft.airspeed_mps) * self.airspeed_scale + (0.0 if n is None else float(n[4]))

    def vanes(self):
        """Reported angle of attack and sideslip of the air-data vanes [rad]."""
        a, b = float(self.aircraft.alpha_rad), float(self.aircraft.beta_rad)
        n = self.noise(AIRCRAFT)
        return (a, b) if n is None else (a + float(n[5][0]), b + float(n[5][1]))

    def tension_N(self) -> float:
        """Reported tension at the tow point [N]."""
        n = self.noise(AIRCRAFT)
        return float(self.cable.top_tension_N) + (0.0 if n is None else float(n[3]))

    def payload(self):
        """Reported payload (cable tip) position and velocity (NED) [m, m/s], or None without a fix."""
        if self.payload_gps_lost:
            return None
        return self._pos_vel(PAYLOAD, self.cable.tip_pos_ned, self.cable.tip_vel_ned)
