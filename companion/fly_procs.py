"""The processes of ``towcable fly``: starting, watching and stopping the companion and the sim.

    free_udp_port()          a free loopback UDP port
    Child(name, argv, ...)   a child in its own session whose output lines are relayed and searchable;
                             it gets SIGTERM if fly dies, even by SIGKILL (PR_SET_PDEATHSIG, Linux);
                             ``stop()`` sends SIGINT, then SIGTERM, then SIGKILL, by PID
    truth_mode(path)         the vehicle's mode in the newest complete row of the sim's truth.csv
    wait_out_of_guided(...)  wait until the vehicle has left GUIDED (its own failsafe or the companion's
                             LOITER), read from truth.csv, before its sim is stopped
    StopSignals              SIGINT / SIGTERM (to fly, or to the companion): the first one ends the flight
                             (KeyboardInterrupt in the main thread), later ones are recorded but do not
                             break the clean-up
"""
from __future__ import annotations

import os
import queue
import re
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

__all__ = ["free_udp_port", "Child", "truth_mode", "wait_out_of_guided", "StopSignals", "signal_name"]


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


def signal_name(returncode) -> str:
    """'SIGKILL' for a return code of -9, 'exit code N' otherwise."""
    if returncode is not None and returncode < 0:
        try:
            return signal.Signals(-returncode).name
        except ValueError:
            return f"signal {-returncode}"
    return f"exit code {returncode}"


class Child:
    """A child process whose output lines are relayed (and searchable) from a reader thread."""

    def __init__(self, name, argv, echo, env=None, log_path=None):
        self.name = name
        self.log = open(log_path, "w", buffering=1) if log_path else None
        self.lines = queue.Queue()
        self.all = []
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
                                  stdin=subprocess.DEVNULL, start_new_session=True, env=env,
                                  preexec_fn=_die_with_parent)
        self.echo = echo
        self.th = threading.Thread(target=self._read, daemon=True)
        self.th.start()

    @property
    def pid(self):
        return self.p.pid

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
        """The first line matching ``pattern`` within ``timeout`` s (a match), or None (timeout or EOF)."""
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

    def error_line(self):
        """The child's last line holding 'error', or its last line, or ''."""
        self.th.join(1.0)
        for line in reversed(self.all):
            if "error" in line:
                return line.strip()
        return self.all[-1].strip() if self.all else ""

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
            self.log = None
        return self.p.returncode


def truth_mode(path):
    """The mode column of the newest complete row of truth.csv (None without one)."""
    try:
        with open(path, "rb") as fh:
            head = fh.readline().decode(errors="replace").strip().split(",")
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - 8192))
            tail = fh.read().decode(errors="replace")
    except OSError:
        return None
    if "mode" not in head:
        return None
    k = head.index("mode")
    lines = tail.split("\n")[:-1]             # the last one: partial, or empty after the final newline
    if size > 8192:
        lines = lines[1:]                       # the first one: cut by the seek
    for line in reversed(lines):
        cells = line.split(",")
        if len(cells) == len(head) and cells != head:
            return cells[k]
    return None


def wait_out_of_guided(truth_csv, sim, timeout_s, poll_s=0.05):
    """Wait until truth.csv shows the vehicle out of GUIDED (or the sim gone, or ``timeout_s``).
    Returns the mode seen last (None if none)."""
    t_end = time.monotonic() + timeout_s
    mode = truth_mode(Path(truth_csv))
    while mode == "GUIDED" and sim.p.poll() is None and time.monotonic() < t_end:
        time.sleep(poll_s)
        mode = truth_mode(Path(truth_csv))
    return mode


class StopSignals:
    """SIGINT and SIGTERM while installed: the first raises KeyboardInterrupt (``first`` names it), unless
    ``hold()`` was called; every one is counted in ``seen``; ``on_signal(name)`` is called first."""

    def __init__(self, on_signal=None):
        self.first = None
        self.seen = []
        self.on_signal = on_signal
        self._held = False
        self._old = {}

    def hold(self):
        """From now on signals are only recorded (a clean-up in progress must not be cut)."""
        self._held = True

    def _handler(self, signum, frame):
        name = signal.Signals(signum).name
        self.seen.append(name)
        if self.on_signal is not None:
            self.on_signal(name)
        if self.first is None and not self._held:
            self.first = name
            self._held = True
            raise KeyboardInterrupt

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False
