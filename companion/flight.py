"""The flight: plan from the estimate, fly it in GUIDED, replan in flight, end the manoeuvre.

Clock: everything is scheduled on the **vehicle's** clock (``Link.t_sim``, sim time from the
telemetry time stamps), so the flight is the same at any ``--speed``; only the telemetry-loss
watchdog and the lockstep gate use wall time (there is no vehicle clock without telemetry).

Threads (none of them waits for the solver):
  * link receive thread (companion/link.py) feeds the estimator;
  * **setpoint thread**: for every setpoint tick k/P of sim time (P = 1/setpoint_hz) it evaluates
    the active plan at the tick, turns (gamma, chi, alpha, mu, eta) into SET_ATTITUDE_TARGET
    (companion/setpoints.py) stamped with the tick, and every 1/winch_hz a MAV_CMD_DO_WINCH rate
    command = planned l1dot + winch_gain * (planned l1 - estimated l1);
  * **replan thread**: on a fixed grid of sim time (launch k at t_k = t_eff of the first plan +
    k * ``replan_period_s``) it takes the estimate made at or before t_k (``Estimator.at``), predicts
    the state at t_eff = t_k + latency_s by integrating the model with the active plan's controls
    (alpha, mu taken from the active plan there: they are commanded, the vehicle's inner loops realise
    them — restarting a plan from the measured alpha fed the autopilot's lag back into every plan and
    made the replans alternate between a climb and a dive), solves warm-started from the active plan
    towards the same rendezvous (shrinking horizon) with at most ``warm_max_iter`` iterations and, if
    the result is good and ready before t_eff, schedules it to take effect at t_eff.  A failed or late
    replan leaves the last good plan flying; the next grid point retries.  Under ``--lockstep`` the
    setpoint thread does not stamp a tick at or past the next t_eff until that replan is decided (at
    most ``gate_wall_s`` of wall time; the sim waits for setpoints).  The grid, the inputs and the
    iteration limit do not depend on the host's speed, so real time and lockstep fly the same replans
    (tests/test_flight_sim.py compares the two);
  * main thread: the phases INIT -> PLAN -> TRACK -> EXIT -> LOITER (DONE) and the failsafes.

Setpoints: the plan is evaluated ``lead_s`` ahead of the tick (the vehicle's attitude loops lag);
the attitude realises the planned alpha and mu about the *flown* path, with ``path_gain`` of the
planned-minus-flown flight-path angle added (0 = pure alpha realisation, 1 = the planned path's
attitude): the point-mass model treats alpha as commanded, the vehicle tracks attitude.

Offset-free replanning: plans start from the estimator's shadow-model state towards the target
moved by the measured tip bias, low-passed (``slow_bias``; companion/estimator.py), with the tip's
terrain clearance imposed on the model tip plus that bias (planner/ocp.py ``tip_offset``): the true
tip's, not the model's.  In-flight plans use the elastic terminal condition (``terminal_weight``,
planner/ocp.py): a re-solve seconds before the rendezvous returns the plan of least priced miss
instead of failing on an aim the tip can no longer reach.

Start (the same in real time and under lockstep): at ``start_s`` - ``guided_lead_s`` of sim time
GUIDED is entered with a steady level-flight setpoint (the model's trim); the first, cold plan is
launched from the estimate made at ``start_s`` and flown from ``start_s + first_latency_s`` on (steady
flight until then, which is what it predicts); under lockstep the sim waits at ``start_s`` while it is
solved.  A companion ready later than that starts at the next whole second.

Vehicle set-up: under lockstep the sim's LS_GRACE is raised to ``lockstep_grace_s`` so that it
waits for a replan, and LS_PERIOD set to one setpoint period (each setpoint applied within a tick
of its stamp, as in real time; after ``nudge_s`` of wall time without a newer vehicle time the next
tick is sent anyway, so lost telemetry cannot stall the sim); and if the first plan needs pitch attitudes beyond the vehicle's
LIM_PITCH_MIN/MAX (ArduPlane-like +-20 deg; the planner does not know them), those are widened
to the planner's envelope (``adapt_pitch_limits``), recorded in the report.

Pull-out floor: while diving, the aircraft must stay above the height its pull-out needs
(``_pullout_floor_breached``); if not, the manoeuvre ends at once (a safety net: the planner's own
terminal recovery constraint holds only for plans that were flown as planned).  After the rendezvous (the plan's end = the tip's closest approach): wings level, a pull-up at
``exit_alpha_deg`` about the flown path until it climbs at ``exit_climb_deg``, reel-in at the
winch's full rate, then LOITER is commanded.  Failsafes: plan ran
out without a rendezvous phase -> LOITER; telemetry silent > ``telemetry_timeout_s`` (wall) ->
hold the last setpoint for ``hold_s`` then LOITER; vehicle refuses a command -> message, LOITER
attempted, exit; the vehicle leaving GUIDED on its own (its setpoint failsafe) -> recorded, exit.
The flight record (``FlightRecord``) is always completed; companion/report.py writes it.

Faults (issue 6; the sim's fault injection, docs/protocol.md; ``towcable fly --sim-arg=...``) and
the companion's reaction — every fault seen is a failsafe entry "<what> [t=<sim s>, detected at unix
<wall s>]" in companion.json / report.json; "abort" = the rendezvous is abandoned at once: the exit
pull-up (``exit_duration_s``), LOITER, exit_reason "aborted: <why>", exit code 1:

  ========================  ===================================================  ====================
  fault                     detected by                                          reaction
  ========================  ===================================================  ====================
  telemetry drop / latency  (nothing to detect: fewer, older messages)           degrade: fly on; a
                                                                                 lost ACK / PARAM_VALUE
                                                                                 is retried (link.py)
  telemetry silent > 1 s    no vehicle message for ``telemetry_timeout_s``       hold the last setpoint
  (vehicle lost)            wall (not while lockstep holds the sim for a         ``hold_s``, LOITER,
                            replan)                                              "telemetry lost"
  vehicle restarted         a vehicle time stamp > 1 s behind the newest one     nothing more sent to
                            (link.py ``restart_seen``)                           it; "vehicle restarted
                                                                                 (clock a -> b s)"
  winch stall               WINCH_STATUS HEALTHY cleared (after it was set) or   no more DO_WINCH; in
                            MAV_CMD_DO_WINCH answered FAILED                     TRACK abort ("winch
                                                                                 stalled at t=...")
  payload GPS loss          payload position older than ``payload_lost_s``       the estimator propagates
                            (0.5 s sim)                                          the tip by the model
                                                                                 (estimator.py); replans
                                                                                 go on; regain recorded
  ... longer than           ``payload_loss_limit_s`` (4 s sim) in TRACK          abort ("payload position
                                                                                 lost for > 4 s")
  wind gust                 (not detected as such: the estimate and the tip      fly on: replanning
                            bias see it)                                         absorbs it
  other refusal             COMMAND_ACK not ACCEPTED (not the stall's FAILED)    LOITER, exit code 3
  ========================  ===================================================  ====================

Measured (tests/test_flight_faults.py, paper scenario, lockstep at --speed 0; the first figures two
runs before the changes of issue 5's second session, the bracketed ones after them): 25 % telemetry
drop: completed, miss 1.4-3.5 m [1.1, 8.2 m] (no fault: [0.9-1.0 m]); gust 8 m/s for 3 s + payload GPS lost
2.5 s: completed, miss 8.3-13.8 m [4.2 m] (the model-propagated tip within 2.0-2.4 m of the truth during
the loss; the last position moved with its velocity: 3.6-4.8 m); winch stall at t = 15 s: noticed at
15.04-15.11 s, aborted; payload GPS lost 8 s from t = 15 s: aborted at t = 18.98-19.07 s; sim
SIGKILLed in TRACK and restarted (real time): loss noticed 1.00-1.02 s after the kill, the clock
reset 0.3-0.45 s later, the companion exited 2.4-2.6 s after the kill.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from . import setpoints as sp
from .estimator import link_unit
from .link import MODES, CommandRefused, mavlink

WINCH_HEALTHY = getattr(mavlink, "MAV_WINCH_STATUS_HEALTHY", 1)

__all__ = ["FlightConfig", "PlanTable", "Flight", "FlightRecord", "straight_prediction"]


@dataclass
class FlightConfig:
    setpoint_hz: float = 50.0          # SET_ATTITUDE_TARGET ticks per second of sim time
    winch_hz: float = 5.0              # DO_WINCH rate commands per second of sim time
    winch_gain: float = 0.5            # [1/s] feedback of the l1 error on the reel rate
    replan_period_s: float = 0.9       # sim time between replan launches (>= 1 Hz with margin)
    latency_s: float = 0.85            # latency budget of a replan [s of sim time] (< the period)
    terminal_weight: float = 0.1       # [1/m^2] in-flight re-solves price the tip's miss instead of demanding 0 (planner/ocp.py)
    warm_max_iter: int = 30            # iteration limit of a warm re-solve (measured: 5-16 in flight, 20 ms each)
    first_latency_s: float = 3.0       # budget of the first (cold) plan, grown while it is late
    min_horizon_s: float = 3.0         # no replan when less than this remains to the rendezvous
    open_loop: bool = False            # fly the first plan only (the paper's way)
    lockstep: bool = False             # hold setpoint stamps at a pending replan's t_eff
    nudge_s: float = 0.03              # lockstep: wall seconds without a newer vehicle time before the next tick is sent anyway
    max_lead_s: float = 0.2            # ... at most this far ahead of the vehicle clock [s sim]
    gate_wall_s: float = 0.8           # longest wall wait at that gate (< the sim's 1 s grace)
    telemetry_timeout_s: float = 1.0   # wall seconds without vehicle telemetry = lost
    hold_s: float = 1.0                # wall seconds holding the last setpoint before LOITER
    exit_duration_s: float = 12.0      # sim seconds of wings-level climb / reel-in after rendezvous
    exit_climb_deg: float = 6.0
    exit_eta: float = 0.7
    exit_alpha_deg: float = 9.0        # pull-out angle of attack (capped at the aircraft's alpha_max)
    exit_alpha_cruise_deg: float = 5.0
    exit_reel_mps: float = None        # None: the winch's full reel-in rate
    lockstep_grace_s: float = 10.0     # LS_GRACE set on the sim under lockstep [s wall]
    adapt_pitch_limits: bool = True    # widen the vehicle's LIM_PITCH_MIN/MAX to what the plan needs
    pitch_margin_deg: float = 15.0
    slow_bias: bool = True             # aim with the low-passed tip bias (Estimate.tip_bias_slow): a gust's swing is not chased
    offset_free: bool = True           # plan from the shadow model towards target - tip bias
    bias_floor_m: float = None         # the shifted target stays >= target z - this [m] (None: no limit)
    start_s: float = 2.0               # sim time [s] the first plan is launched at (companion ready later: the next whole second after)
    guided_lead_s: float = 0.5         # GUIDED, steady flight, is entered this long before it [s sim]
    command_continuity: bool = True    # replans start from the active plan's alpha, mu at t_eff (commanded, not measured)
    path_gain: float = 0.5             # 0: pitch = flown gamma + planned alpha; 1: planned gamma + alpha
    tip_winch_gain: float = 0.6        # [1/s] reel feedback on the true tip height near the end
    tip_winch_window_s: float = 8.0    # ... active this long before the rendezvous
    tip_winch_clearance_m: float = 4.0 # ... and no pay-out with the tip lower than z_tol + this outside R
    tip_winch_final_s: float = 1.5     # ... nor in the last this many seconds
    pre_reel_s: float = 1.0            # reel-in starts this long before the planned rendezvous
    pullout_rate_dps: float = 12.0     # pitch-up rate assumed for the pull-out floor [deg/s]
    pullout_delay_s: float = 0.5       # response delay assumed for it [s]
    lead_s: float = 0.3                # evaluate the plan this far ahead of the tick
    connect_timeout_s: float = 15.0
    estimate_timeout_s: float = 15.0   # wall seconds to wait for a first valid estimate
    payload_lost_s: float = 0.5        # payload position older than this [s sim] = lost (recorded)
    payload_loss_limit_s: float = 4.0  # ... longer than this in TRACK: the rendezvous is abandoned
    max_wall_s: float = 1800.0
    progress: bool = True


@dataclass
class PlanTable:
    """A plan sampled densely in absolute sim time: t [s] (K), Z (K x nx), U (K x 4)."""
    t: np.ndarray
    Z: np.ndarray
    U: np.ndarray
    success: bool = True
    solve_wall_s: float = 0.0
    iterations: int = -1
    status: str = ""
    cost: float = float("nan")
    raw: object = None                 # the planner's own plan (warm start)
    target: list = None                # the point its model tip was aimed at [m]

    @property
    def t0(self):
        return float(self.t[0])

    @property
    def t_end(self):
        return float(self.t[-1])

    def eval(self, t):
        """(zeta, u) at sim time t, linear between samples, clamped at the ends."""
        t = min(max(float(t), self.t[0]), self.t[-1])
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        i = min(max(i, 0), len(self.t) - 2)
        w = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        return (1 - w) * self.Z[i] + w * self.Z[i + 1], (1 - w) * self.U[i] + w * self.U[i + 1]

    def shifted(self, dt):
        return PlanTable(self.t + dt, self.Z, self.U, self.success, self.solve_wall_s, self.iterations,
                         self.status, self.cost, self.raw)


def straight_prediction(zeta, dt, index):
    """Steady straight flight for dt [s]: position advanced along (V, gamma, chi); the rest held."""
    z = np.array(zeta, float)
    V, g, c = z[index["V"]], z[index["gamma"]], z[index["chi"]]
    z[index["x"]] += V * math.cos(g) * math.cos(c) * dt
    z[index["y"]] += V * math.cos(g) * math.sin(c) * dt
    z[index["z"]] += V * math.sin(g) * dt
    z[index["l1"]] += z[index["l1dot"]] * dt
    return z


@dataclass
class FlightRecord:
    exit_reason: str = "not started"
    exit_code: int = 1
    phase_log: list = field(default_factory=list)        # (t_sim, phase)
    replans: list = field(default_factory=list)          # dicts
    plans: list = field(default_factory=list)            # accepted PlanTables (first one first)
    estimates: list = field(default_factory=list)        # (t, zeta, tip, joint)
    setpoints: list = field(default_factory=list)        # (t, roll, pitch, yaw, thrust, winch_rate)
    failsafes: list = field(default_factory=list)        # strings
    statustexts: list = field(default_factory=list)
    guided_t0: float = None
    guided_t1: float = None
    guided_wall: tuple = None
    setpoint_count: int = 0
    closest_est: dict = field(default_factory=dict)
    target: list = None
    open_loop: bool = False
    lockstep: bool = False
    t_rendezvous_planned: float = None
    vehicle_params: dict = field(default_factory=dict)   # name -> value set (or [old, new])
    plan_pitch_range_deg: list = None


class Flight:
    """One flight.  ``planner`` provides ``solve(zeta0, t0, warm, t_end) -> PlanTable`` (absolute
    sim times, t0 = the plan's start; ``warm`` the previous PlanTable or None; ``t_end`` the
    rendezvous time to keep, None for the first plan) and ``predict(zeta, t_from, t_to, plan)``."""

    def __init__(self, link, estimator, planner, scenario, config=None, log=print):
        self.link, self.est, self.planner, self.s = link, estimator, planner, scenario
        self.cfg = config or FlightConfig()
        self.log = log
        self.ix = estimator.index
        self.rec = FlightRecord(target=list(scenario.target.position_m), open_loop=self.cfg.open_loop,
                                lockstep=self.cfg.lockstep)
        self.wind = tuple(scenario.wind.velocity_mps)
        self.ac = scenario.aircraft
        self._lock = threading.Lock()
        self._plans = []               # [(t_eff, PlanTable)] in order
        self._pending = None           # t_eff of a replan still being solved (lockstep gate)
        self._gate_block_wall = None       # wall time the lockstep gate first held a tick
        self._hold_seen_wall = None
        self._replan_done = threading.Event()
        self._stop = threading.Event()
        self._source = "plan"          # plan | exit | hold | steady
        self._steady = None
        self._hold_at = None           # lockstep, first plan: no setpoint stamp past this [s sim]
        self._plan_from = None         # the "steady" source hands over to the plan at this sim time
        self._last_stamp = -1.0          # newest setpoint stamp sent [s]
        self._exit_t0 = None
        self._exit_state = None
        self._last_sp = None
        self._threads = []
        self.phase = "INIT"
        self._t_rdv = None
        self._abort = None               # why the rendezvous was abandoned (a fault), or None
        self._winch_stalled = False
        self._winch_healthy_seen = False
        self._payload_lost_t = None      # sim time the payload position was last fresh, while lost
        try:
            from .report import _grid_height
            self._terrain = _grid_height(scenario)
        except Exception:
            self._terrain = None

    # ------------------------------------------------------------------ helpers
    def _set_phase(self, p):
        self.phase = p
        self.rec.phase_log.append((self.link.t_sim, p))
        if self.cfg.progress:
            self.log(f"[t={self._t():7.2f} s] phase {p}")

    def _t(self):
        return self.link.t_sim if self.link.t_sim is not None else float("nan")

    def _fault(self, text, wall=None):
        """A fault seen: recorded in the failsafes with the sim time and the unix wall time of the
        detection (``wall``, default now) and logged."""
        wall = time.time() if wall is None else wall
        entry = f"{text} [t={self._t():.2f} s, detected at unix {wall:.3f}]"
        self.rec.failsafes.append(entry)
        self.log(f"companion: FAULT: {entry}")

    def _abandon(self, reason):
        """End the manoeuvre now (a fault): the exit pull-up, then LOITER; exit_reason 'aborted: ...'."""
        if self._abort is None:
            self._abort = reason
        if self.phase == "TRACK" and self._t_rdv is not None:
            self._t_rdv = min(self._t_rdv, self._t())

    def _check_faults(self, e):
        """Winch stall and payload position loss (module docstring, fault table)."""
        link, cfg, t = self.link, self.cfg, self._t()
        if not self._winch_stalled:
            ws = link.latest.get((link.vsys, "WINCH_STATUS"))
            # HEALTHY *cleared* (a vehicle that never reports it, e.g. a bare test double, is not stalled)
            if ws is not None and int(ws.status) & WINCH_HEALTHY:
                self._winch_healthy_seen = True
            flags_bad = ws is not None and self._winch_healthy_seen and not (int(ws.status) & WINCH_HEALTHY)
            failed = any(r == mavlink.MAV_RESULT_FAILED for r in link.winch_refusals(self.rec.guided_wall[0]))
            if flags_bad or failed:
                self._winch_stalled = True
                why = "WINCH_STATUS not HEALTHY" if flags_bad else "MAV_CMD_DO_WINCH answered FAILED"
                self._fault(f"winch stalled ({why}) in {self.phase}")
                if self.phase == "TRACK":
                    self._abandon(f"winch stalled at t={t:.2f} s")
        if e is None:
            return
        age = e.extra.get("payload_age_s", 0.0)
        if age > cfg.payload_lost_s:
            if self._payload_lost_t is None:
                self._payload_lost_t = e.t - age
                self._fault(f"payload position lost (tip from the {e.extra.get('tip_source', '?')}) in {self.phase}")
            if age > cfg.payload_loss_limit_s and self.phase == "TRACK":
                self._fault(f"payload position lost for > {cfg.payload_loss_limit_s:g} s: rendezvous abandoned")
                self._abandon(f"payload position lost for > {cfg.payload_loss_limit_s:g} s at t={t:.2f} s")
        elif self._payload_lost_t is not None:
            self._fault(f"payload position regained after {e.t - self._payload_lost_t:.2f} s")
            self._payload_lost_t = None

    def active_plan(self, t):
        with self._lock:
            best = None
            for t_eff, p in self._plans:
                if t_eff <= t + 1e-9:
                    best = p
            return best if best is not None else (self._plans[0][1] if self._plans else None)

    def _install(self, t_eff, plan):
        with self._lock:
            self._plans = [(te, p) for te, p in self._plans if te < t_eff] + [(t_eff, plan)]
        self.rec.plans.append(plan)

    # ------------------------------------------------------------------ commands
    def _command(self, t):
        """(AttitudeSetpoint, winch rate) for sim time t from the current source."""
        ix = self.ix
        est = self.est.latest
        if self._source == "steady" and self._plan_from is not None and t >= self._plan_from - 1e-9:
            self._source = "plan"
        if self._source == "plan":
            plan = self.active_plan(t)
            z, u = plan.eval(t + self.cfg.lead_s)
            V, gamma, chi = z[ix["V"]], z[ix["gamma"]], z[ix["chi"]]
            if est is not None and self.cfg.path_gain < 1.0:
                # realise the planned alpha about the *flown* path (the autopilot tracks attitude;
                # the point-mass model assumes alpha is what it is told): pitch = gamma_flown + alpha
                # + path_gain (gamma_plan - gamma_flown)
                zf = est.zeta
                k = self.cfg.path_gain
                V = zf[ix["V"]]
                gamma = zf[ix["gamma"]] + k * (gamma - zf[ix["gamma"]])
                dchi = (chi - zf[ix["chi"]] + math.pi) % (2 * math.pi) - math.pi
                chi = zf[ix["chi"]] + k * dchi
            s = sp.setpoint_from_model(V, gamma, chi, z[ix["alpha"]], z[ix["mu"]],
                                       u[1], self.wind, (self.ac.eta_min, self.ac.eta_max))
            zl, _ = plan.eval(t)
            rate = zl[ix["l1dot"]]
            if est is not None:
                zl_est = est.zeta_model if est.zeta_model is not None else est.zeta
                rate += self.cfg.winch_gain * (zl[ix["l1"]] - zl_est[ix["l1"]])
                rate += self._tip_height_feedback(t, plan, zl, est)
            if self._t_rdv is not None and self.cfg.pre_reel_s > 0 and t > self._t_rdv - self.cfg.pre_reel_s:
                # start reeling in just before the rendezvous: the winch needs time to reach speed
                # (accel-limited), and a tip that comes in descending must stop sinking right after
                rate = min(rate, -self.s.winch.rate_max_mps)
            rate = max(-self.s.winch.rate_max_mps, min(self.s.winch.rate_max_mps, rate))
            return s, rate
        if self._source == "exit":
            # pull-up: wings level at once, the angle of attack of the pull-out (alpha_exit, below
            # alpha_max) about the *flown* path until it climbs at exit_climb_deg, then that climb at
            # the trim-like alpha; throttle exit_eta; reel in
            z0 = self._exit_state
            zf = est.zeta if est is not None else z0
            gam_f, chi = zf[ix["gamma"]], zf[ix["chi"]]
            climb = math.radians(self.cfg.exit_climb_deg)
            a_pull = math.radians(min(self.cfg.exit_alpha_deg, self.ac.alpha_max_deg))
            a_cruise = math.radians(self.cfg.exit_alpha_cruise_deg)
            if gam_f < climb:
                # blend to the cruise alpha as the flown path reaches the climb
                w = max(0.0, min(1.0, (climb - gam_f) / math.radians(10.0)))
                alpha = a_cruise + w * (a_pull - a_cruise)
                gamma = gam_f
            else:
                alpha, gamma = a_cruise, climb
            s = sp.setpoint_from_model(zf[ix["V"]], gamma, chi, alpha, 0.0, self.cfg.exit_eta, self.wind,
                                       (self.ac.eta_min, self.ac.eta_max))
            l1 = zf[ix["l1"]]
            # reel in at the winch's full rate: the quickest way to lift a tip that still sinks
            # after the rendezvous (the plan ends there and does not ask it to rise)
            reel = -self.s.winch.rate_max_mps if self.cfg.exit_reel_mps is None else self.cfg.exit_reel_mps
            rate = reel if l1 > self.s.winch.length_min_m + 5.0 else 0.0
            return s, rate
        if self._source == "steady":
            return self._steady
        return self._last_sp

    def _plan_tips(self, plan):
        """The model tip along a plan's samples (cached on the plan): 3 x K [m]."""
        tips = getattr(plan, "_tips", None)
        if tips is None:
            ix, Z = self.ix, plan.Z
            tips = Z[:, [ix["x"], ix["y"], ix["z"]]].T.copy()            # eqs 1-3, every sample at once
            for j, L in enumerate([Z[:, ix["l1"]]] + list(self.est.lower)):
                tips = tips - L * link_unit(Z[:, ix["theta"][j]], Z[:, ix["phi"][j]])
            plan._tips = tips
        return tips

    def _tip_height_feedback(self, t, plan, zl, est):
        """Reel rate [m/s] correcting the true tip's height in the last ``tip_winch_window_s`` before
        the rendezvous (the planner leaves the winch idle, and the replans are least reliable there).

        The reference is *spatial*: the height the plan's tip has where it is as far (horizontally)
        from the target as the true tip now is, plus the measured bias, minus the part of that bias
        the plan's aim did not include (the bias's change since the plan was made — it aimed with the
        low-passed one — or a floored aim, ``bias_floor_m``) phased in over the window.
        A tip that runs early is thus asked to be lower, one that is high to come down.  The height
        error becomes a length by -d(tip z)/d(l1) = cos th1 cos ph1."""
        cfg, ix = self.cfg, self.ix
        if cfg.tip_winch_gain <= 0 or cfg.open_loop or self._t_rdv is None or est.tip_bias is None:
            return 0.0
        w = (t - (self._t_rdv - cfg.tip_winch_window_s)) / cfg.tip_winch_window_s
        if w <= 0.0:
            return 0.0
        w = min(1.0, w)
        tips = self._plan_tips(plan)
        tgt = np.asarray(self.rec.target, float)
        b = np.asarray(est.tip_bias, float)
        aimed = getattr(plan, "target", None)
        aimed = tgt if aimed is None else np.asarray(aimed, float)
        d_plan = np.hypot(tips[0] + b[0] - tgt[0], tips[1] + b[1] - tgt[1])
        d_true = math.hypot(est.tip[0] - tgt[0], est.tip[1] - tgt[1])
        k_now = int(np.searchsorted(plan.t, t))
        seg = d_plan[min(k_now, len(d_plan) - 1):]
        if seg.size == 0:
            return 0.0
        k = min(k_now, len(d_plan) - 1) + int(np.argmin(np.abs(seg - d_true)))
        residue = b[2] - (tgt[2] - aimed[2])
        ref = tips[2, k] + b[2] - w * residue
        err = float(est.tip[2]) - ref                      # > 0: too high -> pay out
        dzdl = max(0.3, math.cos(zl[ix["theta"][0]]) * math.cos(zl[ix["phi"][0]]))
        out = w * cfg.tip_winch_gain * err / dzdl
        if out > 0 and t > self._t_rdv - cfg.tip_winch_final_s:
            out = 0.0          # no pay-out just before the rendezvous: the tip must not still sink after it
        if out > 0 and self._terrain is not None:
            # never pay out while the tip is close to the ground outside the exemption radius
            x, y, z = (float(c) for c in est.tip)
            tg = self.s.target
            if math.hypot(x - tg.position_m[0], y - tg.position_m[1]) > tg.exemption_radius_m and \
                    z - float(self._terrain(x, y)) < tg.terrain_tolerance_m + cfg.tip_winch_clearance_m:
                out = 0.0
        return out

    # ------------------------------------------------------------------ setpoint thread
    def _setpoint_loop(self):
        P = 1.0 / self.cfg.setpoint_hz
        Pw = 1.0 / self.cfg.winch_hz
        last_stamp = -1.0
        last_winch = -1e9
        last_send_wall = time.monotonic()
        while not self._stop.is_set():
            t = self.link.t_sim
            if self._source == "hold":
                # no vehicle clock: advance the stamps with wall time, hold the last setpoint
                if self._last_sp is not None:
                    last_stamp += P
                    s, rate = self._last_sp
                    self.link.send_attitude(last_stamp, s.q, s.thrust)
                time.sleep(P)
                continue
            stamp = (math.floor(t / P + 1e-9) + 1) * P
            if stamp <= last_stamp + 1e-9:
                # no newer vehicle time.  Under lockstep the sim may be waiting for us while its
                # telemetry was lost (it runs only one period past our newest stamp): after
                # ``nudge_s`` of wall time, send the next tick anyway (at most ``max_lead_s`` ahead)
                if self.cfg.lockstep and time.monotonic() - last_send_wall > self.cfg.nudge_s \
                        and last_stamp + P <= t + self.cfg.max_lead_s:
                    stamp = last_stamp + P
                else:
                    self.link.wait_clock(t, 0.02)
                    continue
            if self._hold_at is not None and stamp > self._hold_at + P + 1e-9:
                time.sleep(0.002)           # lockstep: the sim waits here while the first plan is solved
                continue
            if self.cfg.lockstep and self._pending is not None and stamp >= self._pending - 1e-9:
                now = time.monotonic()
                if self._gate_block_wall is None:
                    self._gate_block_wall = now
                if now - self._gate_block_wall < self.cfg.gate_wall_s:
                    self._replan_done.wait(0.002)
                    continue
            try:
                s, rate = self._command(stamp)
            except Exception as exc:  # never let the stream die; hold what we had
                self.rec.failsafes.append(f"setpoint computation failed at t={stamp:.2f}: {exc!r}")
                if self._last_sp is None:
                    time.sleep(0.01)
                    continue
                s, rate = self._last_sp
            self.link.send_attitude(stamp, s.q, s.thrust)
            last_send_wall = time.monotonic()
            self.est.command_throttle(stamp, s.thrust)
            self._last_sp = (s, rate)
            if stamp - last_winch >= Pw - 1e-9 and not self._winch_stalled:
                self.link.send_winch_rate(rate)
                last_winch = stamp
            self.rec.setpoints.append((stamp, s.roll, s.pitch, s.yaw, s.thrust, rate))
            self.rec.setpoint_count += 1
            last_stamp = stamp
            self._last_stamp = stamp

    # ------------------------------------------------------------------ replanning
    def _replan_loop(self):
        """Replans on a fixed grid of sim time: launch k at t_k = t_first + k * replan_period_s, from the
        estimate made at or before t_k (Estimator.at), to take effect at t_k + latency_s.  Neither the
        grid nor the input depends on when this thread runs, so a fast and a slow host (or lockstep and
        real time) launch the same replans from the same estimates.  Under lockstep the setpoint
        thread holds its stamps at the next replan's t_eff from the moment the previous one is done,
        so that no tick can pass it before this thread has even woken."""
        cfg = self.cfg
        # the grid starts at the first plan's t_eff (when it starts to be flown)
        next_launch = self.rec.plans[0].t0 if self.rec.plans else self._t() + cfg.replan_period_s
        while next_launch < self._t() - 1e-9:
            next_launch += cfg.replan_period_s
        self._arm_gate(next_launch + cfg.latency_s)
        while not self._stop.is_set() and self.phase == "TRACK":
            # the clock past t_k: every estimate up to t_k is in (the link feeds them in order)
            if not self.link.wait_clock(next_launch + 1e-3, 0.05):
                continue
            if self.phase != "TRACK":
                break
            t_k = next_launch
            next_launch += cfg.replan_period_s
            est = self.est.at(t_k) or self.est.latest
            t_l = est.t
            t_eff = t_k + cfg.latency_s
            z_now, target, offset = self._plan_input(est)
            if self._t_rdv - t_eff < cfg.min_horizon_s:
                break
            if self._t() > t_eff - 1e-9:
                # woke too late for this one (a stalled host, real time): skip it, keep the grid
                self.rec.replans.append({"t_launch": t_k, "t_estimate": t_l, "t_eff": t_eff, "success": False, "accepted": False,
                                         "late": True, "status": "skipped: launched after its t_eff",
                                         "wall_s": 0.0, "t_done": self._t()})
                while next_launch + cfg.latency_s < self._t():
                    next_launch += cfg.replan_period_s
                self._arm_gate(next_launch + cfg.latency_s)
                continue
            plan = self.active_plan(t_l)
            self._gate_block_wall = None
            self._replan_done.clear()
            entry = {"t_launch": t_k, "t_estimate": t_l, "t_eff": t_eff, "target": [float(c) for c in target]}
            w0 = time.monotonic()
            try:
                z_eff = self.planner.predict(z_now, t_l, t_eff, plan)
                if cfg.command_continuity:
                    zc, _ = plan.eval(t_eff)
                    for k in ("alpha", "mu"):
                        z_eff[self.ix[k]] = zc[self.ix[k]]
                new = self.planner.solve(z_eff, t_eff, plan, self._t_rdv, target=target, tip_offset=offset,
                                         terminal_weight=cfg.terminal_weight)
                new.target = [float(c) for c in target]
                entry.update(success=bool(new.success), iterations=new.iterations, status=new.status,
                             solve_wall_s=new.solve_wall_s)
            except Exception as exc:
                new = None
                entry.update(success=False, status=f"exception: {exc!r}", solve_wall_s=time.monotonic() - w0)
            entry["wall_s"] = time.monotonic() - w0
            t_done = self._t()
            entry["t_done"] = t_done
            entry["late"] = bool(self._last_stamp >= t_eff - 1e-9)
            ok = new is not None and new.success and not entry["late"]
            entry["accepted"] = ok
            if ok:
                self._install(t_eff, new)
                self._t_rdv = new.t_end
            self.rec.replans.append(entry)
            if self._t_rdv - (next_launch + cfg.latency_s) < cfg.min_horizon_s:
                self._arm_gate(None)        # no more replans: nothing to hold for
            else:
                self._arm_gate(next_launch + cfg.latency_s)
        self._arm_gate(None)

    def _arm_gate(self, t_eff):
        """Lockstep: setpoint stamps at or past ``t_eff`` wait for the replan taking effect then
        (None: no replan pending)."""
        self._gate_block_wall = None
        self._pending = t_eff
        self._replan_done.set()

    def _plan_input(self, est):
        """(state to plan from, target for the model's tip, tip offset): the shadow model state, the
        target moved by the measured tip bias and that bias (offset-free; companion/estimator.py), when
        available.  The planner imposes the tip's terrain clearance on model tip + offset (the true
        tip), so the shifted target may lie below the model's ground; ``bias_floor_m`` (None: off)
        limits how far below the target it may go."""
        tgt = np.asarray(self.rec.target, float)
        if est.zeta_model is not None and est.tip_bias is not None and self.cfg.offset_free:
            b = np.asarray(est.tip_bias_slow if self.cfg.slow_bias and est.tip_bias_slow is not None
                           else est.tip_bias, float)
            eff = tgt - b
            if self.cfg.bias_floor_m is not None:
                eff[2] = max(eff[2], tgt[2] - self.cfg.bias_floor_m)
            return est.zeta_model, eff, tgt - eff
        return est.zeta, tgt, np.zeros(3)

    def _start_time(self):
        """Sim time of the first plan's launch: ``start_s``, or the next whole second that leaves
        ``guided_lead_s`` to enter GUIDED if the companion is ready later (a fixed instant, so that
        the flight does not depend on how long connecting took)."""
        cfg = self.cfg
        return max(cfg.start_s, float(math.ceil(self._t() + cfg.guided_lead_s + 0.1)))

    def _first_plan(self, t_start):
        """The first (cold) plan, launched from the estimate made at ``t_start``, to take effect
        ``first_latency_s`` later (steady flight until then: the straight prediction).  A late or
        failed attempt is retried from the newest estimate with a budget sized by that attempt."""
        cfg = self.cfg
        L = cfg.first_latency_s
        warm = None      # the first plan is always a cold solve (the warm solver is cut at the in-flight limit)
        for attempt in range(8):
            est = (self.est.at(t_start) if attempt == 0 else None) or self.est.latest
            t_l = t_start if attempt == 0 else est.t
            t_eff = t_l + L
            z_now, target, offset = self._plan_input(est)
            z_eff = straight_prediction(z_now, t_eff - est.t, self.ix)
            w0 = time.monotonic()
            plan = self.planner.solve(z_eff, t_eff, warm, None, target=target, tip_offset=offset,
                                      terminal_weight=cfg.terminal_weight)
            plan.target = [float(c) for c in target]
            wall = time.monotonic() - w0
            t_done = self._t()
            self.rec.replans.append({"t_launch": t_l, "t_eff": t_eff, "success": bool(plan.success),
                                     "iterations": plan.iterations, "status": plan.status,
                                     "solve_wall_s": plan.solve_wall_s, "wall_s": wall, "t_done": t_done,
                                     "late": t_done > t_eff - 0.2, "accepted": False, "first": True})
            if plan.success and t_done <= t_eff - 0.2:
                self.rec.replans[-1]["accepted"] = True
                return t_eff, plan
            # late (or cut short): cold again, with a budget sized by the sim time this attempt took
            rate = max(0.1, (t_done - t_l) / max(wall, 1e-3))
            L = min(max(L, 1.5 * rate * wall + 0.5), 60.0)
            self._hold_at = None            # lockstep: let the sim fly on steadily meanwhile
            if self._stop.is_set():
                break
        return None, None

    # ------------------------------------------------------------------ the flight
    def run(self):
        cfg = self.cfg
        wall0 = time.monotonic()
        try:
            self._run(wall0)
        except CommandRefused as exc:
            self.rec.exit_reason = f"vehicle refused a command: {exc}"
            self.rec.exit_code = 3
            self.log(f"companion: {self.rec.exit_reason}; commanding LOITER and exiting")
            self._safe_loiter()
        except KeyboardInterrupt:
            self.rec.exit_reason = "interrupted"
            self.rec.exit_code = 130
            self._safe_loiter()
        except Exception as exc:
            self.rec.exit_reason = f"companion error: {exc!r}"
            self.rec.exit_code = 1
            self._safe_loiter()
            raise
        finally:
            self._stop.set()
            for th in self._threads:
                # the replan thread may be inside a solve (bounded by the solver's wall-time limit)
                th.join(timeout=10.0 if th.name == "replan" else 2.0)
            if self.rec.guided_t0 is not None and self.rec.guided_t1 is None:
                self.rec.guided_t1 = self.link.t_sim
            self.rec.statustexts = list(self.link.statustexts)
        return self.rec

    def _safe_loiter(self):
        try:
            if self.link.mode() != MODES["LOITER"]:
                self.link.set_mode("LOITER", retries=2, timeout_s=1.0)
        except Exception as exc:
            self.rec.failsafes.append(f"LOITER command failed: {exc}")

    def _start(self, target, name):
        th = threading.Thread(target=target, name=name, daemon=True)
        th.start()
        self._threads.append(th)

    def _run(self, wall0):
        cfg, link, ix = self.cfg, self.link, self.ix
        self._set_phase("INIT")
        t_end = time.monotonic() + cfg.estimate_timeout_s
        while True:
            e = self.est.latest
            if e is not None and e.valid:
                break
            if time.monotonic() > t_end:
                raise CommandRefused("no complete telemetry (aircraft position, attitude, winch, payload) "
                                     f"within {cfg.estimate_timeout_s:g} s")
            time.sleep(0.02)
        if cfg.lockstep:
            # let the sim wait longer for a replan than its default 1 s wall grace
            try:
                link.param_set("LS_GRACE", cfg.lockstep_grace_s)
                self.rec.vehicle_params["LS_GRACE"] = cfg.lockstep_grace_s
                self.cfg.gate_wall_s = max(self.cfg.gate_wall_s, cfg.lockstep_grace_s - 0.5)
            except CommandRefused as exc:
                self.rec.failsafes.append(f"could not raise the lockstep grace: {exc}")
            # the sim may run one setpoint period past the newest stamp (not the default 50 ms): every
            # tick is streamed, each setpoint is applied within a tick of its stamp, as in real time
            try:
                link.param_set("LS_PERIOD", 1.0 / cfg.setpoint_hz)
                self.rec.vehicle_params["LS_PERIOD"] = 1.0 / cfg.setpoint_hz
            except CommandRefused as exc:
                self.rec.failsafes.append(f"could not set the lockstep period: {exc}")
        self._set_phase("PLAN")
        # the same start in real time and under lockstep: GUIDED with a steady-flight setpoint at
        # t_start - guided_lead_s, the first plan launched from the estimate made at t_start and flown
        # from its t_eff on (steady flight until then); under lockstep the sim waits at t_start
        # while it is solved
        t_start = self._start_time()
        self._steady = self._steady_setpoint()
        self._source = "steady"
        while link.t_sim < t_start - cfg.guided_lead_s:
            link.wait_clock(t_start - cfg.guided_lead_s, 0.05)
            if self._stop.is_set():
                return
        if cfg.lockstep:
            self._hold_at = t_start
        self._start(self._setpoint_loop, "setpoints")
        self._enter_guided()
        while not link.wait_clock(t_start + 1e-3, 0.05):
            if time.monotonic() - wall0 > cfg.max_wall_s or self._stop.is_set():
                raise CommandRefused(f"the vehicle clock did not reach t = {t_start:g} s")
            if self._hold_at is not None and self._hold_at < t_start + 1.0:
                # telemetry comes late (latency in sim time): the sim must run a little past t_start
                # before we see t_start; let it, one tick at a time
                self._hold_at += 1.0 / cfg.setpoint_hz
        t_eff, plan = self._first_plan(t_start)
        if plan is None:
            self.rec.exit_reason = "no plan: the first solve failed"
            self.rec.exit_code = 1
            self._hold_at = None
            self._safe_loiter()
            return
        self._install(t_eff, plan)
        self._t_rdv = plan.t_end
        self.rec.t_rendezvous_planned = plan.t_end
        self._check_pitch_limits(plan)
        self._plan_from = t_eff             # the setpoint source turns to the plan at t_eff
        self._hold_at = None
        self._set_phase("TRACK")
        if not cfg.open_loop:
            self._start(self._replan_loop, "replan")
        guided_seen_wall = None
        last_progress = 0.0
        dmin = (math.inf, None)
        if cfg.lockstep:
            # the first plan held the sim: the silence until now was ours, not a lost link
            self._hold_seen_wall = time.monotonic()
        while True:
            now = time.monotonic()
            if now - wall0 > cfg.max_wall_s:
                self.rec.exit_reason = f"wall-clock limit {cfg.max_wall_s:g} s"
                self._safe_loiter()
                break
            # under lockstep the sim sends nothing while we hold it for a replan: that is not a loss
            holding = cfg.lockstep and self._pending is not None and self._gate_block_wall is not None
            if holding:
                self._hold_seen_wall = now
            quiet_since = max(link.last_rx_wall or 0.0, self._hold_seen_wall or 0.0)
            if link.last_rx_wall is not None and now - quiet_since > cfg.telemetry_timeout_s:
                self._telemetry_lost()
                break
            if link.restart_seen is not None:
                self._vehicle_restarted()
                break
            t = link.t_sim
            e = self.est.latest
            self._check_faults(e)
            if e is not None:
                d = float(np.linalg.norm(e.tip - np.asarray(self.rec.target)))
                if d < dmin[0]:
                    dmin = (d, e.t)
                if not self.rec.estimates or e.t - self.rec.estimates[-1][0] >= 0.1:
                    b = e.tip_bias if e.tip_bias is not None else np.full(3, np.nan)
                    self.rec.estimates.append((e.t, e.zeta.copy(), e.tip.copy(), e.nodes[:, 1].copy(), b.copy()))
            mode = link.mode()
            hb = link.heartbeats.get(link.vsys)
            # only a heartbeat sent after GUIDED was accepted counts (on a lossy link the newest one
            # received may be older; under lockstep the held sim sends none for seconds)
            fresh = hb is not None and hb[0] > self.rec.guided_wall[0]
            if mode == MODES["GUIDED"]:
                guided_seen_wall = now
            elif fresh and (guided_seen_wall is not None or (now - self.rec.guided_wall[0] > 3.0)):
                # the vehicle left GUIDED by itself (its failsafe) or never entered it
                msg = "; ".join(txt for _, _, txt in link.statustexts[-3:])
                self.rec.failsafes.append(f"vehicle left GUIDED (mode {link.mode_name()}) at t={t:.2f}: {msg}")
                self.rec.exit_reason = f"vehicle left GUIDED: {msg or link.mode_name()}"
                self.rec.exit_code = 1
                break
            if self.phase == "TRACK" and e is not None and self._pullout_floor_breached(e):
                self._t_rdv = min(self._t_rdv, t)           # abandon the rendezvous: recover now
            if self.phase == "TRACK" and t >= self._t_rdv:
                if self._abort is not None:
                    self.log(f"companion: rendezvous abandoned ({self._abort}): exit pull-up, then LOITER")
                self._exit_state = self.active_plan(t).eval(t)[0]
                self._exit_t0 = t
                self._source = "exit"
                self._set_phase("EXIT")
            if self.phase == "EXIT" and t >= self._exit_t0 + cfg.exit_duration_s:
                self._source = "hold"
                self._stop.set()
                link.set_mode("LOITER")
                link.wait_mode(MODES["LOITER"], 3.0)
                self.rec.guided_t1 = link.t_sim
                self._set_phase("LOITER")
                if self._abort is None:
                    self.rec.exit_reason = "completed"
                    self.rec.exit_code = 0
                else:
                    self.rec.exit_reason = f"aborted: {self._abort}"
                    self.rec.exit_code = 1
                break
            refused = [r for r in link.winch_refusals(self.rec.guided_wall[0]) if r != mavlink.MAV_RESULT_FAILED]
            if refused:
                raise CommandRefused(f"MAV_CMD_DO_WINCH rate control (result {refused[-1]})")
            if cfg.progress and now - last_progress > 2.0:
                last_progress = now
                dd = float("nan") if e is None else float(np.linalg.norm(e.tip - np.asarray(self.rec.target)))
                inflight = [r for r in self.rec.replans if not r.get("first")]     # as the final summary counts
                acc = sum(1 for r in inflight if r.get("accepted"))
                self.log(f"[t={t:7.2f} s] {self.phase:5s} mode {link.mode_name():6s} tip-target {dd:8.1f} m  "
                         f"replans {acc}/{len(inflight)}  to rendezvous {self._t_rdv - t:6.1f} s")
            time.sleep(0.01)
        self.rec.closest_est = {"distance_m": dmin[0], "t_s": dmin[1]}

    def _check_pitch_limits(self, plan):
        """The vehicle clips GUIDED pitch setpoints to its LIM_PITCH_MIN/MAX (ArduPlane's +-20 deg by
        default), narrower than the planner's pitch envelope.  If the plan needs more, widen the vehicle's limits to the plan's range plus
        ``pitch_margin_deg`` (``adapt_pitch_limits``) — recorded in the report — or warn."""
        ix = self.ix
        pitches = []
        for z, u in zip(plan.Z[::5], plan.U[::5]):
            s = sp.setpoint_from_model(z[ix["V"]], z[ix["gamma"]], z[ix["chi"]], z[ix["alpha"]], z[ix["mu"]],
                                       u[1], self.wind)
            pitches.append(math.degrees(s.pitch))
        lo, hi = min(pitches), max(pitches)
        self.rec.plan_pitch_range_deg = [lo, hi]
        vmin = self.link.param_get("LIM_PITCH_MIN", timeout_s=0.3, retries=1)
        vmax = self.link.param_get("LIM_PITCH_MAX", timeout_s=0.3, retries=1) if vmin is not None else None
        if vmin is None or vmax is None:
            return
        m = self.cfg.pitch_margin_deg
        # replans may use all of the planner's pitch envelope (planner.pitch_min/max_deg), not only
        # this plan's range; the margin covers the inner loop's overshoot and the wind
        pl = self.s.planner
        want_min = min(vmin, max(-85.0, min(lo, pl.pitch_min_deg) - m))
        want_max = max(vmax, min(85.0, max(hi, pl.pitch_max_deg) + m))
        if want_min < vmin or want_max > vmax:
            msg = (f"the plan pitches {lo:.1f}..{hi:.1f} deg, beyond the vehicle's LIM_PITCH "
                   f"{vmin:g}..{vmax:g} deg")
            if self.cfg.adapt_pitch_limits:
                try:
                    self.link.param_set("LIM_PITCH_MIN", want_min)
                    self.link.param_set("LIM_PITCH_MAX", want_max)
                    self.rec.vehicle_params.update(LIM_PITCH_MIN=[vmin, want_min], LIM_PITCH_MAX=[vmax, want_max])
                    self.log(f"companion: {msg}: widened to {want_min:.0f}..{want_max:.0f} deg")
                except CommandRefused as exc:
                    self.rec.failsafes.append(f"{msg}; could not widen them: {exc}")
            else:
                self.rec.failsafes.append(msg)

    def _pullout_floor_breached(self, e):
        """True if the aircraft, diving, is lower than it needs to pull out.

        The vehicle pitches up at about ``pullout_rate_dps`` (measured in the sim: -62 deg to level
        in ~4.3 s, ~14 deg/s, while the speed grows from 75 to 103 m/s; 12 deg/s assumed), so from flight-path angle gamma < 0 at speed V a pull-out to level loses
        V/q (1 - cos gamma) plus V sin|gamma| over the response delay; the aircraft keeps
        ``aircraft.clearance_m``/2 on top.  The planner ends its plans recoverable (gamma(tf) >=
        planner.gamma_final_min_deg and a pull-out height), but a late or failed replan can leave the
        aircraft steeper than planned, so the companion still guards it: a breach ends the manoeuvre at
        once (recorded as a failsafe)."""
        ix = self.ix
        z = e.zeta
        gam = z[ix["gamma"]]
        if gam >= 0 or self._terrain is None:
            return False
        V = z[ix["V"]]
        q = math.radians(self.cfg.pullout_rate_dps)
        need = V / q * (1 - math.cos(gam)) + V * math.sin(-gam) * self.cfg.pullout_delay_s \
            + 0.5 * self.ac.clearance_m
        h = z[ix["z"]] - float(self._terrain(z[ix["x"]], z[ix["y"]]))
        if h < need:
            self.rec.failsafes.append(f"pull-out floor at t={e.t:.2f}: aircraft {h:.0f} m above terrain, "
                                      f"diving at {math.degrees(gam):.0f} deg, {V:.0f} m/s, needs {need:.0f} m: "
                                      f"rendezvous abandoned {self._t_rdv - e.t:.2f} s early")
            return True
        return False

    def _enter_guided(self):
        self.link.set_mode("GUIDED")
        self.rec.guided_t0 = self.link.t_sim
        self.rec.guided_wall = (time.monotonic(), None)

    def _steady_setpoint(self):
        """Level, wings-level flight at the trim's speed, heading and angle of attack and the trim
        throttle (the model's equilibrium, the state the sim starts in; without one, the current
        estimate's): the same setpoint whenever the companion got ready."""
        ix = self.ix
        eq = getattr(self.planner, "eq", None)
        z = np.asarray(eq.zeta, float) if eq is not None and getattr(eq, "zeta", None) is not None \
            else self.est.latest.zeta
        eta = getattr(self.planner, "trim_eta", None)
        eta = 0.4 if eta is None else eta
        s = sp.setpoint_from_model(z[ix["V"]], 0.0, z[ix["chi"]], z[ix["alpha"]], 0.0, eta, self.wind,
                                   (self.ac.eta_min, self.ac.eta_max))
        return s, 0.0

    def _telemetry_lost(self):
        cfg = self.cfg
        self._fault(f"telemetry lost for > {cfg.telemetry_timeout_s:g} s (wall) at t={self._t():.2f}: vehicle lost",
                    )
        self._source = "hold"
        time.sleep(cfg.hold_s)
        self._stop.set()
        self.rec.exit_reason = "telemetry lost"
        self.rec.exit_code = 1
        if self.link.restart_seen is not None:
            self._vehicle_restarted(after_loss=True)
            return
        self._safe_loiter()
        if self.link.restart_seen is not None:
            self._vehicle_restarted(after_loss=True)

    def _vehicle_restarted(self, after_loss=False):
        """The vehicle's clock went back (a restarted sim): that vehicle is not the one this flight
        set up (mode, limits, cable state), so nothing more is commanded to it; streams stop, exit."""
        w, _, t_old, t_new = self.link.restart_seen
        if not any("vehicle restarted" in f for f in self.rec.failsafes):
            self._fault(f"vehicle restarted: its clock went back from {t_old:.2f} s to {t_new:.2f} s", wall=w)
        self._source = "hold"
        self._stop.set()
        why = f"vehicle restarted (clock {t_old:.2f} -> {t_new:.2f} s)"
        self.rec.exit_reason = f"telemetry lost; {why}" if after_loss else why
        self.rec.exit_code = 1


# ---------------------------------------------------------------------- the real planner, adapted
class PlannerBackend:
    """companion.planner.Planner behind the ``solve``/``predict`` interface :class:`Flight` uses.

    The planner's plans run on their own clock (0..T from their start, ``t_now`` = time since the
    warm plan's start, tf bounds shrinking with the accumulated offset); here they are tabulated
    on absolute sim time, densely (``dt_table_s``) with the interpolation the collocation implies
    (Hermite cubic states, quadratic controls: companion/planner/result.py)."""

    def __init__(self, scenario, nodes=None, solver=None, dt_table_s=0.02, planner=None, cold_wall_s=6.0,
                 warm_wall_s=0.75, warm_max_iter=None):
        if planner is None:
            from .planner.planner import Planner
            # IPOPT wall-time limits: the cold (first) solve may take seconds; an in-flight warm
            # re-solve longer than the latency budget is useless (and under lockstep would hold the sim
            # past its grace), so it is cut and the last good plan flies on
            planner = Planner(scenario, N=nodes, solver=solver, progress=None,
                              ipopt_options={"max_wall_time": float(cold_wall_s)})
            if getattr(planner, "solver_name", "ipopt") == "ipopt" and hasattr(planner, "extra_opts"):
                planner.extra_opts["max_wall_time"] = float(warm_wall_s)
                # measured on in-flight re-solves: an adaptive barrier from mu = 1e-3 converges in
                # 3-5 iterations where the planner's monotone 1e-5 takes 8-10
                planner.extra_opts.update(mu_init=1e-3, mu_strategy="adaptive")
                if warm_max_iter is not None:
                    planner.extra_opts["max_iter"] = int(warm_max_iter)
                planner._solver("warm")     # built now with the warm limit (not in flight)
        self.pl = planner
        self.model = planner.model
        self.eq = planner.eq
        self.trim_eta = float(planner.eq.u[1])
        self.dt = float(dt_table_s)
        self.build_time_s = getattr(planner, "build_time_s", float("nan"))

    def tabulate(self, plan, t0):
        from .planner.result import control_at, state_at
        K = max(50, int(math.ceil(plan.T / self.dt)) + 1)
        tt = np.linspace(0.0, plan.T, K)
        Z = state_at(self.model, plan, tt)
        U = control_at(plan, tt)
        return PlanTable(t0 + tt, np.asarray(Z), np.asarray(U), bool(plan.success), float(plan.solve_time_s),
                         int(plan.iterations), str(plan.status), float(plan.cost), plan)

    def clip_to_envelope(self, zeta0):
        """The initial state moved just inside the planner's state bounds.  The flown aircraft can
        overshoot them (e.g. V past speed_max at the end of a dive); a fixed initial state outside a
        bound makes the NLP infeasible (observed: every late replan hitting its iteration limit)."""
        z = np.array(zeta0, float)
        ix, ac, wi = self.model.index, self.pl.scenario.aircraft, self.pl.scenario.winch
        d = math.radians
        for k, lo, hi, m in (("V", ac.speed_min_mps, ac.speed_max_mps, 0.5),
                             ("alpha", d(ac.alpha_min_deg), d(ac.alpha_max_deg), d(0.2)),
                             ("mu", -d(ac.mu_max_deg), d(ac.mu_max_deg), d(0.5)),
                             ("l1", wi.length_min_m, wi.length_max_m, 0.5),
                             ("l1dot", -wi.rate_max_mps, wi.rate_max_mps, 0.1)):
            z[ix[k]] = min(max(z[ix[k]], lo + m), hi - m)
        return z

    def solve(self, zeta0, t0, warm, t_end, target=None, tip_offset=None, terminal_weight=None):
        tgt = None if target is None else [float(c) for c in target]
        off = None if tip_offset is None else [float(c) for c in tip_offset]
        zeta0 = self.clip_to_envelope(zeta0)
        if warm is None or warm.raw is None:
            plan = self.pl.solve(np.asarray(zeta0, float), target=tgt, tip_offset=off, terminal_weight=terminal_weight)
        else:
            plan = self.pl.solve(np.asarray(zeta0, float), warm=warm.raw, t_now=float(t0 - warm.t0), target=tgt,
                                 tip_offset=off, terminal_weight=terminal_weight)
        return self.tabulate(plan, t0)

    def predict(self, zeta, t_from, t_to, plan, dt=0.05):
        """zeta at t_to: RK4 of the model's f from (zeta, t_from) with the plan's controls."""
        f = self.model.f
        z = np.asarray(zeta, float).copy()
        n = max(1, int(math.ceil((t_to - t_from) / dt)))
        h = (t_to - t_from) / n
        t = t_from

        def F(z, t):
            return np.asarray(f(z, plan.eval(t)[1])).ravel()
        for _ in range(n):
            k1 = F(z, t)
            k2 = F(z + 0.5 * h * k1, t + 0.5 * h)
            k3 = F(z + 0.5 * h * k2, t + 0.5 * h)
            k4 = F(z + h * k3, t + h)
            z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
        return z
