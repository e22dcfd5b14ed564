"""Vehicle-side autopilot of the SITL aircraft: ArduPlane-numbered modes and PID inner loops.

Modes (MAVLink custom_mode, ArduPlane numbers):
    CRUISE (7)   hold track chi, altitude and airspeed captured at mode entry (the start mode)
    LOITER (12)  circle at the altitude captured at entry, radius |WP_LOITER_RAD| [m] (positive:
                 clockwise, negative: counter-clockwise, as in ArduPlane), holding the entry airspeed;
                 the circle passes through the entry position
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
    altitude error (ALT_HOLD_P, CLMB_MAX), pitch = gamma_cmd + alpha + PI on climb-rate error
    (CLMB_P, CLMB_I); throttle = entry throttle + PI on airspeed error (SPD2THR_P, SPD2THR_I).
    LOITER: desired track = tangent of the circle + atan(LOIT_RAD_GAIN (d - R) / R) towards the
    centre, bank = feed-forward atan(V^2 / (g R)) + HDG2RLL_P x track error.

Units: angles rad (gains named *_DEG in degrees), rates rad/s, speeds m/s, heights m;
commands are the normalised JSBSim inputs (aileron/elevator/rudder in [-1, 1] on top of the trims,
throttle [0, 1]); sign conventions of sim/aircraft.py (elevator + nose down, aileron + roll right,
rudder + nose left).  The failsafe timing is the vehicle loop's; it calls :meth:`enter_loiter`.
"""
from __future__ import annotations

import math

__all__ = ["Autopilot", "CRUISE", "LOITER", "GUIDED", "MODE_NAMES", "ATTITUDE_TARGET_TYPEMASK",
           "DEFAULT_GAINS"]

CRUISE, LOITER, GUIDED = 7, 12, 15
MODE_NAMES = {CRUISE: "CRUISE", LOITER: "LOITER", GUIDED: "GUIDED"}
G0 = 9.80665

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
    "HDG2RLL_P": 1.0,       # bank [rad] per rad of track error
    "ALT_HOLD_P": 0.25,     # climb rate [m/s] per m of altitude error
    "CLMB_MAX": 5.0,        # |climb rate| command limit [m/s]
    "CLMB_P": 0.05,         # pitch [rad] per m/s of climb-rate error
    "CLMB_I": 0.02,         # pitch [rad] per m of integrated climb-rate error
    "SPD2THR_P": 0.2,       # throttle per m/s of airspeed error
    "SPD2THR_I": 0.06,      # throttle per m of integrated airspeed error
    "THR_MIN": 0.0,
    "THR_MAX": 1.0,
    "WP_LOITER_RAD": 400.0,  # loiter radius [m]; sign: + clockwise, - counter-clockwise
    "LOIT_RAD_GAIN": 2.0,   # track correction per relative radius error
}


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _clip(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


class Autopilot:
    """Modes and loops of the vehicle; ``update(dt, t_s, aircraft)`` sets the aircraft's controls.

    ``aircraft`` is a :class:`sim.aircraft.JSBSimAircraft` (or anything with its attributes:
    euler_rad, body_rates, airspeed_mps, alpha_rad, beta_rad, gamma_rad, chi_rad, pos_ned, vel_ned,
    throttle and set_controls).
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
        self._i_roll = self._i_pitch = self._i_yaw = 0.0
        self._i_clmb = self._i_spd = 0.0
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
            rad = self.gains["WP_LOITER_RAD"]
            self.loiter_radius_m = max(abs(rad), 1.0)
            self.loiter_dir = 1.0 if rad >= 0 else -1.0
            vn, ve = ac.vel_ned[0], ac.vel_ned[1]
            vh = math.hypot(vn, ve) or 1.0
            # centre to the right (clockwise) or left of the velocity
            rn, re = -ve / vh * self.loiter_dir, vn / vh * self.loiter_dir
            self.loiter_center_ne = (ac.pos_ned[0] + self.loiter_radius_m * rn,
                                     ac.pos_ned[1] + self.loiter_radius_m * re)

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
        V = max(ac.airspeed_mps, 5.0)
        phi, th, _psi = ac.euler_rad
        p, q, r = ac.body_rates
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
            if self.mode == LOITER:
                cn, ce = self.loiter_center_ne
                dn, de_ = ac.pos_ned[0] - cn, ac.pos_ned[1] - ce
                d = math.hypot(dn, de_)
                R, s = self.loiter_radius_m, self.loiter_dir
                bearing = math.atan2(de_, dn)
                chi_d = bearing + s * (0.5 * math.pi + math.atan(g["LOIT_RAD_GAIN"] * (d - R) / R))
                vg = math.hypot(ac.vel_ned[0], ac.vel_ned[1])
                roll_c = s * math.atan(vg * vg / (G0 * R)) + g["HDG2RLL_P"] * _wrap(chi_d - ac.chi_rad)
            else:  # CRUISE
                roll_c = g["HDG2RLL_P"] * _wrap(self.hold_chi - ac.chi_rad)
            roll_c = _clip(roll_c, -roll_lim, roll_lim)
            # altitude -> climb rate -> pitch
            h = -ac.pos_ned[2]
            hdot = -ac.vel_ned[2]
            hdot_c = _clip(g["ALT_HOLD_P"] * (self.hold_alt - h), -g["CLMB_MAX"], g["CLMB_MAX"])
            e_clmb = hdot_c - hdot
            self._i_clmb = _clip(self._i_clmb + g["CLMB_I"] * e_clmb * dt, -0.15, 0.15)
            gamma_c = math.asin(_clip(hdot_c / V, -0.5, 0.5))
            pitch_c = _clip(gamma_c + ac.alpha_rad * math.cos(phi) + g["CLMB_P"] * e_clmb + self._i_clmb,
                            pmin, pmax)
            # airspeed -> throttle
            e_spd = self.hold_speed - ac.airspeed_mps
            self._i_spd = _clip(self._i_spd + g["SPD2THR_I"] * e_spd * dt, -0.5, 0.5)
            thr = self.hold_thr + g["SPD2THR_P"] * e_spd + self._i_spd
        thr = _clip(thr, g["THR_MIN"], g["THR_MAX"])
        self.roll_cmd, self.pitch_cmd = roll_c, pitch_c

        # ---- inner loops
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

        self.cmd = (ail, ele, rud, thr)
        ac.set_controls(ail, ele, rud, thr)
        return self.cmd
