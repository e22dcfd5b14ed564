"""``towcable-sim [SCENARIO] [--speed X] [--port P] [--out udp:HOST:PORT]... [--log DIR] [--lockstep]
[--signing-key FILE] [--tlm-drop P] [--tlm-latency S] [--winch-stall-at T] [--payload-gps-loss T,D]
[--gust T,D,N,E,D] [--seed N]``

Serves the SITL vehicle: listens for a companion on UDP 127.0.0.1:P (the companion connects with
``udpout:127.0.0.1:P``), pushes to each ``--out`` address (a ground station listening there, e.g.
MAVProxy ``--master=udpin:127.0.0.1:14550``) and accepts commands on every link.  When ready it
prints one line naming the ports it serves.  ``--port 0`` picks a free port (the line names it).

``--signing-key FILE``: MAVLink 2 signing on every link with the 32-byte key in FILE (see
towcable/signing.py and docs/protocol.md "Signing").  The fault-injection flags override the
scenario's ``[sim]`` fields (docs/protocol.md "Fault injection").

Exit codes: 0 after SIGINT/SIGTERM or ``--duration`` (logs flushed), 2 for a user mistake (one
line on stderr; an unwritable ``--log`` directory or a bad key file is reported before the flight).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import socket
import tempfile
import sys
import threading
import time
from pathlib import Path

from towcable.errors import UserError

from .clock import LockstepGate, SimClock
from .vehicle import GUIDED, SEV_WARNING

PROG = "towcable-sim"
POLL_MIN_S = 0.002     # wall time input may always take per loop [s]
MAX_SPEED = 1000.0     # --speed beyond this is "as fast as possible": use 0
MAX_TIME_S = 1.0e6     # longest --duration / fault time that means anything [s of sim time] (11.6 days)
MAX_GUST_MPS = 100.0   # largest --gust component [m/s]


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UserError(message)


def _number(lo, hi, integer=False, lo_open=False, what=""):
    """An argparse type: a finite number in [lo, hi] (``lo_open``: (lo, hi]), an int if ``integer``."""
    def parse(s):
        try:
            v = int(s) if integer else float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {'an integer' if integer else 'a number'}: {s!r}") from None
        ok = math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi
        if not ok:
            rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
            raise argparse.ArgumentTypeError(f"must be in {rng}{what}, got {s}")
        return v
    return parse


def _out(s):
    """``udp:HOST:PORT`` (or ``udpout:``) -> ``udpout:IPV4:PORT``; ``tcp:HOST:PORT`` (or ``tcpin:``) ->
    ``tcpin:IPV4:PORT``, a TCP server there (ArduPilot SITL's ``tcp:5760``); HOST resolved now (one
    line if not)."""
    parts = s.split(":")
    if len(parts) != 3 or parts[0] not in ("udp", "udpout", "tcp", "tcpin") or not parts[1]:
        raise argparse.ArgumentTypeError(f"expected udp:HOST:PORT or tcp:HOST:PORT, got {s!r}")
    kind = "tcpin" if parts[0].startswith("tcp") else "udpout"
    if kind == "tcpin":
        port = _number(0, 65535, integer=True)(parts[2])
    else:
        port = _number(1, 65535, integer=True)(parts[2])
    try:
        info = socket.getaddrinfo(parts[1], port, socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as exc:
        raise argparse.ArgumentTypeError(f"cannot resolve host {parts[1]!r}: {getattr(exc, 'strerror', None) or exc}") \
            from None
    return f"{kind}:{info[0][4][0]}:{port}"


def _floats(names, duration=False, magnitude=None):
    """An argparse type: ``len(names)`` comma-separated finite numbers; the first a start time in
    [0, MAX_TIME_S], the second (``duration``) a duration in (0, MAX_TIME_S], the others within
    +-``magnitude``."""
    def parse(s):
        parts = s.split(",")
        if len(parts) != len(names):
            raise argparse.ArgumentTypeError(f"expected {','.join(names)} ({len(names)} numbers), got {s!r}")
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            raise argparse.ArgumentTypeError(f"not numbers: {s!r}") from None
        if not all(math.isfinite(x) for x in vals):
            raise argparse.ArgumentTypeError(f"must be finite, got {s!r}")
        if not 0 <= vals[0] <= MAX_TIME_S or (duration and not 0 < vals[1] <= MAX_TIME_S):
            raise argparse.ArgumentTypeError(f"the start must be in [0, {MAX_TIME_S:g}] s"
                                             + (f" and the duration in (0, {MAX_TIME_S:g}] s" if duration else "")
                                             + f", got {s!r}")
        if magnitude is not None and any(abs(x) > magnitude for x in vals[2:]):
            raise argparse.ArgumentTypeError(f"{','.join(names[2:])} must be within +-{magnitude:g}, got {s!r}")
        return vals
    return parse


def build_parser():
    ap = _Parser(prog=PROG, description="towcable SITL vehicle (JSBSim aircraft, towed cable, winch) over MAVLink 2.")
    ap.add_argument("scenario", nargs="?", default=None, help="scenario TOML (default: the paper scenario)")
    ap.add_argument("--speed", type=_number(0.0, MAX_SPEED, what=" (0 = as fast as possible)"),
                    default=1.0,
                    help="sim speed: 1 real time, 10 ten times faster, 0 as fast as possible (default 1)")
    ap.add_argument("--port", type=_number(0, 65535, integer=True), default=14540,
                    help="UDP port on 127.0.0.1 the companion connects to (default 14540; 0 = any free)")
    ap.add_argument("--out", type=_out, action="append", default=[], metavar="udp:HOST:PORT",
                    help="also push to this address (a ground station), or tcp:HOST:PORT: serve ground "
                         "stations over TCP there (port 0 = any free); repeatable")
    ap.add_argument("--log", metavar="DIR", default=None, help="write sim.tlog (every link), companion.tlog and gcs.tlog "
                                                        "(one per link), truth.csv, truth_nodes.csv here")
    ap.add_argument("--lockstep", action="store_true",
                    help="in GUIDED never run more than one setpoint period past the newest setpoint")
    ap.add_argument("--duration", type=_number(0.0, MAX_TIME_S, lo_open=True), default=None,
                    metavar="S",
                    help="exit after S seconds of sim time (default: run until SIGINT/SIGTERM)")
    ap.add_argument("--segments", type=_number(1, 400, integer=True), default=None,
                    help="override sim.segments of the scenario (1..400)")
    ap.add_argument("--signing-key", metavar="FILE", default=None,
                    help="MAVLink 2 signing with the key in FILE: exactly 32 raw bytes, or 64 hex digits "
                         "(+ one newline); see towcable/signing.py")
    f = ap.add_argument_group("fault injection (override the scenario's [sim] fields; times in sim seconds)")
    f.add_argument("--tlm-drop", type=_number(0.0, 1.0), default=None, metavar="P",
                   help="drop this fraction of what the sim sends on the companion link")
    f.add_argument("--tlm-latency", type=_number(0.0, 5.0), default=None, metavar="S",
                   help="add S seconds (sim time) of latency on the companion link")
    f.add_argument("--winch-stall-at", type=_floats(["T"]), default=None, metavar="T",
                   help="the winch drum stalls at sim time T")
    f.add_argument("--payload-gps-loss", type=_floats(["T", "DURATION"], duration=True),
                   default=None,
                   metavar="T,DURATION", help="the payload tracker reports no position from T for DURATION")
    f.add_argument("--gust", type=_floats(["T", "DURATION", "N", "E", "D"], duration=True,
                                          magnitude=MAX_GUST_MPS), default=None,
                   metavar="T,DURATION,N,E,D", help="a uniform gust of (N, E, D) m/s (velocity of the air)")
    f.add_argument("--seed", type=_number(0, 2**32 - 1, integer=True), default=None, metavar="N",
                   help="seed of the telemetry noise and drops (scenario sim.noise_seed)")
    return ap


def apply_fault_flags(scenario, args):
    """The scenario with its ``[sim]`` fault fields replaced by the flags given."""
    kw = {}
    if args.tlm_drop is not None:
        kw["telemetry_drop"] = args.tlm_drop
    if args.tlm_latency is not None:
        kw["telemetry_latency_s"] = args.tlm_latency
    if args.winch_stall_at is not None:
        kw["winch_stall_at_s"] = args.winch_stall_at[0]
    if args.payload_gps_loss is not None:
        kw["payload_gps_loss_at_s"], kw["payload_gps_loss_s"] = args.payload_gps_loss
    if args.gust is not None:
        kw["gust_at_s"], kw["gust_duration_s"] = args.gust[:2]
        kw["gust_ned_mps"] = list(args.gust[2:])
    if args.seed is not None:
        kw["noise_seed"] = args.seed
    if not kw:
        return scenario
    return dataclasses.replace(scenario, sim=dataclasses.replace(scenario.sim, **kw))


def check_log_dir(log_dir) -> Path:
    """Create ``log_dir`` and prove it writable (a temporary file), before anything is built."""
    d = Path(log_dir)
    try:
        if d.exists() and not d.is_dir():
            raise UserError(f"--log {log_dir}: not a directory")
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=d):
            pass
    except UserError:
        raise
    except OSError as exc:
        raise UserError(f"--log {log_dir}: cannot write there: {exc.strerror or exc}") from None
    return d


class SimRunner:
    """The sim's main loop: vehicle + endpoint + clock (+ lockstep gate, + logs).

    ``devices``: device classes for :class:`sim.vehicle.Vehicle` (tests may pass stand-ins).
    ``run()`` returns when :meth:`stop` is called or ``duration_s`` of sim time have passed.
    """

    def __init__(self, scenario, speed=1.0, port=14540, outs=(), log_dir=None, lockstep=False,
                 devices=None, segments=None, host="127.0.0.1", duration_s=None, network=True,
                 signing_key=None):
        from .mavlink_endpoint import MavlinkEndpoint
        from .mavlink_link import open_link
        from .mavlink_status import VehicleStatus
        from .params_table import build_table
        from .truth_log import Tlog, TruthLog
        from .vehicle import Vehicle

        if log_dir is not None:
            check_log_dir(log_dir)       # before the (slow) vehicle is built
        self.wall_epoch_s = time.time()
        self.vehicle = Vehicle(scenario, devices=devices, segments=segments)
        self.clock = SimClock(self.vehicle.dt_s, speed)
        self.gate = LockstepGate() if lockstep else None
        self.vehicle.setpoints_at_stamp = bool(lockstep)     # lockstep: a setpoint takes effect at its stamp
        self.links = []
        try:
            if network:
                self.links.append(open_link("companion", f"udpin:{host}:{port}"))
                for o in outs:
                    self.links.append(open_link("gcs", o))
        except OSError as exc:
            for lk in self.links:
                lk.close()
            raise UserError(f"cannot open a link ({host}:{port} or an --out): {exc.strerror or exc}") from None
        v = self.vehicle
        sim = scenario.sim
        for i, lk in enumerate(self.links):
            if signing_key is not None:
                lk.enable_signing(signing_key, link_id=i)
            if lk.name == "companion":
                lk.set_faults(lambda: (v.t_s, v.frame), drop=getattr(sim, "telemetry_drop", 0.0),
                              latency_s=getattr(sim, "telemetry_latency_s", 0.0),
                              seed=getattr(sim, "noise_seed", 0))
        self.tlog = self.truth = None
        if log_dir is not None:
            d = Path(log_dir)
            try:
                d.mkdir(parents=True, exist_ok=True)
                self.tlog = Tlog(d / "sim.tlog", self.wall_epoch_s)
                self.truth = TruthLog(d, self.vehicle, tlog=self.tlog)
                for i, lk in enumerate(self.links):
                    name = lk.name if i <= 1 else f"{lk.name}{i}"
                    lk.tlog = Tlog(d / f"{name}.tlog", self.wall_epoch_s)
            except OSError as exc:
                raise UserError(f"--log {log_dir}: {exc.strerror or exc}") from None
        status = VehicleStatus(self.vehicle.mode)
        self.params = build_table(self.vehicle, self.gate, self.links, status)
        self.endpoint = MavlinkEndpoint(self.vehicle, self.links, self.params, self.gate, self.tlog,
                                        self.wall_epoch_s, status=status)
        self.duration_s = duration_s
        self._stop = threading.Event()
        self.wall_run_s = 0.0
        self.held_wall_s = 0.0

    def ready_line(self) -> str:
        parts = []
        for lk in self.links:
            if lk.name == "companion":
                parts.append(f"companion udp:127.0.0.1:{lk.port}")
            elif lk.kind == "tcpin":
                parts.append(f"gcs tcp:{lk.device.split(':')[1]}:{lk.port}")
            else:
                parts.append(f"gcs udp:{lk.device.split(':', 1)[1]}")
        return f"{PROG} ready: " + ", ".join(parts) if parts else f"{PROG} ready: no links"

    def stop(self):
        self._stop.set()

    def run(self) -> None:
        v, clock, gate, ep = self.vehicle, self.clock, self.gate, self.endpoint
        prev_mode = v.mode
        w0 = w_boot = time.monotonic()
        clock.rebase()
        # lockstep: until a companion first takes the vehicle into GUIDED the sim flies in real time,
        # whatever --speed says, so a companion slow to connect does not find it far downrange
        pre_lockstep = gate is not None
        ep.send_due()
        try:
            while not self._stop.is_set():
                if self.duration_s is not None and v.t_s >= self.duration_s - 1e-9:
                    break
                ep.keepalive()           # the heartbeat's wall-clock floor, whatever sim time does
                # input is handled in the time before the next frame is due (at least POLL_MIN_S): a
                # flood of packets is dropped by the kernel instead of slowing the sim down
                ep.poll(time.monotonic() + max(POLL_MIN_S, min(clock.wait_s(), 0.05)))
                if ep.reboot_requested:  # a new flight from the initial state, as at start
                    self.reboot()
                    prev_mode, pre_lockstep, w_boot = v.mode, gate is not None, time.monotonic()
                    continue
                if v.mode != prev_mode:
                    pre_lockstep = self._mode_changed(pre_lockstep)
                    prev_mode = v.mode
                if pre_lockstep:
                    early = (w_boot + v.t_s) - time.monotonic()
                    if early > 0:
                        ep.wait(min(early, 0.05))
                        continue
                if gate is not None and v.mode == GUIDED:
                    expiries = gate.grace_expiries
                    if not gate.allows(v.t_s + v.dt_s):
                        th = time.monotonic()
                        ep.wait(min(0.02, max(1e-4, gate.remaining_grace_s())))
                        self.held_wall_s += time.monotonic() - th
                        continue
                    if gate.grace_expiries != expiries:
                        v.event(SEV_WARNING, f"Lockstep: no setpoint for {gate.grace_s:g} s wall, running on")
                wait = clock.wait_s()
                if wait > 0:
                    ep.wait(min(wait, 0.05))
                    continue
                v.step()
                clock.tick()
                if v.mode != prev_mode:   # the failsafe, or a lockstep GUIDED entry at its stamp, inside step()
                    pre_lockstep = self._mode_changed(pre_lockstep)
                    prev_mode = v.mode
                ep.send_due()
                if self.truth is not None:
                    self.truth.maybe_write()
        finally:
            self.wall_run_s = time.monotonic() - w0
            self.close()

    def _mode_changed(self, pre_lockstep):
        """The vehicle changed mode: entering GUIDED under lockstep arms the gate (the companion gets
        one period from now, or from its newest stamp if later) and ends the real-time start.  Returns
        the new ``pre_lockstep``."""
        v, gate = self.vehicle, self.gate
        if v.mode == GUIDED and gate is not None:
            gate.reset(max(v.t_s, gate.newest_stamp_s))
            if pre_lockstep:
                self.clock.rebase()
                return False
        return pre_lockstep

    def reboot(self) -> None:
        """The vehicle back at its initial state (t = 0, CRUISE), the clock, streams and logs with it;
        ``duration_s`` counts from the reboot.  The sim's loop stands still while the vehicle is built."""
        self.vehicle.reboot()
        self.clock.restart()
        if self.gate is not None:
            self.gate.reset(-math.inf)   # no stamp of the last flight holds or opens this one
        self.endpoint.rebooted()
        if self.truth is not None:
            self.truth.rebooted()
        self.endpoint.send_due()

    def close(self):
        if self.truth is not None:
            self.truth.close()
            self.truth = None
        if self.tlog is not None:
            self.tlog.close()
            self.tlog = None
        self.endpoint.close()


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        from towcable.params import load_scenario
        key = None
        if args.signing_key is not None:
            from towcable.signing import load_key
            key = load_key(args.signing_key, warn=lambda s: print(f"{PROG}: warning: {s}", file=sys.stderr))
        if args.log is not None:
            check_log_dir(args.log)
        scenario = apply_fault_flags(load_scenario(args.scenario), args)
        runner = SimRunner(scenario, speed=args.speed, port=args.port, outs=args.out, log_dir=args.log,
                           lockstep=args.lockstep, segments=args.segments, duration_s=args.duration,
                           signing_key=key)
    except UserError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130

    def _on_signal(signum, frame):
        runner.stop()
    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        print(runner.ready_line(), flush=True)
        runner.run()
    except UserError as exc:   # the flight became impossible (e.g. the winch or cable refused a state)
        print(f"{PROG}: error at t = {runner.vehicle.t_s:.2f} s: {exc}", file=sys.stderr)
        return 1
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
