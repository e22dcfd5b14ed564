"""``towcable`` command line: one sub-command per module ``companion/cmd_<name>.py``.

Each such module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
User mistakes (:class:`towcable.errors.UserError`) print one line and exit 2; Ctrl-C exits 130.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from towcable.errors import UserError

COMMANDS = ["trim", "plan", "companion", "fly", "campaign"]


def _available():
    out = {}
    for name in COMMANDS:
        try:
            out[name] = importlib.import_module(f"companion.cmd_{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"companion.cmd_{name}":
                raise
    return out


def main(argv=None) -> int:
    cmds = _available()
    ap = argparse.ArgumentParser(prog="towcable", description="Aircraft-towed cable tip guidance (companion side).")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    for name, mod in cmds.items():
        sp = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(sp)
    args = ap.parse_args(argv)
    if args.command is None:
        if "fly" in cmds:
            args = ap.parse_args(["fly"] + list(argv or []))
        else:
            ap.print_help()
            return 2
    try:
        return int(cmds[args.command].run(args) or 0)
    except UserError as exc:
        print(f"towcable {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"towcable {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
