"""Physical constants shared by the sim and the companion (each may keep model constants of its own
only where its model differs on purpose; standard gravity is the same for both).

    G0   standard gravity [m/s^2] (CGPM 1901; constant with altitude in both models, paper §2)
"""
from __future__ import annotations

G0 = 9.80665
