"""``towcable`` command line: one sub-command per module ``companion/cmd_<name>.py``.

Each such module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
Exit codes (companion/cli_types.py, README "Exit codes"): 0 done / met, 1 flown but not met, aborted
or interrupted (Ctrl-C), 2 a user mistake (:class:`towcable.errors.UserError` or a bad flag: one line),
3 an internal error (the traceback, then one line).
"""
from __future__ import annotations

import importlib
import sys
import traceback

from towcable.errors import UserError

from .cli_types import EXIT_INTERNAL, EXIT_NOT_MET, EXIT_USER, Parser, one_line, print_error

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


def build_parser(cmds=None):
    cmds = _available() if cmds is None else cmds
    ap = Parser(prog="towcable", description="Aircraft-towed cable tip guidance (companion side).")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    for name, mod in cmds.items():
        sp = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(sp)
    return ap


def main(argv=None) -> int:
    cmds = _available()
    ap = build_parser(cmds)
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or (argv[0] not in cmds and argv[0] not in ("-h", "--help")):
        if "fly" not in cmds:
            ap.print_help()
            return EXIT_USER
        argv = ["fly"] + argv            # fly is the default command
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:            # a bad flag (one line, 2) or --help (0)
        return exc.code if isinstance(exc.code, int) else EXIT_USER
    prog = f"towcable {args.command}"
    try:
        return int(cmds[args.command].run(args) or 0)
    except UserError as exc:
        print_error(prog, exc)
        return EXIT_USER
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_NOT_MET
    except Exception as exc:             # a fault of towcable itself, not of the user
        traceback.print_exc()
        print(f"{prog}: internal error: {one_line(exc)}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
