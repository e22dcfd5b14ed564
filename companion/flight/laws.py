"""Setpoint laws: what the vehicle is told at each sim time, one small class per way of flying.

In the spirit of ArduPlane's ``Mode`` classes: each law has ``enter(t)``, ``update(t, est) ->
(AttitudeSetpoint, winch rate [m/s])`` and ``exit(t)``; the streamer (streamer.py) calls ``update``
for every setpoint tick t [s sim] with the newest estimate (companion/estimator.py, may be None), and
the supervisor (supervisor.py) decides which law flies.  Attitudes come from the point-mass path
angles (gamma, chi, alpha, mu [rad]) and throttle eta through companion/setpoints.py, alpha and mu
about the air velocity in the estimate's wind (``Estimate.wind``: the companion's wind estimate;
the scenario's without an estimate); the winch rate is positive paying out.

  SteadyTow     level, wings-level flight at the trim (before the first plan takes effect)
  FollowPlan    the active plan (schedule.py) evaluated ``lead_s`` ahead, its alpha and mu realised
                about the flown path (``path_gain``), throttle and path angle pushed back near the
                ends of the airspeed band (``airspeed_guard``), with the winch law PlanWinch
  PlanWinch     planned l1dot + ``winch_gain`` x (planned - model-consistent l1) + the tip-height
                feedback of the last ``tip_winch_window_s`` (led by ``tip_winch_rate_s`` of the tip's
                sink-rate error), under the tip-clearance guard (``tip_guard_*``), + full reel-in
                ``pre_reel_s`` before the rendezvous
  ExitManoeuvre after the rendezvous: wings level, pull-up about the flown path to a climb, reel in
  Hold          the last setpoint, unchanged (no vehicle clock: the streamer stamps it on wall time)
"""
from __future__ import annotations

import math

import numpy as np

from .. import setpoints as sp
from ..vehicle_limits import airspeed_inside

GUARD_GAMMA_MAX = math.radians(10.0)     # FollowPlan.airspeed_guard's largest path-angle correction [rad]

__all__ = ["SetpointLaw", "SteadyTow", "FollowPlan", "PlanWinch", "ExitManoeuvre", "Hold", "Airframe"]


class Airframe:
    """What the laws need of the scenario: state index, its mean wind [m/s, paper frame] (used when no
    estimate gives one), throttle range, alpha_max [deg], the airspeed limits ``airspeed_limits_mps``
    (the aircraft's speed_min/max_mps until :meth:`use_vehicle_airspeed` gives the vehicle's) and the
    band the planner keeps inside them (``airspeed_band_mps``: the limits less
    planner.airspeed_margin_mps) [m/s], winch rate limit [m/s] and shortest upper link [m]."""

    def __init__(self, scenario, index):
        self.ix = index
        self.wind = tuple(scenario.wind.velocity_mps)
        ac, wi = scenario.aircraft, scenario.winch
        self.eta_range = (ac.eta_min, ac.eta_max)
        self._aircraft = ac
        self.airspeed_margin_mps = scenario.planner.airspeed_margin_mps
        self.aircraft_airspeed_mps = (ac.speed_min_mps, ac.speed_max_mps)
        self._set_airspeed_limits(*self.aircraft_airspeed_mps, "aircraft")
        self.alpha_max_deg = ac.alpha_max_deg
        self.reel_max_mps = wi.rate_max_mps
        self.length_min_m = wi.length_min_m

    def _set_airspeed_limits(self, lo, hi, source):
        m = self.airspeed_margin_mps
        self.airspeed_limits_mps = (float(lo), float(hi))
        self.airspeed_band_mps = (lo + m, hi - m)
        self.airspeed_source = source

    def use_vehicle_airspeed(self, vehicle_min, vehicle_max):
        """The laws' airspeed limits from the vehicle's AIRSPEED_MIN / AIRSPEED_MAX [m/s] read at connect
        (companion/vehicle_limits.py), kept inside the aircraft's by the planner's rule (what it plans
        in: ``airspeed_inside``, as ``narrow_airspeed``; and what the verdict judges); None for a parameter the vehicle did not
        answer.  Returns the note to log: the band used, or why the aircraft's is kept (a parameter
        unknown, or a band no wider than twice the margin)."""
        a_lo, a_hi = self.aircraft_airspeed_mps
        self._set_airspeed_limits(a_lo, a_hi, "aircraft")
        if vehicle_min is None or vehicle_max is None:
            return (f"vehicle airspeed limits unknown (no AIRSPEED_MIN/MAX): the laws keep the aircraft's "
                    f"{a_lo:g}..{a_hi:g} m/s")
        inside = airspeed_inside(self._aircraft, self.airspeed_margin_mps, float(vehicle_min), float(vehicle_max))
        if inside is None:
            return (f"AIRSPEED {vehicle_min:g}..{vehicle_max:g} m/s leaves the laws no room: they keep the "
                    f"aircraft's {a_lo:g}..{a_hi:g} m/s")
        lo, hi = inside
        self._set_airspeed_limits(lo, hi, "vehicle")
        b_lo, b_hi = self.airspeed_band_mps
        return (f"laws' airspeed limits {lo:g}..{hi:g} m/s (AIRSPEED {vehicle_min:g}..{vehicle_max:g}), "
                f"band {b_lo:g}..{b_hi:g}")

    def attitude(self, V, gamma, chi, alpha, mu, eta, wind=None):
        """SET_ATTITUDE_TARGET content for the path angles [rad] and throttle (companion/setpoints.py),
        alpha and mu about the air velocity in ``wind`` [m/s] (default: the scenario's)."""
        return sp.setpoint_from_model(V, gamma, chi, alpha, mu, eta, self.wind if wind is None else wind,
                                      self.eta_range)

    def airspeed(self, V, gamma, chi, wind=None):
        """|v - w| [m/s] of the inertial velocity (V [m/s], gamma, chi [rad]; eqs 7-9) in ``wind``
        [m/s, paper frame] (default: the scenario's)."""
        return sp.air_angles(V, gamma, chi, self.wind if wind is None else wind)[0]

    def throttle_in_band(self, eta, va, ramp_mps=5.0):
        """``eta`` eased towards the throttle range's ends as the airspeed ``va`` [m/s] nears the band's:
        linearly to eta_min over the last ``ramp_mps`` below the top, to eta_max over the first above the
        bottom (a throttle that adds speed to a diving aircraft at the top of its band, or takes it away
        near the stall, is what the exit must not do)."""
        lo, hi = self.airspeed_band_mps
        e_min, e_max = self.eta_range
        top = min(1.0, max(0.0, (hi - va) / ramp_mps))
        bottom = min(1.0, max(0.0, (lo + ramp_mps - va) / ramp_mps))
        eta = e_min + top * (eta - e_min)
        return eta + bottom * (e_max - eta)

    @staticmethod
    def wind_of(est):
        """The wind an estimate was made with (None: none given)."""
        return None if est is None else getattr(est, "wind", None)

    def clip_rate(self, rate):
        return max(-self.reel_max_mps, min(self.reel_max_mps, rate))


class SetpointLaw:
    """Base: ``update`` is the law; ``wall_clocked`` laws are stamped on wall time by the streamer."""
    name = "law"
    wall_clocked = False

    def enter(self, t):
        """Called once when the law starts to fly (t: the first tick it computes) [s sim]."""

    def update(self, t, est):
        raise NotImplementedError

    def exit(self, t):
        """Called once when another law takes over at tick t [s sim]."""


class SteadyTow(SetpointLaw):
    """Level, wings-level flight at a fixed state's speed, heading and alpha and the given throttle,
    alpha about the air velocity in the tick's estimated wind (``Estimate.wind``) for estimates made at
    or after ``wind_from_s`` [s sim] (made: before a prediction to the tick, ``extra["predicted_s"]``),
    else in ``wind`` (default: the scenario's).  Under lockstep the supervisor sets ``wind_from_s`` to
    the re-phasing instant (start.py: a sim time past the held instant): the wind estimate before it
    depends on when the companion connected."""
    name = "steady"

    def __init__(self, airframe, zeta, eta, wind=None, wind_from_s=-math.inf):
        ix = airframe.ix
        self.af = airframe
        self.path = (zeta[ix["V"]], 0.0, zeta[ix["chi"]], zeta[ix["alpha"]], 0.0, eta)
        self.setpoint = (airframe.attitude(*self.path, wind), 0.0)
        self.wind_from_s = float(wind_from_s)

    @classmethod
    def at_trim(cls, airframe, planner, est, wind_from_s=-math.inf):
        """At the model's equilibrium (the state the sim starts in; the planner's ``eq``, else the
        estimate's state) and the trim throttle (``trim_eta``, else 0.4)."""
        eq = getattr(planner, "eq", None)
        z = np.asarray(eq.zeta, float) if eq is not None else est.zeta
        eta = getattr(planner, "trim_eta", None)
        return cls(airframe, z, 0.4 if eta is None else eta, wind_from_s=wind_from_s)

    def update(self, t, est):
        wind = self.af.wind_of(est)
        # the time the estimate was made: a prediction to the tick (prediction.py) keeps its wind
        if wind is None or est.t - est.extra.get("predicted_s", 0.0) < self.wind_from_s - 1e-9:
            return self.setpoint
        return self.af.attitude(*self.path, wind), 0.0


class Hold(SetpointLaw):
    """The last setpoint, held (telemetry lost, or the flight over)."""
    name = "hold"
    wall_clocked = True

    def __init__(self, last):
        self.setpoint = last

    def update(self, t, est):
        return self.setpoint


class PlanWinch:
    """The reel rate [m/s] while a plan flies (module docstring); ``settings``: towcable.params.Companion."""

    def __init__(self, airframe, settings, schedule, target, lower_lengths, terrain, scenario, open_loop=False):
        self.af, self.cfg, self.schedule = airframe, settings, schedule
        self.target = np.asarray(target, float)
        self.lower = list(lower_lengths)
        self.terrain = terrain
        self.tg = scenario.target
        self.open_loop = open_loop
        self._offset = (None, None, 0.0)    # (plan, sim time [s], length offset [m]): see ``rate``
        self._pending = 0.0                 # the rate [m/s] the offset integrates from the last tick

    def rate(self, t, plan, est):
        """The reel rate [m/s] at tick t.  With ``tip_winch_keep_length`` the length the tip-height
        feedback and the clearance guard reel (their rate integrated over the ticks since the active plan
        took over) is added to the planned l1 that the length feedback tracks: without it the length
        feedback (``winch_gain``) paid back out what they reeled in (in the wind campaign 1-2 m of a
        2 m reel-in, the tip left 1 m under the plan at the target)."""
        ix, cfg = self.af.ix, self.cfg
        t_rdv = self.schedule.t_rdv_at(t)
        zl, _ = plan.eval(t)
        rate = zl[ix["l1dot"]]
        if est is not None:
            offset = self._length_offset(t, plan)
            zl_est = est.zeta_model if est.zeta_model is not None else est.zeta
            rate += cfg.winch_gain * (zl[ix["l1"]] + offset - zl_est[ix["l1"]])
            tip = self.tip_height_feedback(t, plan, zl, est, t_rdv)
            guarded = self.clearance_guard(rate + tip, zl, est)
            self._absorb(tip + min(0.0, guarded - (rate + tip)))
            rate = guarded
        if t_rdv is not None and cfg.pre_reel_s > 0 and t > t_rdv - cfg.pre_reel_s:
            # start reeling in just before the rendezvous: the winch needs time to reach speed
            # (accel-limited), and a tip that comes in descending must stop sinking right after
            rate = min(rate, -self.af.reel_max_mps)
        return self.af.clip_rate(rate)

    def _length_offset(self, t, plan):
        """The offset [m] at t: the last tick's rate absorbed over the time since (0 on a new plan: it
        starts from the flown length)."""
        last_plan, t_last, offset = self._offset
        if plan is not last_plan or t_last is None or not self.cfg.tip_winch_keep_length:
            offset = 0.0
        elif t > t_last:
            offset += self._pending * min(t - t_last, 0.2)
        self._offset = (plan, float(t), offset)
        self._pending = 0.0
        return offset

    def _absorb(self, rate):
        """The tip feedback's and the guard's share of this tick's rate [m/s], integrated at the next tick."""
        self._pending = float(rate)

    def tip_height_feedback(self, t, plan, zl, est, t_rdv):
        """Reel rate [m/s] correcting the true tip's height in the last ``tip_winch_window_s`` before
        the rendezvous (the planner leaves the winch idle, and the replans are least reliable there).

        The reference is *spatial*: the height the plan's tip has where it is as far (horizontally)
        from the target as the true tip now is, plus the measured bias, minus the part of that bias
        the plan's aim did not include (the bias's change since the plan was made: it aimed with the
        low-passed one) phased in over the window.  A tip that runs early is thus asked to be lower,
        one that is high to come down.  With ``tip_winch_rate_s`` > 0 the error is led by that many
        seconds of the tip's vertical-speed error (the payload's reported vertical speed minus that of
        the plan's tip at the reference point): in the final dive the flown tip lags the plan's flare
        and sinks faster than it a second before it falls under it.  The height error becomes a length
        by -d(tip z)/d(l1) = cos th1 cos ph1."""
        cfg = self.cfg
        if cfg.tip_winch_gain <= 0 or self.open_loop or t_rdv is None or est.tip_bias is None:
            return 0.0
        w = (t - (t_rdv - cfg.tip_winch_window_s)) / cfg.tip_winch_window_s
        if w <= 0.0:
            return 0.0
        w = min(1.0, w)
        ref = self._reference_height(t, plan, est, w)
        if ref is None:
            return 0.0
        err = float(est.tip[2]) - ref[0]                   # > 0: too high -> pay out
        err += cfg.tip_winch_rate_s * self._sink_error(est, ref[1])
        out = w * cfg.tip_winch_gain * err / self._dz_dl(zl)
        if out > 0 and (t > t_rdv - cfg.tip_winch_final_s or self._tip_near_ground(est.tip)):
            out = 0.0          # no pay-out just before the rendezvous, nor with the tip near the ground
        return out

    def _dz_dl(self, zl):
        """-d(tip z)/d(l1) = cos th1 cos ph1 of the plan's state ``zl``, at least 0.3 (a height error
        [m] over it is a length [m])."""
        ix = self.af.ix
        return max(0.3, math.cos(zl[ix["theta"][0]]) * math.cos(zl[ix["phi"][0]]))

    @staticmethod
    def _payload_velocity(est):
        """The payload's reported velocity [m/s, paper frame] (``extra["tip_vel_mps"]``), or None without
        a fresh payload fix (the tip propagated by the model)."""
        if est.extra.get("tip_source", "payload") != "payload":
            return None
        vel = est.extra.get("tip_vel_mps")
        return None if vel is None else np.asarray(vel, float)

    def _sink_error(self, est, vz_ref):
        """The tip's vertical speed minus ``vz_ref`` [m/s] (the payload's velocity); 0 without a fresh
        payload fix (its speed is then the plan's)."""
        vel = self._payload_velocity(est)
        return 0.0 if vel is None else float(vel[2]) - vz_ref

    def _outside_exemption(self, x, y):
        """The point (x, y) [m] farther than the exemption radius from the target (horizontally)?"""
        tg = self.tg
        return math.hypot(x - tg.position_m[0], y - tg.position_m[1]) > tg.exemption_radius_m

    def _reference_height(self, t, plan, est, w):
        """(height [m], vertical speed [m/s]) of the plan's tip where it is as far from the target as the
        true tip: the height + bias - w residue."""
        tips = plan.tips(self.af.ix, self.lower)
        tgt = self.target
        b = np.asarray(est.tip_bias, float)
        aimed = tgt if plan.target is None else np.asarray(plan.target, float)
        d_plan = np.hypot(tips[0] + b[0] - tgt[0], tips[1] + b[1] - tgt[1])
        d_true = math.hypot(est.tip[0] - tgt[0], est.tip[1] - tgt[1])
        k_now = int(np.searchsorted(plan.t, t))
        seg = d_plan[min(k_now, len(d_plan) - 1):]
        if seg.size == 0:
            return None
        k = min(k_now, len(d_plan) - 1) + int(np.argmin(np.abs(seg - d_true)))
        residue = b[2] - (tgt[2] - aimed[2])
        lo, hi = max(k - 1, 0), min(k + 1, len(plan.t) - 1)
        vz = (tips[2, hi] - tips[2, lo]) / (plan.t[hi] - plan.t[lo]) if hi > lo else 0.0
        return tips[2, k] + b[2] - w * residue, float(vz)

    def clearance_guard(self, rate, zl, est):
        """``rate`` [m/s] under the tip-clearance guard: while the tip is outside the exemption radius and
        its height predicted ``tip_guard_lead_s`` ahead (from the payload's reported velocity, sinking
        only) is under the companion's terrain there + z_tol + ``tip_guard_margin_m``, no pay-out and a
        reel-in of ``tip_guard_gain`` per metre short (over d(tip z)/d(l1)).  It is what the verdict
        judges (the tip z_tol above the terrain outside the exemption radius), whatever the plan says: a
        flown tip that sags under its plan within the last replan's horizon, or a plan aimed low."""
        cfg = self.cfg
        if cfg.tip_guard_gain <= 0 or self.open_loop or self.terrain is None:
            return rate
        tip = np.asarray(est.tip, float)
        if not self._outside_exemption(tip[0], tip[1]):
            return rate
        vel = self._payload_velocity(est)
        vel = np.zeros(3) if vel is None else vel
        lead = cfg.tip_guard_lead_s
        x, y = tip[0] + vel[0] * lead, tip[1] + vel[1] * lead
        z_pred = tip[2] + min(float(vel[2]), 0.0) * lead
        short = float(self.terrain.height(x, y)) + self.tg.terrain_tolerance_m + cfg.tip_guard_margin_m - z_pred
        if short <= 0.0:
            return rate
        return min(rate, 0.0) - cfg.tip_guard_gain * short / self._dz_dl(zl)

    def _tip_near_ground(self, tip):
        """True if the tip is outside the exemption radius and lower than z_tol + tip_winch_clearance_m
        above the companion's terrain."""
        x, y, z = (float(c) for c in tip)
        if not self._outside_exemption(x, y):
            return False
        return z - float(self.terrain.height(x, y)) < self.tg.terrain_tolerance_m + self.cfg.tip_winch_clearance_m


class FollowPlan(SetpointLaw):
    """The active plan of the schedule, flown (module docstring)."""
    name = "plan"

    def __init__(self, airframe, settings, schedule, winch):
        self.af, self.cfg, self.schedule, self.winch = airframe, settings, schedule, winch

    def update(self, t, est):
        ix, cfg = self.af.ix, self.cfg
        plan = self.schedule.active(t)
        z, u = plan.eval(t + cfg.lead_s)
        V, gamma, chi = z[ix["V"]], z[ix["gamma"]], z[ix["chi"]]
        if est is not None and cfg.height_gain > 0:
            # the height the plan has now, fed back on the path angle asked (the plan's own pull-up or
            # descent is otherwise followed only as far as the vehicle's attitude loop realises it)
            zp, _ = plan.eval(t)
            dz = zp[ix["z"]] - est.zeta[ix["z"]]
            gamma = gamma + self.climb(math.atan(cfg.height_gain * dz / max(est.zeta[ix["V"]], 1.0)), est)
        if est is not None and cfg.path_gain < 1.0:
            # realise the planned alpha about the *flown* path (the autopilot tracks attitude; the
            # point-mass model assumes alpha is what it is told):
            # pitch = gamma_flown + alpha + path_gain (gamma_plan - gamma_flown)
            zf, k = est.zeta, cfg.path_gain
            V = zf[ix["V"]]
            gamma = zf[ix["gamma"]] + k * (gamma - zf[ix["gamma"]])
            dchi = (chi - zf[ix["chi"]] + math.pi) % (2 * math.pi) - math.pi
            chi = zf[ix["chi"]] + k * dchi
        mu = self.bank(t, plan, est, z[ix["mu"]])
        gamma, eta = self.airspeed_guard(t, plan, z, gamma, u[1], est)
        s = self.af.attitude(V, gamma, chi, z[ix["alpha"]], mu, eta, self.af.wind_of(est))
        return s, self.winch.rate(t, plan, est)

    def airspeed_guard(self, t, plan, z_lead, gamma, eta, est):
        """(path angle [rad], throttle) asked, pushed back as the airspeed nears the band's ends.

        The planner keeps its airspeed ``planner.airspeed_margin_mps`` inside the limits, but the flown
        airspeed lags the plan's (the plan rides the band's edge in the rendezvous dive and at the top of
        the zoom climb before it).  The estimated airspeed |v - w| (eqs 7-9, in the estimate's wind)
        carried forward by the plan's own change over ``lead_s`` (the plan evaluated at t + lead_s,
        ``z_lead``, against t) is judged against the band (``Airframe.airspeed_band_mps``: the vehicle's
        AIRSPEED_MIN/MAX, else the aircraft's, less the margin): the throttle eased to idle over the last
        ``airspeed_guard_ramp_mps`` below its top and to full over the first above its bottom
        (:meth:`Airframe.throttle_in_band`), and ``airspeed_guard_gain_deg_per_mps`` of flight-path angle
        per m/s beyond it (at most 10 deg), up when fast (more of the weight against the motion: the
        m g sin gamma of eq 13), down when slow.  Inside the band by more than the ramp: the plan's
        throttle and path as they are."""
        cfg, af, ix = self.cfg, self.af, self.af.ix
        if est is None or cfg.airspeed_guard_ramp_mps <= 0:
            return gamma, eta
        wind = af.wind_of(est)
        zf, zp = est.zeta, plan.eval(t)[0]
        va = af.airspeed(zf[ix["V"]], zf[ix["gamma"]], zf[ix["chi"]], wind)
        va += (af.airspeed(z_lead[ix["V"]], z_lead[ix["gamma"]], z_lead[ix["chi"]], wind)
               - af.airspeed(zp[ix["V"]], zp[ix["gamma"]], zp[ix["chi"]], wind))
        eta = af.throttle_in_band(eta, va, cfg.airspeed_guard_ramp_mps)
        lo, hi = af.airspeed_band_mps
        beyond = max(0.0, va - hi) - max(0.0, lo - va)          # [m/s] > 0 fast, < 0 slow
        dgamma = math.radians(cfg.airspeed_guard_gain_deg_per_mps) * beyond
        return gamma + max(-GUARD_GAMMA_MAX, min(GUARD_GAMMA_MAX, dgamma)), eta

    def bank(self, t, plan, est, mu_plan):
        """The bank asked [rad] at tick t: the plan's (a subclass adds its feedback)."""
        return mu_plan

    def climb(self, dgamma, est):
        """The height feedback's share of the path angle [rad] (a subclass may bound it)."""
        return dgamma


class ExitManoeuvre(SetpointLaw):
    """After the rendezvous: wings level at once, the pull-out angle of attack (``exit_alpha_deg``,
    below alpha_max) about the *flown* path until it climbs at ``exit_climb_deg``, then that climb at
    ``exit_alpha_cruise_deg``; throttle ``exit_eta``, eased towards idle as the airspeed nears the top of
    the planner's band and towards full near its bottom (:meth:`Airframe.throttle_in_band`: the
    rendezvous dive ends fast, and full exit throttle there carried the aircraft past its airspeed
    limit); reel in at the winch's full rate (the quickest way to lift a tip that still sinks after the
    rendezvous) down to the shortest link + 5 m."""
    name = "exit"

    def __init__(self, airframe, settings, state0):
        self.af, self.cfg = airframe, settings
        self.state0 = np.asarray(state0, float)     # the plan's state at the rendezvous (no estimate yet)

    def update(self, t, est):
        ix, cfg, af = self.af.ix, self.cfg, self.af
        zf = est.zeta if est is not None else self.state0
        gam_f, chi = zf[ix["gamma"]], zf[ix["chi"]]
        climb = math.radians(cfg.exit_climb_deg)
        a_pull = math.radians(min(cfg.exit_alpha_deg, af.alpha_max_deg))
        a_cruise = math.radians(cfg.exit_alpha_cruise_deg)
        if gam_f < climb:
            # blend to the cruise alpha as the flown path reaches the climb
            w = max(0.0, min(1.0, (climb - gam_f) / math.radians(10.0)))
            alpha, gamma = a_cruise + w * (a_pull - a_cruise), gam_f
        else:
            alpha, gamma = a_cruise, climb
        wind = af.wind_of(est)
        va = af.airspeed(zf[ix["V"]], gam_f, chi, wind)
        s = af.attitude(zf[ix["V"]], gamma, chi, alpha, 0.0, af.throttle_in_band(cfg.exit_eta, va), wind)
        rate = -af.reel_max_mps if zf[ix["l1"]] > af.length_min_m + 5.0 else 0.0
        return s, rate
