"""Every flag of `towcable fly | companion | plan | trim | campaign` refuses bad values (NaN, inf,
negative, zero where meaningless, absurd, not a number) with one line on stderr and exit 2, before any
work starts (issue 15 item 6); good values parse.  The sim's flags: tests/test_sim_cli_flags.py.

Run in-process through ``companion.cli.main`` (the parse and the checks that precede any process or
solver), plus one end-to-end case: a bad ``--sim-arg`` is the sim's one line and exit 2 from fly."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from companion.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent
BAD_REAL = ["nan", "inf", "-inf", "x", ""]
MISSING = "/nonexistent/towcable/none.toml"

# (command, flag, bad values): each value alone on the command line must be refused
TABLE = [
    ("fly", "--speed", BAD_REAL + ["-1", "1e9"]),
    ("fly", "--timeout", BAD_REAL + ["-5", "0", "1e9"]),
    ("fly", "--gcs", ["udp:127.0.0.1", "serial:127.0.0.1:14550", "udp:127.0.0.1:0", "udp:127.0.0.1:70000", "udp::14550",
                      "udp:h:x"]),
    ("fly", "--out", [""]),
    ("fly", "--belief", ["", MISSING]),
    ("fly", "--belief-wind", ["", "gale", "TRUTH"]),
    ("fly", "--sim-arg", [""]),
    ("fly", "--mode", ["orbit", ""]),
    ("fly", "--signing-key", [MISSING]),
    ("fly", None, [MISSING]),                          # the scenario
    ("companion", "--nodes", ["-5", "0", "1", "2001", "1e9", "2.5", "x"]),
    ("companion", "--connect", ["udpout:127.0.0.1", "serial:/dev/x:1", "udpout:127.0.0.1:99999", "nonsense"]),
    ("companion", "--connect-timeout", BAD_REAL + ["-1", "0", "1e9"]),
    ("companion", "--latency", BAD_REAL + ["-0.5", "0", "1e9"]),
    ("companion", "--replan-period", BAD_REAL + ["-1", "0", "1e9"]),
    ("companion", "--out", [""]),
    ("companion", "--fly-dir", [""]),
    ("companion", "--mode", ["orbit", ""]),
    ("companion", "--signing-key", [MISSING]),
    ("companion", None, [MISSING]),
    ("plan", "--nodes", ["-5", "0", "1", "2001", "2.5", "nan", "x"]),
    ("plan", "--solver", ["snopt", ""]),
    ("plan", "--out", [""]),
    ("plan", "--mode", ["orbit", ""]),
    ("plan", None, [MISSING]),
    ("trim", "--speed", BAD_REAL + ["-1", "0", "1e9"]),
    ("trim", "--altitude", BAD_REAL + ["1e9", "-1e9"]),
    ("trim", "--heading", BAD_REAL + ["1e4", "-1e4"]),
    ("trim", "--links", ["0", "-1", "1e9", "2.5", "x"]),
    ("trim", None, [MISSING]),
    ("campaign", "--workers", ["0", "-1", "2000", "1.5", "x"]),
    ("campaign", "--scheduler", ["localhost:8786", "tcp://:8786", "tcp://h:x", "tcp://h:0"]),
    ("campaign", "--only", ["x", "-1", "", "1,,x"]),
    ("campaign", "--out", [""]),
    ("campaign", "--runs", ["0", "-1", "1.5", "x", "100000000"]),
    ("campaign", None, [MISSING]),
]
CASES = [(c, f, v) for c, f, vals in TABLE for v in vals]

# a good value of each flag above: must parse (the parse alone, nothing is run)
GOOD = {("fly", "--speed"): "0", ("fly", "--timeout"): "30", ("fly", "--gcs"): "udp:127.0.0.1:14550",
        ("fly", "--belief-wind"): "calm",
        ("companion", "--nodes"): "2", ("companion", "--connect"): "tcp:127.0.0.1:5760",
        ("companion", "--latency"): "0.85", ("plan", "--nodes"): "2000", ("plan", "--solver"): "fatrop",
        ("trim", "--speed"): "50", ("trim", "--altitude"): "-100", ("trim", "--heading"): "-360",
        ("trim", "--links"): "1", ("campaign", "--workers"): "1", ("campaign", "--scheduler"): "tcp://127.0.0.1:8786",
        ("campaign", "--only"): "0,3,7"}


def _argv(cmd, flag, value):
    spec = ["ci"] if cmd == "campaign" else []
    if flag is None:
        return [cmd, value]
    return [cmd, *spec, f"{flag}={value}"]


@pytest.mark.parametrize("cmd,flag,value", CASES, ids=[f"{c} {f or 'positional'}={v!r}" for c, f, v in CASES])
def test_bad_value_is_one_line_exit_2(cmd, flag, value, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)                  # nothing is written into the repository either way
    rc = main(_argv(cmd, flag, value))
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, (rc, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "error" in lines[0]
    assert list(tmp_path.iterdir()) == [] or flag in ("--out", "--fly-dir") or cmd == "fly", list(tmp_path.iterdir())


@pytest.mark.parametrize("cmd,flag", sorted(GOOD), ids=[f"{c} {f}" for c, f in sorted(GOOD)])
def test_good_value_parses(cmd, flag):
    ap = build_parser()
    args = ap.parse_args(_argv(cmd, flag, GOOD[(cmd, flag)]))
    assert args.command == cmd
    assert getattr(args, flag.lstrip("-").replace("-", "_")) is not None


def test_every_flag_is_in_the_table():
    """A new flag must come with its bad values here (the table covers each flag of each command)."""
    ap = build_parser()
    sub = next(a for a in ap._actions if a.__class__.__name__ == "_SubParsersAction")
    covered = {(c, f) for c, f, _ in TABLE}
    switches = {"--open-loop", "--lockstep", "--no-lockstep", "--no-figures", "--quiet", "--json", "--retry-failed", "--no-progress",
                "--help"}
    missing = []
    for cmd in ("fly", "companion", "plan", "trim", "campaign"):
        for act in sub.choices[cmd]._actions:
            opts = [o for o in act.option_strings if o.startswith("--")]
            if not opts:
                continue
            if opts[0] in switches:
                continue
            if (cmd, opts[0]) not in covered:
                missing.append((cmd, opts[0]))
    assert missing == [], f"flags without bad values in TABLE: {missing}"


def test_fly_with_a_bad_sim_arg_is_the_sims_line_and_exit_2(tmp_path):
    """The sim's own check of a passed-on flag: fly prints one line naming it, exit 2, nothing flown."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-m", "companion", "fly", "paper", "--out", str(tmp_path / "o"), "--quiet",
                        "--no-figures", "--speed", "0", "--sim-arg=--tlm-drop", "--sim-arg=5"],
                       capture_output=True, text=True, timeout=240, env=env, cwd=ROOT)
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stdout[-1500:], r.stderr[-1500:])
    assert len(err) == 1 and "sim:" in err[0] and "tlm-drop" in err[0], r.stderr
