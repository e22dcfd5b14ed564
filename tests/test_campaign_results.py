"""Campaign statistics on known synthetic results (companion/campaign/results.py) against numpy."""
from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from companion.campaign import results as R


def _synthetic(n=40, seed=5):
    rng = np.random.default_rng(seed)
    miss = rng.gamma(2.0, 3.0, n)
    res = {}
    for i in range(n):
        if i % 9 == 4:
            res[i] = {"index": i, "status": "failed", "reason": f"attempt 1: boom {i}", "miss_m": None}
        elif i == 7:
            res[i] = {"index": i, "status": "invalid", "reason": "dispersed scenario rejected: x"}
        elif i in (11, 12):
            continue                                            # pending (not flown yet)
        else:
            res[i] = {"index": i, "status": "ok", "miss_m": float(miss[i]), "min_clearance_tip_m": float(10 - i / 10),
                      "max_tension_N": 1000.0 + 3 * i, "wall_s": 20.0 + i}
    return res, miss


def test_summary_against_numpy():
    res, miss = _synthetic()
    ok = [i for i, r in res.items() if r["status"] == "ok"]
    x = miss[ok]
    thr = 6.0
    s = R.summarize(res, 40, thr)
    m = s["miss_m"]
    assert m["n"] == len(ok)
    assert m["mean"] == pytest.approx(np.mean(x), rel=1e-13)
    assert m["median"] == pytest.approx(np.median(x), rel=1e-13)
    assert m["p95"] == pytest.approx(np.percentile(x, 95), rel=1e-13)
    assert m["max"] == np.max(x) and m["min"] == np.min(x)
    assert m["std"] == pytest.approx(np.std(x, ddof=1), rel=1e-12)
    n_failed = sum(1 for i in range(40) if i % 9 == 4)
    assert s["counts"] == {"ok": len(ok), "failed": n_failed, "invalid": 1, "pending": 2}
    # success: completed and within the threshold, over all runs of the spec
    assert s["success_count"] == int((x <= thr).sum())
    assert s["success_rate"] == pytest.approx((x <= thr).sum() / 40)
    worst = s["worst_runs"]
    top = sorted(ok, key=lambda i: -miss[i])[:5]
    assert [w["index"] for w in worst[:5]] == top
    assert [w["index"] for w in worst[5:]] == sorted([i for i in range(40) if i % 9 == 4] + [7])
    assert all(w["reason"] for w in worst[5:])
    assert s["min_clearance_m"]["tip"] == pytest.approx(min(10 - i / 10 for i in ok))
    assert s["max_tension_N"] == 1000.0 + 3 * max(ok)


def test_percentile_is_numpy_linear_on_small_samples():
    for xs in ([3.0], [1.0, 2.0], [5.0, 1.0, 9.0, 2.0], list(np.linspace(0, 1, 21))):
        st = R.miss_statistics(xs)
        assert st["p95"] == pytest.approx(np.percentile(xs, 95)) and st["median"] == pytest.approx(np.median(xs))
    assert R.miss_statistics([])["n"] == 0 and R.miss_statistics([None, float("nan")])["mean"] is None


def test_runs_csv_rows(tmp_path):
    res, miss = _synthetic(n=14)
    table = [{"a": float(i) / 3, "k": i} for i in range(14)]
    R.write_runs_csv(tmp_path / "runs.csv", res, table, 99, ["a", "k"])
    with open(tmp_path / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 14
    for i, r in enumerate(rows):
        assert int(r["index"]) == i and r["seed"] == "99" and float(r["a"]) == i / 3 and int(r["k"]) == i
        st = res.get(i, {}).get("status", "pending")
        assert r["status"] == st
        if st == "ok":
            assert float(r["miss_m"]) == miss[i]
        else:
            assert r["miss_m"] == ""
    assert rows[4]["reason"] == "attempt 1: boom 4" and rows[11]["status"] == "pending"


def test_progress_line():
    buf = io.StringIO()
    p = R.Progress(10, stream=buf, width=10)
    p.add({"status": "ok", "miss_m": 1.0}, resumed=True)
    for m in (2.0, 8.0, 4.0):
        p.add({"status": "ok", "miss_m": m})
    p.add({"status": "failed"})
    p.show()
    line = buf.getvalue().strip()
    assert line.startswith("[#####.....] 5/10 runs  1 failed  ETA ")
    assert f"p95 miss {np.percentile([1.0, 2.0, 8.0, 4.0], 95):.1f} m" in line and "(1 resumed)" in line
    assert "\r" not in buf.getvalue()           # not a terminal: one line per update
