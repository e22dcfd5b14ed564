"""A tiny MAVLink vehicle for the companion's tests (pymavlink on loopback, dynamic port).

Kinematic aircraft (straight flight along the commanded yaw at 50 m/s), a payload trailing 250 m
behind and 350 m below, a winch integrating the commanded rate; CRUISE / GUIDED / LOITER with the
protocol's custom modes; COMMAND_ACK for every command (or a refusal for chosen ones); the
setpoint-age failsafe (1 s of sim time -> LOITER + STATUSTEXT).  Its clock runs ``speed`` times
real time.  ``silent = True`` stops all its output (telemetry loss)."""
from __future__ import annotations

import math
import os
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
CRUISE, GUIDED, LOITER = 7, 15, 12


from companion.cmd_fly import free_udp_port  # noqa: E402,F401  (one free-port helper; tests import it from here too)


class FakeVehicle:
    def __init__(self, speed=4.0, refuse=(), dt=0.02, payload=True):
        self.port = free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=1, source_component=1)
        self.pay = M.MAVLink(self.conn, srcSystem=2, srcComponent=1)
        self.speed, self.dt = speed, dt
        self.refuse = set(refuse)
        self.payload = payload
        self.t = 0.0
        self.mode = CRUISE
        self.pos = [-2000.0, -200.0, -500.0]   # NED
        self.yaw = math.radians(10.0)
        self.V = 50.0
        self.line = 600.0
        self.rate = 0.0
        self.sp_stamp = None
        self.sp_count = 0
        self.sp_last = None
        self.winch_cmds = 0
        self.modes_seen = [CRUISE]
        self.silent = False
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self.th = threading.Thread(target=self._loop, daemon=True)

    def url(self):
        return f"udpout:127.0.0.1:{self.port}"

    def start(self):
        self.th.start()
        return self

    def stop(self):
        self._stop.set()
        self.th.join(2)
        self.conn.close()

    def _ack(self, cmd, ok=True):
        self.conn.mav.command_ack_send(cmd, M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED)

    def _set_mode(self, m):
        if self.mode != m:
            self.mode = m
            self.modes_seen.append(m)

    def _rx(self):
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                return
            typ = msg.get_type()
            if typ == "SET_ATTITUDE_TARGET":
                self.sp_count += 1
                self.sp_stamp = msg.time_boot_ms / 1000.0
                self.sp_last = (msg.q, msg.thrust)
                from pymavlink.quaternion import QuaternionBase
                self.yaw = QuaternionBase(list(msg.q)).euler[2]
            elif typ == "COMMAND_LONG":
                cmd = msg.command
                if cmd == M.MAV_CMD_DO_SET_MODE:
                    m = int(msg.param2)
                    ok = ("mode", m) not in self.refuse
                    if ok:
                        self._set_mode(m)
                        if m == GUIDED:
                            self.sp_stamp = self.t
                    self._ack(cmd, ok)
                elif cmd == 42600:
                    self.winch_cmds += 1
                    ok = "winch" not in self.refuse
                    if ok:
                        self.rate = msg.param4
                    self._ack(cmd, ok)
                else:
                    self._ack(cmd, cmd not in self.refuse)

    def _loop(self):
        w0 = time.monotonic()
        k = 0
        while not self._stop.is_set():
            self._rx()
            target = (time.monotonic() - w0) * self.speed
            if self.t + self.dt > target:
                time.sleep(0.001)
                continue
            self.t += self.dt
            k += 1
            vn, ve = self.V * math.cos(self.yaw), self.V * math.sin(self.yaw)
            self.pos[0] += vn * self.dt
            self.pos[1] += ve * self.dt
            if self.mode == GUIDED:
                self.line += self.rate * self.dt
                if self.sp_stamp is not None and self.t - self.sp_stamp > 1.0:
                    self._set_mode(LOITER)
                    if not self.silent:
                        self.conn.mav.statustext_send(M.MAV_SEVERITY_WARNING, b"setpoints stale: LOITER")
            if self.silent:
                continue
            ms = int(self.t * 1000)
            mav = self.conn.mav
            if k % int(round(1.0 / self.dt)) == 1:
                mav.heartbeat_send(M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_GENERIC,
                                   M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.mode, M.MAV_STATE_ACTIVE)
                if self.payload:
                    self.pay.heartbeat_send(M.MAV_TYPE_GENERIC, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
            mav.attitude_send(ms, 0.0, 0.08, self.yaw, 0, 0, 0)
            mav.local_position_ned_send(ms, self.pos[0], self.pos[1], self.pos[2], vn, ve, 0.0)
            mav.winch_status_send(ms * 1000, self.line, self.rate, 200.0, 0, 0, 0, 0)
            if k % 10 == 0:
                mav.system_time_send(int(time.time() * 1e6), ms)
            if self.payload and k % 5 == 0:
                c, s = math.cos(self.yaw), math.sin(self.yaw)
                self.pay.local_position_ned_send(ms, self.pos[0] - 250 * c, self.pos[1] - 250 * s,
                                                 self.pos[2] + 350.0, vn, ve, 0.0)
