"""The command line's value types and its one-line errors, shared by every ``towcable`` command.

Each factory returns an argparse ``type=`` callable that accepts a string and returns the value, or
raises ``argparse.ArgumentTypeError`` with the reason and the value given; :class:`Parser` turns any
argparse error into one line, ``towcable COMMAND: error: argument --flag: <reason>``, exit 2.

    real(lo, hi, lo_open=False)   a finite float in [lo, hi] ((lo, hi] with lo_open): NaN, inf refused
    integer(lo, hi)               an int in [lo, hi] ("1.5", "1e3" refused)
    mavlink_url()                 a pymavlink URL the companion can open: udp/udpin/udpout/tcp/tcpin:HOST:PORT
                                  (PORT in 1..65535)
    gcs_url()                     where ``fly`` streams to a ground station: udp/udpout:HOST:PORT, or
                                  serves ground stations: tcp:HOST:PORT
    dask_address()                a Dask scheduler address SCHEME://HOST:PORT
    index_list()                  run indices "0,3,7" (each >= 0)
    text(what)                    any non-empty string without NUL or newline (paths, sim arguments)
"""
from __future__ import annotations

import argparse
import math
import sys

__all__ = ["Parser", "real", "integer", "mavlink_url", "gcs_url", "dask_address", "index_list", "text",
           "EXIT_MET", "EXIT_NOT_MET", "EXIT_USER", "EXIT_INTERNAL"]

# the exit codes of every towcable command (README "Exit codes")
EXIT_MET = 0          # done: a flight met its verdict, a plan converged, a campaign's runs all flew
EXIT_NOT_MET = 1      # flown but not met, aborted or interrupted; a plan that failed; a campaign run failed
EXIT_USER = 2         # a user mistake (bad flag, params file, scenario that cannot fly): one line
EXIT_INTERNAL = 3     # a fault of towcable itself (a traceback, then one line)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) and exit code 2; sub-parsers inherit it."""

    def error(self, message):
        msg = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {msg}\n")


def _fmt(lo, hi, lo_open):
    left = "(" if lo_open else "["
    return f"{left}{lo:g}, {hi:g}]"


def real(lo: float, hi: float, lo_open: bool = False):
    """A finite number in [lo, hi] (or (lo, hi] with ``lo_open``)."""
    def parse(s):
        try:
            v = float(s)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"not a number: {s!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be a finite number (got {s!r})")
        if v < lo or v > hi or (lo_open and v == lo):
            raise argparse.ArgumentTypeError(f"must be in {_fmt(lo, hi, lo_open)} (got {s})")
        return v
    parse.__name__ = "number"
    return parse


def integer(lo: int, hi: int):
    """An integer in [lo, hi]."""
    def parse(s):
        try:
            v = int(str(s).strip(), 10)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"not an integer: {s!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be an integer in [{lo}, {hi}] (got {v})")
        return v
    parse.__name__ = "integer"
    return parse


def _host_port(s, schemes, example):
    parts = str(s).split(":")
    if len(parts) != 3 or parts[0] not in schemes or not parts[1] or not parts[2].isdigit() \
            or not 1 <= int(parts[2]) <= 65535:
        raise argparse.ArgumentTypeError(f"expected {'|'.join(schemes)}:HOST:PORT with PORT in 1..65535, "
                                         f"e.g. {example} (got {s!r})")
    return str(s)


def mavlink_url():
    """A pymavlink connection URL of a network vehicle."""
    def parse(s):
        return _host_port(s, ("udp", "udpin", "udpout", "tcp", "tcpin"), "udpout:127.0.0.1:14540")
    parse.__name__ = "URL"
    return parse


def gcs_url():
    """Where ``towcable fly`` has the sim stream to a ground station."""
    def parse(s):
        return _host_port(s, ("udp", "udpout", "tcp", "tcpin"), "udp:127.0.0.1:14550")
    parse.__name__ = "URL"
    return parse


def dask_address():
    def parse(s):
        scheme, sep, rest = str(s).partition("://")
        host, _, port = rest.rpartition(":")
        if not sep or not scheme.isalpha() or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
            raise argparse.ArgumentTypeError(f"expected an address like tcp://127.0.0.1:8786 (got {s!r})")
        return str(s)
    parse.__name__ = "address"
    return parse


def index_list():
    def parse(s):
        try:
            out = [int(x, 10) for x in str(s).split(",") if x.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected run indices like 0,3,7 (got {s!r})") from None
        if not out or min(out) < 0:
            raise argparse.ArgumentTypeError(f"expected run indices >= 0 like 0,3,7 (got {s!r})")
        return out
    parse.__name__ = "indices"
    return parse


def text(what: str = "value"):
    """A non-empty string without NUL or line breaks (a path or an argument handed on)."""
    def parse(s):
        s = str(s)
        if not s or any(c in s for c in "\0\n\r"):
            raise argparse.ArgumentTypeError(f"{what} must be non-empty, one line, without NUL (got {s!r})")
        return s
    parse.__name__ = what
    return parse


def one_line(exc: BaseException) -> str:
    """An exception as one line of text (for the internal-error message)."""
    return " ".join(f"{type(exc).__name__}: {exc}".split())[:300]


def print_error(prog: str, msg: str) -> None:
    print(f"{prog}: error: {' '.join(str(msg).split())}", file=sys.stderr)
