"""``towcable fly [SCENARIO] [--belief FILE] [--out DIR] [--speed X] [--gcs udp:HOST:PORT|tcp:HOST:PORT] [--open-loop] [--lockstep|--no-lockstep] [--sim-arg=ARG ...]``

The scripted flight, end to end, in two separate processes (companion/fly_procs.py).  First, before any
process starts, the scenario's feasibility (companion/feasibility.py: start over the terrain with the
aircraft's clearance, cable clear of the ground, target above the ground, within reach and within
planner.tf_max_s): a scenario that cannot be flown is one line with its cause and number, exit 2.  Then:

  0. ``DIR/fly.json``, the flight's manifest (scenario, options, hashes, seeds, the children's PIDs), so
     that a report can be built from the folder whoever ends the flight, and a provisional
     ``DIR/report.json`` ("aborted: towcable fly ended before its flight"; rewritten, ``provisional``
     true, as soon as the companion has ended, then replaced by the final one);
  1. the companion (``python -m companion companion BELIEF --connect udpout:127.0.0.1:P --fly-dir
     DIR``) is started first and builds its planner (seconds); its progress lines are shown;
  2. once it prints "planner ready", the sim (``python -m sim SCENARIO --port P --log DIR/sim
     --speed X``) is started on a free UDP port P, so the flight starts at the scenario's initial
     state (at --speed 0 the sim would otherwise fly on in CRUISE during the build);
  3. the flight runs to its end (the companion exits).  The sim is stopped only once the vehicle has
     left GUIDED (truth.csv's mode: the companion's LOITER, or the vehicle's own setpoint failsafe when
     the companion was lost), so the tlog shows the vehicle's reaction; then by PID (SIGINT, SIGTERM,
     SIGKILL).  Ctrl-C or SIGTERM to fly: the companion is stopped first (it commands LOITER and
     writes its record), then the sim.  A lost sim: the companion notices and ends by itself.  A
     SIGKILLed fly: both children get SIGTERM (PR_SET_PDEATHSIG); the companion then writes
     ``DIR/report.json`` itself (cmd_companion.py);
  4. ``DIR/report.json`` (companion/report.py: the verdict of companion/verdict.py), the figures
     (companion/figures_flight.py) and the sim's ``DIR/sim/sim.tlog``, ``truth.csv``, ``events.csv``,
     ``truth_nodes.csv``; one verdict line is printed.
SCENARIO is the truth the sim flies; BELIEF (``--belief FILE``) is the scenario the companion is given:
what it believes of the world (nominal masses and coefficients, the wind it is told, its own terrain
map).  Without ``--belief`` the companion gets SCENARIO without its wind and without its [sim] section
(``DIR/companion/belief.toml``, companion/belief.py; ``--belief-wind auto|calm|forecast|truth``: the
scenario's forecast if it has one, else calm).  report.json records both (``scenario_files``: path and
SHA-256 of each scenario file and of the files it names; ``belief_wind``).
``--sim-arg=ARG`` (repeatable) appends ARG to the sim's argv: the fault-injection flags of
docs/protocol.md (``--tlm-drop P``, ``--tlm-latency S``, ``--winch-stall-at T``, ``--payload-gps-loss
T,D``, ``--gust T,D,N,E,D``, ``--seed N``); a bad value makes the sim exit 2 before the flight: fly
prints the sim's line and exits 2.
Lockstep: with ``--speed`` other than 1 the flight is lockstep (the sim waits for the companion's
setpoints, so accelerated time does not outrun the planner), said by one line at the start, unless
``--no-lockstep`` asks for free-running accelerated time; at ``--speed 1`` only ``--lockstep`` makes it so.
DIR defaults to ``out/fly-<timestamp>``.  Exit codes: 0 the verdict is met; 1 flown but not met,
aborted or interrupted; 2 a user mistake (one line); 3 an internal error (the companion's or fly's).
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from towcable.errors import UserError

from . import cli_types as ct
from .fly_procs import Child, StopSignals, free_udp_port, signal_name, wait_out_of_guided

_Child = Child                       # the names tests and tools import from here
__all__ = ["run", "add_arguments", "free_udp_port", "Child"]

HELP = "fly the scenario end to end: sim + companion, report.json, tlog, figures (the default command)"
PLANNER_READY_S = 300.0              # wall time the companion may take to build its planner
DELIVER_READY_S = 900.0              # ... and to solve a delivery plan (entry, lap, exit: minutes under load)
SIM_READY_S = 120.0
COMPANION_STOP_S = 15.0              # SIGINT to SIGTERM: the companion joins its replan thread, LOITER, record
SIM_LOSS_GRACE_S = 10.0              # after the sim is lost: the companion's own loss detection + hold + LOITER try


def add_arguments(ap):
    ap.add_argument("scenario", nargs="?", default=None, type=ct.text("scenario"),
                    help="scenario TOML (default: the paper scenario)")
    ap.add_argument("--belief", default=None, metavar="FILE", type=ct.text("FILE"),
                    help="the companion's scenario (its belief of the world; default: SCENARIO without its wind)")
    from .belief import BELIEF_WINDS
    ap.add_argument("--belief-wind", default="auto", choices=BELIEF_WINDS,
                    help="without --belief, the wind the companion is told: auto (the scenario's wind.forecast_mps "
                         "if any, else calm), calm, forecast, truth (default auto)")
    ap.add_argument("--out", default=None, metavar="DIR", type=ct.text("DIR"),
                    help="output folder (default out/fly-<timestamp>)")
    ap.add_argument("--speed", type=ct.real(0.0, 1000.0), default=1.0,
                    help="sim speed: 1 real time, 10 ten times faster, 0 as fast as possible (default 1); "
                         "any speed but 1 flies lockstep unless --no-lockstep")
    ap.add_argument("--gcs", default=None, metavar="udp:HOST:PORT", type=ct.gcs_url(),
                    help="also stream the vehicle to a ground station there (e.g. udp:127.0.0.1:14550), "
                         "or serve ground stations over TCP (tcp:127.0.0.1:5760, as ArduPilot SITL)")
    ap.add_argument("--open-loop", action="store_true", help="fly the first plan without replanning (the paper's way)")
    ap.add_argument("--mode", default=None, choices=("pass", "deliver"),
                    help="pass (the rendezvous) or deliver (an orbit that holds the tip slow over the target; "
                         "docs/deliver.md); default: the scenario's target.mode")
    ap.add_argument("--lockstep", action="store_true",
                    help="the sim waits for the companion's setpoints (any --speed flies like real time); "
                         "the default when --speed is not 1")
    ap.add_argument("--no-lockstep", action="store_true",
                    help="with --speed other than 1: free-running accelerated time (replans may not keep up)")
    ap.add_argument("--timeout", type=ct.real(0.0, 86400.0, lo_open=True), default=900.0, metavar="S",
                    help="wall-clock limit of the flight (default 900 s)")
    ap.add_argument("--no-figures", action="store_true", help="skip the figures")
    ap.add_argument("--quiet", action="store_true", help="only the final line")
    ap.add_argument("--sim-arg", action="append", default=[], metavar="ARG", type=ct.text("ARG"),
                    help="append ARG to the sim's command line (repeatable; use the = form for values that "
                         "start with '-'), e.g. fault injection (docs/protocol.md): --sim-arg=--tlm-drop "
                         "--sim-arg=0.2, --sim-arg=--winch-stall-at --sim-arg=20, --sim-arg=--payload-gps-loss "
                         "--sim-arg=20,3, --sim-arg=--gust --sim-arg=20,3,0,8,0, --sim-arg=--seed --sim-arg=1")
    from . import signing
    signing.add_argument(ap)


@dataclass
class Ending:
    """How the processes ended: ``abort`` why the flight did not fly to its end (None: it did, as far
    as fly saw), ``user_error`` / ``internal`` a one-line cause for exit 2 / 3."""
    abort: str = None
    user_error: str = None
    internal: str = None
    companion_rc: int = None
    sim_rc: int = None
    mode_at_stop: str = None


def _out_dir(args) -> Path:
    out = Path(args.out) if args.out else Path("out") / f"fly-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        (out / "sim").mkdir(parents=True, exist_ok=True)
        (out / "companion").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: {exc.strerror or exc}") from None
    return out


def _argvs(args, scn_path, comp_scn_path, out, port):
    from . import signing
    py = sys.executable
    comp = [py, "-m", "companion", "companion", comp_scn_path, "--connect", f"udpout:127.0.0.1:{port}",
            "--out", str(out / "companion"), "--fly-dir", str(out)]
    comp += ["--open-loop"] if args.open_loop else []
    comp += ["--lockstep"] if args.lockstep else []
    comp += ["--mode", args.mode] if args.mode else []
    sim = [py, "-m", "sim", scn_path, "--port", str(port), "--log", str(out / "sim"), "--speed", f"{args.speed:g}"]
    sim += ["--lockstep"] if args.lockstep else []
    sim += ["--out", args.gcs] if args.gcs else []
    sim += list(args.sim_arg or [])        # fault injection etc.: the sim checks them (exit 2)
    return comp + signing.sim_args(args.signing_key), sim + signing.sim_args(args.signing_key)


def _loiter_wait_s(scenario, args) -> float:
    """Longest wall wait for the vehicle to leave GUIDED by itself: under lockstep the sim first waits
    LS_GRACE for setpoints, then its sim-time failsafe (failsafe_timeout_s) fires."""
    grace = scenario.companion.lockstep_grace_s if args.lockstep else 0.0
    pace = args.speed if 0 < args.speed < 1 else 1.0
    return grace + scenario.sim.failsafe_timeout_s / pace + 5.0


class _Flight:
    """Start, watch and stop the two children (module docstring, steps 1-3)."""

    def __init__(self, args, out, argvs, manifest, loiter_wait_s):
        self.args, self.out, self.manifest, self.loiter_wait_s = args, out, manifest, loiter_wait_s
        self.comp_argv, self.sim_argv = argvs
        self.env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.end = Ending()
        self.comp = self.sim = None
        self.deadline = time.monotonic() + args.timeout

    def _left(self, cap):
        return max(0.1, min(cap, self.deadline - time.monotonic()))

    def _start(self, name, argv):
        child = _Child(name, argv, not self.args.quiet, self.env, self.out / f"{name}.log")
        self.manifest.setdefault("pids", {})[name] = child.pid
        _write_manifest(self.out, self.manifest)
        return child

    def _failed_start(self, child, what):
        """A child that ended (or hung) before its ready line: a user error (its exit 2), else an abort."""
        try:
            rc = child.p.wait(2.0)
        except Exception:
            rc = None
        line = child.error_line()
        if rc == ct.EXIT_USER:
            msg = line.split("error: ", 1)[-1] if "error: " in line else line
            self.end.user_error = f"sim: {msg}" if child.name == "sim" else msg
        elif rc == ct.EXIT_INTERNAL and child.name == "companion":
            self.end.internal = f"companion: {line}"
        elif time.monotonic() >= self.deadline:
            self.end.abort = f"flight exceeded --timeout {self.args.timeout:g} s before the {child.name} was ready"
        else:
            self.end.abort = f"{what} ({signal_name(rc) if rc is not None else 'no answer'}): {line}"

    def run(self, stops) -> Ending:
        """The flight; ``stops``: the installed StopSignals (held from the end of the flight on)."""
        try:
            self.comp = self._start("companion", self.comp_argv)
            ready_s = DELIVER_READY_S if self.manifest.get("mode") == "deliver" else PLANNER_READY_S
            if self.comp.wait_line(r"planner ready", self._left(ready_s)) is None:
                self._failed_start(self.comp, "companion failed before its planner was ready")
                return self.end
            self.sim = self._start("sim", self.sim_argv)
            if self.sim.wait_line(r"ready", self._left(SIM_READY_S)) is None:
                self._failed_start(self.sim, "sim did not start")
                return self.end
            self._watch()
        except KeyboardInterrupt:
            self.end.abort = "interrupted (SIGINT)" if stops.first == "SIGINT" else f"stopped by {stops.first}"
        finally:
            stops.hold()                 # from here on a signal must not cut the clean-up or the report
            self._stop_all()
        return self.end

    def _watch(self):
        """Until the companion ends (the flight's end), the sim is lost or the timeout."""
        comp, sim, end = self.comp, self.sim, self.end
        while True:
            rc = comp.p.poll()
            if rc is not None:
                end.companion_rc = rc
                if rc < 0 or rc not in (0, 1, 2, 3):
                    end.abort = f"companion lost ({signal_name(rc)})"
                elif rc == ct.EXIT_INTERNAL:
                    end.internal = f"companion: {comp.error_line()}"
                elif rc == ct.EXIT_USER:
                    end.user_error = comp.error_line()
                return
            rc = sim.p.poll()
            if rc is not None:
                end.sim_rc = rc
                end.abort = f"sim lost ({signal_name(rc)}{': ' + sim.error_line() if rc > 0 else ''})"
                try:                     # the companion sees the loss itself, ends and writes its record
                    comp.p.wait(SIM_LOSS_GRACE_S)
                except Exception:
                    pass
                return
            if time.monotonic() > self.deadline:
                end.abort = f"flight exceeded --timeout {self.args.timeout:g} s"
                return
            time.sleep(0.05)

    def _stop_all(self):
        """The companion first (it hands the vehicle back); the sim once the vehicle left GUIDED."""
        if self.comp is not None:
            rc = self.comp.stop(grace=COMPANION_STOP_S)
            self.end.companion_rc = rc if self.end.companion_rc is None else self.end.companion_rc
            _provisional_report(self.out, self.end.abort)    # a fly killed from here on leaves this one
        if self.sim is not None:
            if self.sim.p.poll() is None:
                self.end.mode_at_stop = wait_out_of_guided(self.out / "sim" / "truth.csv", self.sim,
                                                           self.loiter_wait_s)
            rc = self.sim.stop()
            self.end.sim_rc = rc if self.end.sim_rc is None else self.end.sim_rc


def _provisional_report(out, abort):
    """report.json from what exists now, replaced by the final one: whoever kills fly later (its children
    are gone or going) still finds a report with a verdict."""
    from .report import flight_report
    try:
        flight_report(out, abort=abort, extra={"provisional": True})
    except Exception as exc:          # the final report will say what is wrong
        print(f"towcable fly: warning: provisional report not written: {exc!r}", file=sys.stderr)


def _write_manifest(out, manifest):
    from .report import MANIFEST, write_json
    write_json(out / MANIFEST, manifest)


def _manifest(args, out, scenario, belief, scn_path, belief_path, belief_kind) -> dict:
    """DIR/fly.json before any child starts: what a report of this folder needs (report.py flight_report);
    ``belief_kind``: how the companion's scenario was made (companion/belief.py; "file": --belief)."""
    from .report import provenance
    sim = out / "sim"
    manifest = dict(provenance(scenario, belief, args.sim_arg), scenario=scn_path, belief=belief_path,
                    belief_wind=belief_kind,
                    speed=args.speed, lockstep=args.lockstep, open_loop=args.open_loop, sim_args=list(args.sim_arg),
                    mode=args.mode or belief.target.mode,
                    started_unix=time.time(), pids={"fly": os.getpid()},
                    files={"tlog": str(sim / "sim.tlog"), "truth_csv": str(sim / "truth.csv"),
                           "events_csv": str(sim / "events.csv"), "truth_nodes_csv": str(sim / "truth_nodes.csv"),
                           "companion": str(out / "companion"), "companion_log": str(out / "companion.log"),
                           "sim_log": str(out / "sim.log")})
    _write_manifest(out, manifest)
    return manifest


def _verdict_line(rep, out) -> str:
    v = rep.get("verdict") or {}
    where = f"report in {out / 'report.json'}"
    if v.get("outcome") == "flown" and rep.get("miss_t_s") is not None:
        return (f"towcable fly: verdict: {v.get('summary')} (closest approach at t = {rep['miss_t_s']:.2f} s, "
                f"tip speed {rep['tip_speed_mps']:.1f} m/s); {where}")
    return f"towcable fly: verdict: {v.get('summary')}; {where}"


def _exit_code(end, rep) -> int:
    if end.user_error is not None:
        return ct.EXIT_USER
    if end.internal is not None:
        return ct.EXIT_INTERNAL
    return ct.EXIT_MET if (rep.get("verdict") or {}).get("met") else ct.EXIT_NOT_MET


def resolve_lockstep(args) -> None:
    """``args.lockstep`` from --speed / --lockstep / --no-lockstep (module docstring), with its line."""
    no = getattr(args, "no_lockstep", False)
    if args.lockstep and no:
        raise UserError("--lockstep and --no-lockstep: choose one")
    if args.speed != 1.0 and not no and not args.lockstep:
        args.lockstep = True
        if not getattr(args, "quiet", False):
            print(f"towcable fly: --speed {args.speed:g} flies lockstep (the sim waits for the companion's "
                  "setpoints); --no-lockstep for free-running time", flush=True)


def run(args) -> int:
    from towcable.params import load_scenario, resolve_scenario

    from .report import with_mode

    resolve_lockstep(args)
    scenario = with_mode(load_scenario(args.scenario), args.mode)
    scn_path = str(resolve_scenario(args.scenario).resolve()) if args.scenario else str(scenario.path)
    if args.belief is not None:
        load_scenario(args.belief)      # a bad belief file: one line, before anything is made
    from .feasibility import require_feasible
    require_feasible(scenario)          # before any process starts: an infeasible scenario is one line, exit 2
    from . import signing
    signing.load(args.signing_key, "towcable fly")       # a bad key file: one line, before anything is made
    out = _out_dir(args)
    from .belief import write_belief
    belief_path, belief_kind = (args.belief, "file") if args.belief is not None else \
        write_belief(scenario, out / "companion", args.belief_wind)
    belief = load_scenario(belief_path)
    belief_path = str(belief.path)
    wall0 = time.monotonic()
    argvs = _argvs(args, scn_path, belief_path, out, free_udp_port())
    manifest = _manifest(args, out, scenario, belief, scn_path, belief_path, belief_kind)
    _provisional_report(out, "towcable fly ended before its flight")   # until the companion or fly replaces it
    with StopSignals() as stops:
        end = _Flight(args, out, argvs, manifest, _loiter_wait_s(scenario, args)).run(stops)
        rep = _report(out, end, scenario, args, time.monotonic() - wall0)
    if end.user_error is not None:
        raise UserError(end.user_error)
    print(_verdict_line(rep, out), flush=True)
    if args.gcs:
        from .gcs import tell_verdict
        tell_verdict(args.gcs, (rep.get("verdict") or {}).get("summary"))
    if end.internal is not None:
        print(f"towcable fly: internal error: {end.internal}", file=sys.stderr)
    return _exit_code(end, rep)


def _report(out, end, scenario, args, wall_s):
    """report.json (and the figures) of the flight that ended as ``end``; an internal error on the way
    still leaves a report.json saying so."""
    from .report import flight_report, write_json
    abort = end.abort
    if end.user_error is not None:
        abort = f"refused before the flight: {end.user_error}"
    elif end.internal is not None:
        abort = f"internal error: {end.internal}"
    try:
        rep = flight_report(out, abort=abort, extra={
            "companion_exit_code": end.companion_rc, "sim_exit_code": end.sim_rc,
            "mode_at_sim_stop": end.mode_at_stop, "wall_time_s": wall_s})
    except Exception as exc:
        write_json(out / "report.json", {"verdict": {"met": False, "outcome": "aborted", "violations": [],
                                                     "summary": f"internal error: the report failed: {exc!r}"}})
        raise
    if not args.no_figures and rep.get("sim_duration_s"):
        try:
            from .figures_flight import make_figures
            rep["figures"] = make_figures(out, scenario)
        except Exception as exc:  # figures must not lose the report
            rep["figures_error"] = repr(exc)
        write_json(out / "report.json", rep)
    return rep
