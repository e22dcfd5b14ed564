"""The vehicle: aircraft, autopilot, winch, cable, wind and ground stepped together, SITL style.

One :meth:`Vehicle.step` is one JSBSim frame of ``dt_s = 1 / sim.frame_rate_hz`` [s]:

    1. wind.update(dt); the aircraft gets the wind at its position        (NED, m/s)
    2. failsafe check (GUIDED setpoint age in sim time)                    (may switch to LOITER)
       fault injection due at t (winch stall, payload GPS loss / regain)   (docs/protocol.md)
       held setpoints stamped at or before t take effect (``setpoints_at_stamp``)
    3. autopilot.update(dt, t, aircraft)    -> control surfaces, throttle (forced to 0 if disarmed)
    4. winch.tension_N = cable tension at the tow point [N]; winch.update(dt)
                                            -> paid-out length [m], rate [m/s, + = paying out]
    5. cable.step(dt, t, tow point pos/vel, length, rate) -> force on the aircraft [N, NED]
    6. aircraft.step(force)                 -> JSBSim integrates one frame (tow force applied
                                               through external_reactions at the tow point)
    7. sensors.update(dt)                   -> the new frame's telemetry noise draw, the payload
                                               tracker's GPS fix (sim/sensors.py); wind_sensor.update(dt)
                                               -> the vehicle's own wind estimate (sim/wind_sensor.py)
    8. t += dt; ground strikes of the cable / payload detected (sim/ground_strike.py: ``strikes``)

State kept here (frames and units):
    t_s                 sim time since start [s]
    mode                ArduPlane custom-mode number: CRUISE 7, LOITER 12, GUIDED 15
    armed               motor armed (disarmed: throttle forced to 0 after the autopilot)
    failsafe_timeout_s  GUIDED setpoint age [s of sim time] that triggers LOITER
    last_setpoint_t_s   sim time the newest accepted setpoint was *received*, or GUIDED was
                        entered (the failsafe's clock) [s]
    setpoints_at_stamp  lockstep (SimRunner sets it): an accepted setpoint stamped in the future is
                        held and applied at the first frame at or after its stamp (at most
                        ``MAX_HOLD_S`` ahead), not when it arrives, so the flight does not depend on
                        when in [stamp - LS_PERIOD, stamp] it arrived; otherwise applied on arrival.
                        A DO_WINCH rate command received in GUIDED then takes effect with the next
                        attitude setpoint (at that setpoint's stamp): send it just before the setpoint
    events              STATUSTEXT queue: (MAV_SEVERITY_*, text <= 50 chars)
    strikes             ground strikes of the payload / cable (sim/ground_strike.py; ``strikes.records``)
    payload_gps_lost    fault injection: the payload tracker has no fix now (``sensors``' state)

Fault injection (``scenario.sim``, times in sim time, < 0 = never): ``winch_stall_at_s`` freezes the
drum from then on (``set_winch_stall`` changes it at run time); ``payload_gps_loss_at_s`` for
``payload_gps_loss_s`` (the sensors device); ``gust_at_s`` for ``gust_duration_s`` adds
``gust_ned_mps`` [m/s, NED] to the air velocity everywhere (``sim.wind.Wind.gust``).

The start is steady tow at the scenario's initial state (paper frame -> NED via towcable.frames):
the aircraft is placed with zero tow force to find its tow point, the cable is settled there at
the initial velocity, and the aircraft is then trimmed with the settled cable's force, in CRUISE,
armed.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from towcable.frames import paper_to_ned, ned_to_geodetic
from towcable.modes import CRUISE, GUIDED, LOITER, MODE_NAMES  # noqa: F401  (re-exported for the sim)

from . import winch_commands
from .ground_strike import GroundStrikes

# MAV_SEVERITY
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6

MAX_HOLD_S = 1.0          # setpoints_at_stamp: a stamp further ahead than this is applied this far ahead [s]
MAX_PENDING = 256         # ... setpoints held at most (the oldest are applied at once beyond it)


def default_devices():
    """The real device classes (JSBSim aircraft etc.), imported only when a vehicle is built."""
    from . import aircraft, autopilot, cable, ground, sensors, wind, wind_sensor, winch
    return SimpleNamespace(Aircraft=aircraft.JSBSimAircraft, Autopilot=autopilot.Autopilot,
                           Winch=winch.Winch, Cable=cable.TowCable, Wind=wind.Wind, Ground=ground.Ground,
                           Sensors=sensors.Sensors, WindSensor=wind_sensor.WindSensor)


def setpoint_valid(roll_rad, pitch_rad, yaw_rad, thrust, type_mask: int) -> bool:
    """Whether an attitude setpoint can be used: every value its ``type_mask`` does not exclude
    (0x80: attitude ignored, 0x40: thrust ignored) finite, thrust in [0, 1], |roll| <= pi and
    |pitch| <= pi/2 [rad]."""
    ign_att = bool(type_mask & 0x80)
    ign_thr = bool(type_mask & 0x40)
    vals = [] if ign_att else [roll_rad, pitch_rad, yaw_rad]
    if not ign_thr:
        vals.append(thrust)
    if any(not math.isfinite(x) for x in vals) or (not ign_thr and not -1e-6 <= thrust <= 1.0 + 1e-6):
        return False
    return ign_att or (abs(roll_rad) <= math.pi and abs(pitch_rad) <= math.pi / 2 + 1e-6)


class Vehicle:
    """The truth world of one flight.  ``devices``: namespace of the device classes (tests may
    pass stand-ins); ``segments`` overrides ``scenario.sim.segments``."""

    def __init__(self, scenario, devices=None, segments: int | None = None):
        dev = devices if devices is not None else default_devices()
        self._devices, self._segments = devices, segments     # for reboot()
        s = self.scenario = scenario
        self.dt_s = 1.0 / s.sim.frame_rate_hz
        self.t_s = 0.0
        self.frame = 0
        self.failsafe_timeout_s = float(s.sim.failsafe_timeout_s)
        self.events: list[tuple[int, str]] = []
        self.rejected_setpoints = 0
        self.strikes = GroundStrikes()     # ground strikes of the truth cable: .records
        self.failsafes = 0
        self.last_failsafe_t_s = None

        ini = s.initial
        self.home_lat_deg = s.sim.home_lat_deg
        self.home_lon_deg = s.sim.home_lon_deg
        self.home_alt_m = s.atmosphere.ground_altitude_m
        self.lower_links_m = [float(x) for x in ini.link_lengths_m[1:]]
        self.joint_arc_m = float(sum(self.lower_links_m))

        self._build_devices(dev, s, segments)
        self._start_steady_tow(ini)

        self.mode = CRUISE
        self.armed = True
        self.autopilot.set_mode(CRUISE, self.aircraft)
        self.last_setpoint_t_s = -math.inf
        self.setpoint_count = 0
        self.setpoints_at_stamp = False
        self._held = []                     # [(stamp [s], roll, pitch, yaw, thrust, mask, carried)] by stamp
        self._with_next = {}                # setpoints_at_stamp: what the next setpoint carries to its stamp
        self._guided_asked_t_s = -math.inf  # ... when GUIDED was asked for [s]
        self.event(SEV_INFO, f"towcable-sim: {s.name}, CRUISE, armed")
        self.sensors = dev.Sensors(s.sim, self.aircraft, self.cable, self.event, self.dt_s)
        ws = getattr(dev, "WindSensor", None)          # stand-in devices may have none: no WIND_COV then
        self.wind_sensor = ws(s.sim, self.sensors, self.dt_s) if ws is not None else None
        self._faults()      # a fault at t = 0 is in effect before the first command

    def _build_devices(self, dev, s, segments):
        """The devices of scenario ``s``: wind (with its scheduled gust), ground, aircraft, autopilot,
        winch, cable."""
        from towcable.terrain_io import read_asc
        ini = s.initial
        self.wind = dev.Wind(s.wind)
        self.wind_mean_ned = paper_to_ned(s.wind.velocity_mps).astype(float)
        self.winch_stall_at_s = float(s.sim.winch_stall_at_s)
        gust_at, gust_dur = float(s.sim.gust_at_s), float(s.sim.gust_duration_s)
        if gust_at >= 0.0 and gust_dur > 0.0:
            self.wind.gust(np.asarray(s.sim.gust_ned_mps, float), gust_dur, t_s=gust_at)
        self.ground = dev.Ground(read_asc(s.terrain_path))
        self.aircraft = dev.Aircraft(s.aircraft, s.atmosphere, self.home_lat_deg, self.home_lon_deg,
                                     dt_s=self.dt_s)
        self.autopilot = dev.Autopilot()
        if "AIRSPEED_MIN" in self.autopilot.gains:     # ArduPlane's airspeed limits: the aircraft file's
            self.autopilot.gains.update(AIRSPEED_MIN=float(s.aircraft.speed_min_mps),
                                        AIRSPEED_MAX=float(s.aircraft.speed_max_mps))
        self.autopilot.on_warning = lambda text: self.event(SEV_WARNING, text)
        self.winch = dev.Winch(s.winch, ini.cable_length_m, self.joint_arc_m)
        nseg = int(segments if segments is not None else s.sim.segments)
        self.cable = dev.Cable(s.cable, s.payload, s.atmosphere, nseg, ini.cable_length_m,
                               s.sim.segment_length_max_m, self.wind, self.ground,
                               s.sim.ground_stiffness_Npm, s.sim.ground_friction)

    def _start_steady_tow(self, ini):
        """Steady tow at the initial state ``ini`` (module docstring): aircraft placed, cable settled at
        its tow point, aircraft trimmed with the settled cable's force."""
        pos0 = paper_to_ned(ini.position_m)
        gam, chi = math.radians(ini.flight_path_deg), math.radians(ini.heading_deg)
        vel0 = ini.speed_mps * np.array([math.cos(gam) * math.cos(chi), math.cos(gam) * math.sin(chi),
                                         -math.sin(gam)])
        # steady tow is defined in the mean air: trim there, then let the turbulence act.  The scenario
        # gives the inertial speed V and track chi (eq 28's states); JSBSim is trimmed at the air-relative
        # speed and body heading that, with the mean wind added, give that ground velocity (no sideslip)
        self.aircraft.set_wind_ned(self.wind_mean_ned)
        v_air = vel0 - self.wind_mean_ned
        airspeed = float(np.linalg.norm(v_air))
        air_heading_deg = math.degrees(math.atan2(v_air[1], v_air[0]))
        self.aircraft.initialize(pos0, airspeed, air_heading_deg, np.zeros(3))
        tow_p = np.asarray(self.aircraft.tow_point_ned(), float)
        self.tow_force_ned = np.asarray(self.cable.settle(tow_p, vel0), float)
        self.winch.tension_N = self.tension_N
        self.aircraft.initialize(pos0, airspeed, air_heading_deg, self.tow_force_ned)
        self._wind_set = None
        self._set_wind(pos0)

    def reboot(self) -> None:
        """Back to the scenario's initial state, as after a restart of the sim (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN):
        every device built anew, t = 0, steady tow, CRUISE, armed; parameters set at run time are
        the scenario's again; the runner's ``setpoints_at_stamp`` is kept.  The object stays the same
        one (the endpoint, the parameter table and the logs keep their reference)."""
        at_stamp = self.setpoints_at_stamp
        self.__init__(self.scenario, self._devices, self._segments)
        self.setpoints_at_stamp = at_stamp
        self.event(SEV_NOTICE, "Rebooted: initial state")

    # ------------------------------------------------------------------ events / modes
    def event(self, severity: int, text: str) -> None:
        self.events.append((severity, text[:50]))

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, str(self.mode))

    def set_mode(self, mode: int, reason: str = "") -> bool:
        """Switch to CRUISE / LOITER / GUIDED; False (and nothing changes) for any other number.
        With ``setpoints_at_stamp`` GUIDED is entered with the next setpoint, at its stamp."""
        if mode not in MODE_NAMES:
            return False
        if mode == GUIDED and self.setpoints_at_stamp and self.mode != GUIDED:
            self._with_next["guided"] = True
            self._guided_asked_t_s = self.t_s
            return True
        if mode != GUIDED:                  # a GUIDED entry still waiting for its setpoint is off
            self._with_next.pop("guided", None)
            for h in self._held:
                h[6].pop("guided", None)
        if mode == self.mode:
            return True
        self._enter(mode, reason)
        return True

    def _enter(self, mode, reason=""):
        self.mode = mode
        if mode != GUIDED:
            self._with_next = {}
        if mode == GUIDED:
            # the companion gets a full timeout from now for its first setpoint
            self.last_setpoint_t_s = self.t_s
        self.autopilot.set_mode(mode, self.aircraft, reason)
        if mode == LOITER:
            self.winch.hold()
        self.event(SEV_NOTICE if not reason else SEV_CRITICAL,
                   f"Mode {MODE_NAMES[mode]}" + (f": {reason}" if reason else ""))

    def arm(self, armed: bool) -> bool:
        self.armed = bool(armed)
        self.event(SEV_NOTICE, "Armed" if self.armed else "Disarmed: throttle cut")
        return True

    # ------------------------------------------------------------------ inputs
    def setpoint(self, roll_rad, pitch_rad, yaw_rad, thrust, type_mask: int, stamp_s: float) -> bool:
        """A companion attitude setpoint (NED body attitude [rad], thrust 0..1).  Counted and
        ignored if it carries a non-finite or out-of-range value the mask does not exclude
        (:func:`setpoint_valid`)."""
        if not setpoint_valid(roll_rad, pitch_rad, yaw_rad, thrust, type_mask):
            self.rejected_setpoints += 1
            return False
        self.last_setpoint_t_s = self.t_s
        self.setpoint_count += 1
        sp = (roll_rad, pitch_rad, yaw_rad, min(max(thrust, 0.0), 1.0) if math.isfinite(thrust) else thrust,
              int(type_mask), self._with_next)
        self._with_next = {}
        if self.setpoints_at_stamp and math.isfinite(stamp_s) and stamp_s > self.t_s + 1e-9:
            self._hold(min(float(stamp_s), self.t_s + MAX_HOLD_S), sp)
        else:
            self._apply_setpoint(sp)
        return True

    def _apply_setpoint(self, sp):
        """(roll, pitch, yaw, thrust, mask, {"guided": True, "winch": rate}) in effect now: the GUIDED
        entry and the winch rate it carries (setpoints_at_stamp), then the attitude (in GUIDED only)."""
        extra = sp[5]
        if extra.get("guided") and self.mode != GUIDED:
            self._enter(GUIDED)
        if self.mode == GUIDED:
            self.autopilot.set_attitude_target(*sp[:5], self.t_s)
            if extra.get("winch") is not None and not self.winch.stalled:
                self.winch.command_rate(extra["winch"])

    def _hold(self, stamp, sp):
        """Keep a setpoint until the first frame at or after ``stamp`` (ordered by stamp; a repeated
        stamp replaces the one held for it, keeping what that one carried).  A GUIDED entry waits at
        most ``MAX_HOLD_S`` for a setpoint (then it is entered anyway)."""
        held = []
        extra = dict(sp[5])
        for h in self._held:
            if abs(h[0] - stamp) > 1e-9:
                held.append(h)
            else:
                extra = {**h[6], **extra}
        held.append((stamp, *sp[:5], extra))
        held.sort(key=lambda h: h[0])
        while len(held) > MAX_PENDING:
            self._apply_setpoint(held.pop(0)[1:])
        self._held = held

    def _apply_due_setpoints(self):
        """The held setpoints whose stamp has come, in stamp order (the last one stays in effect)."""
        while self._held and self._held[0][0] <= self.t_s + 1e-9:
            self._apply_setpoint(self._held.pop(0)[1:])
        if self._with_next.get("guided") and self.t_s >= self._guided_asked_t_s + MAX_HOLD_S - 1e-9:
            self._with_next.pop("guided")
            self._enter(GUIDED)                 # asked for GUIDED, but no setpoint came

    def winch_command(self, action: int, length_m: float, rate_mps: float) -> tuple[bool, str]:
        """MAV_CMD_DO_WINCH: see :func:`sim.winch_commands.winch_command`."""
        return winch_commands.winch_command(self, action, length_m, rate_mps)

    def hold_command(self, cmd: int, p) -> tuple[int, str]:
        """MAV_CMD_DO_CHANGE_ALTITUDE / MAV_CMD_DO_REPOSITION: see :func:`sim.hold_commands.hold_command`."""
        from .hold_commands import hold_command
        return hold_command(self, cmd, p)

    # ------------------------------------------------------------------ tunables (params table)
    def winch_limit(self, name: str) -> float:
        return winch_commands.winch_limit(self, name)

    def set_winch_limit(self, name: str, value: float) -> None:
        """See :func:`sim.winch_commands.set_winch_limit`."""
        winch_commands.set_winch_limit(self, name, value)

    def set_winch_stall(self, stalled: bool) -> None:
        """Fault injection: freeze (True) or free (False) the winch drum now."""
        stalled = bool(stalled)
        if stalled == self.winch.stalled:
            return
        self.winch.stalled = stalled
        self.event(SEV_CRITICAL if stalled else SEV_NOTICE, "Winch stalled" if stalled else "Winch free")

    def _faults(self):
        t = self.t_s
        if 0.0 <= self.winch_stall_at_s <= t + 1e-9:
            self.winch_stall_at_s = -1.0        # once
            self.set_winch_stall(True)

    def set_wind_component(self, k: int, value: float) -> None:
        self.wind_mean_ned[k] = float(value)
        self.wind.set_mean_ned(self.wind_mean_ned.copy())

    # ------------------------------------------------------------------ stepping
    def _set_wind(self, pos=None):
        if self.wind.steady:
            # uniform air: the aircraft's wind changes only when the mean does (a param, say)
            w = self.wind.mean_ned
            if self._wind_set is not None and np.array_equal(w, self._wind_set):
                return
        else:
            pos = self.aircraft.pos_ned if pos is None else pos
            w = np.asarray(self.wind.velocity_ned(self.t_s, np.asarray(pos, float)[None, :]),
                           float).reshape(-1, 3)[0]
        self._wind_set = np.array(w, float)
        self.aircraft.set_wind_ned(self._wind_set)

    def _check_failsafe(self):
        if self.mode == GUIDED and self.t_s - self.last_setpoint_t_s > self.failsafe_timeout_s:
            age = self.t_s - self.last_setpoint_t_s
            self.failsafes += 1
            self.last_failsafe_t_s = self.t_s
            self.set_mode(LOITER, f"no setpoint for {age:.2f} s")

    def step(self) -> None:
        dt, t = self.dt_s, self.t_s
        self.wind.update(dt)
        self._set_wind()
        self._check_failsafe()
        self._faults()
        self._apply_due_setpoints()
        self.autopilot.update(dt, t, self.aircraft)
        if not self.armed:
            self.aircraft.set_controls(throttle=0.0)
        self.winch.tension_N = self.tension_N
        self.winch.update(dt)
        tow_p = np.asarray(self.aircraft.tow_point_ned(), float)
        tow_v = np.asarray(self.aircraft.tow_point_vel_ned(), float)
        self.tow_force_ned = np.asarray(
            self.cable.step(dt, t, tow_p, tow_v, self.winch.length_m, self.winch.rate_mps), float)
        self.aircraft.step(self.tow_force_ned)
        self.sensors.update(dt)
        if self.wind_sensor is not None:
            self.wind_sensor.update(dt)
        self.frame += 1
        self.t_s = self.frame * dt
        self.strikes.update(self)

    # ------------------------------------------------------------------ outputs
    @property
    def payload_gps_lost(self) -> bool:
        return self.sensors.payload_gps_lost

    @property
    def tension_N(self) -> float:
        return float(self.cable.top_tension_N)

    def geodetic(self, pos_ned):
        return ned_to_geodetic(float(pos_ned[0]), float(pos_ned[1]), float(pos_ned[2]),
                               self.home_lat_deg, self.home_lon_deg, self.home_alt_m)

    def joint_ned(self):
        return np.asarray(self.cable.point_at_arc_from_tip(self.joint_arc_m), float)
