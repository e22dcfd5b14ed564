"""``towcable companion [SCENARIO] --connect URL``: fly the planned rendezvous over MAVLink.

Connects (pymavlink URL, default udpout:127.0.0.1:14540), waits for the vehicle (sysid 1) and the
payload tracker (sysid 2), sets the telemetry rates it needs, builds the planner, estimates the
state, plans, switches to GUIDED and flies (companion/flight/).  The flight's settings are the
scenario's ``[companion]`` section (towcable/params.py ``Companion``); ``--latency`` and
``--replan-period`` override two of them.  Writes companion.json,
plans.npz and flown.npz to ``--out``.  Exit codes: 0 flown to the end, 1 the flight ended early
(failsafe, no plan), 2 a user mistake (bad scenario, nobody at the URL), 3 the vehicle refused a
command.
"""
from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

from towcable.errors import UserError

HELP = "fly the planned rendezvous on a MAVLink vehicle (the sim or a real one)"


def add_arguments(ap):
    ap.add_argument("scenario", nargs="?", default=None, help="scenario TOML (default: the paper scenario)")
    ap.add_argument("--connect", default="udpout:127.0.0.1:14540", metavar="URL",
                    help="pymavlink connection URL of the vehicle (default udpout:127.0.0.1:14540)")
    ap.add_argument("--out", default=None, metavar="DIR", help="write companion.json, plans.npz, flown.npz here")
    ap.add_argument("--open-loop", action="store_true", help="fly the first plan without replanning (the paper's way)")
    ap.add_argument("--lockstep", action="store_true",
                    help="the sim runs --lockstep: hold setpoint stamps at a pending replan's effect time")
    ap.add_argument("--connect-timeout", type=float, default=15.0, metavar="S",
                    help="seconds to wait for the vehicle and payload heartbeats (default 15)")
    ap.add_argument("--latency", type=float, default=None, metavar="S",
                    help="latency budget of a replan [s of sim time] (default: the scenario's companion.latency_s)")
    ap.add_argument("--replan-period", type=float, default=None, metavar="S",
                    help="sim seconds between replans (default: the scenario's companion.replan_period_s)")
    ap.add_argument("--nodes", type=int, default=None, help="collocation intervals (default: the scenario's)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    from . import signing
    signing.add_argument(ap)


def _positive(name, v):
    if v is not None and not v > 0:
        raise UserError(f"{name}: must be > 0 (got {v})")


def _settings(scenario, args):
    """The scenario's companion settings with the command-line overrides."""
    over = {k: v for k, v in (("latency_s", args.latency), ("replan_period_s", args.replan_period)) if v is not None}
    return dataclasses.replace(scenario.companion, **over)


def _set_rates(link, say):
    """The telemetry rates the estimator needs (a refusal: flown with the default rate)."""
    from . import link as linkmod
    M = linkmod.mavlink
    for msg_id, hz, target in ((M.MAVLINK_MSG_ID_ATTITUDE, 50, None), (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50, None),
                               (M.MAVLINK_MSG_ID_WINCH_STATUS, 20, None), (M.MAVLINK_MSG_ID_SYSTEM_TIME, 5, None),
                               (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20, (2, 1))):
        try:
            link.set_message_interval(msg_id, hz, target=target, retries=2, timeout_s=1.0)
        except linkmod.CommandRefused as exc:
            say(f"companion: warning: {exc} (flying with the default rate)")


def run(args) -> int:
    from towcable.params import load_scenario
    from . import link as linkmod
    from .estimator import Estimator
    from .flight import Flight, FlightOptions
    from .planner.backend import PlannerBackend
    from .report import write_record

    for name in ("connect_timeout", "latency", "replan_period"):
        _positive("--" + name.replace("_", "-"), getattr(args, name))
    from . import signing
    key = signing.load(args.signing_key, "towcable companion")
    scenario = load_scenario(args.scenario)
    settings = _settings(scenario, args)
    out = Path(args.out) if args.out else Path("out") / f"companion-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: {exc.strerror or exc}") from None
    say = (lambda *a: None) if args.quiet else (lambda m: print(m, flush=True))
    options = FlightOptions(open_loop=args.open_loop, lockstep=args.lockstep, progress=not args.quiet)

    # the planner first (seconds): the vehicle may be flying already, and `towcable fly` starts the
    # sim only once this line is printed, so the flight starts where the scenario says
    t0 = time.monotonic()
    # the warm re-solve's wall limit is a safety net (its iteration limit decides): under lockstep
    # (the sim waits; LS_GRACE raised) 9 s; in real time the latency budget's 80 % (a later result
    # could not take effect anyway)
    wall = 9.0 if args.lockstep else 0.8 * settings.latency_s
    backend = PlannerBackend(scenario, nodes=args.nodes, warm_wall_s=wall, warm_max_iter=settings.warm_max_iter)
    say(f"companion: planner ready ({time.monotonic() - t0:.1f} s; model {backend.model.n} links, "
        f"{backend.model.nx} states)")
    link = linkmod.Link(args.connect, signing_key=key).open()
    rec = None
    flight = None
    try:
        say(f"companion: connecting to {args.connect} ...")
        link.wait_for_systems(args.connect_timeout)
        say(f"companion: vehicle and payload tracker seen (mode {link.mode_name()})")
        _set_rates(link, say)
        est = Estimator.from_model(backend.model, backend.eq, tuple(scenario.wind.velocity_mps),
                                   bias_tau_s=settings.bias_tau_s, rate_window_s=settings.rate_window_s)
        link.subscribers.append(est.feed)
        flight = Flight(link, est, backend, scenario, options, settings=settings, terrain=backend.terrain, log=say)
        rec = flight.run()
    except linkmod.CommandRefused as exc:
        print(f"towcable companion: vehicle refused a command: {exc}", file=sys.stderr)
        return 3
    finally:
        if rec is None and flight is not None:
            rec = flight.rec            # the flight raised: its record so far
        if rec is not None:
            config = dict(dataclasses.asdict(settings), **dataclasses.asdict(options))
            summ = write_record(rec, out, config=config)
            say(f"companion: {rec.exit_reason}; replans {summ['replan_count']}/{summ['replans_attempted']}, "
                f"setpoints {summ['setpoint_rate_hz'] or 0:.1f} Hz; record in {out}")
        link.close()
    if rec.exit_code == 3:
        print(f"towcable companion: {rec.exit_reason}", file=sys.stderr)
    return rec.exit_code
