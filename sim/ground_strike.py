"""Ground strikes of the truth cable: the payload or any cable node touching the terrain, at any speed.

After every vehicle step the nodes 1..k of ``cable.nodes_ned`` (node 0, the tow point, is the
aircraft's) are compared with the truth terrain (``ground.height_up``, the spline the cable's contact
uses):

    clearance_i = z_up_i - r_i - h(n_i, e_i)  [m],  z_up = -d,  r = payload sphere radius (payload),
                                                  0 (cable nodes);   touching: clearance_i <= 0.

A strike is the start of a contact *episode* of the payload ("payload") or of the cable nodes
("cable"): the first step with a touching node after at least ``CLEAR_S`` of sim time without one of
that kind (so a payload bouncing along the ground is one strike).  Each strike becomes a record

    t_s, event = "ground_strike", what, node, arc_m (unstretched arc length from the payload),
    n_m, e_m, d_m (node position, NED), agl_m (node centre above the terrain), speed_mps (|v|),
    vn_mps, ve_mps, vd_mps, force_N (the cable's ground reaction on the node, mean over the step)

in ``records`` (t_s is the sim time of the state, the instant truth.csv / truth_nodes.csv rows carry)
and a STATUSTEXT through ``vehicle.event`` (severity CRITICAL).  When an episode ends (CLEAR_S clear)
a record with event = "ground_contact_end" follows: its t_s is the last touching instant, its node,
position and force_N those of the greatest contact force of the episode, duration_s the episode's
length.  The truth log (sim/truth_log.py) writes the records to events.csv the frame they appear.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["GroundStrikes", "EVENT_COLUMNS", "CLEAR_S"]

CLEAR_S = 1.0          # sim time without contact that ends an episode [s]
SEV_CRITICAL, SEV_NOTICE = 2, 5
EVENT_COLUMNS = ["t_s", "event", "what", "node", "arc_m", "n_m", "e_m", "d_m", "agl_m", "speed_mps",
                 "vn_mps", "ve_mps", "vd_mps", "force_N", "duration_s"]


class GroundStrikes:
    """Detects strikes on a vehicle's truth cable; ``update(vehicle)`` after every step."""

    def __init__(self):
        self.records: list[dict] = []
        self._episode = {"payload": None, "cable": None}    # open episode: dict or None

    @staticmethod
    def _clearance(cable, ground, x):
        """Clearance [m] of nodes 1..k (array), or None when no node can be near the ground."""
        r = np.zeros(x.shape[0] - 1)
        r[-1] = float(getattr(cable, "r_p", 0.0))
        z = -x[1:, 2] - r
        if z.min() > getattr(ground, "h_max", math.inf):  # cheap bound first, the spline only near it
            return None
        return z - np.asarray(ground.height_up(x[1:, 0], x[1:, 1]), float).reshape(-1)

    def update(self, vehicle) -> None:
        cable, ground = vehicle.cable, getattr(vehicle, "ground", None)
        if ground is None or not hasattr(cable, "nodes_ned"):
            return
        t = float(vehicle.t_s)
        x = np.asarray(cable.nodes_ned, float)
        clear = self._clearance(cable, ground, x)
        touching = {"payload": [], "cable": []}
        if clear is not None:
            for j in np.nonzero(clear <= 0.0)[0]:
                touching["payload" if j == clear.size - 1 else "cable"].append(int(j) + 1)
        force = getattr(cable, "contact_forces_N", None)
        force = np.zeros(x.shape[0]) if force is None or len(force) != x.shape[0] else np.asarray(force)
        for what, nodes in touching.items():
            ep = self._episode[what]
            if nodes:
                i = max(nodes, key=lambda k: (force[k], -clear[k - 1]))
                if ep is None:
                    self._strike(vehicle, what, i, t, x, clear, force)
                    ep = self._episode[what] = {"t0": t, "peak": self.records[-1].copy()}
                ep["t1"] = t
                if force[i] > ep["peak"]["force_N"]:
                    ep["peak"] = self._record(vehicle, "ground_contact_end", what, i, t, x, clear, force)
            elif ep is not None and t - ep["t1"] >= CLEAR_S:
                end = dict(ep["peak"], event="ground_contact_end", t_s=round(ep["t1"], 6),
                           duration_s=round(ep["t1"] - ep["t0"], 6))
                self.records.append(end)
                self._episode[what] = None
                vehicle.event(SEV_NOTICE, f"Ground contact ended: {what}, peak {end['force_N']:.0f} N")

    def _record(self, vehicle, event, what, i, t, x, clear, force) -> dict:
        cable = vehicle.cable
        v = np.asarray(cable.vel_ned, float)[i]
        L = np.asarray(cable.segment_lengths_m, float)
        return {"t_s": round(t, 6), "event": event, "what": what, "node": i, "arc_m": float(L[i:].sum()),
                "n_m": float(x[i, 0]), "e_m": float(x[i, 1]), "d_m": float(x[i, 2]),
                "agl_m": float(clear[i - 1] + (getattr(cable, "r_p", 0.0) if i == x.shape[0] - 1 else 0.0)),
                "speed_mps": float(math.sqrt(v @ v)), "vn_mps": float(v[0]), "ve_mps": float(v[1]),
                "vd_mps": float(v[2]), "force_N": float(force[i]), "duration_s": None}

    def _strike(self, vehicle, what, i, t, x, clear, force) -> None:
        rec = self._record(vehicle, "ground_strike", what, i, t, x, clear, force)
        self.records.append(rec)
        where = "payload" if what == "payload" else f"cable node {i}"
        vehicle.event(SEV_CRITICAL, f"Ground strike: {where} at {rec['speed_mps']:.1f} m/s")
