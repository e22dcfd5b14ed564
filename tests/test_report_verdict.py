"""The flight verdict (companion/verdict.py) and report.json's provenance (companion/report.py), on
truth logs written here with the sim's own column list (sim/truth_log.py TRUTH_COLUMNS) and
events.csv columns (sim/ground_strike.py EVENT_COLUMNS): a straight tip pass at a known distance from
the target, then one limit broken at a time, each judged against the scenario's own thresholds."""
import csv
import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from companion.report import build_report, flight_report, provenance, write_json, MANIFEST
from companion.verdict import judge
from sim.ground_strike import EVENT_COLUMNS
from sim.truth_log import TRUTH_COLUMNS
from towcable.errors import ParamsError
from towcable.params import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCN = load_scenario("paper")
TG = np.array(SCN.target.position_m, float)


def _truth(tmp, miss_m=1.0, n=201, edit=None, modes=None):
    """truth.csv: the tip flies straight along North through (target + miss_m East, at the target's
    height) at 40 m/s; aircraft 400 m above and behind at 50 m/s airspeed; all heights comfortable.
    ``edit(rows)`` changes columns (dict of arrays) before writing."""
    t = np.linspace(0.0, 20.0, n)
    tip_n = TG[0] + 40.0 * (t - 10.0)
    cols = {c: np.zeros(n) for c in TRUTH_COLUMNS if c != "mode"}
    cols.update(t_s=t, tip_n_m=tip_n, tip_e_m=np.full(n, TG[1] + miss_m), tip_d_m=np.full(n, -TG[2]),
                tip_vn_mps=np.full(n, 40.0), n_m=tip_n - 500.0, e_m=np.full(n, TG[1]), d_m=np.full(n, -450.0),
                joint_n_m=tip_n - 250, joint_e_m=np.full(n, TG[1]), joint_d_m=np.full(n, -200.0),
                airspeed_mps=np.full(n, 50.0), tip_agl_m=np.full(n, 50.0), joint_agl_m=np.full(n, 200.0),
                aircraft_agl_m=np.full(n, 450.0), cable_min_agl_m=np.full(n, 30.0), tension_N=np.full(n, 3000.0))
    mode = list(modes) if modes is not None else ["GUIDED"] * n
    if edit is not None:
        edit(cols, mode)
    tmp.mkdir(parents=True, exist_ok=True)
    with open(tmp / "truth.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRUTH_COLUMNS)
        for i in range(n):
            w.writerow([mode[i] if c == "mode" else f"{cols[c][i]:.6g}" for c in TRUTH_COLUMNS])
    with open(tmp / "events.csv", "w", newline="") as fh:
        csv.writer(fh).writerow(EVENT_COLUMNS)
    return tmp / "truth.csv"


def _companion(tmp, **kw):
    doc = {"exit_reason": "completed", "exit_code": 0, "guided_t0_s": 0.0, "guided_t1_s": 20.0, "replan_count": 10,
           "replans_attempted": 10, "open_loop": False, "failsafes": []}
    doc.update(kw)
    write_json(tmp / "companion.json", doc)
    return tmp / "companion.json"


def _report(tmp, scenario=SCN, abort=None, **comp):
    return build_report(tmp, scenario, _companion(tmp, **comp), tmp / "truth.csv", abort=abort)


def test_a_pass_within_tolerance_is_met(tmp_path):
    _truth(tmp_path, miss_m=1.2)
    rep = _report(tmp_path)
    v = rep["verdict"]
    assert rep["miss_m"] == pytest.approx(1.2, abs=1e-6)           # the straight pass's analytic distance
    assert v["met"] and v["outcome"] == "flown" and v["violations"] == []
    assert v["summary"].startswith("met: missed by 1.20 m (tolerance 3 m)")


def test_the_tolerance_is_the_scenarios(tmp_path):
    _truth(tmp_path, miss_m=4.0)
    v = _report(tmp_path)["verdict"]
    assert not v["met"] and v["violations"][0]["kind"] == "miss" and v["summary"] == "missed by 4.00 m (tolerance 3 m)"
    wide = dataclasses.replace(SCN, target=dataclasses.replace(SCN.target, tolerance_m=5.0))
    assert _report(tmp_path, scenario=wide)["verdict"]["met"]


def test_a_ground_strike_anywhere_breaks_the_verdict(tmp_path):
    _truth(tmp_path, miss_m=0.5)
    with open(tmp_path / "events.csv", "a", newline="") as fh:
        row = {"t_s": 10.0, "event": "ground_strike", "what": "payload", "node": 20, "arc_m": 0, "n_m": TG[0],
               "e_m": 0.5, "d_m": 0.0, "agl_m": 0.4, "speed_mps": 36.2, "force_N": 0}
        csv.writer(fh).writerow([row.get(c, "") for c in EVENT_COLUMNS])
        row.update(t_s=12.0, event="ground_contact_end")
        csv.writer(fh).writerow([row.get(c, "") for c in EVENT_COLUMNS])
    v = _report(tmp_path)["verdict"]
    assert not v["met"] and [x["kind"] for x in v["violations"]] == ["ground_strike"]   # the end row is no strike
    s = v["violations"][0]
    assert s["value"] == 36.2 and s["where"] == [TG[0], 0.5] and s["t_s"] == 10.0
    assert v["summary"].startswith(f"payload struck the ground at ({TG[0]:.1f}, 0.5) m, 36.2 m/s")


def test_contact_columns_judge_a_log_without_events(tmp_path):
    def edit(c, m):
        c["tip_contact_N"][150:160] = 800.0
    _truth(tmp_path, edit=edit)
    (tmp_path / "events.csv").unlink()
    v = _report(tmp_path)["verdict"]
    assert [x["kind"] for x in v["violations"]] == ["ground_strike"]
    assert v["violations"][0]["t_s"] == pytest.approx(15.0) and v["violations"][0]["value"] == 800.0


def test_tip_clearance_counts_outside_the_exemption_radius_only(tmp_path):
    R, ztol = SCN.target.exemption_radius_m, SCN.target.terrain_tolerance_m

    def low_near(c, m):        # 0.5 m above the ground while within R of the target: allowed
        near = np.hypot(c["tip_n_m"] - TG[0], c["tip_e_m"] - TG[1]) <= R
        c["tip_agl_m"][near] = 0.5
    _truth(tmp_path, edit=low_near)
    assert _report(tmp_path)["verdict"]["met"]

    def low_far(c, m):         # 0.3 .. 1.3 m above the ground 200-240 m before the target: broken
        c["tip_agl_m"][40:51] = np.linspace(1.3, 0.3, 11)
    _truth(tmp_path, edit=low_far)
    v = _report(tmp_path)["verdict"]
    (x,) = v["violations"]
    assert x["kind"] == "clearance_tip" and x["limit"] == ztol and x["value"] == pytest.approx(0.3)
    assert x["t_s"] == pytest.approx(5.0) and x["first_t_s"] == pytest.approx(4.0)
    assert x["duration_s"] == pytest.approx(11 * 0.1)


def test_aircraft_clearance_and_airspeed_limits(tmp_path):
    ac = SCN.aircraft

    def edit(c, m):
        c["aircraft_agl_m"][100] = ac.clearance_m - 5.0            # within the radius: no exemption for the aircraft
        c["airspeed_mps"][30:40] = ac.speed_min_mps - 9.0
        c["airspeed_mps"][60] = ac.speed_max_mps + 1.0
    _truth(tmp_path, edit=edit)
    v = _report(tmp_path)["verdict"]
    kinds = [x["kind"] for x in v["violations"]]
    assert kinds == ["clearance_aircraft", "airspeed_low", "airspeed_high"]
    low = v["violations"][1]
    assert low["value"] == pytest.approx(ac.speed_min_mps - 9.0) and low["limit"] == ac.speed_min_mps
    assert f"airspeed {ac.speed_min_mps - 9:.1f} m/s below the minimum {ac.speed_min_mps:g} m/s" in v["summary"]


def test_bank_is_judged_while_the_companion_flies(tmp_path):
    over = math.radians(SCN.aircraft.mu_max_deg + 5.0)
    modes = ["GUIDED"] * 150 + ["LOITER"] * 51

    def edit(c, m):
        c["roll_rad"][160:] = over                     # the vehicle's own LOITER: its own bank limit
    _truth(tmp_path, edit=edit, modes=modes)
    assert _report(tmp_path)["verdict"]["met"]

    def edit2(c, m):
        c["roll_rad"][100] = -over
    _truth(tmp_path, edit=edit2, modes=modes)
    (x,) = _report(tmp_path)["verdict"]["violations"]
    assert x["kind"] == "bank" and x["value"] == pytest.approx(SCN.aircraft.mu_max_deg + 5.0, abs=1e-3)


def test_replans_none_accepted_and_companion_excursions(tmp_path):
    _truth(tmp_path)
    v = _report(tmp_path, replan_count=0, replans_attempted=25)["verdict"]
    assert [x["text"] for x in v["violations"]] == ["0 of 25 replans accepted"]
    assert _report(tmp_path, replan_count=0, replans_attempted=0, open_loop=True)["verdict"]["met"]
    exc = [{"kind": "terrain", "t_s": 7.0, "value": 1.1, "limit": 2.0, "where": [1.0, 2.0],
            "text": "tip 1.1 m above the companion's terrain"}]
    v = _report(tmp_path, excursions=exc)["verdict"]
    (x,) = v["violations"]
    assert x["kind"] == "companion" and x["t_s"] == 7.0 and "tip 1.1 m" in x["text"]


def test_an_aborted_flight_has_no_miss_distance(tmp_path):
    _truth(tmp_path, miss_m=0.4)
    rep = _report(tmp_path, exit_reason="aborted: winch stalled at t=15.00 s", exit_code=1)
    v = rep["verdict"]
    assert not v["met"] and v["outcome"] == "aborted" and v["summary"] == "aborted: winch stalled at t=15.00 s"
    assert rep["miss_m"] is None
    assert rep["closest_approach"]["flown"] is False and rep["closest_approach"]["distance_m"] == pytest.approx(0.4)
    rep = _report(tmp_path, abort="companion lost (SIGKILL)")       # fly's reason, the companion said completed
    assert rep["verdict"]["summary"] == "aborted: companion lost (SIGKILL)" and rep["miss_m"] is None


def test_no_record_and_no_truth_still_a_verdict(tmp_path):
    rep = build_report(tmp_path, SCN, tmp_path / "none.json", tmp_path / "none.csv")
    assert rep["verdict"]["outcome"] == "aborted" and not rep["verdict"]["met"]
    assert json.loads((tmp_path / "report.json").read_text())["verdict"]["summary"] == \
        "aborted: companion wrote no record"


def test_provenance_hashes_the_files_and_takes_the_seed(tmp_path):
    src = ROOT / "params"
    dst = tmp_path / "params"
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("campaigns"))
    s1 = load_scenario(dst / "scenarios" / "paper.toml")
    p1 = provenance(s1, sim_args=["--sim-arg-ignored", "--seed", "7"])
    assert p1["schema_version"] >= 2 and p1["towcable_version"]
    assert p1["seeds"] == {"turbulence": s1.wind.seed, "telemetry_noise": 7}
    assert provenance(s1, sim_args=["--seed=9"])["seeds"]["telemetry_noise"] == 9
    assert provenance(s1)["seeds"]["telemetry_noise"] == s1.sim.noise_seed
    h1 = p1["scenario_files"]["truth"]["sha256"]
    assert provenance(s1)["scenario_files"]["truth"]["sha256"] == h1
    assert p1["scenario_files"]["belief"] == p1["scenario_files"]["truth"]      # no belief: the truth's own
    cable = dst / "cable" / "steel_2p5mm.toml"                   # a file the scenario names, not the scenario
    cable.write_text(cable.read_text() + "\n# changed\n")
    assert provenance(load_scenario(dst / "scenarios" / "paper.toml"))["scenario_files"]["truth"]["sha256"] != h1


def test_flight_report_from_a_fly_folder(tmp_path):
    """What a companion whose fly died writes: the manifest's provenance and the truth's verdict."""
    _truth(tmp_path / "sim", miss_m=2.0)
    (tmp_path / "companion").mkdir()
    _companion(tmp_path / "companion")
    write_json(tmp_path / MANIFEST, dict(provenance(SCN, sim_args=["--seed", "3"]), scenario=str(SCN.path), speed=0.0,
                                         lockstep=True))
    rep = flight_report(tmp_path, abort="towcable fly died")
    assert rep["seeds"]["telemetry_noise"] == 3 and rep["lockstep"] is True
    assert rep["verdict"]["summary"] == "aborted: towcable fly died" and rep["closest_approach"]["distance_m"] == \
        pytest.approx(2.0)


def test_judge_orders_violations_worst_first():
    strike = [{"event": "ground_strike", "what": "cable", "node": 3, "t_s": 1.0, "n_m": 0.0, "e_m": 0.0,
               "speed_mps": 5.0}]
    comp = {"replan_count": 0, "replans_attempted": 4}
    far = {"distance_m": 12.0, "t_s": 30.0, "tip_at_miss": [0.0, 12.0, 0.0]}
    v = judge(SCN, None, strike, comp, far)
    assert [x["kind"] for x in v["violations"]] == ["ground_strike", "miss", "replans"]
    assert v["summary"] == "cable node 3 struck the ground at (0.0, 0.0) m, 5.0 m/s; missed by 12.00 m " \
                           "(tolerance 3 m); 0 of 4 replans accepted"
    v = judge(SCN, None, strike, comp, far, abort="interrupted (SIGINT)")     # no miss, no replan rule
    assert [x["kind"] for x in v["violations"]] == ["aborted", "ground_strike"]
    assert v["summary"].startswith("aborted: interrupted (SIGINT); cable node 3 struck the ground")


def test_tolerance_is_a_validated_parameter(tmp_path):
    assert SCN.target.tolerance_m == 3.0
    d = tmp_path / "params"
    shutil.copytree(ROOT / "params", d, ignore=shutil.ignore_patterns("campaigns"))
    f = d / "scenarios" / "paper.toml"
    for bad in ("-1.0", "0.0", "nan", '"three"'):
        text = (ROOT / "params" / "scenarios" / "paper.toml").read_text()
        f.write_text("\n".join(f"tolerance_m = {bad}" if ln.startswith("tolerance_m") else ln
                               for ln in text.splitlines()))
        with pytest.raises(ParamsError, match="tolerance_m"):
            load_scenario(f)
    f.write_text("\n".join(ln for ln in text.splitlines() if not ln.startswith("tolerance_m")))
    assert load_scenario(f).target.tolerance_m == 3.0                # the default


def test_report_has_the_replans_solve_times_apart_from_the_first_plan(tmp_path):
    """report.json carries the in-flight replans' solve p50/p99 (linear percentiles of the record's
    replans) without the first plan's cold solve, and the first plan's own solve time."""
    from companion.flight import FlightRecord
    from companion.report import record_summary
    _truth(tmp_path)
    rec = FlightRecord(target=list(TG))
    rec.replans.append({"t_launch": 2.0, "first": True, "accepted": True, "success": True, "solve_wall_s": 7.0})
    solves = [0.1 * (k + 1) for k in range(10)]          # 0.1 .. 1.0 s
    for k, s in enumerate(solves):
        rec.replans.append({"t_launch": 5.0 + 0.5 * k, "accepted": True, "success": True, "solve_wall_s": s})
    write_json(tmp_path / "companion.json", record_summary(rec))
    rep = build_report(tmp_path, SCN, tmp_path / "companion.json", tmp_path / "truth.csv")
    assert rep["first_plan_solve_s"] == 7.0
    assert rep["replan_solve_p50_s"] == pytest.approx(np.percentile(solves, 50))
    assert rep["replan_solve_p99_s"] == pytest.approx(np.percentile(solves, 99))
    assert rep["replan_solve_p99_s"] < 1.0 + 1e-12 < rep["solve_time_p99_s"]     # the cold solve left out
