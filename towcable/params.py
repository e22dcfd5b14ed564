"""The one parameter loader, shared by the companion and the sim.

A *scenario* file (``params/scenarios/*.toml``) names the aircraft, cable, payload and terrain
files it uses (paths relative to the scenario file) and holds the flight itself: initial state,
target, atmosphere, wind, winch, planner, sim and companion (the flight's) settings.  ``load_scenario(path)`` reads it and
every file it names, validates each value (type, unit, range, unknown and missing keys) and returns
a frozen :class:`Scenario`.  Any problem raises :class:`ParamsError` whose message is one line::

    params/cable/steel.toml: cable.diameter_m: must be > 0 (got 0.0)

Frames: every position and vector here is in the paper's frame (x North, y East, z up, metres);
see :mod:`towcable.frames` for the mapping to MAVLink NED.  Angles in files are degrees (key
suffix ``_deg``); the dataclasses keep the file's units and offer radians where the model needs
them.
"""
from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from .constants import G0
from .errors import ParamsError

__all__ = [
    "ParamsError", "Aircraft", "Cable", "Payload", "Atmosphere", "Wind", "Initial", "Target",
    "Winch", "Planner", "SimSettings", "Companion", "Scenario", "load_scenario", "default_scenario_path",
    "params_dir", "resolve_scenario", "SCENARIO_SECTIONS",
]


# --------------------------------------------------------------------------------------------
# validation helpers: each field carries metadata {"check": callable(value) -> str | None, "doc": …}
def _positive(v):
    return None if v > 0 else f"must be > 0 (got {v!r})"


def _nonneg(v):
    return None if v >= 0 else f"must be >= 0 (got {v!r})"


def _between(lo, hi):
    def check(v):
        return None if lo <= v <= hi else f"must be in [{lo}, {hi}] (got {v!r})"
    return check


def _finite_value(v):
    return None if math.isfinite(v) else f"must be finite (got {v!r})"


def _len(n):
    def check(v):
        return None if len(v) == n else f"must have {n} elements (got {len(v)})"
    return check


def _len_in(*ns):
    def check(v):
        return None if len(v) in ns else f"must have {' or '.join(map(str, ns))} elements (got {len(v)})"
    return check


def _all_positive(v):
    if len(v) < 1:
        return "must have at least one element"
    bad = [x for x in v if not x > 0]
    return None if not bad else f"every element must be > 0 (got {bad[0]!r})"


def _one_of(*choices):
    def check(v):
        return None if v in choices else f"must be one of {', '.join(map(repr, choices))} (got {v!r})"
    return check


def p(doc, check=None, default=dataclasses.MISSING):
    """A parameter field: ``doc`` says its meaning and unit; ``check`` validates the value."""
    md = {"doc": doc, "check": check}
    if default is dataclasses.MISSING:
        return field(metadata=md)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda d=default: type(d)(d), metadata=md)
    return field(default=default, metadata=md)


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Aircraft:
    """Point-mass aircraft of the paper's Table 1 plus what the paper leaves out."""
    name: str = p("identifier")
    mass_kg: float = p("aircraft mass m0 [kg] (Table 1)", _positive)
    wing_area_m2: float = p("reference wing area S [m^2] (Table 1)", _positive)
    cl_alpha_per_rad: float = p("lift-curve slope CL_alpha [1/rad], CL = CL_alpha*alpha (Table 1)", _positive)
    cd0: float = p("profile drag coefficient CD0 (Table 1)", _nonneg)
    induced_drag_k: float = p("induced drag factor k in CD = CD0 + k CL^2", _nonneg)
    thrust_max_N: float = p("maximum thrust Tmax [N], T = Tmax*eta (Table 1, eq 16)", _positive)
    alpha_min_deg: float = p("lowest angle of attack allowed [deg]", _between(-30, 30))
    alpha_stall_deg: float = p("stall angle of attack [deg]", _between(0, 40))
    stall_margin_deg: float = p("margin kept below stall: alpha_max = alpha_stall - margin [deg]", _nonneg)
    mu_max_deg: float = p("largest velocity roll (bank) angle |mu| [deg]", _between(0, 89))
    eta_min: float = p("lowest throttle [-]", _between(0, 1))
    eta_max: float = p("highest throttle [-]", _between(0, 1))
    speed_min_mps: float = p("lowest airspeed allowed [m/s]", _positive)
    speed_max_mps: float = p("highest airspeed allowed [m/s]", _positive)
    clearance_m: float = p("aircraft terrain clearance kept in flight [m]", _nonneg)
    load_factor_max: float = p("largest normal load factor n = (L + T sin alpha)/(m0 g) a plan may use [-] "
                               "(structure limit less a margin for gusts and tow-load transients)",
                               _between(1, 10), default=2.5)

    @property
    def alpha_max_deg(self) -> float:
        return self.alpha_stall_deg - self.stall_margin_deg

    @property
    def cl_max(self) -> float:
        """Lift coefficient at the stall angle, CL_alpha * alpha_stall (the linear lift curve)."""
        return self.cl_alpha_per_rad * math.radians(self.alpha_stall_deg)

    def stall_speed_mps(self, density_kgpm3: float, load_factor: float = 1.0) -> float:
        """Airspeed [m/s] at which the lift n m0 g needs CL_max: sqrt(2 n m0 g / (rho S CL_max))."""
        return math.sqrt(2.0 * load_factor * self.mass_kg * G0 / (density_kgpm3 * self.wing_area_m2 * self.cl_max))


@dataclass(frozen=True)
class Cable:
    """Cable material and aerodynamics."""
    name: str = p("identifier")
    diameter_m: float = p("cable diameter d [m] (Table 1)", _positive)
    density_kgpm3: float = p("cable material density rho_c [kg/m^3] (Table 1)", _positive)
    cd_normal: float = p("normal (cross-flow) drag coefficient of the cylinder, on area d*l", _nonneg)
    cd_tangential: float = p("tangential (skin-friction) drag coefficient, on wetted area pi*d*l", _nonneg)
    youngs_modulus_Pa: float = p("Young's modulus E [Pa] (EA = E*pi*d^2/4: the sim's elastic line; the "
                                 "companion's aim for the stretch, [companion] aim_stretch)", _positive)
    damping_ratio: float = p("internal (axial) damping ratio of a segment [-] (sim only)", _nonneg)

    @property
    def area_m2(self) -> float:
        return math.pi * self.diameter_m ** 2 / 4.0

    @property
    def mass_per_length_kgpm(self) -> float:
        return self.density_kgpm3 * self.area_m2

    @property
    def axial_stiffness_N(self) -> float:
        """E A [N]: the force that would double a length of the line (Hooke)."""
        return self.youngs_modulus_Pa * self.area_m2


@dataclass(frozen=True)
class Payload:
    """Payload sphere at the cable tip."""
    name: str = p("identifier")
    mass_kg: float = p("payload mass m_p [kg] (Table 1)", _positive)
    area_m2: float = p("payload reference (frontal) area [m^2] (Table 1)", _positive)
    cd: float = p("payload drag coefficient on area_m2 (Table 1)", _nonneg)

    @property
    def radius_m(self) -> float:
        """Radius of the payload sphere of frontal area area_m2 [m]."""
        return math.sqrt(self.area_m2 / math.pi)


@dataclass(frozen=True)
class Atmosphere:
    model: str = p("'isa' (ISA troposphere density with altitude) or 'vacuum' (rho = 0, for verification)",
                   _one_of("isa", "vacuum"), default="isa")
    sea_level_density_kgpm3: float = p("ISA sea-level density [kg/m^3]", _positive, default=1.225)
    sea_level_temperature_K: float = p("ISA sea-level temperature [K]", _positive, default=288.15)
    ground_altitude_m: float = p("altitude above mean sea level of the local z = 0 [m]", _between(-500, 8000),
                                 default=0.0)


@dataclass(frozen=True)
class Wind:
    velocity_mps: list = p("constant wind: velocity of the air [x N, y E, z up] [m/s]", _len(3),
                           default=[0.0, 0.0, 0.0])
    turbulence_intensity: float = p("turbulence standard deviation / mean wind speed [-] (sim only)",
                                    _between(0, 1), default=0.0)
    turbulence_length_m: float = p("turbulence length scale [m] (sim only)", _positive, default=200.0)
    seed: int = p("random seed of the turbulence (sim only)", default=0)
    forecast_mps: list = p("the wind forecast an operator gives the companion [x N, y E, z up] [m/s]: `towcable fly` "
                           "hands it to the companion as its wind (companion/belief.py); [] = none (calm)",
                           _len_in(0, 3), default=[])


@dataclass(frozen=True)
class Initial:
    position_m: list = p("aircraft position [x N, y E, z up] [m]", _len(3))
    heading_deg: float = p("track angle chi, from North towards East [deg]", _between(-360, 360))
    speed_mps: float = p("aircraft speed V [m/s]", _positive)
    link_lengths_m: list = p("model cable link lengths, aircraft end first [m]; sum = cable length",
                             _all_positive)
    flight_path_deg: float = p("initial flight-path angle gamma [deg] (0: level equilibrium)",
                               _between(-30, 30), default=0.0)

    @property
    def cable_length_m(self) -> float:
        return float(sum(self.link_lengths_m))


@dataclass(frozen=True)
class Target:
    position_m: list = p("rendezvous target [x N, y E, z up] [m]", _len(3))
    terrain_tolerance_m: float = p("required tip height above terrain, z_tol of eq. 38 [m]", _nonneg)
    exemption_radius_m: float = p("horizontal radius around the target inside which clearance is "
                                  "not required of the tip and joint [m]", _nonneg, default=60.0)
    payload_clearance_m: float = p("what the payload's surface keeps above the terrain everywhere, inside the "
                                   "exemption radius too: the tip (its centre) keeps the payload's radius + this "
                                   "[m]", _nonneg, default=0.3)
    # soft delivery (companion/deliver): "pass" is the paper's rendezvous, "deliver" an orbit over the target
    mode: str = p("'pass' (the paper's rendezvous: the tip passes the target) or 'deliver' (the tip held slow "
                  "over the target by an orbit, companion/deliver)", _one_of("pass", "deliver"), default="pass")
    dwell_s: float = p("deliver: least time the tip is held over the target on the orbit [s]", _between(0, 3600),
                       default=30.0)
    tip_height_m: float = p("deliver: commanded tip height above the terrain under the target [m]",
                            _between(0, 500), default=5.0)
    tip_speed_max_mps: float = p("deliver: largest tip speed over the dwell [m/s]; pass: the tip speed at the "
                                 "rendezvous it is compared with (reported)", _positive, default=12.0)
    dwell_radius_m: float = p("deliver: horizontal radius around the target the tip is to stay within over "
                              "the dwell [m] (the reference length of the orbit's cost; time within it reported)",
                              _positive, default=10.0)
    tolerance_m: float = p("rendezvous tolerance: the flight meets its target when the true tip's closest "
                           "approach is within this distance [m] (companion/verdict.py)", _positive, default=3.0)


@dataclass(frozen=True)
class Winch:
    length_min_m: float = p("shortest upper link l1 [m]", _positive)
    length_max_m: float = p("longest upper link l1 [m]", _positive)
    rate_max_mps: float = p("largest |l1dot| reel speed [m/s]", _positive)
    accel_max_mps2: float = p("largest |l1ddot| reel acceleration [m/s^2]", _positive)


@dataclass(frozen=True)
class Planner:
    nodes: int = p("collocation intervals N", _between(2, 2000), default=40)
    tf_min_s: float = p("earliest final time [s]", _positive, default=5.0)
    tf_max_s: float = p("latest final time [s]", _positive, default=120.0)
    throttle_weight: float = p("weight w of the throttle regulariser w*(eta-eta_trim)^2 in the cost", _nonneg,
                               default=1e-2)
    solver: str = p("'ipopt' or 'fatrop'", _one_of("ipopt", "fatrop"), default="ipopt")
    max_iter: int = p("solver iteration limit", _between(1, 100000), default=500)
    tol: float = p("solver tolerance", _positive, default=1e-6)
    # attitude envelope and terminal recovery (companion/planner/ocp.py "Attitude and recovery")
    pitch_min_deg: float = p("lowest body pitch attitude of the plan [deg] (path constraint)", _between(-89, 0),
                             default=-30.0)
    pitch_max_deg: float = p("highest body pitch attitude of the plan [deg] (path constraint)", _between(0, 89),
                             default=25.0)
    gamma_final_min_deg: float = p("lowest flight-path angle at t_f [deg] (terminal recovery)", _between(-60, 0),
                                   default=-20.0)
    tip_vz_final_max_mps: float = p("largest vertical speed of the tip at t_f, up or down [m/s]: it arrives "
                                    "level (a tip still sinking goes on sinking into the ground; one rising has "
                                    "dived under the target's height just before)", _nonneg, default=2.0)
    airspeed_margin_mps: float = p("what the planned airspeed keeps inside the aircraft's speed_min/max_mps (the flown "
                                   "airspeed follows the plan's with a lag, and gusts) [m/s]", _between(0, 10), default=2.0)
    tip_lookahead_s: float = p("a tip arriving sinking keeps its floor this long more at its sink rate of t_f [s] "
                               "(terminal row tip_clear_after(tf), companion/planner/ocp.py; 0: off)", _between(0, 10),
                               default=1.0)
    airspeed_recovery_mps2: float = p("how fast a plan must bring an airspeed outside its band (the flown aircraft's, at "
                                      "the start of a replan) back into it [m/s^2] (companion/planner/airspeed_funnel.py)",
                                      _between(0.05, 20), default=1.0)
    clearance_margin_m: float = p("what the plan keeps the tip and joints above the required terrain clearance z_tol "
                                  "outside the exemption radius [m]", _between(0, 50),
                                  default=1.0)
    approach_radius_m: float = p("horizontal radius around the target inside which the tip's sink rate is bounded by "
                                 "tip_vz_final_max_mps (an approach from level; 0: only at t_f) [m]", _nonneg, default=60.0)
    pullup_load_factor: float = p("load factor n of the pull-out the terminal height must allow [-]",
                                  _between(1.1, 10), default=2.0)


@dataclass(frozen=True)
class SimSettings:
    segments: int = p("truth-cable segments at the initial length", _between(1, 400), default=20)
    segment_length_max_m: float = p("winch inserts a node when the top segment exceeds this [m]", _positive,
                                    default=45.0)
    frame_rate_hz: float = p("JSBSim step rate [Hz]", _between(10, 2000), default=120.0)
    failsafe_timeout_s: float = p("GUIDED setpoint age that triggers LOITER [s of sim time]", _positive,
                                  default=1.0)
    ground_stiffness_Npm: float = p("terrain contact stiffness per node [N/m]", _positive, default=2.0e4)
    ground_friction: float = p("terrain contact Coulomb friction coefficient [-]", _nonneg, default=0.5)
    home_lat_deg: float = p("latitude of the local origin (x = y = 0) [deg]", _between(-89, 89), default=-37.8)
    home_lon_deg: float = p("longitude of the local origin [deg]", _between(-180, 180), default=144.96)
    # telemetry fault injection (campaign dispersions; the sim must honour these: noise added to what it
    # reports over MAVLink, never to its truth; delay of every telemetry message it sends).  0 = off.
    noise_position_m: float = p("std of the white noise on reported positions, per axis [m] (sim telemetry)",
                                _nonneg, default=0.0)
    noise_velocity_mps: float = p("std of the white noise on reported velocities, per axis [m/s] (sim telemetry)",
                                  _nonneg, default=0.0)
    noise_attitude_deg: float = p("std of the white noise on reported roll/pitch/yaw [deg] (sim telemetry)",
                                  _nonneg, default=0.0)
    noise_tension_N: float = p("std of the white noise on the reported winch tension [N] (sim telemetry)",
                               _nonneg, default=0.0)
    noise_airspeed_mps: float = p("std of the white noise on the reported true airspeed [m/s] (sim telemetry)",
                                  _nonneg, default=0.0)
    airspeed_scale_error: float = p("pitot calibration error: the reported airspeed is the true one times (1 + "
                                    "this) [-] (sim telemetry)", _between(-0.2, 0.2), default=0.0)
    wind_estimate_tau_s: float = p("time constant of the vehicle's own wind estimate (WIND_COV; sim/wind_sensor.py) "
                                   "[s]", _positive, default=5.0)
    telemetry_latency_s: float = p("delay of every message the sim sends on the companion link [s of sim time]",
                                   _between(0, 5), default=0.0)
    noise_seed: int = p("random seed of the telemetry noise and of the telemetry drops (sim telemetry)", default=0)
    # fault injection (sim only; docs/protocol.md "Fault injection").  Times are sim time [s]; < 0 = never.
    telemetry_drop: float = p("fraction of the messages the sim sends on the companion link that are dropped "
                              "(deterministic for noise_seed) [-]", _between(0, 1), default=0.0)
    winch_stall_at_s: float = p("sim time the winch drum stalls (frozen for the rest of the run) [s]; < 0 never",
                                _finite_value, default=-1.0)
    payload_gps_loss_at_s: float = p("sim time the payload tracker loses GPS (stops its position reports) [s]; "
                                     "< 0 never", _finite_value, default=-1.0)
    payload_gps_loss_s: float = p("duration of the payload GPS loss [s of sim time]", _nonneg, default=0.0)
    gust_at_s: float = p("sim time a uniform wind gust starts [s]; < 0 never", _finite_value, default=-1.0)
    gust_duration_s: float = p("duration of the gust [s of sim time]", _nonneg, default=0.0)
    gust_ned_mps: list = p("gust added to the air velocity, NED (velocity of the air) [m/s]", _len(3),
                           default=[0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Companion:
    """The companion's flight (companion/flight/): setpoint laws, replanning, start, exit, faults.
    Times are sim time [s] unless the doc says wall time.  Runtime switches (open loop, lockstep,
    progress output) are ``towcable companion`` flags, not parameters."""
    # streams (companion/flight/streamer.py)
    setpoint_hz: float = p("SET_ATTITUDE_TARGET ticks per second of sim time [Hz]", _between(5, 500), default=50.0)
    winch_hz: float = p("MAV_CMD_DO_WINCH rate commands per second of sim time [Hz]", _between(0.5, 100),
                        default=5.0)
    lead_s: float = p("the plan is evaluated this far ahead of the setpoint tick (attitude loop lag) [s]",
                      _between(0, 5), default=0.3)
    estimate_lag_s: float = p("a setpoint tick t is computed from the estimate made at or before t - this, once "
                              "the vehicle clock has passed t - this [s] (lockstep: at least the telemetry's "
                              "latency + one setpoint period)", _between(0, 2), default=0.04)
    path_gain: float = p("0: pitch = flown gamma + planned alpha; 1: the planned path's attitude [-]",
                         _between(0, 1), default=0.5)
    height_gain: float = p("feedback of the planned-minus-flown height on the flight-path angle asked [1/s]: "
                           "gamma_ref = planned gamma + this (z_plan - z) / V (0: none)", _between(0, 5), default=0.5)
    airspeed_guard_ramp_mps: float = p("FollowPlan's airspeed guard (companion/flight/laws.py): the plan's throttle "
                                       "eased to idle over this last stretch below the top of the airspeed band "
                                       "(the vehicle's AIRSPEED_MIN/MAX less planner.airspeed_margin_mps), to full "
                                       "over the first above its bottom (0: no guard, the default: on, 2 m/s, it "
                                       "broke the latency acceptance, 250 ms 1.75 m against 1.5 x 0.93 m, and the "
                                       "paper flight went 1.64 -> 2.90 m; docs/flight.md) [m/s]", _between(0, 20),
                                       default=0.0)
    airspeed_guard_gain_deg_per_mps: float = p("FollowPlan's airspeed guard: flight-path angle added per m/s of "
                                               "estimated airspeed beyond the band (up when fast, down when slow; "
                                               "at most 10 deg) [deg/(m/s)]", _between(0, 10), default=2.0)
    # latency compensation (companion/latency.py, companion/flight/prediction.py)
    latency_compensation: bool = p("compute each setpoint from its tick's estimate predicted by the model to the "
                                   "tick itself (companion/flight/prediction.py; false: the estimate as is)",
                                   default=True)
    timesync_period_s: float = p("a TIMESYNC latency request every this much sim time [s]", _between(0.02, 60),
                                 default=0.25)
    predict_max_s: float = p("longest prediction of the estimate to a setpoint's tick [s] (further: as is)",
                             _between(0, 5), default=1.0)
    # winch law of the plan (companion/flight/laws.py)
    winch_gain: float = p("feedback of the planned-minus-estimated l1 on the reel rate [1/s]", _nonneg, default=0.5)
    tip_winch_gain: float = p("reel feedback on the true tip height near the rendezvous [1/s] (0: off)", _nonneg,
                              default=0.6)
    tip_winch_rate_s: float = p("the tip-height feedback's error is led by this many seconds of the tip's "
                                "vertical-speed error against the plan's (a PD loop; 0: height only) [s]",
                                _between(0, 5), default=1.0)
    tip_winch_keep_length: bool = p("the length feedback tracks the planned l1 plus what the tip-height feedback "
                                    "and the tip-clearance guard reeled since the plan took over (false: the "
                                    "planned l1, paying their reel back out)", default=True)
    tip_winch_window_s: float = p("the tip-height feedback acts this long before the rendezvous [s]", _positive,
                                  default=8.0)
    tip_winch_clearance_m: float = p("no pay-out with the tip lower than z_tol + this outside the exemption "
                                     "radius [m]", _nonneg, default=4.0)
    tip_winch_final_s: float = p("no pay-out in the last this many seconds before the rendezvous [s]", _nonneg,
                                 default=1.5)
    tip_guard_gain: float = p("tip-clearance guard of the plan's winch: reel-in per metre the tip, predicted "
                              "tip_guard_lead_s ahead, is under z_tol + tip_guard_margin_m above the terrain "
                              "outside the exemption radius [1/s] (0: off)", _nonneg, default=1.0)
    tip_guard_margin_m: float = p("the guard acts with the tip this much above z_tol or lower [m]", _between(0, 20),
                                  default=0.5)
    tip_guard_lead_s: float = p("the guard acts on the tip height predicted this far ahead from its sink rate "
                                "[s]", _between(0, 5), default=0.5)
    pre_reel_s: float = p("full reel-in starts this long before the planned rendezvous [s] (0: off)", _nonneg,
                          default=1.0)
    # replanning (companion/flight/replanner.py)
    replan_period_s: float = p("sim time between replan launches [s]", _positive, default=0.5)
    latency_s: float = p("latency budget of a replan: it takes effect this long after its launch [s]", _positive,
                         default=0.5)
    replan_solver: str = p("in-flight re-solve (benchmarks/replan_solvers.md): 'ipopt-coarse' (warm IPOPT on "
                           "replan_nodes intervals) or 'ipopt' (warm IPOPT on the planner's mesh)",
                           _one_of("ipopt-coarse", "ipopt"), default="ipopt-coarse")
    replan_nodes: int = p("collocation intervals of the in-flight re-solves with replan_solver 'ipopt-coarse'",
                          _between(4, 2000), default=20)
    terminal_weight: float = p("in-flight re-solves price the tip's miss with this weight [1/m^2] "
                               "(planner/ocp.py elastic terminal condition)", _positive, default=0.1)
    warm_max_iter: int = p("iteration limit of a warm (in-flight) re-solve", _between(1, 10000), default=30)
    replan_warm: str = p("warm start of a replan (companion/flight/replanner.py): 'newest' (the newest re-solve's "
                         "last iterate, converged or cut at warm_max_iter, so that the iterations add up over "
                         "the replan grid) or 'installed' (the plan being flown)",
                         _one_of("newest", "installed"), default="newest")
    first_latency_s: float = p("budget of the first (cold) plan [s], grown while it is late", _positive,
                               default=3.0)
    min_horizon_s: float = p("no replan when less than this remains to the rendezvous [s]", _nonneg, default=3.0)
    bias_tau_s: float = p("time constant of the low-passed tip bias the plans aim with [s] (0: the raw bias)",
                          _nonneg, default=3.0)
    aim_stretch: bool = p("a replan aims with the tip bias plus the change of the line's elastic stretch "
                          "(cable youngs_modulus_Pa) from now to the active plan's end, from the model's "
                          "tensions (companion/model/stretch.py; false: the bias as measured)", default=False)
    cable_observer: str = p("observer of the model cable: 'shadow' (open loop + low-passed tip bias, "
                            "companion/observer.py) or 'ekf' (Kalman filter of the cable and a tip force, "
                            "companion/cable_ekf.py)", _one_of("shadow", "ekf"), default="ekf")
    cable_ekf_tip_std_m: float = p("cable filter: 1-sigma of the payload position per axis [m]", _positive,
                                   default=0.5)
    cable_ekf_force_walk_N_per_sqrt_s: float = p("cable filter: random walk of the tip force [N/sqrt(s)]",
                                                 _positive, default=20.0)
    plan_tip_force: bool = p("the replans' model carries the cable filter's tip force (planner/ocp.py tip_force; "
                             "false: the model's tip feels only its own forces)", default=False)
    cable_ekf_tension_std_N: float = p("cable filter: 1-sigma of the winch tension (WINCH_STATUS) against the "
                                       "model's upper-link tension, sensor noise and model error [N]; 0: the "
                                       "tension is not used", _nonneg, default=0.0)
    rate_window_s: float = p("link angle rates: least-squares line over this much sim time [s]", _positive,
                             default=0.5)
    # the wind (companion/wind.py): the companion's own estimate from air data, its prior the scenario's wind
    wind_estimate: bool = p("estimate the mean wind from air data and plan and fly in the estimate (false: the "
                            "scenario's wind, as told)", default=True)
    wind_prior_std_mps: float = p("1-sigma of the scenario's wind (the estimate's prior) per horizontal axis [m/s]",
                                  _positive, default=5.0)
    wind_walk_mps_per_sqrt_s: float = p("random walk of the mean wind in the wind filter [m/s/sqrt(s)]", _positive,
                                        default=0.005)
    airspeed_std_mps: float = p("1-sigma of the airspeed measurement, turbulence included [m/s]", _positive,
                                default=1.0)
    sideslip_std_deg: float = p("1-sigma of the synthetic zero-sideslip measurement [deg]", _positive, default=1.7)
    wind_fuse_vehicle: bool = p("also fuse the vehicle's own estimate (WIND_COV)", default=False)
    airspeed_hz: float = p("VFR_HUD (airspeed) rate asked of the vehicle [Hz]", _between(1, 100), default=20.0)
    # start (companion/flight/supervisor.py)
    start_s: float = p("sim time the first plan is launched at [s] (a companion ready later: the next whole "
                       "second after; it must leave the companion time to connect)", _nonneg, default=3.0)
    guided_lead_s: float = p("GUIDED, in steady flight, is entered this long before start_s [s]", _nonneg,
                             default=0.5)
    estimate_timeout_s: float = p("wall seconds to wait for a first complete estimate [s wall]", _positive,
                                  default=15.0)
    # exit manoeuvre after the rendezvous (companion/flight/laws.py)
    exit_duration_s: float = p("wings-level pull-up, climb and reel-in after the rendezvous, then LOITER [s]",
                               _positive, default=12.0)
    exit_climb_deg: float = p("flight-path angle of the exit climb [deg]", _between(0, 30), default=6.0)
    exit_eta: float = p("throttle of the exit climb [-]", _between(0, 1), default=0.7)
    exit_alpha_deg: float = p("pull-out angle of attack [deg] (capped at the aircraft's alpha_max)",
                              _between(0, 30), default=9.0)
    exit_alpha_cruise_deg: float = p("angle of attack of the settled exit climb [deg]", _between(-10, 30),
                                     default=5.0)
    # safety (companion/flight/faults.py)
    pullout_rate_dps: float = p("pitch-up rate assumed for the pull-out floor [deg/s]", _positive, default=12.0)
    pullout_delay_s: float = p("response delay assumed for the pull-out floor [s]", _nonneg, default=0.5)
    telemetry_timeout_s: float = p("wall seconds without vehicle telemetry = vehicle lost [s wall]", _positive,
                                   default=1.0)
    hold_s: float = p("wall seconds the last setpoint is held after telemetry loss, then LOITER [s wall]",
                      _nonneg, default=1.0)
    payload_lost_s: float = p("payload position older than this = lost (recorded) [s]", _positive, default=0.5)
    payload_loss_limit_s: float = p("payload position lost longer than this in TRACK: rendezvous abandoned [s]",
                                    _positive, default=4.0)
    max_wall_s: float = p("wall-clock limit of the whole flight [s wall]", _positive, default=1800.0)
    # vehicle set-up (companion/flight/vehicle_setup.py)
    adapt_pitch_limits: bool = p("widen the vehicle's LIM_PITCH_MIN/MAX to what the planner may command "
                                 "(false: only record that they are narrower)", default=True)
    pitch_margin_deg: float = p("margin added to the planner's pitch envelope when widening [deg]",
                                _between(0, 45), default=15.0)
    # lockstep (the sim waits for setpoints; docs/protocol.md)
    lockstep_grace_s: float = p("LS_GRACE set on the sim under lockstep: how long it waits for a plan "
                                "[s wall] (a solve that takes longer makes the flight depend on the host)",
                                _positive, default=10.0)
    gate_wall_s: float = p("longest wall wait of a setpoint tick for a pending replan under lockstep "
                           "[s wall] (at least lockstep_grace_s - 0.5 once LS_GRACE is set)", _positive,
                           default=0.8)
    nudge_s: float = p("lockstep: wall seconds the next tick is not due (no newer vehicle time) before it "
                       "is sent anyway [s wall] (lost telemetry; a slow but live sim is not nudged)", _positive,
                       default=0.25)
    max_lead_s: float = p("lockstep: ... at most this far ahead of the vehicle clock [s]", _positive, default=0.2)


@dataclass(frozen=True)
class Scenario:
    """A whole flight: everything the planner, the companion and the sim need."""
    name: str
    path: Path
    aircraft: Aircraft
    cable: Cable
    payload: Payload
    atmosphere: Atmosphere
    wind: Wind
    initial: Initial
    target: Target
    winch: Winch
    planner: Planner
    sim: SimSettings
    terrain_path: Path
    files: dict = field(default_factory=dict)  # component name -> file it came from
    companion: Companion = field(default_factory=Companion)

    @property
    def n_links(self) -> int:
        return len(self.initial.link_lengths_m)


# --------------------------------------------------------------------------------------------
_TYPES = {float: (int, float), int: (int,), str: (str,), list: (list,), bool: (bool,)}
_TYPE_NAMES = {"float": float, "int": int, "str": str, "list": list, "bool": bool}
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]{1,64}")


def _key(k) -> str:
    """A key or table name as read from a file, safe to put in a one-line message."""
    k = str(k)
    return k if _BARE_KEY.fullmatch(k) else repr(k[:64] + ("..." if len(k) > 64 else ""))


def _show(value) -> str:
    """A value for a one-line message: repr, shortened."""
    r = repr(value)
    return r if len(r) <= 80 else r[:77] + "..."


def _field_type(cls_field):
    """(container type, element type or None) of a field annotation: float, int, str, bool, list[...]."""
    tp = cls_field.type
    if isinstance(tp, str):
        name = tp.replace(" ", "").strip("'\"")
        elem = None
        if name.startswith(("list[", "tuple[")) and name.endswith("]"):
            elem = _TYPE_NAMES.get(name[name.index("[") + 1:-1].split(",")[0])
            name = "list"
        tp = _TYPE_NAMES.get(name)
        return tp, (float if tp is list and elem is None else elem)
    if tp in _TYPES:
        return tp, (float if tp is list else None)
    return None, None


def _coerce(cls_field, value, where):
    tp, elem = _field_type(cls_field)
    if tp is None:  # an annotation this loader does not know: pass the TOML value through
        return value
    ok = _TYPES[tp]
    if (isinstance(value, bool) and tp is not bool) or not isinstance(value, ok):
        raise ParamsError(f"{where}: must be {tp.__name__} (got {type(value).__name__} {_show(value)})")
    if tp is float:
        try:
            value = float(value)
        except OverflowError:
            raise ParamsError(f"{where}: must be finite (got {_show(value)})") from None
        if not math.isfinite(value):
            raise ParamsError(f"{where}: must be finite (got {value!r})")
    if tp is list:
        value = [_coerce_element(x, elem, where) for x in value]
    return value


def _coerce_element(x, elem, where):
    """One element of a list field: a finite number (float for float lists) or an int, or a value of ``elem``."""
    if elem in (float, int, None):
        if isinstance(x, bool) or not isinstance(x, _TYPES[elem or float]) or not _finite(x):
            kind = "an int" if elem is int else "a finite number"
            raise ParamsError(f"{where}: every element must be {kind} (got {_show(x)})")
        return float(x) if elem in (float, None) else x
    if not isinstance(x, _TYPES[elem]) or (isinstance(x, bool) and elem is not bool):
        raise ParamsError(f"{where}: every element must be {elem.__name__} (got {_show(x)})")
    return x


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False


def _build(cls, table, file, section):
    if not isinstance(table, dict):
        raise ParamsError(f"{file}: {section}: must be a table [{section}] (got {type(table).__name__})")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ParamsError(f"{file}: {section}.{_key(unknown[0])}: unknown key (allowed: {', '.join(fields)})")
    kwargs = {}
    for name, f in fields.items():
        where = f"{file}: {section}.{name}"
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ParamsError(f"{where}: missing ({f.metadata.get('doc', '')})")
            continue
        v = _coerce(f, table[name], where)
        check = f.metadata.get("check")
        if check is not None:
            try:
                msg = check(v)
            except (TypeError, ValueError, OverflowError):  # a check that does not fit the value's type
                raise ParamsError(f"{where}: invalid value {_show(v)}") from None
            if msg:
                raise ParamsError(f"{where}: {msg}")
        kwargs[name] = v
    return cls(**kwargs)


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ParamsError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ParamsError(f"{path}: is a directory, not a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamsError(f"{path}: not valid TOML: {' '.join(str(exc).split())}") from None
    except UnicodeDecodeError:
        raise ParamsError(f"{path}: not valid TOML: not UTF-8 text") from None
    except OSError as exc:
        raise ParamsError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except ValueError as exc:  # e.g. a NUL byte in the path
        raise ParamsError(f"{_key(str(path))}: cannot read: {exc}") from None


def _is_file_or_dir(path: Path, where: str) -> bool:
    try:
        return path.exists()
    except (OSError, ValueError) as exc:  # e.g. a name too long for the file system
        raise ParamsError(f"{where}: not a usable file path: {exc.strerror if isinstance(exc, OSError) else exc}") from None


def _relative_path(scn_file: Path, key: str, rel) -> Path:
    """``scenario.<key>``: a path relative to the scenario file, resolved."""
    where = f"{scn_file}: scenario.{key}"
    if not isinstance(rel, str):
        raise ParamsError(f"{where}: must be str, a path relative to the scenario (got {type(rel).__name__} {_show(rel)})")
    if not rel.strip() or "\x00" in rel:
        raise ParamsError(f"{where}: not a usable file path (got {_show(rel)})")
    try:
        return (scn_file.parent / rel).resolve()
    except (OSError, ValueError, RuntimeError) as exc:
        raise ParamsError(f"{where}: not a usable file path {_show(rel)}: {exc}") from None


def _component(scn_file, scn_table, key, cls):
    """A component file named by ``scenario.<key>``: read it and build its ``[key]`` table."""
    where = f"{scn_file}: scenario.{key}"
    rel = scn_table.get(key)
    if rel is None:
        raise ParamsError(f"{where}: missing (path of the {key} file, relative to the scenario)")
    path = _relative_path(scn_file, key, rel)
    if not _is_file_or_dir(path, where):
        raise ParamsError(f"{where}: file not found: {path}")
    doc = _read_toml(path)
    extra = sorted(set(doc) - {key})
    if extra:
        raise ParamsError(f"{path}: {_key(extra[0])}: unknown table (a {key} file holds only [{key}])")
    if key not in doc:
        raise ParamsError(f"{path}: {key}: missing table [{key}]")
    return _build(cls, doc[key], path, key), path


_SECTIONS = {
    "atmosphere": (Atmosphere, False), "wind": (Wind, False), "initial": (Initial, True),
    "target": (Target, True), "winch": (Winch, True), "planner": (Planner, False), "sim": (SimSettings, False),
    "companion": (Companion, False),
}
# section name -> class of the tables a scenario file holds (components have their own files)
SCENARIO_SECTIONS = {name: cls for name, (cls, _) in _SECTIONS.items()}
_SCENARIO_KEYS = {"name", "aircraft", "cable", "payload", "terrain"}


def params_dir() -> Path:
    """The shipped ``params/`` folder (inside the installed package, or the source tree)."""
    src = Path(__file__).resolve().parent.parent / "params"
    if (src / "scenarios").is_dir():
        return src
    return Path(str(resources.files("towcable") / "params_data"))


def default_scenario_path() -> Path:
    return params_dir() / "scenarios" / "paper.toml"


def resolve_scenario(arg: str | Path | None) -> Path:
    """A scenario argument as users type it: a path, or the bare name of a shipped scenario."""
    if arg is None:
        return default_scenario_path()
    path = Path(arg)
    if path.exists():
        return path
    shipped = params_dir() / "scenarios" / (path.name if path.suffix == ".toml" else path.name + ".toml")
    if path.parent == Path(".") and shipped.exists():
        return shipped
    if path.parts[:1] == ("params",) and (params_dir() / Path(*path.parts[1:])).exists():
        return params_dir() / Path(*path.parts[1:])
    return path


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read and validate a scenario and every file it names.  Raises :class:`ParamsError`."""
    scn_file = resolve_scenario(path).resolve() if path is not None else default_scenario_path().resolve()
    doc = _read_toml(scn_file)
    allowed = {"scenario"} | set(_SECTIONS)
    unknown = sorted(set(doc) - allowed)
    if unknown:
        raise ParamsError(f"{scn_file}: {_key(unknown[0])}: unknown table (allowed: {', '.join(sorted(allowed))})")
    scn = doc.get("scenario")
    if scn is None:
        raise ParamsError(f"{scn_file}: scenario: missing table [scenario]")
    if not isinstance(scn, dict):
        raise ParamsError(f"{scn_file}: scenario: must be a table [scenario] (got {type(scn).__name__})")
    bad = sorted(set(scn) - _SCENARIO_KEYS)
    if bad:
        raise ParamsError(f"{scn_file}: scenario.{_key(bad[0])}: unknown key (allowed: {', '.join(sorted(_SCENARIO_KEYS))})")
    name = scn.get("name", scn_file.stem)
    if not isinstance(name, str):
        raise ParamsError(f"{scn_file}: scenario.name: must be str (got {type(name).__name__} {_show(name)})")

    aircraft, f_ac = _component(scn_file, scn, "aircraft", Aircraft)
    cable, f_cb = _component(scn_file, scn, "cable", Cable)
    payload, f_pl = _component(scn_file, scn, "payload", Payload)
    terrain_rel = scn.get("terrain")
    if terrain_rel is None:
        raise ParamsError(f"{scn_file}: scenario.terrain: missing (path of the ESRI ASCII .asc grid, relative to the scenario)")
    terrain_path = _relative_path(scn_file, "terrain", terrain_rel)
    if not _is_file_or_dir(terrain_path, f"{scn_file}: scenario.terrain") or terrain_path.is_dir():
        raise ParamsError(f"{scn_file}: scenario.terrain: file not found: {terrain_path}")

    parts = {}
    for sec, (cls, required) in _SECTIONS.items():
        if sec not in doc:
            if required:
                raise ParamsError(f"{scn_file}: {sec}: missing table [{sec}]")
            parts[sec] = cls()
        else:
            parts[sec] = _build(cls, doc[sec], scn_file, sec)

    s = Scenario(name=name, path=scn_file, aircraft=aircraft, cable=cable, payload=payload,
                 terrain_path=terrain_path,
                 files={"scenario": scn_file, "aircraft": f_ac, "cable": f_cb, "payload": f_pl,
                        "terrain": terrain_path}, **parts)
    _cross_checks(s)
    return s


def _cross_checks(s: Scenario) -> None:
    """Relations between values (each error names the key that has to change)."""
    f = s.path
    a = s.aircraft
    if a.alpha_max_deg <= a.alpha_min_deg:
        raise ParamsError(f"{s.files['aircraft']}: aircraft.stall_margin_deg: leaves alpha_max "
                          f"({a.alpha_max_deg}) <= alpha_min_deg ({a.alpha_min_deg})")
    if a.eta_max <= a.eta_min:
        raise ParamsError(f"{s.files['aircraft']}: aircraft.eta_max: must be > eta_min ({a.eta_min})")
    if a.speed_max_mps <= a.speed_min_mps:
        raise ParamsError(f"{s.files['aircraft']}: aircraft.speed_max_mps: must be > speed_min_mps")
    if a.speed_max_mps - a.speed_min_mps <= 2 * s.planner.airspeed_margin_mps:
        raise ParamsError(f"{f}: planner.airspeed_margin_mps: {s.planner.airspeed_margin_mps} leaves no airspeed "
                          f"between the aircraft's [{a.speed_min_mps}, {a.speed_max_mps}] m/s")
    if s.planner.pullup_load_factor > a.load_factor_max:
        raise ParamsError(f"{f}: planner.pullup_load_factor: {s.planner.pullup_load_factor} exceeds the aircraft's "
                          f"load_factor_max ({a.load_factor_max})")
    if not a.speed_min_mps <= s.initial.speed_mps <= a.speed_max_mps:
        raise ParamsError(f"{f}: initial.speed_mps: {s.initial.speed_mps} outside the aircraft's "
                          f"[{a.speed_min_mps}, {a.speed_max_mps}] m/s")
    w = s.winch
    if w.length_max_m <= w.length_min_m:
        raise ParamsError(f"{f}: winch.length_max_m: must be > length_min_m ({w.length_min_m})")
    l1 = s.initial.link_lengths_m[0]
    if not w.length_min_m <= l1 <= w.length_max_m:
        raise ParamsError(f"{f}: initial.link_lengths_m: upper link {l1} m outside the winch's "
                          f"[{w.length_min_m}, {w.length_max_m}] m")
    if s.planner.tf_max_s <= s.planner.tf_min_s:
        raise ParamsError(f"{f}: planner.tf_max_s: must be > tf_min_s ({s.planner.tf_min_s})")
    if s.initial.position_m[2] <= 0:
        raise ParamsError(f"{f}: initial.position_m: aircraft altitude z must be > 0 (got {s.initial.position_m[2]})")
    # the target must lie on the terrain grid
    # the whole grid is read (~6 ms for the paper's 137 x 97): a malformed .asc fails here, at load time
    from .terrain_io import read_asc
    g = read_asc(s.terrain_path)
    (xmin, xmax), (ymin, ymax) = (float(g.x_m[0]), float(g.x_m[-1])), (float(g.y_m[0]), float(g.y_m[-1]))
    xt, yt, _ = s.target.position_m
    if not (xmin <= xt <= xmax and ymin <= yt <= ymax):
        raise ParamsError(f"{f}: target.position_m: ({xt}, {yt}) is outside the terrain grid "
                          f"x [{xmin}, {xmax}], y [{ymin}, {ymax}] of {s.terrain_path.name}")
    x0, y0, _ = s.initial.position_m
    if not (xmin <= x0 <= xmax and ymin <= y0 <= ymax):
        raise ParamsError(f"{f}: initial.position_m: ({x0}, {y0}) is outside the terrain grid "
                          f"x [{xmin}, {xmax}], y [{ymin}, {ymax}] of {s.terrain_path.name}")

