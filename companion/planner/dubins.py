"""Plane geometry of a turn followed by a straight line (the "CS" paths of Dubins' car), for the turning
initial guess (``guess.py``) and the time lower bound of the pre-flight checks (``companion/feasibility.py``).

Frame: the paper's horizontal plane, x North, y East [m]; heading χ [rad] from North towards East, so a
right turn (direction +1) increases χ and, seen from above with North up, is clockwise.

A car at p0 with heading χ0 turns on a circle of radius R in direction d ∈ {+1, −1} until its heading
points at the point t, then flies straight to it.  The circle's centre is c = p0 + d R (−sin χ0, cos χ0);
on the circle, p(χ) = c + d R (sin χ, −cos χ).  With q = t − c, D = |q|, β = atan2(q_y, q_x), the exit
heading is χ_f = β + d asin(R/D) and the straight part has length √(D² − R²) (no CS path when D < R).
The shortest path of a car with turn radius ≥ R from (p0, χ0) to a point with free final heading is
the shorter of the two CS paths when the point lies outside both turn circles (the free-terminal-heading
Dubins problem); ``length_lower_bound`` uses the straight distance for points inside one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class TurnStraight:
    """One CS path: start p0 [m], χ0 [rad], direction d (+1 right, −1 left), radius R [m], turn angle ψ
    [rad] ∈ [0, 2π), straight length ℓ [m] to the point it aims at."""
    p0: tuple
    chi0: float
    direction: int
    radius_m: float
    turn_rad: float
    straight_m: float

    @property
    def length_m(self) -> float:
        return self.radius_m * self.turn_rad + self.straight_m

    @property
    def chi_final(self) -> float:
        return self.chi0 + self.direction * self.turn_rad

    def centre(self):
        d, R, c0 = self.direction, self.radius_m, self.chi0
        return np.array([self.p0[0] - d * R * math.sin(c0), self.p0[1] + d * R * math.cos(c0)])

    def at(self, s):
        """(x, y, χ) at arc lengths s [m] (array) from the start; s < 0 on the straight line behind the
        start, s beyond the path's end on the straight line continued."""
        s = np.asarray(s, float)
        R, d = self.radius_m, self.direction
        arc = R * self.turn_rad
        c = self.centre()
        x = np.empty_like(s)
        y = np.empty_like(s)
        chi = np.empty_like(s)
        back = s < 0
        on_arc = (s >= 0) & (s <= arc)
        ahead = s > arc
        x[back] = self.p0[0] + s[back] * math.cos(self.chi0)
        y[back] = self.p0[1] + s[back] * math.sin(self.chi0)
        chi[back] = self.chi0
        ca_ = self.chi0 + d * s[on_arc] / R
        x[on_arc] = c[0] + d * R * np.sin(ca_)
        y[on_arc] = c[1] - d * R * np.cos(ca_)
        chi[on_arc] = ca_
        cf = self.chi_final
        ex = c[0] + d * R * math.sin(cf)
        ey = c[1] - d * R * math.cos(cf)
        x[ahead] = ex + (s[ahead] - arc) * math.cos(cf)
        y[ahead] = ey + (s[ahead] - arc) * math.sin(cf)
        chi[ahead] = cf
        return x, y, chi


def turn_then_straight(p0, chi0, point, radius_m, direction):
    """The CS path from (p0, χ0) through ``point`` turning in ``direction`` on ``radius_m``, or None when the
    point lies inside that turn circle."""
    d = 1 if direction > 0 else -1
    R = float(radius_m)
    c = np.array([p0[0] - d * R * math.sin(chi0), p0[1] + d * R * math.cos(chi0)])
    q = np.asarray(point[:2], float) - c
    D = float(np.hypot(q[0], q[1]))
    if D < R:
        return None
    chi_f = math.atan2(q[1], q[0]) + d * math.asin(min(1.0, R / D)) if D > 0 else chi0
    psi = (d * (chi_f - chi0)) % TWO_PI
    if psi > TWO_PI - 1e-9:
        psi = 0.0
    return TurnStraight((float(p0[0]), float(p0[1])), float(chi0), d, R, psi, math.sqrt(max(D * D - R * R, 0.0)))


def length_lower_bound(p0, chi0, points, radius_m):
    """Per point of ``points`` (K × 2): a lower bound [m] on the length of any path with turn radius
    ≥ ``radius_m`` from (p0, χ0) to it, final heading free.  For a point outside both turn circles the
    shorter CS path, which is then the shortest such path (the free-terminal-heading Dubins problem); for
    one inside a turn circle (where the shortest path is of another type) the straight distance."""
    P = np.atleast_2d(np.asarray(points, float))
    R = float(radius_m)
    straight = np.hypot(P[:, 0] - p0[0], P[:, 1] - p0[1])
    best = np.full(len(P), np.inf)
    inside = np.zeros(len(P), bool)
    for d in (+1, -1):
        c = np.array([p0[0] - d * R * math.sin(chi0), p0[1] + d * R * math.cos(chi0)])
        q = P - c
        D = np.hypot(q[:, 0], q[:, 1])
        inside |= D < R
        Ds = np.maximum(D, R)
        chi_f = np.arctan2(q[:, 1], q[:, 0]) + d * np.arcsin(np.minimum(1.0, R / np.maximum(Ds, 1e-12)))
        psi = np.mod(d * (chi_f - chi0), TWO_PI)
        best = np.minimum(best, R * psi + np.sqrt(Ds ** 2 - R ** 2))
    return np.where(inside, straight, best)
