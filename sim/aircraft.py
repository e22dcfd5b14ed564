"""The truth aircraft: the JSBSim model ``sim/jsbsim/aircraft/towplane`` run in-process, in NED and SI.

JSBSim works in ft, lbf, slug over a round rotating (WGS-84) Earth; this wrapper is the unit and frame
boundary.  Everything it exposes is SI and relative to the local origin ("home"):

    t_s                sim time [s]
    pos_ned            CG position [N, E, D] from home [m]; D = -(alt_msl - atmosphere.ground_altitude_m)
    vel_ned            CG velocity over the ground [N, E, D] [m/s]
    euler_rad          (roll phi, pitch theta, yaw psi) of the body w.r.t. local NED [rad]
    body_rates         (p, q, r) body angular rates, body axes forward/right/down [rad/s]
    airspeed_mps       true airspeed [m/s];  alpha_rad, beta_rad: angle of attack, sideslip [rad]
    gamma_rad, chi_rad flight-path angle (climb +) and track over the ground (from North to East) [rad]
    throttle           throttle position eta [0..1] (thrust = 10 kN x eta along body x)
    lat_deg, lon_deg, alt_msl_m   position as the project maps it (towcable.frames.ned_to_geodetic
                       of pos_ned; JSBSim's own geodetic position is in jsbsim_lat_deg/jsbsim_lon_deg)

Local position: North/East offsets come from JSBSim's geodetic latitude/longitude through the WGS-84
meridian and prime-vertical radii at home (true metres, so d/dt pos_ned = vel_ned to < 1e-4 over a
few km).  The cable tension enters through the ``tow`` external force (frame LOCAL, i.e. NED, x/y/z
in lbf with magnitude 1 -- checked in tests/test_sim_aircraft.py) applied at the tow point, which is
the CG unless ``tow_offset_body_m`` (forward/right/down of the CG [m]) is given.

Controls (``set_controls``) are the normalised JSBSim FCS commands in [-1, 1] (throttle [0, 1]):
elevator + = nose down, aileron + = roll right, rudder + = nose left; the pitch/roll/yaw trim
commands found by ``initialize`` are added by the FCS summers, so a zero command keeps the trim.

Parts: sim/aircraft_trim.py (the steady level trim behind ``initialize``), sim/jsbsim_io.py (JSBSim's
units and the guard that silences its stdout).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from towcable.errors import UserError
from towcable.frames import ned_to_geodetic

from .aircraft_trim import LevelTrim, TrimResult
from .jsbsim_io import FT, KG_PER_LB, LBF, SLUG, Silenced

__all__ = ["JSBSimAircraft", "TrimResult", "jsbsim_root", "FT", "LBF", "SLUG"]

WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3
MODEL = "towplane"
XML_MASS_KG = 1200.0            # <emptywt> of towplane.xml; the ballast point mass makes up the rest
XML_THRUST_MAX_N = 10000.0      # electric_10kN.xml: 3048 W x 3.2808 N/W
XML_WING_AREA_M2 = 20.0


def jsbsim_root() -> Path:
    """JSBSim root_dir holding aircraft/towplane and engine/ (inside the installed package too)."""
    return Path(__file__).resolve().parent / "jsbsim"


def _check_params(a, atm):
    """UserError for parameters the JSBSim model cannot represent (its XML fixes thrust and wing area)."""
    if atm.model == "vacuum":
        raise UserError("atmosphere.model = 'vacuum': the JSBSim aircraft cannot fly without air "
                        "(vacuum is for cable verification only)")
    if abs(a.thrust_max_N - XML_THRUST_MAX_N) > 1e-6 * XML_THRUST_MAX_N:
        raise UserError(f"aircraft.thrust_max_N = {a.thrust_max_N}: the JSBSim model gives "
                        f"{XML_THRUST_MAX_N:.0f} N (sim/jsbsim/engine/electric_10kN.xml)")
    if abs(a.wing_area_m2 - XML_WING_AREA_M2) > 1e-6 * XML_WING_AREA_M2:
        raise UserError(f"aircraft.wing_area_m2 = {a.wing_area_m2}: the JSBSim model has "
                        f"{XML_WING_AREA_M2} m^2 (sim/jsbsim/aircraft/towplane/towplane.xml)")
    if a.mass_kg < 0.5 * XML_MASS_KG:
        raise UserError(f"aircraft.mass_kg = {a.mass_kg}: the JSBSim model (empty {XML_MASS_KG} kg) "
                        f"takes {0.5 * XML_MASS_KG:.0f} kg or more")


def _load_fdm(jsbsim):
    """A JSBSim FGFDMExec with the towplane loaded (its banner silenced); UserError if it does not load."""
    with Silenced() as out:
        fdm = jsbsim.FGFDMExec(str(jsbsim_root()))
        fdm.set_debug_level(0)
        ok = fdm.load_model(MODEL)
    if not ok:
        raise UserError(f"JSBSim could not load {jsbsim_root() / 'aircraft' / MODEL}: "
                        f"{out.text.strip().splitlines()[-1] if out.text.strip() else 'no message'}")
    return fdm


class JSBSimAircraft:
    """The tow aircraft in JSBSim, stepped at ``dt_s`` (see the module docstring for states and units)."""

    def __init__(self, aircraft_params, atmosphere_params, home_lat_deg, home_lon_deg, dt_s=1.0 / 120.0,
                 tow_offset_body_m=(0.0, 0.0, 0.0)):
        import jsbsim  # local: importing the sim package must not need JSBSim (CLI --help etc.)
        self._jsbsim = jsbsim
        a = aircraft_params
        _check_params(a, atmosphere_params)
        self.params = a
        self.atmosphere = atmosphere_params
        self.home_lat_deg = float(home_lat_deg)
        self.home_lon_deg = float(home_lon_deg)
        self.dt_s = float(dt_s)
        self.ground_alt_m = float(atmosphere_params.ground_altitude_m)
        lat0 = math.radians(self.home_lat_deg)
        w = math.sqrt(1.0 - WGS84_E2 * math.sin(lat0) ** 2)
        self._r_north = WGS84_A * (1.0 - WGS84_E2) / w ** 3            # meridian radius [m]
        self._r_east = WGS84_A / w * math.cos(lat0)                     # prime vertical x cos(lat) [m]
        self.tow_offset_body_m = np.asarray(tow_offset_body_m, dtype=float)
        self._trimmer = LevelTrim(self)

        self.fdm = fdm = _load_fdm(jsbsim)
        fdm.set_dt(self.dt_s)
        pm = fdm.get_property_manager()
        catalog = set(k.split(" ")[0] for k in fdm.get_property_catalog())

        def node(name):
            if name not in catalog and not pm.hasNode(name):
                raise RuntimeError(f"JSBSim property {name!r} does not exist (misspelt?)")
            return pm.get_node(name, False)

        self._node = node
        # parameters -> model (the XML holds the Table 1 values; the params file is the authority)
        fdm["towplane/cl-alpha-per-rad"] = a.cl_alpha_per_rad
        fdm["towplane/cd0"] = a.cd0
        fdm["towplane/induced-drag-k"] = a.induced_drag_k
        fdm["towplane/alpha-stall-rad"] = math.radians(a.alpha_stall_deg)
        fdm["inertia/pointmass-weight-lbs[0]"] = (a.mass_kg - XML_MASS_KG) / KG_PER_LB
        self._set_atmosphere(atmosphere_params)
        fdm["external_reactions/tow/magnitude"] = 1.0
        self._bind_nodes(node)
        self.trim: TrimResult | None = None
        self._tow = np.zeros(3)
        self._wind = np.zeros(3)
        self._initialized = False

    def _bind_nodes(self, n):
        """Cached property nodes of the tow force, the commands, the wind and the state read every step."""
        self._n_tow = (n("external_reactions/tow/x"), n("external_reactions/tow/y"), n("external_reactions/tow/z"))
        self._n_cmd = (n("fcs/aileron-cmd-norm"), n("fcs/elevator-cmd-norm"), n("fcs/rudder-cmd-norm"),
                       n("fcs/throttle-cmd-norm[0]"))
        self._n_wind = (n("atmosphere/wind-north-fps"), n("atmosphere/wind-east-fps"),
                        n("atmosphere/wind-down-fps"))
        self._n_read = [n(k) for k in (
            "simulation/sim-time-sec",
            "position/lat-geod-rad", "position/long-gc-rad", "position/h-sl-meters",
            "velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps",
            "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
            "velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec",
            "velocities/vt-fps", "aero/alpha-rad", "aero/beta-rad", "fcs/throttle-pos-norm[0]")]

    # ---------------------------------------------------------------------------------------- setup
    def _set_atmosphere(self, atm):
        """ISA as in towcable.isa: sea-level temperature T0 and density rho0 (P_sl = rho0 R T0)."""
        fdm = self.fdm
        t_std = 288.15
        fdm["atmosphere/delta-T"] = (atm.sea_level_temperature_K - t_std) * 1.8          # Rankine
        p_sl_pa = atm.sea_level_density_kgpm3 * 287.05287 * atm.sea_level_temperature_K
        fdm["atmosphere/P-sl-psf"] = p_sl_pa / (LBF / FT ** 2)

    def _ned_to_latlon_rad(self, n, e):
        return (math.radians(self.home_lat_deg) + n / self._r_north,
                math.radians(self.home_lon_deg) + e / self._r_east)

    def initialize(self, pos_ned, speed_mps, heading_deg, tow_force_ned=(0.0, 0.0, 0.0),
                   trim_method="jsbsim") -> TrimResult:
        """Steady level flight at ``pos_ned`` [m], true airspeed ``speed_mps``, heading ``heading_deg``
        (body yaw from North), with the constant NED force ``tow_force_ned`` [N] applied; sim time 0.
        ``trim_method`` "jsbsim" (FGTrim, the own root find if it fails) or "scipy" (the own root find);
        see :meth:`sim.aircraft_trim.LevelTrim.run`."""
        return self._trimmer.run(pos_ned, speed_mps, heading_deg, tow_force_ned, trim_method)

    def place_tow_point(self):
        """Tow point in the structural frame (x aft, y right, z up) [in]: CG + offset."""
        fdm = self.fdm
        off = self.tow_offset_body_m / FT * 12.0
        fdm["external_reactions/tow/location-x-in"] = fdm["inertia/cg-x-in"] - off[0]
        fdm["external_reactions/tow/location-y-in"] = fdm["inertia/cg-y-in"] + off[1]
        fdm["external_reactions/tow/location-z-in"] = fdm["inertia/cg-z-in"] - off[2]

    # ---------------------------------------------------------------------------------------- run
    def set_tow_force_ned(self, force_ned):
        """Cable force on the aircraft at the tow point [N, E, D] [N], held until changed."""
        fx, fy, fz = (float(v) for v in force_ned)
        self._tow[:] = (fx, fy, fz)
        nx, ny, nz = self._n_tow
        nx.set_double_value(fx / LBF)
        ny.set_double_value(fy / LBF)
        nz.set_double_value(fz / LBF)

    def set_wind_ned(self, wind_ned):
        """Velocity of the air [N, E, D] [m/s] (steady wind; turbulence is added by the caller)."""
        self._wind[:] = [float(v) for v in wind_ned]
        for node, v in zip(self._n_wind, self._wind):
            node.set_double_value(v / FT)

    def set_controls(self, aileron=None, elevator=None, rudder=None, throttle=None):
        """Normalised commands: aileron/elevator/rudder in [-1, 1] (added to the trims), throttle [0, 1]."""
        na, ne, nr, nt = self._n_cmd
        if aileron is not None:
            na.set_double_value(min(1.0, max(-1.0, aileron)))
        if elevator is not None:
            ne.set_double_value(min(1.0, max(-1.0, elevator)))
        if rudder is not None:
            nr.set_double_value(min(1.0, max(-1.0, rudder)))
        if throttle is not None:
            nt.set_double_value(min(1.0, max(0.0, throttle)))

    def step(self, tow_force_ned=None):
        """Advance one dt; ``tow_force_ned`` [N, E, D] [N] (None: keep the last) is held until changed.

        Timing (JSBSim: Propagate runs first in a frame, integrating with the accelerations of the
        previous frames, Adams-Bashforth 2): this call moves the state from t to t + dt with the
        forces evaluated at t (the previous call's force among them), then evaluates the forces at
        t + dt with the force given here.  So the force given here acts at the state this call
        returns and over the following interval; the velocity responds from the next call on
        (1.5 F/m dt, then F/m dt per step; tests check it).  A cable that computes its tension from
        the tow point read after call k and passes it to call k+1 is coupled with one frame
        (dt) of lag."""
        if not self._initialized:
            raise RuntimeError("JSBSimAircraft.step() before initialize()")
        if tow_force_ned is not None:
            self.set_tow_force_ned(tow_force_ned)
        self.fdm.run()
        self._read()

    def _read(self):
        (t, lat, lon, h, vn, ve, vd, phi, th, psi, p, q, r, vt, al, be, thr) = [
            nd.get_double_value() for nd in self._n_read]
        self.t_s = t
        self.jsbsim_lat_deg = math.degrees(lat)
        self.jsbsim_lon_deg = math.degrees(lon)
        self.pos_ned = np.array([(lat - math.radians(self.home_lat_deg)) * self._r_north,
                                 (lon - math.radians(self.home_lon_deg)) * self._r_east,
                                 self.ground_alt_m - h])
        self.vel_ned = np.array([vn * FT, ve * FT, vd * FT])
        self.euler_rad = np.array([phi, th, psi])
        self.body_rates = np.array([p, q, r])
        self.airspeed_mps = vt * FT
        self.alpha_rad = al
        self.beta_rad = be
        self.throttle = thr
        vh = math.hypot(self.vel_ned[0], self.vel_ned[1])
        self.gamma_rad = math.atan2(-self.vel_ned[2], vh)
        self.chi_rad = math.atan2(self.vel_ned[1], self.vel_ned[0])

    # ---------------------------------------------------------------------------------------- outputs
    @property
    def lat_deg(self) -> float:
        return ned_to_geodetic(*self.pos_ned, self.home_lat_deg, self.home_lon_deg, self.ground_alt_m)[0]

    @property
    def lon_deg(self) -> float:
        return ned_to_geodetic(*self.pos_ned, self.home_lat_deg, self.home_lon_deg, self.ground_alt_m)[1]

    @property
    def alt_msl_m(self) -> float:
        return self.ground_alt_m - self.pos_ned[2]

    def dcm_body_to_ned(self) -> np.ndarray:
        """Rotation matrix taking body (forward, right, down) components to NED."""
        phi, th, psi = self.euler_rad
        cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
        return np.array([[ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
                         [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
                         [-st, sf * ct, cf * ct]])

    def tow_point_ned(self) -> np.ndarray:
        """Tow point position [N, E, D] from home [m]."""
        if not self.tow_offset_body_m.any():
            return self.pos_ned.copy()
        return self.pos_ned + self.dcm_body_to_ned() @ self.tow_offset_body_m

    def tow_point_vel_ned(self) -> np.ndarray:
        """Tow point velocity over the ground [N, E, D] [m/s]."""
        if not self.tow_offset_body_m.any():
            return self.vel_ned.copy()
        return self.vel_ned + self.dcm_body_to_ned() @ np.cross(self.body_rates, self.tow_offset_body_m)

    @property
    def tow_force_ned(self) -> np.ndarray:
        """Cable force on the aircraft at the tow point now [N, E, D] [N] (what a 3-axis load cell at
        the hook measures, resolved in NED)."""
        return self._tow.copy()

    @property
    def thrust_max_N(self) -> float:
        return XML_THRUST_MAX_N

    @property
    def thrust_N(self) -> float:
        return self.fdm["propulsion/engine/thrust-lbs"] * LBF

    @property
    def mass_kg(self) -> float:
        return self.fdm["inertia/mass-slugs"] * SLUG

    def aero_coefficients(self) -> tuple[float, float]:
        """(CL, CD) from JSBSim's total aerodynamic force in wind axes (JSBSim's forces/fw{x,z}-aero-lbs
        hold drag and lift, positive against the air flow and upwards): L/(qbar S), D/(qbar S)."""
        fdm = self.fdm
        qs = fdm["aero/qbar-psf"] * fdm["metrics/Sw-sqft"]
        return fdm["forces/fwz-aero-lbs"] / qs, fdm["forces/fwx-aero-lbs"] / qs
