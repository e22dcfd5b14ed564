"""Steady level flight of the JSBSim aircraft (sim/aircraft.py): the trim behind ``JSBSimAircraft.initialize``.

The initial condition is set in still air (``apply_ic``: position, true airspeed, heading, alpha, bank,
sideslip, no rates), trimmed either by JSBSim's FGTrim (``simulation/do_simple_trim``) or by the own root
find (``scipy_trim``: the six body accelerations = 0 over alpha, throttle, bank and the pitch/roll/yaw FCS
trims at zero sideslip), and then moved into the steady wind (``add_wind``: same attitude and
air-relative velocity, ground velocity = air velocity + wind).  JSBSim keeps the IC's ground velocity when
the IC wind is set, so the wind goes in last.

State (``LevelTrim``): ``ic`` the initial condition asked for (lat, lon [rad], h_ft [ft MSL], vt_fps [ft/s],
psi_deg [deg]) and ``ic_has_wind`` (``add_wind`` left a ground velocity with wind in the IC).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from towcable.errors import UserError

from .jsbsim_io import FT, Silenced

__all__ = ["LevelTrim", "TrimResult"]


@dataclass(frozen=True)
class TrimResult:
    """Steady level flight found by :meth:`JSBSimAircraft.initialize`."""
    method: str            # "jsbsim" (FGTrim, full) or "scipy" (own root find)
    alpha_rad: float
    theta_rad: float
    phi_rad: float
    beta_rad: float
    throttle: float
    elevator_rad: float    # surface deflections at trim [rad]
    aileron_rad: float
    rudder_rad: float
    pitch_trim_norm: float  # FCS trim commands (added to the *-cmd-norm inputs)
    roll_trim_norm: float
    yaw_trim_norm: float
    residual: float        # largest |body acceleration| at trim: [ft/s^2] and [rad/s^2] mixed, ~0

    @property
    def alpha_deg(self) -> float:
        return math.degrees(self.alpha_rad)


class LevelTrim:
    """The trim of one :class:`sim.aircraft.JSBSimAircraft` (``aircraft``; module docstring)."""

    def __init__(self, aircraft):
        self.ac = aircraft
        self.ic = None
        self.ic_has_wind = False

    def run(self, pos_ned, speed_mps, heading_deg, tow_force_ned=(0.0, 0.0, 0.0),
            trim_method="jsbsim") -> TrimResult:
        """Steady level flight at ``pos_ned`` [m], true airspeed ``speed_mps``, heading ``heading_deg``
        (body yaw from North), with the constant NED force ``tow_force_ned`` [N] applied; sim time 0.

        ``trim_method`` "jsbsim": JSBSim's full trim (FGTrim; residual ~7e-4 ft/s^2) and, if it
        fails, the own root find; "scipy": the own root find only (alpha, throttle, bank, pitch/roll/yaw
        FCS trims at zero sideslip; residual ~1e-12).  Wings are level unless the force has a sideways
        component (then the bank balances it)."""
        ac = self.ac
        fdm = ac.fdm
        n, e, d = (float(v) for v in pos_ned)
        lat, lon = ac._ned_to_latlon_rad(n, e)
        ac.set_tow_force_ned(tow_force_ned)
        self.ic = dict(lat=lat, lon=lon, h_ft=(ac.ground_alt_m - d) / FT, vt_fps=speed_mps / FT,
                       psi_deg=float(heading_deg))
        for k in ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/rudder-cmd-norm",
                  "fcs/pitch-trim-cmd-norm", "fcs/roll-trim-cmd-norm", "fcs/yaw-trim-cmd-norm"):
            fdm[k] = 0.0
        self.apply_ic(alpha=0.07, phi=0.0, beta=0.0)
        fdm["fcs/throttle-cmd-norm[0]"] = 0.3
        fdm["propulsion/set-running"] = -1
        if trim_method not in ("jsbsim", "scipy"):
            raise ValueError(f"trim_method must be 'jsbsim' or 'scipy' (got {trim_method!r})")
        method = trim_method
        if method == "jsbsim":
            try:
                with Silenced():
                    fdm["simulation/do_simple_trim"] = 1
            except ac._jsbsim.TrimFailureError:
                method = "scipy"
        if method == "scipy":
            self.scipy_trim()
        res = self.residual()
        if res > 1e-2:
            method = "scipy"
            self.scipy_trim()
            res = self.residual()
        if ac._wind.any():
            self.add_wind()
            res = max(res, self.residual())
        if res > 1e-2:
            raise UserError(f"cannot trim level flight at {speed_mps} m/s with tow force "
                            f"{[round(float(v), 1) for v in tow_force_ned]} N (residual {res:.3g}; below stall speed?)")
        ac._initialized = True
        fdm.set_sim_time(0.0)
        ac._read()
        ac.trim = self._record(method, res)
        # fold any trim found in the *-cmd inputs into the trim summers, so zero command = trim
        fdm["fcs/pitch-trim-cmd-norm"] = ac.trim.pitch_trim_norm
        fdm["fcs/roll-trim-cmd-norm"] = ac.trim.roll_trim_norm
        fdm["fcs/yaw-trim-cmd-norm"] = ac.trim.yaw_trim_norm
        ac.set_controls(0.0, 0.0, 0.0, ac.trim.throttle)
        return ac.trim

    def _record(self, method, res) -> TrimResult:
        """The trim found (state, surface positions and FCS trims read back from JSBSim)."""
        ac, fdm = self.ac, self.ac.fdm
        return TrimResult(
            method=method, alpha_rad=ac.alpha_rad, theta_rad=float(ac.euler_rad[1]),
            phi_rad=float(ac.euler_rad[0]),
            beta_rad=ac.beta_rad, throttle=fdm["fcs/throttle-cmd-norm[0]"],
            elevator_rad=fdm["fcs/elevator-pos-rad"], aileron_rad=fdm["fcs/aileron-pos-rad"],
            rudder_rad=fdm["fcs/rudder-pos-rad"], pitch_trim_norm=fdm["fcs/pitch-trim-cmd-norm"] + fdm["fcs/elevator-cmd-norm"],
            roll_trim_norm=fdm["fcs/roll-trim-cmd-norm"] + fdm["fcs/aileron-cmd-norm"],
            yaw_trim_norm=fdm["fcs/yaw-trim-cmd-norm"] + fdm["fcs/rudder-cmd-norm"], residual=res)

    def apply_ic(self, alpha, phi, beta):
        fdm, ic = self.ac.fdm, self.ic
        fdm["ic/lat-geod-rad"] = ic["lat"]
        fdm["ic/long-gc-rad"] = ic["lon"]
        fdm["ic/h-sl-ft"] = ic["h_ft"]
        fdm["ic/vw-mag-fps"] = 0.0             # trim in still air; the wind is added afterwards
        if self.ic_has_wind:
            # the ground velocity add_wind left in the IC replaced by the still-air one: JSBSim keeps
            # the IC's track when gamma / alpha are set, so the heading came out as the earlier ground
            # track (measured in a crosswind: psi 10.0 deg where 4.3 was asked)
            psi = math.radians(ic["psi_deg"])
            fdm["ic/vn-fps"], fdm["ic/ve-fps"] = ic["vt_fps"] * math.cos(psi), ic["vt_fps"] * math.sin(psi)
            fdm["ic/vd-fps"] = 0.0
            self.ic_has_wind = False
        fdm["ic/psi-true-deg"] = ic["psi_deg"]
        fdm["ic/vt-fps"] = ic["vt_fps"]
        fdm["ic/gamma-deg"] = 0.0
        fdm["ic/alpha-rad"] = alpha
        fdm["ic/beta-rad"] = beta
        fdm["ic/phi-rad"] = phi
        fdm["ic/p-rad_sec"] = fdm["ic/q-rad_sec"] = fdm["ic/r-rad_sec"] = 0.0
        for node in self.ac._n_wind:
            node.set_double_value(0.0)
        fdm.run_ic()
        self.ac.place_tow_point()                # the CG is known once the model has run

    def add_wind(self):
        """Move the trimmed still-air state into the steady wind: same attitude and air-relative
        velocity, ground velocity = air velocity + wind.  (The wind goes in last because JSBSim's IC
        keeps the ground velocity: an IC wind set before the airspeed gives wrong airspeeds and sideslip.)"""
        fdm = self.ac.fdm
        w = self.ac._wind / FT
        v = [fdm[f"velocities/v-{c}-fps"] for c in ("north", "east", "down")]
        att = (fdm["attitude/phi-rad"], fdm["attitude/theta-rad"], fdm["attitude/psi-rad"])
        fdm["ic/psi-true-rad"], fdm["ic/theta-rad"], fdm["ic/phi-rad"] = att[2], att[1], att[0]
        fdm["ic/vn-fps"], fdm["ic/ve-fps"], fdm["ic/vd-fps"] = v[0] + w[0], v[1] + w[1], v[2] + w[2]
        fdm["ic/vw-mag-fps"] = math.hypot(w[0], w[1])
        fdm["ic/vw-dir-deg"] = math.degrees(math.atan2(w[1], w[0]))   # direction the air moves to
        fdm.run_ic()
        self.ic_has_wind = True
        self.ac.set_wind_ned(self.ac._wind)          # the vertical component too

    def residual(self) -> float:
        fdm = self.ac.fdm
        return max(abs(fdm[k]) for k in ("accelerations/udot-ft_sec2", "accelerations/vdot-ft_sec2",
                                         "accelerations/wdot-ft_sec2", "accelerations/pdot-rad_sec2",
                                         "accelerations/qdot-rad_sec2", "accelerations/rdot-rad_sec2"))

    def scipy_trim(self):
        """Own trim: the six body accelerations = 0 by scipy.optimize.root over alpha, throttle, bank
        and the pitch/roll/yaw FCS trims, sideslip held at 0 (a sideways tow force is balanced by bank;
        Earth rotation needs a hair of bank too, so the lateral axes are always trimmed)."""
        from scipy.optimize import root
        fdm = self.ac.fdm

        def f(x):
            alpha, thr, pt, phi, rt, yt = x
            fdm["fcs/throttle-cmd-norm[0]"] = thr
            fdm["fcs/pitch-trim-cmd-norm"] = pt
            fdm["fcs/roll-trim-cmd-norm"] = rt
            fdm["fcs/yaw-trim-cmd-norm"] = yt
            for k in ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/rudder-cmd-norm"):
                fdm[k] = 0.0
            # the actuators are rate limited: run the FCS to the commanded positions with the state held
            for _ in range(4):
                self.apply_ic(alpha, phi, 0.0)
            return [fdm["accelerations/udot-ft_sec2"], fdm["accelerations/wdot-ft_sec2"],
                    fdm["accelerations/qdot-rad_sec2"] * 10.0, fdm["accelerations/vdot-ft_sec2"],
                    fdm["accelerations/pdot-rad_sec2"] * 10.0, fdm["accelerations/rdot-rad_sec2"] * 10.0]

        sol = root(f, [0.07, 0.3, 0.0, 0.0, 0.0, 0.0], method="hybr")
        f(sol.x)
