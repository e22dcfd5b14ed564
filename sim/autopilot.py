"""Vehicle-side autopilot of the SITL aircraft: ArduPlane-numbered modes and PID inner loops.

Modes (MAVLink custom_mode, ArduPlane numbers):
    CRUISE (7)   hold track chi, altitude and airspeed captured at mode entry (the start mode)
    LOITER (12)  circle at radius |WP_LOITER_RAD| [m] (positive: clockwise, negative: counter-clockwise,
                 as in ArduPlane) about a centre placed at entry so that the circle passes through the
                 entry position, holding the entry airspeed, at LOITER_ALT [m above the local origin]
                 (0: the altitude at entry).  Both parameters are read every step: a change in flight
                 takes effect at once (the centre stays, the aircraft spirals onto the new circle and
                 climbs or descends at up to CLMB_MAX).  :meth:`Autopilot.set_loiter` (the vehicle's
                 MAV_CMD_DO_CHANGE_ALTITUDE / MAV_CMD_DO_REPOSITION) moves the centre, radius, direction
                 or altitude too; whichever was changed last holds.
    GUIDED (15)  track the roll/pitch attitude setpoints of SET_ATTITUDE_TARGET; thrust 0..1 passes
                 straight to the throttle; yaw is not tracked (turns are coordinated from the bank)

Loops (all computed in :meth:`Autopilot.update`, once per sim step):
    roll    aileron  = s (RLL2SRV_P e_phi - RLL2SRV_D (p - p_ff)) + I_roll,  I_roll' = RLL2SRV_I e_phi
    pitch   elevator = -[s (PTCH2SRV_P e_theta - PTCH2SRV_D (q - q_ff)) + I_pitch]
    yaw     rudder   = s (-YAW2SRV_SLIP beta + YAW2SRV_DAMP (r - r_ff)) - YAW2SRV_RLL aileron + I_yaw,
            I_yaw' = -YAW2SRV_INT beta     (turn coordinator: keeps beta near 0)
    s = SCALING_SPEED / airspeed (surface effectiveness ~ V^2, damping ~ V), clipped to [0.5, 2].
    p_ff, q_ff, r_ff: body rates of a coordinated level turn at the current bank,
    psi_dot = g tan(phi) / V.
    Outer loops (CRUISE, LOITER): bank from track error (HDG2RLL_P, LIM_ROLL_DEG); climb rate from
    altitude error (ALT_HOLD_P, CLMB_MAX, slewed at CLMB_ACC from the climb rate at entry), pitch = gamma_cmd + alpha cos(phi) + PI on climb-rate error
    (CLMB_P, CLMB_I), at most gamma + LIM_AOA_DEG cos(phi) (stall protection: the pitch that keeps
    alpha at LIM_AOA_DEG on the present flight path; past the stall it lowers the nose);
    throttle = entry throttle + PI on airspeed error (SPD2THR_P, SPD2THR_I).
    LOITER: desired track = tangent of the circle + atan(LOIT_RAD_GAIN (d - R) / R) towards the
    centre, bank = feed-forward + HDG2RLL_P x track error.  The feed-forward bank is the direction of
    the lift that gives the circle's centripetal acceleration V_g^2 / R with the cable's pull F (the
    tow-point force, N E D [N], from a load cell at the hook: ``aircraft.tow_force_ned``) taken off:
        tan(phi_ff) = (m V_g^2 / R - c F.n_in) / (m g + c F_down),
    n_in the horizontal unit vector normal to the ground track towards the turn, m the aircraft's mass,
    c = LOIT_TOW_FF (0: the cable-free atan(V_g^2 / (g R))).  Throttle feed-forward in LOITER:
    c (F_back - F_back,entry) / T_max + m g sin(gamma_cmd) / T_max (F_back = F against the velocity:
    the cable's drag as it changes from what the entry throttle already carries, and the climb power).
    The pitch loop needs no cable term: it commands gamma + alpha, with the measured alpha, which
    already carries the cable's downward pull.

Airspeed watch (every mode): an airspeed below AIRSPEED_MIN or above AIRSPEED_MAX [m/s] is announced once
through ``on_warning(text)`` (the vehicle's STATUSTEXT), and its end once the airspeed is back inside by
AIRSPEED_HYST_MPS; the loops do not act on it.

Units: angles rad (gains named *_DEG in degrees), rates rad/s, speeds m/s, heights m;
commands are the normalised JSBSim inputs (aileron/elevator/rudder in [-1, 1] on top of the trims,
throttle [0, 1]); sign conventions of sim/aircraft.py (elevator + nose down, aileron + roll right,
rudder + nose left).  The failsafe timing is the vehicle loop's; it calls :meth:`enter_loiter`.
"""
from __future__ import annotations

import math

from towcable.constants import G0
from towcable.modes import CRUISE, GUIDED, LOITER, MODE_NAMES

__all__ = ["Autopilot", "CRUISE", "LOITER", "GUIDED", "MODE_NAMES", "ATTITUDE_TARGET_TYPEMASK",
           "DEFAULT_GAINS"]


# MAVLink ATTITUDE_TARGET_TYPEMASK bits of SET_ATTITUDE_TARGET.type_mask
ATTITUDE_TARGET_TYPEMASK = {
    "BODY_ROLL_RATE_IGNORE": 1, "BODY_PITCH_RATE_IGNORE": 2, "BODY_YAW_RATE_IGNORE": 4,
    "THRUST_BODY_SET": 32, "THROTTLE_IGNORE": 64, "ATTITUDE_IGNORE": 128,
}
_IGN_P, _IGN_Q, _IGN_THR, _IGN_ATT = 1, 2, 64, 128

# name (<= 16 chars, ArduPilot-ish) -> value; the MAVLink PARAM protocol exposes this dict
DEFAULT_GAINS = {
    "RLL2SRV_P": 3.0,       # aileron per rad of roll error
    "RLL2SRV_I": 0.35,       # aileron per rad s
    "RLL2SRV_D": 0.35,      # aileron per rad/s of roll rate
    "RLL2SRV_IMAX": 0.3,    # |integrator| limit [aileron]
    "PTCH2SRV_P": 4.0,      # elevator per rad of pitch error
    "PTCH2SRV_I": 1.5,      # elevator per rad s
    "PTCH2SRV_D": 1.0,      # elevator per rad/s of pitch rate
    "PTCH2SRV_IMAX": 0.5,
    "YAW2SRV_SLIP": 3.0,    # rudder per rad of sideslip
    "YAW2SRV_INT": 3.0,     # rudder per rad s of sideslip
    "YAW2SRV_DAMP": 1.0,    # rudder per rad/s of yaw rate off the coordinated-turn rate
    "YAW2SRV_RLL": 0.27,    # rudder per aileron (adverse-yaw cross-feed)
    "YAW2SRV_PFF": 0.13,    # rudder per rad/s of roll rate (cross-feed of the yaw due to roll rate)
    "YAW2SRV_IMAX": 0.5,
    "SCALING_SPEED": 50.0,  # airspeed at which the gains above hold [m/s]
    "LIM_ROLL_DEG": 45.0,   # bank limit of the outer loops and of GUIDED setpoints [deg]
    "LIM_PITCH_MAX": 20.0,  # [deg]
    "LIM_PITCH_MIN": -20.0,  # [deg]
    "LIM_AOA_DEG": 12.0,    # CRUISE/LOITER pitch keeps alpha below this [deg] (Table 1: stall 15 - margin 3)
    "HDG2RLL_P": 1.0,       # bank [rad] per rad of track error
    "ALT_HOLD_P": 0.25,     # climb rate [m/s] per m of altitude error
    "CLMB_MAX": 5.0,        # |climb rate| command limit [m/s]
    "CLMB_ACC": 1.0,        # slew of the climb-rate command [m/s^2]
    "CLMB_P": 0.05,         # pitch [rad] per m/s of climb-rate error
    "CLMB_I": 0.02,         # pitch [rad] per m of integrated climb-rate error
    "SPD2THR_P": 0.2,       # throttle per m/s of airspeed error
    "SPD2THR_I": 0.06,      # throttle per m of integrated airspeed error
    "THR_MIN": 0.0,
    "THR_MAX": 1.0,
    "WP_LOITER_RAD": 400.0,  # loiter radius [m]; sign: + clockwise, - counter-clockwise
    "LOIT_RAD_GAIN": 2.0,   # track correction per relative radius error
    "LOIT_TOW_FF": 1.0,     # fraction of the measured cable force in the LOITER bank/throttle feed-forward
    "AIRSPEED_MIN": 36.0,   # ArduPlane's airspeed limits [m/s]: a warning on leaving them (Autopilot.on_warning);
    "AIRSPEED_MAX": 75.0,   # sim/vehicle.py sets the aircraft file's speed_min_mps / speed_max_mps
}
AIRSPEED_HYST_MPS = 1.0     # an airspeed excursion ends this far back inside the limits [m/s]
LOITER_ALT_MAX_M = 1.0e4    # LOITER_ALT / set_loiter altitude bound [m above the local origin]


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _clip(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


class Autopilot:
    """Modes and loops of the vehicle; ``update(dt, t_s, aircraft)`` sets the aircraft's controls.

    ``aircraft`` is a :class:`sim.aircraft.JSBSimAircraft` (or anything with its attributes:
    euler_rad, body_rates, airspeed_mps, alpha_rad, beta_rad, gamma_rad, chi_rad, pos_ned, vel_ned,
    throttle and set_controls; the LOITER feed-forward also uses mass_kg, thrust_max_N and the hook's
    load cell, tow_force_ned, and leaves the cable out when they are missing).
    """

    def __init__(self, gains=None, mode=CRUISE, on_mode_change=None):
        self.gains = dict(DEFAULT_GAINS)
        if gains:
            unknown = set(gains) - set(DEFAULT_GAINS)
            if unknown:
                raise ValueError(f"unknown autopilot gain {sorted(unknown)[0]!r}")
            self.gains.update({k: float(v) for k, v in gains.items()})
        self.mode = mode
        self.on_mode_change = on_mode_change   # callable(old, new, text) or None
        self.on_warning = None                 # callable(text) or None: the airspeed watch (module docstring)
        self.airspeed_excursion = 0            # -1 below AIRSPEED_MIN, +1 above AIRSPEED_MAX, 0 inside
        self._i_roll = self._i_pitch = self._i_yaw = 0.0
        self._i_clmb = self._i_spd = 0.0
        self._hdot_c = 0.0                     # climb-rate command [m/s] (slewed at CLMB_ACC)
        self._entered = False
        # GUIDED setpoint
        self.target_roll = self.target_pitch = self.target_yaw = 0.0
        self.target_thrust = 0.0
        self.target_rates = (0.0, 0.0, 0.0)
        self.target_type_mask = 0
        self.last_setpoint_t_s = None
        # captured at mode entry (CRUISE / LOITER)
        self.hold_chi = self.hold_alt = self.hold_speed = self.hold_thr = 0.0
        self.loiter_center_ne = (0.0, 0.0)
        self.loiter_radius_m = abs(self.gains["WP_LOITER_RAD"])
        self.loiter_dir = 1.0
        self.loiter_alt_param_m = 0.0          # LOITER_ALT [m above the local origin]; 0 = entry altitude
        self._seen_rad = self._seen_alt = None  # parameter values last adopted (a change is applied)
        self._f_back_entry = 0.0               # cable force against the velocity at LOITER entry [N]
        # last commands and loop targets (for logs / tests)
        self.cmd = (0.0, 0.0, 0.0, 0.0)
        self.roll_cmd = self.pitch_cmd = 0.0

    # ------------------------------------------------------------------------------ modes
    @staticmethod
    def mode_name(mode) -> str:
        return MODE_NAMES.get(mode, f"MODE{mode}")

    def set_mode(self, mode, aircraft, reason="") -> str:
        """Switch mode (ValueError if unsupported), capturing the hold values from ``aircraft``.
        Returns the STATUSTEXT-worthy line, e.g. ``"Mode LOITER: GUIDED setpoint timeout"``, and
        calls ``on_mode_change(old, new, text)`` if set."""
        if mode not in MODE_NAMES:
            raise ValueError(f"mode {mode} not supported (CRUISE 7, LOITER 12, GUIDED 15)")
        old = self.mode
        self.mode = mode
        self._capture(aircraft)
        text = f"Mode {self.mode_name(mode)}" + (f": {reason}" if reason else "")
        if self.on_mode_change is not None:
            self.on_mode_change(old, mode, text)
        return text

    def enter_loiter(self, aircraft, reason="") -> str:
        return self.set_mode(LOITER, aircraft, reason)

    def _capture(self, ac):
        self._entered = True
        self._i_clmb = self._i_spd = 0.0
        self._hdot_c = -ac.vel_ned[2]
        self.hold_chi = ac.chi_rad
        self.hold_alt = -ac.pos_ned[2]
        self.hold_speed = ac.airspeed_mps
        self.hold_thr = ac.throttle
        if self.mode == GUIDED:
            # until the first setpoint: hold the present attitude and throttle
            phi, th, psi = ac.euler_rad
            self.target_roll, self.target_pitch, self.target_yaw = phi, th, psi
            self.target_thrust = ac.throttle
            self.target_rates = (0.0, 0.0, 0.0)
            self.target_type_mask = _IGN_P | _IGN_Q | 4
        if self.mode == LOITER:
            self._seen_rad = self._seen_alt = None
            self._sync_loiter_params()           # LOITER_ALT > 0 replaces the entry altitude
            vn, ve = ac.vel_ned[0], ac.vel_ned[1]
            vh = math.hypot(vn, ve) or 1.0
            # centre to the right (clockwise) or left of the velocity
            rn, re = -ve / vh * self.loiter_dir, vn / vh * self.loiter_dir
            self.loiter_center_ne = (ac.pos_ned[0] + self.loiter_radius_m * rn,
                                     ac.pos_ned[1] + self.loiter_radius_m * re)
            self._f_back_entry = self._cable_back_N(ac)

    # ------------------------------------------------------------------------------ LOITER targets
    def _sync_loiter_params(self):
        """Adopt WP_LOITER_RAD / LOITER_ALT when they differ from the values last adopted."""
        rad = self.gains["WP_LOITER_RAD"]
        if rad != self._seen_rad:
            self._seen_rad = rad
            self.loiter_radius_m = max(abs(rad), 1.0)
            self.loiter_dir = 1.0 if rad >= 0 else -1.0
        alt = self.loiter_alt_param_m
        if alt != self._seen_alt:
            self._seen_alt = alt
            if alt > 0.0 and self.mode == LOITER:
                self.hold_alt = alt

    def set_loiter(self, alt_m=None, radius_m=None, clockwise=None, center_ne=None):
        """Change the hold targets now (None keeps a value): altitude [m above the local origin] (in
        LOITER and CRUISE, the modes that hold one), and in LOITER the radius [m, > 0], direction and
        centre (N, E) [m].  ValueError for a value out of range or a mode that has no such target."""
        if alt_m is not None:
            if self.mode not in (LOITER, CRUISE):
                raise ValueError(f"no altitude target in {self.mode_name(self.mode)}")
            if not (math.isfinite(alt_m) and -LOITER_ALT_MAX_M <= alt_m <= LOITER_ALT_MAX_M):
                raise ValueError(f"altitude {alt_m:g} m out of range")
        if radius_m is not None and not (math.isfinite(radius_m) and 1.0 <= radius_m <= 1.0e5):
            raise ValueError(f"loiter radius {radius_m:g} m out of range [1, 1e5]")
        if center_ne is not None and not all(math.isfinite(x) and abs(x) < 1.0e7 for x in center_ne):
            raise ValueError("loiter centre not finite")
        if (radius_m, clockwise, center_ne) != (None, None, None) and self.mode != LOITER:
            raise ValueError(f"no loiter circle in {self.mode_name(self.mode)}")
        if alt_m is not None:
            self.hold_alt = float(alt_m)
        if radius_m is not None:
            self.loiter_radius_m = float(radius_m)
        if clockwise is not None:
            self.loiter_dir = 1.0 if clockwise else -1.0
        if center_ne is not None:
            self.loiter_center_ne = (float(center_ne[0]), float(center_ne[1]))

    # ------------------------------------------------------------------------------ feed-forward
    @staticmethod
    def _cable_back_N(ac) -> float:
        """Cable force on the aircraft against its ground velocity [N] (0 without a load cell)."""
        f = getattr(ac, "tow_force_ned", None)
        vn, ve, vd = ac.vel_ned
        v = math.sqrt(vn * vn + ve * ve + vd * vd)
        if f is None or v < 1.0:
            return 0.0
        return -(f[0] * vn + f[1] * ve + f[2] * vd) / v

    def _loiter_bank_ff(self, ac, radius_m, s, vg) -> float:
        """Feed-forward bank [rad] of the circle (module docstring), signed with the direction s."""
        lat, up = vg * vg / radius_m, G0
        f = getattr(ac, "tow_force_ned", None)
        m = getattr(ac, "mass_kg", None)
        c = self.gains["LOIT_TOW_FF"]
        if c and f is not None and m and vg > 1.0:
            vn, ve = ac.vel_ned[0], ac.vel_ned[1]
            f_in = (-ve * f[0] + vn * f[1]) * s / vg      # towards the turn's side of the track
            lat -= c * f_in / m
            up += c * f[2] / m
        return s * math.atan2(lat, max(up, 0.1 * G0))

    def _loiter_throttle_ff(self, ac, gamma_c) -> float:
        """Feed-forward throttle [0..1] on top of the entry throttle (module docstring)."""
        m = getattr(ac, "mass_kg", None)
        tmax = getattr(ac, "thrust_max_N", None)
        if not (m and tmax):
            return 0.0
        cable = self.gains["LOIT_TOW_FF"] * (self._cable_back_N(ac) - self._f_back_entry)
        return (cable + m * G0 * math.sin(gamma_c)) / tmax

    # ------------------------------------------------------------------------------ setpoints
    def set_attitude_target(self, roll_rad, pitch_rad, yaw_rad, thrust_0_1, type_mask=0, t_s=None,
                            body_rates=(0.0, 0.0, 0.0)):
        """A SET_ATTITUDE_TARGET (already converted to Euler angles [rad] in NED).

        type_mask: ATTITUDE_IGNORE (128) keeps the previous attitude target, which then moves with
        the body roll/pitch rates given (bits 1/2 clear) [rad/s]; THROTTLE_IGNORE (64) keeps the
        previous thrust.  Yaw is recorded but not tracked (coordinated turns)."""
        m = int(type_mask)
        if not m & _IGN_ATT:
            self.target_roll = float(roll_rad)
            self.target_pitch = float(pitch_rad)
            self.target_yaw = float(yaw_rad)
        if not m & _IGN_THR:
            self.target_thrust = _clip(float(thrust_0_1), 0.0, 1.0)
        self.target_rates = tuple(float(v) for v in body_rates)
        self.target_type_mask = m
        self.last_setpoint_t_s = t_s

    # ------------------------------------------------------------------------------ loops
    def update(self, dt, t_s, ac):
        """One control step: compute and set aileron, elevator, rudder, throttle on ``ac``."""
        g = self.gains
        if not self._entered:
            self._capture(ac)
        roll_lim = math.radians(g["LIM_ROLL_DEG"])
        pmin, pmax = math.radians(g["LIM_PITCH_MIN"]), math.radians(g["LIM_PITCH_MAX"])
        if self.mode == GUIDED:
            m = self.target_type_mask
            if m & _IGN_ATT:  # attitude ignored: integrate the body-rate setpoints given
                if not m & _IGN_P:
                    self.target_roll += self.target_rates[0] * dt
                if not m & _IGN_Q:
                    self.target_pitch += self.target_rates[1] * dt
            roll_c = _clip(self.target_roll, -roll_lim, roll_lim)
            pitch_c = _clip(self.target_pitch, pmin, pmax)
            thr = self.target_thrust
        else:
            roll_c = _clip(self._loiter_roll(ac) if self.mode == LOITER else
                           g["HDG2RLL_P"] * _wrap(self.hold_chi - ac.chi_rad), -roll_lim, roll_lim)
            pitch_c, thr = self._height_and_speed(dt, ac, pmin, pmax)
        thr = _clip(thr, g["THR_MIN"], g["THR_MAX"])
        self._watch_airspeed(ac.airspeed_mps)
        self.roll_cmd, self.pitch_cmd = roll_c, pitch_c
        self.cmd = self._inner_loops(dt, ac, roll_c, pitch_c, thr)
        ac.set_controls(*self.cmd)
        return self.cmd

    def _watch_airspeed(self, va):
        """The airspeed watch (module docstring): one warning per excursion, one line at its end."""
        lo, hi = self.gains["AIRSPEED_MIN"], self.gains["AIRSPEED_MAX"]
        now = -1 if va < lo else 1 if va > hi else 0
        if self.airspeed_excursion == 0 and now != 0:
            self.airspeed_excursion = now
            self._warn(f"Airspeed {va:.1f} m/s " + (f"below AIRSPEED_MIN {lo:g}" if now < 0 else
                                                    f"above AIRSPEED_MAX {hi:g}"))
        elif self.airspeed_excursion != 0 and lo + AIRSPEED_HYST_MPS <= va <= hi - AIRSPEED_HYST_MPS:
            self.airspeed_excursion = 0
            self._warn(f"Airspeed {va:.1f} m/s back within limits")

    def _warn(self, text):
        if self.on_warning is not None:
            self.on_warning(text)

    def _loiter_roll(self, ac) -> float:
        """Bank command of LOITER [rad]: feed-forward of the circle + HDG2RLL_P x track error."""
        g = self.gains
        self._sync_loiter_params()
        cn, ce = self.loiter_center_ne
        dn, de_ = ac.pos_ned[0] - cn, ac.pos_ned[1] - ce
        d = math.hypot(dn, de_)
        R, s = self.loiter_radius_m, self.loiter_dir
        bearing = math.atan2(de_, dn)
        chi_d = bearing + s * (0.5 * math.pi + math.atan(g["LOIT_RAD_GAIN"] * (d - R) / R))
        vg = math.hypot(ac.vel_ned[0], ac.vel_ned[1])
        return self._loiter_bank_ff(ac, R, s, vg) + g["HDG2RLL_P"] * _wrap(chi_d - ac.chi_rad)

    def _height_and_speed(self, dt, ac, pmin, pmax):
        """Altitude -> climb rate -> pitch, airspeed -> throttle (CRUISE, LOITER): (pitch_c, thr)."""
        g = self.gains
        V = max(ac.airspeed_mps, 5.0)
        h = -ac.pos_ned[2]
        hdot = -ac.vel_ned[2]
        hdot_c = _clip(g["ALT_HOLD_P"] * (self.hold_alt - h), -g["CLMB_MAX"], g["CLMB_MAX"])
        step = g["CLMB_ACC"] * dt                  # the climb-rate command slews: no pitch step
        hdot_c = self._hdot_c = _clip(hdot_c, self._hdot_c - step, self._hdot_c + step)
        e_clmb = hdot_c - hdot
        gamma_c = math.asin(_clip(hdot_c / V, -0.5, 0.5))
        cphi = math.cos(ac.euler_rad[0])
        pitch_c = gamma_c + ac.alpha_rad * cphi + g["CLMB_P"] * e_clmb + self._i_clmb
        # stall protection: the pitch that would give alpha = LIM_AOA_DEG on the present flight path
        # (theta ~ gamma + alpha cos(phi)); the climb integrator does not wind up against it
        cap = ac.gamma_rad + math.radians(g["LIM_AOA_DEG"]) * cphi
        if pitch_c < cap or e_clmb < 0.0:
            self._i_clmb = _clip(self._i_clmb + g["CLMB_I"] * e_clmb * dt, -0.15, 0.15)
        pitch_c = _clip(min(pitch_c, cap), pmin, pmax)
        e_spd = self.hold_speed - ac.airspeed_mps
        self._i_spd = _clip(self._i_spd + g["SPD2THR_I"] * e_spd * dt, -0.5, 0.5)
        thr = self.hold_thr + g["SPD2THR_P"] * e_spd + self._i_spd
        if self.mode == LOITER:
            thr += self._loiter_throttle_ff(ac, gamma_c)
        return pitch_c, thr

    def _inner_loops(self, dt, ac, roll_c, pitch_c, thr):
        """Attitude -> surfaces (module docstring); returns (aileron, elevator, rudder, throttle)."""
        g = self.gains
        V = max(ac.airspeed_mps, 5.0)
        phi, th, _psi = ac.euler_rad
        p, q, r = ac.body_rates
        sc = _clip(g["SCALING_SPEED"] / V, 0.5, 2.0)
        psidot = G0 * math.tan(_clip(phi, -1.3, 1.3)) / V      # coordinated level turn
        p_ff = -psidot * math.sin(th)
        q_ff = psidot * math.sin(phi) * math.cos(th)
        r_ff = psidot * math.cos(phi) * math.cos(th)

        # integrators run only while the output is not saturated (clamping anti-windup)
        e_phi = _wrap(roll_c - phi)
        u = sc * (g["RLL2SRV_P"] * e_phi - g["RLL2SRV_D"] * (p - p_ff))
        if abs(u + self._i_roll) < 1.0:
            imax = g["RLL2SRV_IMAX"]
            self._i_roll = _clip(self._i_roll + g["RLL2SRV_I"] * e_phi * dt, -imax, imax)
        ail = _clip(u + self._i_roll, -1.0, 1.0)

        e_th = pitch_c - th
        u = sc * (g["PTCH2SRV_P"] * e_th - g["PTCH2SRV_D"] * (q - q_ff))
        if abs(u + self._i_pitch) < 1.0:
            imax = g["PTCH2SRV_IMAX"]
            self._i_pitch = _clip(self._i_pitch + g["PTCH2SRV_I"] * e_th * dt, -imax, imax)
        ele = _clip(-(u + self._i_pitch), -1.0, 1.0)

        beta = ac.beta_rad
        imax = g["YAW2SRV_IMAX"]
        self._i_yaw = _clip(self._i_yaw - g["YAW2SRV_INT"] * beta * dt, -imax, imax)
        rud = _clip(sc * (-g["YAW2SRV_SLIP"] * beta + g["YAW2SRV_DAMP"] * (r - r_ff) - g["YAW2SRV_PFF"] * p)
                    - g["YAW2SRV_RLL"] * ail + self._i_yaw, -1.0, 1.0)
        return ail, ele, rud, thr
