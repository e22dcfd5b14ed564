"""Dispersion distributions, sampled reproducibly from (campaign seed, run index, variable name).

Every draw comes from its own numpy generator seeded by
``SeedSequence(entropy=seed, spawn_key=(run_index, crc32(name)))``: the value of variable ``name`` in
run ``i`` depends on nothing else — not on the number of runs, not on the other variables, not on
the order they are listed or sampled in — so any single run can be regenerated on its own and a
variable can be added to a campaign without changing the draws of the others.

Each distribution draws one uniform u in [0, 1) from that generator and maps it through its inverse
CDF (closed forms; the normal quantile from :class:`statistics.NormalDist`), so a distribution's draw
is a deterministic function of u.  A truncated normal maps u into [Phi(a), Phi(b)] first; it is meant
for truncation within a few standard deviations (far-tail bounds lose accuracy).

Distributions (``dist = ...`` in a campaign spec; the parameters are in the variable's own unit):

  constant     value
  uniform      low, high                        (low < high)
  normal       mean, std                        (std > 0)
  truncnormal  mean, std, low, high             normal restricted to [low, high]
  lognormal    median, sigma                    log(x) ~ normal(log(median), sigma); x > 0
  triangular   low, mode, high
  choice       values = [...], weights = [...]  (weights optional, normalised)
  integers     low, high                        uniform integer in [low, high] (e.g. a turbulence seed)
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from statistics import NormalDist

import numpy as np

__all__ = ["Distribution", "DISTRIBUTIONS", "make_distribution", "run_generator", "sample_run",
           "sample_table"]

# name -> (required parameters, optional parameters)
DISTRIBUTIONS = {
    "constant": (("value",), ()),
    "uniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ()),
    "truncnormal": (("mean", "std", "low", "high"), ()),
    "lognormal": (("median", "sigma"), ()),
    "triangular": (("low", "mode", "high"), ()),
    "choice": (("values",), ("weights",)),
    "integers": (("low", "high"), ()),
}


_N01 = NormalDist()      # standard normal: inverse CDF (Wichura's AS241, ~1e-16 relative)


class DistributionError(ValueError):
    """A distribution's parameters are unusable; the message is the reason, without the location."""


@dataclass(frozen=True)
class Distribution:
    kind: str
    params: dict = field(default_factory=dict)

    def ppf(self, u: float):
        """The value at cumulative probability ``u`` in [0, 1)."""
        k, p = self.kind, self.params
        if k == "constant":
            return p["value"]
        if k == "uniform":
            return p["low"] + u * (p["high"] - p["low"])
        if k == "normal":
            return p["mean"] + p["std"] * _N01.inv_cdf(_open(u))
        if k == "truncnormal":
            lo, hi = _N01.cdf((p["low"] - p["mean"]) / p["std"]), _N01.cdf((p["high"] - p["mean"]) / p["std"])
            x = p["mean"] + p["std"] * _N01.inv_cdf(_open(lo + u * (hi - lo)))
            return min(max(x, p["low"]), p["high"])
        if k == "lognormal":
            return p["median"] * math.exp(p["sigma"] * _N01.inv_cdf(_open(u)))
        if k == "triangular":
            lo, c, hi = p["low"], p["mode"], p["high"]
            fc = (c - lo) / (hi - lo)
            if u < fc:
                return lo + math.sqrt(u * (hi - lo) * (c - lo))
            return hi - math.sqrt((1.0 - u) * (hi - lo) * (hi - c))
        if k == "choice":
            cdf = np.cumsum(p["weights"])
            i = int(np.searchsorted(cdf / cdf[-1], u, side="right"))
            return p["values"][min(i, len(p["values"]) - 1)]
        if k == "integers":
            lo, hi = p["low"], p["high"]
            return int(lo + min(int(u * (hi - lo + 1)), hi - lo))
        raise DistributionError(f"unknown distribution {k!r}")

    def support(self):
        """(lowest, highest) value this distribution can draw (None for unbounded, numbers only)."""
        k, p = self.kind, self.params
        if k == "constant":
            return p["value"], p["value"]
        if k in ("uniform", "truncnormal", "triangular", "integers"):
            return p["low"], p["high"]
        if k == "lognormal":
            return 0.0, None
        if k == "choice":
            try:
                return min(p["values"]), max(p["values"])
            except TypeError:
                return None, None
        return None, None


def _open(u):
    """u in the open interval (0, 1) (the normal ppf is infinite at 0)."""
    return min(max(u, 1e-16), 1.0 - 1e-16)


def _num(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise DistributionError(f"{name}: must be a finite number (got {v!r})")
    return float(v)


def _check_constant(params, req):
    v = params["value"]
    if isinstance(v, float) and not math.isfinite(v):
        raise DistributionError(f"value: must be finite (got {v!r})")
    return {"value": v}


def _check_choice(params, req):
    vals = params["values"]
    if not isinstance(vals, list) or not vals:
        raise DistributionError(f"values: must be a non-empty list (got {vals!r})")
    w = params.get("weights", [1.0] * len(vals))
    if not isinstance(w, list) or len(w) != len(vals):
        raise DistributionError(f"weights: must be a list of {len(vals)} numbers (got {w!r})")
    w = [_num("weights", x) for x in w]
    if any(x < 0 for x in w) or not sum(w) > 0:
        raise DistributionError(f"weights: must be >= 0 with a positive sum (got {w!r})")
    return {"values": list(vals), "weights": w}


def _check_integers(params, req):
    q = {}
    for r in req:
        v = params[r]
        if isinstance(v, bool) or not isinstance(v, int):
            raise DistributionError(f"{r}: must be an integer (got {v!r})")
        q[r] = v
    if q["high"] < q["low"]:
        raise DistributionError(f"high: must be >= low ({q['low']}) (got {q['high']})")
    return q


def _positive(q, *names):
    for n in names:
        if not q[n] > 0:
            raise DistributionError(f"{n}: must be > 0 (got {q[n]:g})")


def _high_above_low(q):
    if not q["high"] > q["low"]:
        raise DistributionError(f"high: must be > low ({q['low']:g}) (got {q['high']:g})")


def _check_numeric(kind):
    """The checker of a distribution whose parameters are all finite numbers."""
    def check(params, req):
        q = {r: _num(r, params[r]) for r in req}
        if kind in ("normal", "truncnormal"):
            _positive(q, "std")
        if kind in ("uniform", "truncnormal", "triangular"):
            _high_above_low(q)
        if kind == "lognormal":
            _positive(q, "median", "sigma")
        if kind == "triangular" and not q["low"] <= q["mode"] <= q["high"]:
            raise DistributionError(f"mode: must be in [low, high] (got {q['mode']:g})")
        return q
    return check


_CHECKS = {"constant": _check_constant, "choice": _check_choice, "integers": _check_integers}


def make_distribution(kind, params: dict) -> Distribution:
    """Check ``params`` for distribution ``kind``; raises :class:`DistributionError` (a one-line reason)."""
    if kind not in DISTRIBUTIONS:
        raise DistributionError(f"dist: must be one of {', '.join(DISTRIBUTIONS)} (got {kind!r})")
    req, opt = DISTRIBUTIONS[kind]
    unknown = sorted(set(params) - set(req) - set(opt))
    if unknown:
        raise DistributionError(f"{unknown[0]}: unknown key for dist {kind!r} (allowed: {', '.join(req + opt)})")
    for r in req:
        if r not in params:
            raise DistributionError(f"{r}: missing (dist {kind!r} needs {', '.join(req)})")
    check = _CHECKS.get(kind) or _check_numeric(kind)
    return Distribution(kind, check(params, req))


def run_generator(seed: int, run_index: int, name: str) -> np.random.Generator:
    """The generator of variable ``name`` in run ``run_index`` of a campaign seeded ``seed``."""
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(int(run_index), zlib.crc32(name.encode())))
    return np.random.Generator(np.random.PCG64(ss))


def sample_run(seed: int, run_index: int, dists: dict) -> dict:
    """{name: value} of one run; ``dists`` maps variable names to :class:`Distribution`."""
    out = {}
    for name, d in dists.items():
        u = float(run_generator(seed, run_index, name).random())
        v = d.ppf(u)
        out[name] = float(v) if isinstance(v, (float, np.floating)) else v
    return out


def sample_table(seed: int, n_runs: int, dists: dict) -> list[dict]:
    """The dispersion table: one :func:`sample_run` dict per run index 0..n_runs-1."""
    return [sample_run(seed, i, dists) for i in range(n_runs)]
