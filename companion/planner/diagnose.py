"""Which constraint binds when a solve fails: the constraint violation at the solver's last iterate, by name.

Every row of the NLP's g has a name (the transcription's ``g_names``: the OCP constraint's name, which
carries its equation number, and its collocation point ``k=…`` or ``k=…+1/2``), a scale (row value × scale
= the constraint in its own unit, ``g_scale``) and a unit (``g_unit``).  Rows are grouped into families —
the OCP's named constraints (``clearance_tip (eq 38)``, ``tip_z(tf)=target (eq 36)``, ``airspeed (eq 28
limits)``, …), the collocation defects of every state as ``dynamics (eq 30)``, the implicit M q̈ = B rows as
``M qdd = B (eq 25)`` — and each family is reported once, at its worst row:

    clearance_tip (eq 38) violated by 3.2 m at t = 12.4 s

with t the row's collocation time (k h, (k + ½) h; h = T/N of the last iterate) or t_f for the terminal
conditions.  Families are ordered by the scaled violation, the measure the solver itself drives to zero.
"""
from __future__ import annotations

import re

import numpy as np

_ROW = re.compile(r"^(?P<name>.*?)(?: k=(?P<k>\d+)(?P<half>\+1/2)?)?$")
_DEFECT = re.compile(r"^(?:simpson|hermite|d=f|gap|x0)\[(?P<state>[^\]]+)\]$")
TOL = 1e-6            # scaled violation below which a row is satisfied (the solver's default tolerance)


def family(name):
    """(family, detail, k, midpoint) of a g row name, e.g. 'simpson[theta1] k=3' -> ('dynamics (eq 30)',
    'theta1', 3, False); the terminal rows have k None."""
    m = _ROW.match(name)
    base, k, half = m.group("name"), m.group("k"), bool(m.group("half"))
    k = None if k is None else int(k)
    d = _DEFECT.match(base)
    if d:
        fam = "initial state (eq 31)" if base.startswith("x0[") else "dynamics (eq 30)"
        return fam, d.group("state"), k, half
    if base.startswith("alg["):
        return "M qdd = B (eq 25)", base[4:-1], k, half
    if base.startswith("T continuity"):
        return "free final time", "", k, half
    return base, "", k, half


def binding(g_names, g_scale, g_unit, g, lbg, ubg, T, N, top=3):
    """The ``top`` violated constraint families at g: a list of dicts {constraint, detail, violation (in
    ``unit``), unit, t_s, row, violation_scaled}, worst first (module docstring)."""
    g = np.asarray(g, float)
    viol = np.maximum(np.asarray(lbg) - g, g - np.asarray(ubg))
    worst = {}
    for i in np.flatnonzero(viol > TOL):
        fam, detail, k, half = family(g_names[i])
        if fam not in worst or viol[i] > worst[fam][0]:
            worst[fam] = (viol[i], i, detail, k, half)
    out = []
    for fam, (v, i, detail, k, half) in sorted(worst.items(), key=lambda kv: -kv[1][0]):
        t = (0.0 if fam.startswith("initial") else T) if k is None else (k + (0.5 if half else 0.0)) * T / N
        out.append({"constraint": fam, "detail": detail, "violation": float(v * g_scale[i]), "unit": g_unit[i],
                    "t_s": float(t), "row": g_names[i], "violation_scaled": float(v)})
    return out[:top]


def _number(v):
    return f"{v:.1f}" if abs(v) >= 0.1 else f"{v:.2g}"


def describe(b):
    """One entry of :func:`binding` as a phrase: 'clearance_tip (eq 38) violated by 3.2 m at t = 12.4 s'."""
    unit = "" if b["unit"] in ("", "-") else f" {b['unit']}"
    what = b["constraint"] + (f" [{b['detail']}]" if b["detail"] else "")
    return f"{what} violated by {_number(b['violation'])}{unit} at t = {b['t_s']:.1f} s"
