"""Every ``towcable-sim`` flag's bad values (NaN, inf, negative, zero where meaningless, absurd,
malformed) are refused with one line on stderr and exit code 2, before a vehicle is built
(issue 15 item 6).  In-process (``sim.cli.main``); each case runs after ``--speed 0 --port 0
--duration 0.1`` so that a value wrongly accepted ends in a short flight, not a hang."""
from __future__ import annotations

import pytest

from sim.cli import build_parser, main

BAD = {
    "scenario": [["no/such/scenario.toml"]],
    "--speed": [["--speed", "nan"], ["--speed", "inf"], ["--speed", "-1"], ["--speed", "x"], ["--speed", "1e9"]],
    "--port": [["--port", "-1"], ["--port", "70000"], ["--port", "x"], ["--port", "1.5"]],
    "--out": [["--out", "serial:/dev/ttyS0:57600"], ["--out", "tcp:127.0.0.1:70000"], ["--out", "udp:127.0.0.1"], ["--out", "udp::14550"],
              ["--out", "udp:127.0.0.1:0"], ["--out", "udp:127.0.0.1:99999"], ["--out", "udp:127.0.0.1:x"],
              ["--out", "udp:no.such.host.invalid:14550"]],
    "--log": [["--log", "{file}"], ["--log", "/proc/forbidden"]],
    "--lockstep": [["--lockstep=1"]],
    "--duration": [["--duration", "nan"], ["--duration", "inf"], ["--duration", "0"], ["--duration", "-5"],
                   ["--duration", "x"], ["--duration", "1e30"]],
    "--segments": [["--segments", "0"], ["--segments", "-1"], ["--segments", "401"], ["--segments", "x"],
                   ["--segments", "2.5"]],
    "--signing-key": [["--signing-key", "{missing}"], ["--signing-key", "{file}"]],
    "--tlm-drop": [["--tlm-drop", "2"], ["--tlm-drop", "-0.1"], ["--tlm-drop", "nan"]],
    "--tlm-latency": [["--tlm-latency", "-1"], ["--tlm-latency", "6"], ["--tlm-latency", "nan"]],
    "--winch-stall-at": [["--winch-stall-at", "nan"], ["--winch-stall-at", "inf"], ["--winch-stall-at", "-1"],
                         ["--winch-stall-at", "1e30"]],
    "--payload-gps-loss": [["--payload-gps-loss", "1"], ["--payload-gps-loss", "-1,2"], ["--payload-gps-loss", "1,0"],
                           ["--payload-gps-loss", "1,nan"], ["--payload-gps-loss", "1,1e30"]],
    "--gust": [["--gust", "1,0,0,0,0"], ["--gust", "1,2,x,0,0"], ["--gust", "1,2,1e4,0,0"],
               ["--gust", "nan,1,0,0,0"], ["--gust", "1,2,0,0"]],
    "--seed": [["--seed", "one"], ["--seed", "-1"], ["--seed", str(2**64)], ["--seed", "1.5"]],
    "unknown": [["--bogus"]],
}
CASES = [(flag, args) for flag, cases in BAD.items() for args in cases]


def test_the_table_covers_every_flag():
    flags = {o for a in build_parser()._actions for o in a.option_strings if o.startswith("--") and o != "--help"}
    assert flags <= set(BAD), f"flags without bad-value cases: {sorted(flags - set(BAD))}"


@pytest.mark.parametrize("flag,args", CASES, ids=[f"{f}:{' '.join(a)}" for f, a in CASES])
def test_bad_value_one_line_exit_2(flag, args, tmp_path, capsys):
    afile = tmp_path / "a_file"
    afile.write_bytes(b"")
    args = [a.format(file=afile, missing=tmp_path / "missing") for a in args]
    code = main(["--speed", "0", "--port", "0", "--duration", "0.1", *args])
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.strip()]
    assert code == 2, (args, code, err)
    assert len(lines) == 1 and lines[0].startswith("towcable-sim: error:"), (args, err)
