"""Air loads on the truth cable (sim/cable.py): Morison drag of its segments and the payload sphere's drag.

Segment j joins node j (upper) and node j+1 (lower); e_j (k, 3) is its unit direction (upwards, NED),
l_j (k,) its stretched length [m].  The relative air velocity of a node is u = wind - v [m/s, NED].

    segment   u_j = mean of its two nodes' u, split into tangential u_t = (u.e) e and normal
              u_n = u - u_t (inclined cylinder / Morison form):
              D_j = 1/2 rho_j l_j [ Cdn d |u_n| u_n + Cdt pi d |u.e| (u.e) e ],  half to each end node
              (Cdn on the projected area d l, Cdt on the wetted area pi d l, as params.Cable documents);
              rho_j = mean ISA density of the two nodes (towcable.isa, at the node altitudes).
    payload   1/2 rho Cd A |u| u at the tip node.

State (for the stable-step rule of sim/cable_integrator.py, refreshed once per step when ``need_rates``):
    drag_rate (k,)  |dD_j/du| bound [N s/m] of every segment at the last evaluation
    tip_rate        |dD_payload/du| bound [N s/m]
"""
from __future__ import annotations

import math

import numpy as np

from towcable.isa import density_fn

__all__ = ["CableAir"]


class CableAir:
    """Drag of the cable's segments and payload in ``wind`` (None: still air) and ``atmosphere``."""

    def __init__(self, cable, payload, atmosphere, wind, segments: int):
        d = cable.diameter_m
        self.kdn = 0.5 * cable.cd_normal * d                    # normal drag: kdn rho l |u_n| u_n
        self.kdt = 0.5 * cable.cd_tangential * math.pi * d      # tangential drag: kdt rho l |u_t| u_t
        self.kdp = 0.5 * payload.cd * payload.area_m2           # payload drag: kdp rho |u| u
        self.wind = wind
        self.density = density_fn(atmosphere)                   # altitude [m] -> rho [kg/m^3]
        self.vacuum = atmosphere.model == "vacuum"
        self.need_rates = True
        self.drag_rate = np.zeros(segments)
        self.tip_rate = 0.0

    def relative(self, t_s, x, v):
        """Air velocity relative to the nodes (wind - v) (k+1, 3) [m/s, NED] and densities (k+1,) [kg/m^3]."""
        if self.wind is None:
            u = -v
        elif self.wind.steady:
            u = self.wind.mean_ned - v
        else:
            u = self.wind.velocity_ned(t_s, x) - v
        rho = self.density(-x[:, 2])
        return u, rho

    def segment_drag(self, e, l, u_nodes, rho_nodes, scale=1.0):
        """Segment drag D_j (k, 3) [N] (times ``scale``) for unit directions e (k, 3), stretched lengths l (k,)."""
        us = 0.5 * (u_nodes[:-1] + u_nodes[1:])
        rs = 0.5 * (rho_nodes[:-1] + rho_nodes[1:]) * l
        ut = np.einsum("ij,ij->i", us, e)
        un = us - ut[:, None] * e
        unm = np.sqrt(np.einsum("ij,ij->i", un, un))
        aut = np.abs(ut)
        if self.need_rates:            # |dD/du| bound, for the stable-step rule (once per step)
            self.drag_rate = rs * (2.0 * self.kdn * unm + 2.0 * self.kdt * aut)
            self.need_rates = False
        return (rs * (self.kdn * scale) * unm)[:, None] * un + (rs * (self.kdt * scale) * aut * ut)[:, None] * e

    def payload_drag(self, u_tip, rho_tip):
        """Drag of the payload sphere [N, NED] for its relative air velocity ``u_tip`` [m/s] and density."""
        ua = math.sqrt(u_tip @ u_tip)
        self.tip_rate = 2.0 * self.kdp * rho_tip * ua
        return self.kdp * rho_tip * ua * u_tip

    def add_loads(self, F, t_s, x, v, e, l):
        """Add half of every segment's drag to each of its end nodes and the payload drag to the tip (in
        place on the node forces F (k+1, 3) [N]); nothing in vacuum."""
        if self.vacuum:
            return
        u, rho = self.relative(t_s, x, v)
        Dh = self.segment_drag(e, l, u, rho, 0.5)      # half of each segment's drag
        F[:-1] += Dh
        F[1:] += Dh
        F[-1] += self.payload_drag(u[-1], rho[-1])
