"""Tip prediction 2 s ahead: the shadow cable + tip bias (companion/observer.py) against the cable
filter (companion/cable_ekf.py), both fed one recorded flight's telemetry offline.

    python benchmarks/tip_prediction.py FLIGHT_DIR [FLIGHT_DIR ...] [--ahead 2] [--every 0.5]

FLIGHT_DIR is a ``towcable fly --out`` folder: its sim/sim.tlog (every message the vehicle and the
payload tracker sent, and the companion's setpoints) is replayed in order through two estimators
(companion/estimator.py), one per observer, the companion's wind estimator (companion/wind.py) and the
throttle of each SET_ATTITUDE_TARGET (its stamp, as the flight's streamer tells the estimator).  The
model is the companion's: companion/belief.toml when there is one, else ``--scenario``.

Every ``--every`` seconds of sim time with a fresh payload fix (``--from`` <= t, and t + ``--ahead``
<= the flight's closest approach, report.json's miss_t_s: the part a plan aims; ``--to`` overrides
it), each observer is
cloned and the clone is driven ``--ahead`` seconds on with the aircraft's measured motion, the winch
and the commanded throttle but *no* payload fix (the observer's payload-loss path: the shadow's model
tip + its last bias; the filter's model tip with its tip force held).  Its tip then is the prediction,
compared with truth.csv's tip at that time.  Printed: RMS and max error of each, and the ratio
shadow / filter (> 2: the filter halves the error), and the filter's innovation statistics.

The aircraft's future motion is the measured one for both (what differs is only the cable estimate);
this is deterministic and cheap (no flight is flown).
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.cmd_companion import observer_tuning, wind_estimator  # noqa: E402
from companion.estimator import Estimator  # noqa: E402
from companion.model import build  # noqa: E402
from companion.model.equilibrium import trim  # noqa: E402
from companion.report import read_truth  # noqa: E402
from towcable.errors import ParamsError  # noqa: E402
from towcable.params import Companion, load_scenario  # noqa: E402

DEFAULT_SCENARIO = ROOT / "params/scenarios/paper.toml"


class _Forecasts:
    """Wraps an observer: passes every update through and drives the clones started from it."""

    def __init__(self, observer, ahead_s):
        self.obs, self.ahead = observer, float(ahead_s)
        self.live = []          # (t_start, clone)
        self.done = []          # (t_start, t_end, predicted tip)

    def __getattr__(self, name):
        return getattr(self.obs, name)

    def start(self, t):
        c = copy.copy(self.obs)
        for k in ("_nis", "_innov", "_nis_T"):
            if hasattr(c, k):
                setattr(c, k, list(getattr(c, k)))
        self.live.append((t, c))

    def update(self, t, z, tip, throttle_at, tip_fresh=True, wind=None, **kw):
        out = self.obs.update(t, z, tip, throttle_at, tip_fresh=tip_fresh, wind=wind, **kw)
        keep = []
        for t0, c in self.live:
            o = c.update(t, z, tip, throttle_at, tip_fresh=False, wind=wind)
            if t - t0 >= self.ahead - 1e-9:
                self.done.append((t0, t, np.asarray(o.tip, float).copy()))
            else:
                keep.append((t0, c))
        self.live = keep
        return out


def _model(flight, scenario_path):
    belief = flight / "companion" / "belief.toml"
    try:
        sc = load_scenario(str(belief if belief.is_file() and scenario_path is None else scenario_path))
    except ParamsError as exc:          # a belief whose component files have gone: the named scenario
        print(f"{flight}: {exc}; using {DEFAULT_SCENARIO}")
        sc = load_scenario(str(DEFAULT_SCENARIO))
    m = build(sc)
    ini = sc.initial
    eq = trim(m, ini.speed_mps, ini.position_m[2], ini.heading_deg, ini.position_m[:2])
    return sc, m, eq


def replay(flight, kinds=("shadow", "ekf"), ahead_s=2.0, every_s=0.5, from_s=5.0, scenario_path=None,
           settings=None, tension_std_N=None):
    """{kind: (list of (t0, t1, predicted tip)), stats} of a flight folder (module docstring).  Kind
    "ekf_T" is the cable filter told the winch tension with 1-sigma ``tension_std_N`` [N]; "ekf" is
    the filter without it (``cable_ekf_tension_std_N`` = 0)."""
    from pymavlink import mavutil
    flight = Path(flight)
    settings = settings or Companion()
    sc, m, eq = _model(flight, scenario_path)
    wind = wind_estimator(sc, settings)
    ests, wraps = {}, {}
    for k in kinds:
        std = (tension_std_N or settings.cable_ekf_tension_std_N) if k == "ekf_T" else 0.0
        kw = observer_tuning(dataclasses.replace(settings, cable_observer="shadow" if k == "shadow" else "ekf",
                                                 cable_ekf_tension_std_N=std))
        e = Estimator.from_model(m, eq, tuple(sc.wind.velocity_mps), bias_tau_s=settings.bias_tau_s,
                                 rate_window_s=settings.rate_window_s, wind_source=wind,
                                 observer="shadow" if k == "shadow" else "ekf", observer_kw=kw)
        wraps[k] = e.observer = _Forecasts(e.observer, ahead_s)
        ests[k] = e
    log = mavutil.mavlink_connection(str(flight / "sim" / "sim.tlog"), dialect="all")
    next_t = from_s
    while True:
        msg = log.recv_match()
        if msg is None:
            break
        typ = msg.get_type()
        if typ == "SET_ATTITUDE_TARGET":
            for e in ests.values():
                e.command_throttle(msg.time_boot_ms * 1e-3, msg.thrust)
            continue
        if wind is not None:
            wind.feed(msg)
        for k, e in ests.items():
            est = e.feed(msg)
            if est is not None and k == kinds[0] and est.t >= next_t and est.extra["tip_source"] == "payload":
                next_t = est.t + every_s
                for w in wraps.values():
                    w.start(est.t)
    return {k: (wraps[k].done, getattr(wraps[k].obs, "stats", lambda: None)()) for k in kinds}


def _truth_tip(flight):
    T = read_truth(Path(flight) / "sim" / "truth.csv")
    tips = np.vstack([T["tip_n_m"], T["tip_e_m"], -T["tip_d_m"]])
    return lambda t: np.array([np.interp(t, T["t_s"], tips[i]) for i in range(3)]), T["t_s"][-1]


def _closest_approach_t(flight):
    try:
        return float(json.loads((Path(flight) / "report.json").read_text())["miss_t_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def errors(flight, result, to_s=None):
    """{kind: array of |predicted - true| [m]} over the forecasts that end by ``to_s`` (default: the
    closest approach; the end of truth.csv)."""
    truth, t_end = _truth_tip(flight)
    to_s = to_s if to_s is not None else _closest_approach_t(flight)
    t_end = min(t_end, to_s) if to_s is not None else t_end
    out = {}
    for k, (done, _) in result.items():
        out[k] = np.array([np.linalg.norm(p - truth(t1)) for _, t1, p in done if t1 <= t_end])
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("flights", nargs="+")
    ap.add_argument("--ahead", type=float, default=2.0)
    ap.add_argument("--every", type=float, default=0.5)
    ap.add_argument("--from", dest="from_s", type=float, default=5.0)
    ap.add_argument("--to", dest="to_s", type=float, default=None,
                    help="last sim time a forecast may end at [s] (default: the closest approach)")
    ap.add_argument("--scenario", default=None, help="the companion's scenario (default: the flight's belief.toml)")
    ap.add_argument("--tension-std", type=float, default=None,
                    help="also replay the filter told the winch tension with this 1-sigma [N] (kind ekf_T)")
    ap.add_argument("--json", default=None, help="also write the numbers here")
    a = ap.parse_args(argv)
    summary = {}
    kinds = ("shadow", "ekf") + (("ekf_T",) if a.tension_std else ())
    for f in a.flights:
        res = replay(f, kinds=kinds, ahead_s=a.ahead, every_s=a.every, from_s=a.from_s, scenario_path=a.scenario,
                     tension_std_N=a.tension_std)
        err = errors(f, res, a.to_s)
        row = {k: {"n": int(len(v)), "rms_m": float(np.sqrt(np.mean(v ** 2))), "max_m": float(v.max())}
               for k, v in err.items()}
        row["ratio_rms"] = row["shadow"]["rms_m"] / row["ekf"]["rms_m"]
        row["ratio_max"] = row["shadow"]["max_m"] / row["ekf"]["max_m"]
        for k in kinds[1:]:
            row[f"{k}_innovation"] = res[k][1]
        summary[f] = row
        print(f"{f}: tip {a.ahead:g} s ahead over {row['ekf']['n']} forecasts")
        for k in kinds:
            print(f"  {k:6s}  RMS {row[k]['rms_m']:7.2f} m   max {row[k]['max_m']:7.2f} m")
        print(f"  ratio shadow/ekf: RMS {row['ratio_rms']:.2f}  max {row['ratio_max']:.2f}")
        for k in kinds[1:]:
            s = row[f"{k}_innovation"]
            print(f"  {k} innovations: {s['count']}  NIS mean {s['nis_mean']:.2f} (dim {s['nis_dim']})  "
                  f"above chi2 95%: {100 * s['nis_above_95']:.1f} %  RMS {np.round(s['innovation_rms'], 2).tolist()}")
            if s.get("tension"):
                T = s["tension"]
                print(f"    tension: {T['count']}  nu^2/S mean {T['nis_mean']:.2f}  above 95%: "
                      f"{100 * T['nis_above_95']:.1f} %  innovation mean {T['innovation_mean_N']:.1f} N  "
                      f"RMS {T['innovation_rms_N']:.1f} N (sigma {T['std_N']:g} N)")
    if a.json:
        Path(a.json).write_text(json.dumps(summary, indent=1))
    return summary


if __name__ == "__main__":
    main()
