"""Initial guesses of the planner's NLP (collocation states and controls at the 2N+1 points).

* ``flown`` — the paper's: the initial state flown straight at constant speed and flight-path angle for T
  (cable angles and controls as they are): the straight and the descending guesses of ``planner.py``.
* ``turning`` — the aircraft on a turn-then-straight path (``dubins.py``) that takes the tip, trailing
  along the same path, over the target at T, with the cable trailing behind it:

    - the path: from the aircraft's position and track, a turn of radius R = V²/(g tan μ_g) in direction
      d until the heading points at the target, then straight, continued past the target by the tip's
      horizontal trail d_n (so that the tip, d_n behind the aircraft along the path, is over it at T);
      T = (path length)/V, or, for a T given (e.g. clipped to the t_f bounds), the path flown at the
      speed that fits it (within the aircraft's limits);
    - the height: a constant flight-path angle that brings the initial tip height to the target's at T;
    - node j sits on the path d_j behind the aircraft (d_j: the initial horizontal trail of node j); link j
      keeps its initial elevation and length and is turned, about the vertical, by the change of the
      bearing of the path chord between its end nodes since t = 0 (so at t = 0 the cable is exactly the
      initial one), angle rates by finite differences;
    - bank ±μ_g along the arc (rolled in from the initial bank and out to 0 over ``RAMP_S``), α raised by
      1/cos μ for the turn's load factor, the other states as in the initial state (exactly so at t = 0);
      controls α̇, μ̇ the guess's own rates, η the trim throttle.

  It is not a solution of the dynamics (the cable cuts inside a turn); it gives the solver the turn
  direction and the time scale, which a straight guess does not.
"""
from __future__ import annotations

import math

import numpy as np

from ..model.cable import G as G0
from .dubins import turn_then_straight

RAMP_S = 3.0            # bank roll-in / roll-out time of the turning guess [s]


def collocation_times(T, N):
    t = np.linspace(0.0, T, N + 1)
    return t, t[:-1] + 0.5 * T / N


def pack_states(planner, T, X, Xm, U=None, Um=None):
    """The transcription's w from states at the nodes and midpoints (controls default: trim)."""
    N = planner.N
    u0 = np.asarray(planner.eq.u, float)
    U = np.tile(u0, (N + 1, 1)) if U is None else U
    Um = np.tile(u0, (N, 1)) if Um is None else Um
    nz = planner.tr.L.nz
    return planner.tr.pack(T, X, U, np.zeros((N + 1, nz)), Xm, Um, np.zeros((N, nz)))


def flown(planner, zeta0, T, gam, set_gamma=False):
    """zeta0 flown straight at constant speed and flight-path angle ``gam`` for T, trim controls."""
    idx = planner.model.index
    V, chi = zeta0[idx["V"]], zeta0[idx["chi"]]

    def traj(tt):
        X = np.tile(zeta0, (tt.size, 1))
        if set_gamma:
            X[:, idx["gamma"]] = gam
        X[:, idx["x"]] += V * np.cos(gam) * np.cos(chi) * tt
        X[:, idx["y"]] += V * np.cos(gam) * np.sin(chi) * tt
        X[:, idx["z"]] += V * np.sin(gam) * tt
        return X
    t, tm = collocation_times(T, planner.N)
    return pack_states(planner, T, traj(t), traj(tm))


def descent_angle(planner, zeta0, T, target, V=None):
    """The constant flight-path angle [rad] that brings the tip of zeta0 to the target's height in T."""
    tip0 = np.array(planner.model.tip(zeta0)).ravel()
    V = zeta0[planner.model.index["V"]] if V is None else V
    return float(np.clip(np.arctan2(target[2] - tip0[2], V * T), -0.25, 0.25))


def cable_trail(model, zeta0):
    """Per link j: horizontal trail [m] of its lower node behind the aircraft (cumulative), unit vector e_j."""
    n = model.n
    P = np.array(model.nodes(zeta0))                     # 3 x (n+1), aircraft first
    e = [(P[:, j] - P[:, j + 1]) / np.linalg.norm(P[:, j] - P[:, j + 1]) for j in range(n)]
    d = np.cumsum([np.hypot(*(P[:2, j] - P[:2, j + 1])) for j in range(n)])
    return d, e


def turn_path(planner, zeta0, target, direction, bank_rad):
    """The CS path (``dubins.TurnStraight``) of the aircraft and its tip trail, or None."""
    idx = planner.model.index
    V = float(zeta0[idx["V"]])
    R = V ** 2 / (G0 * math.tan(bank_rad))
    d_trail, _ = cable_trail(planner.model, zeta0)
    path = turn_then_straight(zeta0[[idx["x"], idx["y"]]], float(zeta0[idx["chi"]]), target, R, direction)
    return None if path is None else (path, float(d_trail[-1]))


def turning(planner, zeta0, target, direction, bank_rad, T=None):
    """The turning guess (module docstring): (w, T)."""
    model, idx, N = planner.model, planner.model.index, planner.N
    got = turn_path(planner, zeta0, target, direction, bank_rad)
    if got is None:
        return None
    path, d_tip = got
    V0 = float(zeta0[idx["V"]])
    ac = planner.scenario.aircraft
    length = path.length_m + d_tip
    T = length / V0 if T is None else T
    V = float(np.clip(length / T, ac.speed_min_mps, ac.speed_max_mps))    # a T given: the path flown in it
    t, tm = collocation_times(T, N)
    tt = np.concatenate([t, tm])
    gam = descent_angle(planner, zeta0, T, target, V)
    s = V * math.cos(gam) * tt
    X = np.tile(np.asarray(zeta0, float), (tt.size, 1))
    x, y, chi = path.at(s)
    X[:, idx["x"]], X[:, idx["y"]], X[:, idx["chi"]] = x, y, chi
    X[:, idx["z"]] = zeta0[idx["z"]] + V * math.sin(gam) * tt
    X[:, idx["gamma"]], X[:, idx["V"]] = gam, V
    arc_t = path.radius_m * path.turn_rad / (V * math.cos(gam))
    roll_in = np.clip(tt / RAMP_S, 0.0, 1.0)
    roll_out = np.clip((arc_t - tt) / RAMP_S, 0.0, 1.0)
    mu = (float(zeta0[idx["mu"]]) * (1 - roll_in) + path.direction * bank_rad * roll_in) * roll_out
    X[:, idx["mu"]] = mu
    X[:, idx["alpha"]] = zeta0[idx["alpha"]] / np.cos(mu)
    _set_cable(model, X, zeta0, path, s, tt)
    X[0] = zeta0
    order = np.argsort(tt)
    U = np.tile(np.asarray(planner.eq.u, float), (tt.size, 1))
    for state, ctrl in (("alpha", 2), ("mu", 3)):
        U[order, ctrl] = np.gradient(X[order, idx[state]], tt[order])
    return pack_states(planner, T, X[:N + 1], X[N + 1:], U[:N + 1], U[N + 1:]), T


def _set_cable(model, X, zeta0, path, s, tt):
    """Link angles and rates of the turning guess (module docstring), in place."""
    idx = model.index
    d, e0 = cable_trail(model, zeta0)
    dd = np.concatenate([[0.0], d])
    order = np.argsort(tt)
    for j, ej in enumerate(e0):
        xa, ya, _ = path.at(s - dd[j])
        xb, yb, _ = path.at(s - dd[j + 1])
        bearing = np.unwrap(np.arctan2(ya - yb, xa - xb)[order])
        rot = np.empty_like(tt)
        rot[order] = bearing - bearing[0]             # tt[order][0] = 0: the initial cable, unturned
        c, sn = np.cos(rot), np.sin(rot)
        ex = c * ej[0] - sn * ej[1]
        ey = sn * ej[0] + c * ej[1]
        th = np.arcsin(np.clip(ex, -1.0, 1.0))
        ph = np.arctan2(ey, np.full_like(ey, ej[2]))
        X[:, idx["theta"][j]], X[:, idx["phi"][j]] = th, ph
        X[order, idx["thetadot"][j]] = np.gradient(th[order], tt[order])
        X[order, idx["phidot"][j]] = np.gradient(ph[order], tt[order])



GUESS_BANK_DEG = 30.0   # bank of the turning guess [deg] (at most 3/4 of the aircraft's limit)
STEEP_BANK_FRACTION = 0.85  # the steeper guess turn, for a target inside the GUESS_BANK_DEG circle [of mu_max]
SECOND_TURN_RATIO = 1.25  # a turn-around (> 90°) whose other direction is at most this much longer: try both


def guess_banks(planner):
    """The banks [rad] a turning guess may use, gentlest first: GUESS_BANK_DEG (at most 3/4 of the aircraft's
    limit), then STEEP_BANK_FRACTION of the limit (``candidates``)."""
    mu_max = planner.scenario.aircraft.mu_max_deg
    gentle = min(GUESS_BANK_DEG, 0.75 * mu_max)
    return [math.radians(b) for b in sorted({gentle, max(gentle, STEEP_BANK_FRACTION * mu_max)})]


def direction_paths(planner, zeta0, target):
    """Per turn direction, the CS path of the gentlest bank of ``guess_banks`` whose turn circle leaves the
    target outside (a target inside the gentle circle on its own side has no CS path that way at that
    bank: only the other way round, a loop of ~270°+; the steeper circle turns to it directly).
    [(path + tip trail length [m], direction, path, bank [rad])], shorter first."""
    paths = []
    for d in (+1, -1):
        for bank in guess_banks(planner):
            got = turn_path(planner, zeta0, target, d, bank)
            if got is not None:
                paths.append((got[0].length_m + got[1], d, got[0], bank))
                break
    paths.sort(key=lambda c: c[0])
    return paths


def candidates(planner, zeta0, target, T_lb, T_ub, T_guess=None):
    """Initial guesses in the order to try them: the turning guesses of both directions (each at the gentlest
    bank that reaches the target: ``direction_paths``), shorter path first, then the descending straight one
    (the fallback).  Each is (w, info); info says the guess ('turn left'/'turn right'/'descent'), T [s], the
    path length [m], the bank [deg], and ``also``: try it even when an earlier start succeeded (the second
    direction of a turn-around whose paths are of similar length)."""
    paths = direction_paths(planner, zeta0, target)
    V = float(zeta0[planner.model.index["V"]])
    out = []
    for i, (length, d, path, bank) in enumerate(paths):
        T = float(np.clip(T_guess if T_guess else length / V, T_lb, T_ub))
        w, _ = turning(planner, zeta0, target, d, bank, T=T)
        also = i > 0 and paths[0][2].turn_rad > math.pi / 2 and length <= SECOND_TURN_RATIO * paths[0][0]
        out.append((w, {"guess": "turn right" if d > 0 else "turn left", "T_s": T, "path_m": length,
                        "turn_deg": math.degrees(path.turn_rad), "bank_deg": math.degrees(bank),
                        "also": also}))
    T = float(np.clip(T_guess or straight_time(planner, zeta0, target), T_lb, T_ub))
    out.append((flown(planner, zeta0, T, descent_angle(planner, zeta0, T, target), set_gamma=True),
                {"guess": "descent", "T_s": T, "also": False}))
    return out


def straight_time(planner, zeta0, target):
    """Final-time guess of the straight guesses: horizontal tip-to-target distance / V [s]."""
    tip = np.array(planner.model.tip(zeta0)).ravel()
    return float(np.hypot(target[0] - tip[0], target[1] - tip[1]) / zeta0[planner.model.index["V"]])
