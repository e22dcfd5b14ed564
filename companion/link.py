"""The companion's MAVLink link to the vehicle (docs/protocol.md), pymavlink for every byte.

* Identity: system 1, component 191 (MAV_COMP_ID_ONBOARD_COMPUTER), HEARTBEAT 1 Hz as
  MAV_TYPE_ONBOARD_CONTROLLER / MAV_AUTOPILOT_INVALID (a heartbeat thread).
* A receive thread decodes everything, keeps the vehicle clock (``t_sim`` [s] = the newest
  time_boot_ms / time_usec of system 1, i.e. sim time), the modes of both systems, the STATUSTEXTs
  and COMMAND_ACKs, and hands each message to the subscribers (the estimator).  Each message carries
  ``_rx_wall`` (monotonic wall time it was handled) and ``_rx_backlog``: True if more of the vehicle's
  bytes were already waiting (in the socket or pymavlink's buffer) when it was handled, i.e. the
  receive thread is behind the vehicle and the message is stale by a host-dependent amount (the
  TIMESYNC burst, companion/latency.py, is not stamped with such a message).
* ``wait_for_systems``: vehicle (sysid 1) and payload tracker (sysid 2) heartbeats within a timeout,
  else :class:`UserError` naming the URL (the CLI exits 2).
* ``command``: COMMAND_LONG, waits for its COMMAND_ACK (wall-clock timeout), retries with the
  confirmation counter incremented; a refusal or silence raises :class:`CommandRefused`.  On a lossy
  link (dropped ACKs / PARAM_VALUEs) the early tries wait only ``_early(timeout)`` (0.15 x, >= 0.1 s),
  the last one the full timeout: a lost answer costs a fraction of a second, not the whole timeout
  (at --speed 0 the sim flies on in CRUISE meanwhile).
* Fire-and-forget senders for the streams: SET_ATTITUDE_TARGET, MAV_CMD_DO_WINCH rate control, TIMESYNC
  requests (companion/latency.py).
Sends from several threads are serialised by a lock (pymavlink's packer is not thread-safe).
* Vehicle restart: a vehicle time stamp more than ``restart_back_s`` (1 s) *behind* the newest one
  (a restarted sim counts from 0 again) sets ``restart_seen`` = (unix wall, monotonic wall, old
  t_sim, new t) once; the vehicle clock ``t_sim`` never goes back (later stamps of the new vehicle
  are ignored by it).
"""
from __future__ import annotations

import os
import select
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from towcable.errors import UserError  # noqa: E402
from towcable.modes import MODE_NAMES, MODES  # noqa: E402  (ArduPlane custom-mode numbers)

mavlink = mavutil.mavlink

__all__ = ["Link", "CommandRefused", "MODES", "mavlink"]

MAV_CMD_DO_WINCH = 42600
ACCEPTED = (mavlink.MAV_RESULT_ACCEPTED,)


def _early(timeout_s, attempt, retries):
    """Wall time to wait for the answer of try ``attempt`` (0-based) of ``retries + 1``."""
    return timeout_s if attempt >= retries else min(timeout_s, max(0.1, 0.15 * timeout_s))


def vehicle_stamp_s(msg):
    """The vehicle time [s] a message is stamped with (time_boot_ms, or WINCH_STATUS's time_usec), or None."""
    if hasattr(msg, "time_boot_ms"):
        return msg.time_boot_ms * 1e-3
    if msg.get_type() == "WINCH_STATUS":
        return msg.time_usec * 1e-6
    return None


class CommandRefused(Exception):
    """The vehicle refused (or never acknowledged) a command."""


class Link:
    def __init__(self, url, source_system=1, source_component=191, vehicle_sysid=1, payload_sysid=2,
                 signing_key=None):
        self.url = url
        self.signing_key = signing_key   # 32 bytes or None (never printed)
        self.vsys, self.psys = vehicle_sysid, payload_sysid
        self._src = (source_system, source_component)
        self.conn = None
        self._send_lock = threading.Lock()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._threads = []
        self.subscribers = []
        self.t_sim = None              # vehicle sim time [s]
        self.t_sim_wall = None         # wall time (monotonic) when t_sim last advanced
        self.last_rx_wall = None       # wall time of the last message from the vehicle
        self.heartbeats = {}           # sysid -> (wall time, custom_mode, base_mode)
        self.statustexts = []          # (t_sim, severity, text)
        self.acks = []                 # (command, result, wall time)
        self.latest = {}               # (sysid, type) -> msg
        self.rx_count = 0
        self.tx_counts = {}
        self.restart_back_s = 1.0
        self.restart_seen = None       # (time.time(), time.monotonic(), t_sim before, t after)

    # ---------------------------------------------------------------- lifecycle
    def open(self):
        try:
            self.conn = mavutil.mavlink_connection(self.url, source_system=self._src[0],
                                                   source_component=self._src[1], autoreconnect=False)
        except Exception as exc:  # bad URL / port in use: the user's to fix
            raise UserError(f"cannot open MAVLink connection {self.url!r}: {exc}") from None
        self.conn.mav.robust_parsing = True
        from . import signing
        signing.sign(self.conn, self.signing_key)
        for target in (self._rx_loop, self._hb_loop):
            th = threading.Thread(target=target, name=f"link-{target.__name__}", daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def close(self):
        self._stop.set()
        for th in self._threads:
            th.join(timeout=1.0)
        if self.conn is not None:
            try:
                self.conn.close()
            except Exception:
                pass

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    # ---------------------------------------------------------------- threads
    def heartbeat(self):
        self._send(lambda mav: mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                 mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE))

    def _hb_loop(self):
        while not self._stop.is_set():
            self.heartbeat()
            # faster until the vehicle answers (udpout: it learns our address from what we send)
            self._stop.wait(1.0 if self.vsys in self.heartbeats else 0.2)

    def _rx_loop(self):
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, ValueError):
                if self._stop.is_set():
                    return
                time.sleep(0.01)
                continue
            if msg is None:
                continue
            typ = msg.get_type()
            if typ == "BAD_DATA":
                continue
            self._handle(msg, typ)

    def _handle(self, msg, typ):
        now = time.monotonic()
        src = msg.get_srcSystem()
        self.rx_count += 1
        msg._rx_wall = now
        msg._rx_backlog = self._backlogged()
        self.latest[(src, typ)] = msg
        if src == self.vsys:
            self.last_rx_wall = now
        if typ == "HEARTBEAT" and msg.get_srcComponent() != self._src[1]:
            self.heartbeats[src] = (now, msg.custom_mode, msg.base_mode)
        elif typ == "COMMAND_ACK":
            self.acks.append((msg.command, msg.result, now))
        elif typ == "STATUSTEXT" and src == self.vsys:
            self.statustexts.append((self.t_sim, msg.severity, msg.text))
        t = vehicle_stamp_s(msg) if src == self.vsys else None
        for fn in self.subscribers:
            try:
                fn(msg)
            except Exception as exc:  # a subscriber bug must not kill the link
                self.statustexts.append((self.t_sim, -1, f"companion subscriber error: {exc!r}"))
        with self._cond:
            if t is not None and self.t_sim is not None and t < self.t_sim - self.restart_back_s \
                    and self.restart_seen is None:
                self.restart_seen = (time.time(), now, self.t_sim, t)
            if t is not None and (self.t_sim is None or t > self.t_sim):
                self.t_sim = t
                self.t_sim_wall = now
            self._cond.notify_all()

    def _backlogged(self):
        """More received bytes already waiting to be parsed (module docstring ``_rx_backlog``)?"""
        conn = self.conn
        try:
            if conn.mav.buf_len() > 0:
                return True
            port = getattr(conn, "port", None)
            return port is not None and bool(select.select([port], [], [], 0)[0])
        except (AttributeError, OSError, ValueError):
            return False

    def wait_clock(self, after, timeout):
        """Block until the vehicle clock exceeds ``after`` [s] or ``timeout`` wall seconds pass."""
        with self._cond:
            return self._cond.wait_for(lambda: self.t_sim is not None and self.t_sim > after, timeout)

    # ---------------------------------------------------------------- queries
    def mode(self, sysid=None):
        hb = self.heartbeats.get(self.vsys if sysid is None else sysid)
        return None if hb is None else hb[1]

    def mode_name(self):
        m = self.mode()
        return MODE_NAMES.get(m, str(m))

    def wait_for_systems(self, timeout_s=10.0, need_payload=True):
        """Wait for the vehicle's (and the payload tracker's) HEARTBEAT; UserError naming the URL."""
        t_end = time.monotonic() + timeout_s
        need = [self.vsys] + ([self.psys] if need_payload else [])
        while time.monotonic() < t_end:
            if all(s in self.heartbeats for s in need):
                return
            time.sleep(0.05)
        missing = [("vehicle (system %d)" % s) if s == self.vsys else ("payload tracker (system %d)" % s)
                   for s in need if s not in self.heartbeats]
        raise UserError(f"no heartbeat from the {' or the '.join(missing)} on {self.url} within "
                        f"{timeout_s:g} s (is the sim running and serving that address?)")

    def wait_mode(self, mode, timeout_s=3.0):
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if self.mode() == mode:
                return True
            time.sleep(0.02)
        return False

    # ---------------------------------------------------------------- sending
    def _send(self, fn):
        with self._send_lock:
            fn(self.conn.mav)

    def command(self, cmd, *params, target=None, retries=3, timeout_s=1.0, name=None):
        """COMMAND_LONG ``cmd`` with up to 7 params; waits for its ACK.  Returns the result."""
        name = name or str(cmd)
        p = list(params) + [0.0] * (7 - len(params))
        ts, tc = target or (self.vsys, 1)
        last = None
        for attempt in range(retries + 1):
            t0 = time.monotonic()
            self._send(lambda mav: mav.command_long_send(ts, tc, cmd, attempt, *p))
            while time.monotonic() - t0 < _early(timeout_s, attempt, retries):
                for c, r, tw in reversed(self.acks):
                    if c == cmd and tw >= t0:
                        if r in ACCEPTED:
                            return r
                        if r == mavlink.MAV_RESULT_IN_PROGRESS:
                            continue
                        last = r
                        raise CommandRefused(f"vehicle refused {name}: "
                                             f"{mavlink.enums['MAV_RESULT'][r].name if r in mavlink.enums['MAV_RESULT'] else r}")
                time.sleep(0.01)
        raise CommandRefused(f"no COMMAND_ACK for {name} from system {ts} after {retries + 1} tries "
                             f"({timeout_s:g} s each){'' if last is None else f'; last result {last}'}")

    def set_mode(self, mode, **kw):
        m = MODES[mode] if isinstance(mode, str) else int(mode)
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, m,
                            name=f"DO_SET_MODE {MODE_NAMES.get(m, m)}", **kw)

    def send_command(self, cmd, *params, target=None):
        """COMMAND_LONG ``cmd`` sent once, its ACK not waited for (a vehicle holding its answers back)."""
        p = list(params) + [0.0] * (7 - len(params))
        ts, tc = target or (self.vsys, 1)
        self._send(lambda mav: mav.command_long_send(ts, tc, cmd, 0, *p))

    def set_message_interval(self, msg_id, rate_hz, target=None, ack=True, **kw):
        """MAV_CMD_SET_MESSAGE_INTERVAL; ``ack`` False: sent once, unacknowledged (``send_command``)."""
        if not ack:
            return self.send_command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz, target=target)
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz, target=target,
                            name=f"SET_MESSAGE_INTERVAL {msg_id} {rate_hz:g} Hz", **kw)

    def send_attitude(self, t_sim_s, q, thrust, type_mask=0x07):
        """SET_ATTITUDE_TARGET stamped with the vehicle time it was computed for (body rates ignored)."""
        ms = int(round(t_sim_s * 1000.0)) & 0xFFFFFFFF
        self._send(lambda mav: mav.set_attitude_target_send(ms, self.vsys, 1, type_mask, list(q),
                                                            0.0, 0.0, 0.0, float(thrust)))
        self.tx_counts["SET_ATTITUDE_TARGET"] = self.tx_counts.get("SET_ATTITUDE_TARGET", 0) + 1

    def send_timesync(self, ts1_ns):
        """A TIMESYNC request (tc1 = 0) stamped ``ts1_ns`` (companion/latency.py)."""
        self._send(lambda mav: mav.timesync_send(0, int(ts1_ns)))
        self.tx_counts["TIMESYNC"] = self.tx_counts.get("TIMESYNC", 0) + 1

    def send_winch_rate(self, rate_mps, instance=1):
        """MAV_CMD_DO_WINCH rate control, positive = pay out; the ACK is not awaited (stream)."""
        self._send(lambda mav: mav.command_long_send(self.vsys, 1, MAV_CMD_DO_WINCH, 0, instance, 2, 0.0,
                                                     float(rate_mps), 0, 0, 0))
        self.tx_counts["DO_WINCH"] = self.tx_counts.get("DO_WINCH", 0) + 1

    def _param_echo(self, name, t0):
        """The vehicle's newest PARAM_VALUE for ``name`` if it arrived after wall time ``t0``, else None."""
        m = self.latest.get((self.vsys, "PARAM_VALUE"))
        pid = getattr(m, "param_id", None) if m is not None else None
        if isinstance(pid, bytes):
            pid = pid.decode(errors="replace")
        if pid is not None and pid.rstrip("\x00") == name and getattr(m, "_rx_wall", 0) >= t0:
            return m
        return None

    def param_get(self, name, timeout_s=1.0, retries=2):
        """PARAM_REQUEST_READ -> value (float), or None if the vehicle does not answer."""
        for attempt in range(retries + 1):
            t0 = time.monotonic()
            self._send(lambda mav: mav.param_request_read_send(self.vsys, 1, name.encode(), -1))
            while time.monotonic() - t0 < _early(timeout_s, attempt, retries):
                m = self._param_echo(name, t0)
                if m is not None:
                    return float(m.param_value)
                time.sleep(0.01)
        return None

    def param_set(self, name, value, timeout_s=1.0, retries=2):
        """PARAM_SET, confirmed by the PARAM_VALUE echo; raises CommandRefused if not."""
        for attempt in range(retries + 1):
            t0 = time.monotonic()
            self._send(lambda mav: mav.param_set_send(self.vsys, 1, name.encode(), float(value),
                                                      mavlink.MAV_PARAM_TYPE_REAL32))
            while time.monotonic() - t0 < _early(timeout_s, attempt, retries):
                m = self._param_echo(name, t0)
                if m is not None:
                    if abs(float(m.param_value) - float(value)) <= 1e-4 * max(1.0, abs(float(value))):
                        return float(m.param_value)
                    raise CommandRefused(f"vehicle kept {name} = {m.param_value} (asked {value})")
                time.sleep(0.01)
        raise CommandRefused(f"no PARAM_VALUE for {name} after {retries + 1} tries")

    def winch_refusals(self, since_wall):
        return [r for c, r, tw in self.acks if c == MAV_CMD_DO_WINCH and tw >= since_wall
                and r not in ACCEPTED and r != mavlink.MAV_RESULT_IN_PROGRESS]
