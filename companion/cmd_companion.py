"""``towcable companion [SCENARIO] --connect URL``: fly the planned rendezvous over MAVLink.

Connects (pymavlink URL, default udpout:127.0.0.1:14540), waits for the vehicle (sysid 1) and the
payload tracker (sysid 2), sets the telemetry rates it needs, builds the planner, estimates the
state, plans, switches to GUIDED and flies (companion/flight/).  The flight's settings are the
scenario's ``[companion]`` section (towcable/params.py ``Companion``); ``--latency`` and
``--replan-period`` override two of them.  Writes companion.json, plans.npz and flown.npz to
``--out`` however the flight ends: flown, aborted, Ctrl-C (SIGINT) or SIGTERM (the vehicle is
commanded to LOITER first; exit reason ``aborted: interrupted (SIGINT)`` / ``aborted: stopped by
SIGTERM``).  ``--fly-dir DIR`` (set by ``towcable fly``): if the parent ``fly`` dies (its SIGKILL
reaches the companion as SIGTERM, PR_SET_PDEATHSIG), the companion also writes ``DIR/report.json``
from what exists (companion/report.py ``flight_report``) after the sim has exited.
Exit codes: 0 flown to the end, 1 the flight ended early (aborted, a failsafe, no plan, a refused
command, interrupted), 2 a user mistake (bad scenario, nobody at the URL), 3 an internal error.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path

from towcable.errors import UserError

from . import cli_types as ct

HELP = "fly the planned rendezvous on a MAVLink vehicle (the sim or a real one)"
SIM_EXIT_WAIT_S = 5.0        # a dead fly's sim: how long to wait for it to close its logs


def add_arguments(ap):
    ap.add_argument("scenario", nargs="?", default=None, type=ct.text("scenario"),
                    help="scenario TOML (default: the paper scenario)")
    ap.add_argument("--connect", default="udpout:127.0.0.1:14540", metavar="URL", type=ct.mavlink_url(),
                    help="pymavlink connection URL of the vehicle (default udpout:127.0.0.1:14540)")
    ap.add_argument("--out", default=None, metavar="DIR", type=ct.text("DIR"),
                    help="write companion.json, plans.npz, flown.npz here")
    ap.add_argument("--fly-dir", default=None, metavar="DIR", type=ct.text("DIR"),
                    help="(set by towcable fly) the flight's folder: report.json is written there if fly dies")
    ap.add_argument("--open-loop", action="store_true", help="fly the first plan without replanning (the paper's way)")
    ap.add_argument("--lockstep", action="store_true",
                    help="the sim runs --lockstep: hold setpoint stamps at a pending replan's effect time")
    ap.add_argument("--connect-timeout", type=ct.real(0.0, 3600.0, lo_open=True), default=15.0, metavar="S",
                    help="seconds to wait for the vehicle and payload heartbeats (default 15)")
    ap.add_argument("--latency", type=ct.real(0.0, 60.0, lo_open=True), default=None, metavar="S",
                    help="latency budget of a replan [s of sim time] (default: the scenario's companion.latency_s)")
    ap.add_argument("--replan-period", type=ct.real(0.0, 600.0, lo_open=True), default=None, metavar="S",
                    help="sim seconds between replans (default: the scenario's companion.replan_period_s)")
    ap.add_argument("--nodes", type=ct.integer(2, 2000), default=None, metavar="N",
                    help="collocation intervals (default: the scenario's)")
    ap.add_argument("--mode", default=None, choices=("pass", "deliver"),
                    help="pass (the rendezvous) or deliver (an orbit over the target, companion/deliver/fly.py); "
                         "default: the scenario's target.mode")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    from . import signing
    signing.add_argument(ap)


def _settings(scenario, args):
    """The scenario's companion settings with the command-line overrides."""
    over = {k: v for k, v in (("latency_s", args.latency), ("replan_period_s", args.replan_period)) if v is not None}
    return dataclasses.replace(scenario.companion, **over)


def wind_estimator(scenario, settings):
    """The companion's wind estimator (companion/wind.py), its prior the scenario's wind; None when
    ``wind_estimate`` is off (the scenario's wind is then taken as known)."""
    if not settings.wind_estimate:
        return None
    import math
    from .wind import WindEstimator
    return WindEstimator(prior=scenario.wind.velocity_mps, prior_std_mps=settings.wind_prior_std_mps,
                         walk_mps_per_sqrt_s=settings.wind_walk_mps_per_sqrt_s,
                         airspeed_std_mps=settings.airspeed_std_mps,
                         sideslip_std_rad=math.radians(settings.sideslip_std_deg),
                         fuse_vehicle=settings.wind_fuse_vehicle)


def observer_tuning(settings):
    """The cable observer's keyword tuning from ``[companion]`` (companion/cable_ekf.py; none for the shadow)."""
    if settings.cable_observer != "ekf":
        return {}
    return {"tip_std_m": settings.cable_ekf_tip_std_m,
            "force_walk_N_per_sqrt_s": settings.cable_ekf_force_walk_N_per_sqrt_s,
            "tension_std_N": settings.cable_ekf_tension_std_N or None}


class _Stop:
    """The companion's SIGINT / SIGTERM: why it was stopped, and whether its parent (fly) is gone."""

    def __init__(self):
        from .fly_procs import StopSignals
        self.ppid0 = os.getppid()
        self.parent_gone = False
        self.signals = StopSignals(on_signal=self._seen)

    def _seen(self, name):
        if os.getppid() != self.ppid0 and not self.parent_gone:
            self.parent_gone = True
            _mute()                       # nobody reads our output any more (a print would raise EPIPE)

    def why(self):
        first = self.signals.first
        if first is None:
            return None
        if self.parent_gone:
            return "towcable fly died"
        return "interrupted (SIGINT)" if first == "SIGINT" else f"stopped by {first}"


def _mute():
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
    except OSError:
        pass


def _say(quiet):
    def say(m):
        try:
            print(m, flush=True)
        except OSError:                   # the reader is gone (a dead parent)
            pass
    return (lambda *a: None) if quiet else say


def _finish(rec, out, settings, options, stop, failure, say):
    """The record of however the flight ended (the exit reason of a signal); the process exit code.
    ``failure``: None, "user" (exit 2) or "internal" (exit 3)."""
    from .report import write_record
    why = stop.why()
    if why is not None and rec.exit_reason != "completed":
        rec.exit_reason = f"aborted: {why}"
    if failure is not None:
        rec.exit_code = ct.EXIT_USER if failure == "user" else ct.EXIT_INTERNAL
    else:
        rec.exit_code = ct.EXIT_MET if rec.exit_reason == "completed" else ct.EXIT_NOT_MET
    config = dict(dataclasses.asdict(settings), **dataclasses.asdict(options))
    summ = write_record(rec, out, config=config)
    say(f"companion: {rec.exit_reason}; replans {summ['replan_count']}/{summ['replans_attempted']}, "
        f"setpoints {summ['setpoint_rate_hz'] or 0:.1f} Hz; record in {out}")
    return rec.exit_code


def _report_for_dead_fly(fly_dir):
    """fly is gone: report.json from the folder once its sim (SIGTERMed with us) has closed its logs."""
    import json
    from .report import MANIFEST, flight_report
    try:
        pid = json.loads((Path(fly_dir) / MANIFEST).read_text()).get("pids", {}).get("sim")
    except (OSError, ValueError):
        pid = None
    t_end = time.monotonic() + SIM_EXIT_WAIT_S
    while pid is not None and time.monotonic() < t_end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        except PermissionError:
            break
        time.sleep(0.05)
    flight_report(fly_dir, abort="towcable fly died", extra={"report_written_by": "companion"})


class _Session:
    """What the flight has opened so far (for the clean-up, whatever interrupts it)."""
    flight = None
    link = None


def _connect_and_fly(args, scenario, settings, options, key, say, sess):
    """Planner, link, estimator, flight (module docstring); fills ``sess`` as it goes."""
    from .planner.backend import PlannerBackend
    # the planner first (seconds): the vehicle may be flying already, and `towcable fly` starts the
    # sim only once this line is printed, so the flight starts where the scenario says
    t0 = time.monotonic()
    if scenario.target.mode == "deliver":
        return _connect_and_deliver(args, scenario, settings, options, key, say, sess)
    backend = PlannerBackend.for_flight(scenario, settings, args.lockstep, nodes=args.nodes)
    if backend.prepared is None:
        say("companion: warning: no prepared first plan (its cold solve failed); the first plan is solved cold")
    say(f"companion: planner ready ({time.monotonic() - t0:.1f} s; model {backend.model.n} links, "
        f"{backend.model.nx} states)")
    _fly_with(args, scenario, settings, options, key, say, sess, backend)


def _fly_with(args, scenario, settings, options, key, say, sess, backend, variant=None):
    """Link, estimator and flight with a ready planner ``backend`` (and the flight's ``variant``)."""
    from . import link as linkmod
    from .estimator import Estimator
    from .flight import Flight
    from .flight.vehicle_setup import telemetry_rates
    link = sess.link = linkmod.Link(args.connect, signing_key=key).open()
    say(f"companion: connecting to {args.connect} ...")
    link.wait_for_systems(args.connect_timeout)
    say(f"companion: vehicle and payload tracker seen (mode {link.mode_name()})")
    telemetry_rates(link, say, settings.airspeed_hz)
    wind = wind_estimator(scenario, settings)
    if wind is not None:
        link.subscribers.append(wind.feed)       # before the estimator: the wind at t is in when it runs
    est = Estimator.from_model(backend.model, backend.eq, tuple(scenario.wind.velocity_mps),
                               bias_tau_s=settings.bias_tau_s, rate_window_s=settings.rate_window_s,
                               wind_source=wind, observer=settings.cable_observer,
                               observer_kw=observer_tuning(settings))
    link.subscribers.append(est.feed)
    sess.flight = Flight(link, est, backend, scenario, options, settings=settings, terrain=backend.terrain, log=say,
                         variant=variant)
    sess.flight.run()


def _connect_and_deliver(args, scenario, settings, options, key, say, sess):
    """The delivery (companion/deliver/fly.py): planned for the nominal start before connecting, flown."""
    from .deliver.fly import DELIVER_START_S, DeliveryBackend, DeliveryVariant
    t0 = time.monotonic()
    # the plan is made for a fixed start, late enough for a companion that connects slowly (a loaded host)
    settings = dataclasses.replace(settings, start_s=max(settings.start_s, DELIVER_START_S))
    backend = DeliveryBackend(scenario)
    plan = backend.prepare(settings.start_s + settings.first_latency_s)
    if not plan.success:
        bad = [name for name, leg in (("entry", plan.entry), ("lap", plan.lap), ("exit", plan.exit)) if not leg.success]
        say(f"companion: warning: the delivery plan's {', '.join(bad)} did not solve (flown as found)")
    say(f"companion: planner ready ({time.monotonic() - t0:.1f} s; delivery: established at "
        f"{plan.t_join:.0f} s, {plan.laps} laps of {plan.lap.T:.1f} s; model {backend.model.n} links, "
        f"{backend.model.nx} states)")
    _fly_with(args, scenario, settings, options, key, say, sess, backend, DeliveryVariant(backend))


def run(args) -> int:
    from towcable.params import load_scenario
    from . import link as linkmod
    from . import signing
    from .flight import FlightOptions, FlightRecord

    key = signing.load(args.signing_key, "towcable companion")
    scenario = load_scenario(args.scenario)
    if args.mode is not None and args.mode != scenario.target.mode:
        scenario = dataclasses.replace(scenario, target=dataclasses.replace(scenario.target, mode=args.mode))
    settings = _settings(scenario, args)
    out = Path(args.out) if args.out else Path("out") / f"companion-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: {exc.strerror or exc}") from None
    say = _say(args.quiet)
    options = FlightOptions(open_loop=args.open_loop, lockstep=args.lockstep, progress=not args.quiet)
    stop, sess = _Stop(), _Session()
    rec = FlightRecord(target=list(scenario.target.position_m), open_loop=args.open_loop, lockstep=args.lockstep)
    failure = None
    with stop.signals:
        try:
            _connect_and_fly(args, scenario, settings, options, key, say, sess)
        except KeyboardInterrupt:
            pass                          # a signal outside the flight's own handling: recorded below
        except linkmod.CommandRefused as exc:
            rec.exit_reason = f"vehicle refused a command: {exc}"
        except UserError:
            rec.exit_reason = "not started: a user mistake (see the error line)"
            failure = "user"
            raise
        except Exception:
            failure = "internal"
            raise
        finally:
            stop.signals.hold()
            rec = sess.flight.rec if sess.flight is not None else rec
            code = _finish(rec, out, settings, options, stop, failure, say)
            if sess.link is not None:
                sess.link.close()
            if args.fly_dir is not None and (stop.parent_gone or os.getppid() != stop.ppid0):
                _report_for_dead_fly(args.fly_dir)
    if "refused a command" in rec.exit_reason:
        print(f"towcable companion: {rec.exit_reason}", file=sys.stderr)
    return code
