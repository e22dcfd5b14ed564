"""Deterministic lockstep (issue 12 item 5): the same scenario and seed flown twice under
``--lockstep`` is the same flight — the same setpoints, the same replans (launch times, iteration
counts, decisions) and misses within 1 cm — even with the host's CPU loaded during one of the runs.

What makes it so (docs/flight.md "Threads and timing"): the sim holds lockstep setpoints (and the
winch command and the GUIDED entry they carry) to their stamps, the first one sent with the GUIDED
request, not when due (a receive thread behind the real-time sim sent it late); every setpoint tick
is computed from the estimate at a fixed sim-time lag (the latency counted from the smallest TIMESYNC
answer, burst requests only on messages handled without a receive backlog, companion/latency.py)
once every estimate up to it is in; the telemetry is re-phased while the sim waits at the first
setpoint, once the hold's last tick is out, and the estimator (its attitude, winch and payload
messages too) and the wind estimate restart there (what they had came on the connection's phases);
the steady tow before the plan is the equilibrium's, and flies the estimated wind only of estimates
*made* after the re-phasing's sim time (not those a latency prediction carried past it); replans
launch on a sim-time grid, are decided by iteration limits, and the rendezvous and the exit are
switched at ticks.  The paper scenario with a 2 s exit, started at 7 s: the idle run is the session's
``short_flight`` (tests/conftest.py, also the latency test's latency-free flight), flown again here
with two busy loops beside it.  Below it, the parts on their own."""
import dataclasses
import time

import numpy as np
import pytest

from flight_harness import fly_lockstep as _fly


@pytest.mark.timeout(1500)
def test_lockstep_flight_is_repeatable_under_load(short_flight, tmp_path):
    # start_s 7 s: a companion that connects on a loaded host in time for it (the scenario's 3 s is
    # missed there, and a start moved by a slow connection is a different flight, recorded as such)
    scn, *a = short_flight       # flight_harness.SHORT_FLIGHT_START_S = 7 s
    # the verdict is not asked for: with the 2 s exit the cable still hangs low in LOITER and the sim
    # may see the payload strike after the flight (main d01c60e: at t = 41 s); the flight completes
    t1 = time.monotonic()
    b = _fly(scn, tmp_path / "loaded", load=2, expect_met=False)
    t2 = time.monotonic()
    (ra, ca, spa), (rb, cb, spb) = a, b
    seq = [[(r["t_launch"], r.get("iterations"), r["accepted"]) for r in c["replans"]] for c in (ca, cb)]
    print(f"misses {ra['miss_m']:.6f} / {rb['miss_m']:.6f} m; replans {len(seq[0])} / {len(seq[1])}; "
          f"wall {ra['wall_time_s']:.0f} s idle, {t2 - t1:.0f} s loaded; nudged {ca['ticks_nudged']} / {cb['ticks_nudged']}")
    assert ca["exit_reason"] == cb["exit_reason"] == "completed", (ca["failsafes"], cb["failsafes"])
    # the start and the lag (a host too slow for the start moves it, or inflates every TIMESYNC
    # answer: recorded, another flight)
    assert ca["t_start_s"] == cb["t_start_s"], (ca["failsafes"], cb["failsafes"])
    assert ca["latency"]["lag_s"] == cb["latency"]["lag_s"], (ca["latency"], cb["latency"])
    assert ca["ticks_nudged"] == cb["ticks_nudged"] == 0
    assert abs(ra["miss_m"] - rb["miss_m"]) <= 0.01
    assert seq[0] == seq[1]
    # the very same setpoints, tick by tick, over the whole flight
    n = min(len(spa), len(spb))
    assert n > 1000
    assert np.array_equal(spa[:n, 0], spb[:n, 0])
    assert np.abs(spa[:n] - spb[:n]).max() < 1e-9


# ---------------------------------------------------------------- the parts, on their own (fast)

class _EqPlanner:
    """What SteadyTow.at_trim reads of a planner: the equilibrium and its throttle."""
    class eq:
        zeta = None
    trim_eta = 0.42


def _est_with_wind(wind, ix):
    from companion.estimator import Estimate
    z = np.zeros(18)
    z[ix["V"]], z[ix["chi"]], z[ix["alpha"]] = 49.0, 0.3, 0.02
    return Estimate(t=1.0, zeta=z, tip=np.zeros(3), nodes=None, beta=0.0, tension_N=0.0, stretch_m=0.0,
                    wind=np.asarray(wind, float))


def test_steady_tow_before_the_plan_does_not_depend_on_the_wind_estimate_of_the_moment():
    """The steady-tow setpoint is chosen before GUIDED, from the estimate of that (wall-time) moment:
    with an equilibrium it is the equilibrium's attitude about the scenario's wind, whatever the wind
    estimate then (the estimate before the telemetry is re-phased depends on when the companion
    connected: issue 12 item 5)."""
    from companion import setpoints as sp
    from companion.estimator import state_index
    from companion.flight.laws import Airframe, SteadyTow
    from towcable.params import load_scenario
    scn = load_scenario("params/scenarios/paper.toml")
    ix = state_index(2)
    af = Airframe(scn, ix)
    pl = _EqPlanner()
    pl.eq.zeta = _est_with_wind((0, 0, 0), ix).zeta
    a = SteadyTow.at_trim(af, pl, _est_with_wind((0.3, -0.2, 0.0), ix)).update(3.0, None)[0]
    b = SteadyTow.at_trim(af, pl, _est_with_wind((-1.1, 0.4, 0.0), ix)).update(3.0, None)[0]
    ref = sp.setpoint_from_model(49.0, 0.0, 0.3, 0.02, 0.0, 0.42, scn.wind.velocity_mps, af.eta_range)
    for s in (a, b):
        assert (s.roll, s.pitch, s.yaw, s.thrust) == (ref.roll, ref.pitch, ref.yaw, ref.thrust)
    # the wind does change the attitude (what made the two flights differ before)
    other = sp.setpoint_from_model(49.0, 0.0, 0.3, 0.02, 0.0, 0.42, (0.3, -0.2, 0.0), af.eta_range)
    assert abs(other.yaw - ref.yaw) > 1e-6
    # from the re-phasing on (``wind_from_s``) each tick flies in its estimate's wind (a crosswind's crab)
    law = SteadyTow.at_trim(af, pl, None, wind_from_s=2.0)
    early, late = _est_with_wind((0.3, -0.2, 0.0), ix), _est_with_wind((0.3, -0.2, 0.0), ix)
    early = dataclasses.replace(early, t=1.9)
    late = dataclasses.replace(late, t=2.1)
    assert law.update(2.0, early)[0].yaw == ref.yaw
    assert law.update(2.2, late)[0].yaw == pytest.approx(other.yaw, abs=1e-12)
    # an estimate made before the re-phasing and predicted to a tick after it (latency compensation,
    # prediction.py: t = the tick) is still one of before: the scenario's wind (two lockstep runs
    # differed by 1e-7 rad in three ticks after the re-phasing: the pre-restart wind estimates)
    predicted = dataclasses.replace(early, t=2.1, extra={"predicted_s": 0.2})
    assert law.update(2.1, predicted)[0].yaw == ref.yaw


def test_rephasing_the_telemetry_restarts_the_wind_estimate(monkeypatch):
    """Under lockstep the telemetry is re-phased while the sim waits at the first setpoint
    (vehicle_setup.py): the estimator and its wind estimate (companion/wind.py) both start afresh
    there, the wind estimate from its prior, ignoring what a latency still delivers from before."""
    from companion.flight import vehicle_setup
    from companion.wind import WindEstimator
    wind = WindEstimator(prior=(0.5, 0.0, 0.0))
    wind.set_attitude(2.0, 0.0, 0.05, 0.0)
    wind.set_airspeed(2.0, 50.0)
    wind.update_air_data(2.0, (52.0, 1.0, 0.0))
    assert wind.samples == 1 and wind.latest.wind[0] != 0.5

    class Est:
        wind_source = wind
        restarted = None

        def restart(self, after_t=None):
            self.restarted = after_t

    class Link:
        t_sim, last_rx_wall = 2.6, time.monotonic() - 1.0

    class Rec:
        vehicle_params = {}
        failsafe = print
    monkeypatch.setattr(vehicle_setup, "telemetry_rates", lambda *a, **k: None)
    est = Est()
    assert vehicle_setup.rephase_telemetry(Link(), est, 2.5, Rec(), timeout_s=1.0, held_to=2.58)
    assert est.restarted == 2.58
    assert wind.samples == 0 and wind.latest.wind == (0.5, 0.0, 0.0) and wind.wind_at(2.7)[0] == 0.5


def test_rephasing_waits_for_the_last_tick_the_hold_lets_go(monkeypatch):
    """The telemetry is re-phased at the instant the sim is held at, which is a sim time only once the
    last tick the first-setpoint hold admits has been sent (the sim then runs one period past it):
    before that, a quiet link (a starved setpoint thread) is not a held sim (issue 12 item 5)."""
    from companion.flight import vehicle_setup
    asked = []
    monkeypatch.setattr(vehicle_setup, "telemetry_rates", lambda *a, **k: asked.append(k))

    class Est:
        wind_source = None
        restarted = None

        def restart(self, after_t=None):
            self.restarted = after_t

    class Link:
        t_sim, last_rx_wall = 2.52, time.monotonic() - 1.0

    class Rec:
        vehicle_params = {}
        failsafes = []

        def failsafe(self, text):
            self.failsafes.append(text)
    est, rec = Est(), Rec()
    sent = [(2.5, time.monotonic() - 1.0)]          # tick 2.5 only: 2.52 not yet sent
    assert not vehicle_setup.rephase_telemetry(Link(), est, 2.5, rec, 2.54, timeout_s=0.5,
                                               last_tick=(2.52, lambda: sent[-1]))
    assert est.restarted is None and not asked and "not re-phased" in rec.failsafes[-1]
    sent.append((2.52, time.monotonic()))         # sent now: quiet for QUIET_S from now on
    w0 = time.monotonic()
    assert vehicle_setup.rephase_telemetry(Link(), est, 2.5, rec, 2.54, timeout_s=2.0, ack=False,
                                           last_tick=(2.52, lambda: sent[-1]))
    assert time.monotonic() - w0 >= vehicle_setup.QUIET_S
    assert est.restarted == 2.54 and asked == [{"ack": False}]


def test_lockstep_first_setpoint_is_sent_with_the_guided_request_not_when_due():
    """Before GUIDED the sim runs in real time; a companion whose receive thread is behind it (a loaded
    host) saw t_g - estimate_lag_s only after the sim had passed t_g, so the first setpoint, sent when
    due, arrived late and the vehicle entered GUIDED on its arrival (issue 12 item 5: "GUIDED asked for
    late").  Under lockstep it is sent at once (``start(first_t, early=True)``: the vehicle holds it and
    the GUIDED entry to its stamp); the next tick still waits until it is due."""
    import threading
    from types import SimpleNamespace

    from companion.flight.laws import SetpointLaw
    from companion.flight.streamer import Streamer

    class Law(SetpointLaw):
        def update(self, t, est):
            return SimpleNamespace(q=(1.0, 0.0, 0.0, 0.0), thrust=0.4, roll=0.0, pitch=0.0, yaw=0.0), 0.0

    class Link:
        t_sim = 5.0                               # the telemetry 1.5 s before t_g

        def __init__(self):
            self.sent = []
            self.sent_any = threading.Event()

        def wait_clock(self, after, timeout):
            time.sleep(min(timeout, 0.01))
            return self.t_sim > after

        def send_attitude(self, t, q, thrust):
            self.sent.append(round(t, 6))
            self.sent_any.set()

        def send_winch_rate(self, rate):
            pass

    class Est:
        latest = None

        def at(self, t):
            return None

        def command_throttle(self, t, eta):
            pass

    class Schedule:
        def admit(self, stamp, period_s):
            return True

        def wait(self, s):
            time.sleep(s)

    rec = SimpleNamespace(setpoints=[], setpoint_count=0, failsafe=print)
    # nudge_s short: the sim is not waiting for us before the first tick (GUIDED), no tick is nudged
    # there (the second tick went out 0.25 s after the early first one: "nudged 3" in a loaded run)
    cfg = SimpleNamespace(setpoint_hz=50.0, winch_hz=5.0, estimate_lag_s=0.04, nudge_s=0.01, max_lead_s=2.0)
    for early, first in ((True, [6.5]), (False, [])):
        link = Link()
        st = Streamer(link, Est(), Schedule(), rec, cfg, lockstep=True)
        st.use(Law())
        st.start(first_t=6.5, early=early)
        link.sent_any.wait(1.0)
        time.sleep(0.1)
        st.stop()
        st._thread.join(2.0)
        assert link.sent == first and st.nudges == 0


def test_lockstep_warm_solves_have_no_wall_time_limit(monkeypatch):
    """Under lockstep the sim waits for the plans: the warm solver (the first plan warm from the
    prepared one, the replans) is cut by its iteration limit alone.  A wall-time limit of LS_GRACE - 1 s
    cut the first plan's warm solve on a host at load ~50 (7.8 s at load ~30): its cold fallback took
    43 iterations to the warm one's 26, another flight (issue 12 item 5).  In real time the limit
    stays (80 % of the latency budget)."""
    from companion.planner import backend
    from towcable.params import load_scenario
    scn = load_scenario("params/scenarios/paper.toml")
    built = []

    class Planner:
        solver_name = "ipopt"

        def __init__(self):
            self.extra_opts = {}

        def _solver(self, kind):
            built.append(dict(self.extra_opts))

    def init(self, scenario, nodes=None, cold_wall_s=6.0, warm_wall_s=0.75, warm_max_iter=None, replan_nodes=None):
        backend.PlannerBackend._warm_limits(Planner(), warm_wall_s, warm_max_iter)

    monkeypatch.setattr(backend.PlannerBackend, "__init__", init)
    monkeypatch.setattr(backend.PlannerBackend, "prepare", lambda self, settings: None)
    backend.PlannerBackend.for_flight(scn, scn.companion, lockstep=True)
    backend.PlannerBackend.for_flight(scn, scn.companion, lockstep=False)
    lock, real = built
    assert "max_wall_time" not in lock and lock["max_iter"] == scn.companion.warm_max_iter
    assert real["max_wall_time"] == pytest.approx(0.8 * scn.companion.latency_s)
