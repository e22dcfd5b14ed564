"""What the planner takes from the tow model (companion.model).

``load_model`` builds the model of a scenario and names its trim; ``qdd_to_zdot`` is the model's own
ζ̇ = g(ζ, u, q̈) (linear in q̈: kinematics, eqs 7-12 inverted, reel and attitude rates), which the
implicit transcription needs beside M(ζ,u), B(ζ,u) of eq. (25).
"""
from __future__ import annotations


def load_model(scenario, prefer="model"):
    """(model, trim function, source name) of ``scenario`` (companion.model; ``prefer`` names the
    source asked for, and companion.model is the only one)."""
    import companion.model as cm
    from companion.model import equilibrium as ceq
    return cm.build(scenario), ceq.trim, "companion.model"


def qdd_to_zdot(model, zeta_sample=None, u_sample=None):
    """The Function g(ζ, u, q̈) -> ζ̇ (= f(ζ,u) when M q̈ = B) of ``model``."""
    return model.qdd_to_zdot
