"""Companion side of MAVLink 2 signing (``towcable companion|fly --signing-key FILE``).

The key file and pymavlink's signing set-up are shared with the sim (``towcable/signing.py``: exactly
32 raw bytes or 64 hex digits + one optional newline, nothing else; one-line errors, a warning when
group/others can read the file, monotonic wall-clock timestamps, forged-timestamp hardening).  This module is the glue the companion's
commands call:

    add_argument(ap)                      the --signing-key FILE option
    key = load(args.signing_key, PROG)    None without the option; UserError (one line) on a bad file
    sign(link.conn, key)                  on the open mavutil connection, before anything but heartbeats
    sim_args(args.signing_key)            ["--signing-key", /abs/FILE] for a child's command line

With a key, everything the companion sends is signed (link id COMPANION_LINK_ID), and what it receives
unsigned or wrongly signed (except HEARTBEAT and RADIO_STATUS) comes out of ``recv_match`` as BAD_DATA
with reason "Invalid signature" — filter messages by type.  The key is never printed or logged.
"""
from __future__ import annotations

import sys
from pathlib import Path

from towcable.signing import apply_signing, load_key

__all__ = ["COMPANION_LINK_ID", "add_argument", "load", "sign", "sim_args"]

COMPANION_LINK_ID = 1


def add_argument(ap) -> None:
    ap.add_argument("--signing-key", metavar="FILE", default=None,
                    help="MAVLink 2 signing with the key in FILE: exactly 32 raw bytes or 64 hex digits "
                         "(+ one newline); "
                         "the sim must use the same key")


def load(path, prog="towcable"):
    """The key in ``path`` (None if ``path`` is None); a readable-by-others warning goes to stderr."""
    if path is None:
        return None
    return load_key(path, warn=lambda s: print(f"{prog}: warning: {s}", file=sys.stderr))


def sign(conn, key, link_id: int = COMPANION_LINK_ID):
    """Sign on the mavutil connection ``conn`` with ``key`` (no-op when ``key`` is None)."""
    if key is None:
        return None
    return apply_signing(conn, key, link_id)


def sim_args(path) -> list[str]:
    """The ``--signing-key`` arguments (absolute path, never the key) that give a child process --
    towcable-sim or ``towcable companion`` -- the same key file."""
    return [] if path is None else ["--signing-key", str(Path(path).resolve())]
