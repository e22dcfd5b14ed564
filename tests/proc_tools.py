"""Test helper: which processes are still running with a given text in their command line (Linux /proc)."""
from pathlib import Path


def pids_with(text):
    """[(pid, command line)] of every process whose command line contains ``text``."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmd:
            out.append((int(d.name), cmd))
    return out


def stop_by_pid(p, timeout=10.0):
    """Stop the subprocess.Popen ``p`` by its PID: SIGTERM, then SIGKILL if it does not exit in
    ``timeout`` s; returns its exit code."""
    import os
    import signal
    import subprocess
    if p.poll() is None:
        os.kill(p.pid, signal.SIGTERM)
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            os.kill(p.pid, signal.SIGKILL)
            p.wait(5)
    return p.returncode
