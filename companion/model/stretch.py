"""The line's elastic stretch, which the model's rigid links (paper §2, eqs 1-3) do not have, as a tip shift.

The real line is elastic: link j of length l_j [m] under tension T_j [N] is l_j T_j / (E A) longer
(Hooke, E A the line's axial stiffness [N] from the cable file: E ``youngs_modulus_Pa``, A = pi d^2/4),
which moves the node below it by that much *down* the link (e_j of eqs 2-3 points up the cable).  The
tip of the real line is therefore, against the model's,

    s(zeta, u, w) = - sum_j  l_j T_j(zeta, u, w) / (E A) e_j(zeta)          [m, paper frame x N, y E, z up]

with T_j the model's link tensions (companion/model ``tensions_w``, Newton on the sub-chain below link
j: the cable's own weight and drag along a link taken at the link's transmitted force).  The flight
aims its plans with the *measured* tip bias, which holds today's stretch; the stretch the plan will
have at its end is not today's: in the final dive's pull-out the tensions rise (a paper flight: the
winch's 1.1 kN 7 s before the rendezvous, 2.8 kN 1.5 s before it: +1.7 kN, +2 m of stretch on 600 m of
2.5 mm steel, E A = 491 kN), and a tip aimed with today's bias passes under its aim by the difference
(issues 12, 13: the flown tip came in up to 1.4 m under its plan's tip + bias in the last seconds of
wind draws that struck the ground at the target).  Flown, it did not make the wind draws better
(docs/flight.md "The final dive: what was tried"): off by default.
:meth:`LineStretch.shift` is that difference along a plan: s at the plan's end minus s now.
"""
from __future__ import annotations

import math

import numpy as np

from .cable import unit_vector_np

__all__ = ["LineStretch"]


class LineStretch:
    """The stretch's tip shift of a model (``model.tensions_w``, ``model.index``, ``model.lower_lengths``)
    on a line of axial stiffness ``ea_N`` [N]."""

    def __init__(self, model, ea_N):
        if not (ea_N > 0 and math.isfinite(ea_N)):
            raise ValueError(f"axial stiffness E A must be positive and finite, not {ea_N!r} N")
        self.model, self.ea = model, float(ea_N)

    @classmethod
    def of_cable(cls, model, cable):
        """From a ``towcable.params.Cable`` (its ``axial_stiffness_N``)."""
        return cls(model, cable.axial_stiffness_N)

    def tip_offset(self, zeta, u, wind):
        """s(zeta, u, wind): the real tip minus the model's [m, paper frame] (module docstring); a slack
        link (T < 0 in the model) stretches by nothing."""
        ix = self.model.index
        tension = self.model.tensions_w(zeta, u, np.asarray(wind, float)).full().ravel()
        lengths = [float(zeta[ix["l1"]])] + [float(l) for l in self.model.lower_lengths]
        s = np.zeros(3)
        for j, (l, T) in enumerate(zip(lengths, tension)):
            e = unit_vector_np(float(zeta[ix["theta"][j]]), float(zeta[ix["phi"][j]]))
            s -= l * max(float(T), 0.0) / self.ea * e
        return s

    def shift(self, plan, t_now, wind):
        """s at the end of ``plan`` (a PlanTable: ``eval(t) -> (zeta, u)``, ``t_end``) minus s at sim time
        ``t_now`` [s] along it, in ``wind`` [m/s]: how much lower (z < 0) and where the real tip will be at
        the plan's end than a tip bias measured now says [m, paper frame]."""
        z_now, u_now = plan.eval(t_now)
        z_end, u_end = plan.eval(plan.t_end)
        return self.tip_offset(z_end, u_end, wind) - self.tip_offset(z_now, u_now, wind)
