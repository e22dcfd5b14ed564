"""Generate the synthetic terrain of the paper scenario: ``params/terrain/paper_ridge.asc``.

Rolling ground (a few long-wave sinusoids with seeded random phases, a few metres high), a ridge
running roughly East-West between the start and the target that the cable tip must clear, and flat
ground (height 0) within ``FLAT_RADIUS_M`` of the target, so the target at z = 1.5 m sits 1.5 m above
it.  Deterministic: the same seed gives the same file, byte for byte.

    python tools/make_terrain.py [--seed 7] [--out params/terrain/paper_ridge.asc]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from towcable.terrain_io import write_asc  # noqa: E402

TARGET_XY = (-1000.0, 0.0)
FLAT_RADIUS_M = 220.0     # flat pad around the target
RIDGE_X_M = -1500.0       # ridge crest northing at y = 0
RIDGE_HEIGHT_M = 28.0     # crest height above the surrounding ground
RIDGE_WIDTH_M = 90.0      # Gaussian half-width of the crest profile
CELL_M = 25.0


def heights(x, y, seed):
    rng = np.random.default_rng(seed)
    X, Y = np.meshgrid(x, y, indexing="ij")
    h = np.zeros_like(X)
    for _ in range(4):  # rolling ground: wavelengths 0.8-2.5 km, 1-3 m amplitude
        lam = rng.uniform(800, 2500)
        ang = rng.uniform(0, np.pi)
        amp = rng.uniform(1.0, 3.0)
        ph = rng.uniform(0, 2 * np.pi)
        h += amp * np.sin(2 * np.pi * (X * np.cos(ang) + Y * np.sin(ang)) / lam + ph)
    h -= h.min()
    crest = RIDGE_X_M + 60.0 * np.sin(Y / 700.0)          # a gently curving crest line
    ridge = RIDGE_HEIGHT_M * np.exp(-0.5 * ((X - crest) / RIDGE_WIDTH_M) ** 2)
    ridge *= 0.85 + 0.15 * np.cos(Y / 500.0)               # a little lower towards the ends
    h = h + ridge
    r = np.hypot(X - TARGET_XY[0], Y - TARGET_XY[1])
    blend = np.clip((r - FLAT_RADIUS_M) / 200.0, 0.0, 1.0)  # 0 on the pad, 1 beyond 420 m
    blend = blend * blend * (3 - 2 * blend)                 # smoothstep
    return h * blend


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "params/terrain/paper_ridge.asc"))
    a = ap.parse_args(argv)
    x = np.arange(-3200.0, 200.0 + 1e-9, CELL_M)    # northing (paper x)
    y = np.arange(-1200.0, 1200.0 + 1e-9, CELL_M)   # easting (paper y)
    write_asc(a.out, x, y, heights(x, y, a.seed), fmt="%.2f")
    print(f"wrote {a.out}: {len(x)} x {len(y)} points, {CELL_M} m cells")


if __name__ == "__main__":
    main()
