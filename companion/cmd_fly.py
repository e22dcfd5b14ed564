"""``towcable fly [SCENARIO] [--belief FILE] [--out DIR] [--speed X] [--gcs udp:HOST:PORT] [--open-loop] [--lockstep] [--sim-arg=ARG ...]``

The scripted flight, end to end, in two separate processes.  First, before any process starts, the
scenario's feasibility (companion/feasibility.py: start over the terrain with the aircraft's clearance,
cable clear of the ground, target above the ground, within reach and within planner.tf_max_s): a scenario
that cannot be flown is one line with its cause and number, exit 2.  Then:

  1. the companion (``python -m companion companion BELIEF --connect udpout:127.0.0.1:P``) is
     started first and builds its planner (seconds); its progress lines are shown;
  2. once it prints "planner ready", the sim (``python -m sim SCENARIO --port P --log DIR/sim
     --speed X``) is started on a free UDP port P, so the flight starts at the scenario's initial
     state (at --speed 0 the sim would otherwise fly on in CRUISE during the build);
  3. the flight runs to its end (the companion exits); then the sim is stopped by PID (SIGINT,
     then SIGTERM, then SIGKILL) — also on Ctrl-C, SIGTERM or any failure: no child is left behind;
  4. ``DIR/report.json`` (companion/report.py), the figures (companion/figures_flight.py) and the
     sim's ``DIR/sim/sim.tlog``, ``truth.csv``, ``truth_nodes.csv``; the miss distance is printed.
SCENARIO is the truth the sim flies; BELIEF (``--belief FILE``, default: SCENARIO itself) is the scenario the
companion is given: what it believes of the world (nominal masses and coefficients, the wind it is told,
its own terrain map).  report.json records both (``scenario_files``: path and SHA-256 of each scenario
file and of the files it names).
``--sim-arg=ARG`` (repeatable) appends ARG to the sim's argv: the fault-injection flags of
docs/protocol.md (``--tlm-drop P``, ``--tlm-latency S``, ``--winch-stall-at T``, ``--payload-gps-loss
T,D``, ``--gust T,D,N,E,D``, ``--seed N``); a bad value makes the sim exit 2 and the flight does not start.
DIR defaults to ``out/fly-<timestamp>``.  Exit code: the companion's (0 = flown to the end).
"""
from __future__ import annotations

import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from towcable.errors import UserError

HELP = "fly the scenario end to end: sim + companion, report.json, tlog, figures (the default command)"


def add_arguments(ap):
    ap.add_argument("scenario", nargs="?", default=None, help="scenario TOML (default: the paper scenario)")
    ap.add_argument("--belief", default=None, metavar="FILE",
                    help="the companion's scenario (its belief of the world; default: SCENARIO, the sim's truth)")
    ap.add_argument("--out", default=None, metavar="DIR", help="output folder (default out/fly-<timestamp>)")
    ap.add_argument("--speed", type=float, default=1.0,
                    help="sim speed: 1 real time, 10 ten times faster, 0 as fast as possible (default 1); "
                         "faster than real time needs --lockstep for replanning to keep up")
    ap.add_argument("--gcs", default=None, metavar="udp:HOST:PORT",
                    help="also stream the vehicle to a ground station there (e.g. udp:127.0.0.1:14550)")
    ap.add_argument("--open-loop", action="store_true", help="fly the first plan without replanning (the paper's way)")
    ap.add_argument("--lockstep", action="store_true",
                    help="the sim waits for the companion's setpoints (any --speed flies like real time)")
    ap.add_argument("--timeout", type=float, default=900.0, metavar="S", help="wall-clock limit of the flight (default 900 s)")
    ap.add_argument("--no-figures", action="store_true", help="skip the figures")
    ap.add_argument("--quiet", action="store_true", help="only the final line")
    ap.add_argument("--sim-arg", action="append", default=[], metavar="ARG",
                    help="append ARG to the sim's command line (repeatable; use the = form for values that "
                         "start with '-'), e.g. fault injection (docs/protocol.md): --sim-arg=--tlm-drop "
                         "--sim-arg=0.2, --sim-arg=--winch-stall-at --sim-arg=20, --sim-arg=--payload-gps-loss "
                         "--sim-arg=20,3, --sim-arg=--gust --sim-arg=20,3,0,8,0, --sim-arg=--seed --sim-arg=1")
    from . import signing
    signing.add_argument(ap)


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
    finally:
        s.close()


try:  # resolved here, in the parent: the child may only call it (no imports after fork)
    import ctypes
    _PRCTL = ctypes.CDLL("libc.so.6", use_errno=True).prctl
except Exception:  # not Linux
    _PRCTL = None


def _die_with_parent():
    """In the child (Linux): SIGTERM when `towcable fly` itself dies, even by SIGKILL (PR_SET_PDEATHSIG)."""
    if _PRCTL is not None:
        _PRCTL(1, int(signal.SIGTERM))


class _Child:
    """A child process whose output lines are relayed (and searchable) from a reader thread."""

    def __init__(self, name, argv, echo, env=None, log_path=None):
        self.name = name
        self.log = open(log_path, "w", buffering=1) if log_path else None
        self.lines = queue.Queue()
        self.all = []
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
                                  start_new_session=True, env=env, preexec_fn=_die_with_parent)
        self.echo = echo
        self.th = threading.Thread(target=self._read, daemon=True)
        self.th.start()

    def _read(self):
        for line in self.p.stdout:
            line = line.rstrip("\n")
            self.all.append(line)
            self.lines.put(line)
            if self.log is not None:
                self.log.write(line + "\n")
            if self.echo:
                print(line if line.startswith(self.name + ":") else f"{self.name}: {line}", flush=True)
        self.lines.put(None)

    def wait_line(self, pattern, timeout):
        rx = re.compile(pattern)
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            if line is None:
                return None
            m = rx.search(line)
            if m:
                return m
        return None

    def stop(self, grace=5.0):
        """SIGINT, then SIGTERM, then SIGKILL, by PID; returns the exit code."""
        if self.p.poll() is None:
            for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
                try:
                    os.kill(self.p.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    self.p.wait(wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
        self.th.join(2.0)
        if self.log is not None:
            self.log.close()
        return self.p.returncode


def _check_gcs(s):
    if s is None:
        return None
    parts = s.split(":")
    if len(parts) != 3 or parts[0] not in ("udp", "udpout") or not parts[2].isdigit():
        raise UserError(f"--gcs: expected udp:HOST:PORT, got {s!r}")
    return s


def scenario_record(scenario) -> dict:
    """{"path", "sha256", "files"}: a loaded scenario's file and one SHA-256 over it and every file it names
    (scenario, aircraft, cable, payload, terrain, in that order: name, NUL, bytes, NUL)."""
    import hashlib
    h = hashlib.sha256()
    names = {}
    for k in ("scenario", "aircraft", "cable", "payload", "terrain"):
        p = Path(scenario.files[k])
        names[k] = str(p)
        h.update(k.encode() + b"\0" + p.read_bytes() + b"\0")
    return {"path": str(scenario.path), "sha256": h.hexdigest(), "files": names}


def run(args) -> int:
    from towcable.params import load_scenario, resolve_scenario

    from .report import build_report

    scenario = load_scenario(args.scenario)
    scn_path = str(resolve_scenario(args.scenario).resolve()) if args.scenario else str(scenario.path)
    belief = load_scenario(args.belief) if args.belief is not None else scenario
    belief_path = str(belief.path) if args.belief is not None else scn_path
    scenario_files = {"truth": scenario_record(scenario), "belief": scenario_record(belief)}
    if not args.speed >= 0:
        raise UserError(f"--speed: must be >= 0 (got {args.speed})")
    gcs = _check_gcs(args.gcs)
    from .feasibility import require_feasible
    require_feasible(scenario)          # before any process starts: an infeasible scenario is one line, exit 2
    out = Path(args.out) if args.out else Path("out") / f"fly-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        (out / "sim").mkdir(parents=True, exist_ok=True)
        (out / "companion").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: {exc.strerror or exc}") from None
    echo = not args.quiet
    port = free_udp_port()
    py = sys.executable
    comp_argv = [py, "-m", "companion", "companion", belief_path, "--connect", f"udpout:127.0.0.1:{port}",
                 "--out", str(out / "companion")]
    if args.open_loop:
        comp_argv.append("--open-loop")
    if args.lockstep:
        comp_argv.append("--lockstep")
    sim_argv = [py, "-m", "sim", scn_path, "--port", str(port), "--log", str(out / "sim"), "--speed", f"{args.speed:g}"]
    if args.lockstep:
        sim_argv.append("--lockstep")
    if gcs:
        sim_argv += ["--out", gcs]
    sim_argv += list(args.sim_arg or [])        # fault injection etc.: the sim checks them (exit 2)
    from . import signing
    signing.load(args.signing_key, "towcable fly")
    comp_argv += signing.sim_args(args.signing_key)
    sim_argv += signing.sim_args(args.signing_key)
    env = dict(os.environ, PYTHONUNBUFFERED="1")

    comp = sim = None
    reason = None
    comp_rc = None
    wall0 = time.monotonic()

    def _sigterm(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _sigterm)
    try:
        comp = _Child("companion", comp_argv, echo, env, out / "companion.log")
        if comp.wait_line(r"planner ready", 300.0) is None:
            reason = "companion failed before its planner was ready: " + " | ".join(comp.all[-3:])
        else:
            sim = _Child("sim", sim_argv, echo, env, out / "sim.log")
            if sim.wait_line(r"ready", 120.0) is None:
                reason = "sim did not start: " + " | ".join(sim.all[-3:])
            else:
                try:
                    comp_rc = comp.p.wait(max(1.0, args.timeout - (time.monotonic() - wall0)))
                except subprocess.TimeoutExpired:
                    reason = f"flight exceeded --timeout {args.timeout:g} s"
                if sim.p.poll() is not None and reason is None and comp_rc not in (0, None):
                    reason = f"sim exited early (code {sim.p.returncode})"
    except KeyboardInterrupt:
        reason = "interrupted"
    finally:
        if comp is not None:
            rc = comp.stop()
            comp_rc = rc if comp_rc is None else comp_rc
        if sim is not None:
            sim.stop()
        signal.signal(signal.SIGTERM, old)

    files = {"tlog": str(out / "sim" / "sim.tlog"), "truth_csv": str(out / "sim" / "truth.csv"),
             "truth_nodes_csv": str(out / "sim" / "truth_nodes.csv"), "companion": str(out / "companion"),
             "companion_log": str(out / "companion.log"), "sim_log": str(out / "sim.log")}
    rep = build_report(out, scenario, out / "companion" / "companion.json", out / "sim" / "truth.csv",
                       extra={"companion_exit_code": comp_rc, "wall_time_s": time.monotonic() - wall0,
                              "speed": args.speed, "lockstep": args.lockstep, "open_loop": args.open_loop,
                              "files": files, "scenario_files": scenario_files})
    if reason is not None:
        rep["exit_reason"] = reason if rep.get("exit_reason") in (None, "companion wrote no record") \
            else f"{reason}; companion: {rep['exit_reason']}"
    if not args.no_figures:
        try:
            from .figures_flight import make_figures
            rep["figures"] = make_figures(out, scenario)
        except Exception as exc:  # figures must not lose the report
            rep["figures_error"] = repr(exc)
    from .report import write_json
    write_json(out / "report.json", rep)
    miss = rep.get("miss_m")
    if miss is None:
        print(f"towcable fly: no miss distance ({rep.get('exit_reason')}); report in {out / 'report.json'}")
    else:
        print(f"towcable fly: miss distance {miss:.2f} m (true tip closest approach at t = {rep['miss_t_s']:.2f} s, "
              f"tip speed {rep['tip_speed_mps']:.1f} m/s; {rep.get('exit_reason')}); report in {out / 'report.json'}")
    if reason == "interrupted":
        return 130
    return int(comp_rc) if comp_rc is not None else 1
