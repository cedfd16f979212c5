"""Regenerate the stored DEMs of the shipped terrains (``python terrains/make_terrains.py``).

Only ``crater_field.npz`` is stored; the other shipped terrains are generated from their TOML
description when loaded. The DEM is seeded, so running this again gives the same file on
the same numpy version (NumPy may change its random streams between versions; the stored
file is what the environments use).

crater_field: 20 m x 8 m at 0.05 m, rough fractal ground (rms 25 mm, H = 0.8), four fresh
simple craters (rim crest to floor 0.3 R, rim 0.06 R, so the inner wall is about 31 deg at
the rim) whose floors hold loose fines (soil label 1), and scattered rocks up to 0.12 m high
(1.2 wheel radii of a 0.10 m wheel). The start area x < 2.5 m has no craters or rocks.
Heights are stored as float32 to keep the file under 300 kB.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from rover_slip_env.physics.terrain import Terrain, crater, fractal, rock_field, save_npz

HERE = Path(__file__).resolve().parent

#: (x, y, radius) in m of the crater_field craters
CRATERS = ((5.5, 1.6, 1.0), (9.5, -2.0, 1.5), (13.2, 2.3, 0.7), (16.5, -0.8, 1.2))
CRATER_SOILS = ("dry_sand", "dlr_mars_simulant")  # ground, crater-floor fines


def build_crater_field() -> Terrain:
    """The crater_field terrain (float64; the stored file holds it in float32)."""
    t = fractal(0.8, 0.025, seed=11, cell_size=0.05, size=(20.0, 8.0), soils=CRATER_SOILS)
    for cx, cy, r in CRATERS:
        t = crater(r, 0.3 * r, 0.06 * r, center=(cx, cy), base=t)
    t = rock_field(0.2, 0.12, seed=5, min_height=0.02, aspect=1.5, keep_out=(-1.0, 2.5, -5.0, 5.0), base=t)
    X, Y = np.meshgrid(t.xs, t.ys)
    labels = np.zeros(t.shape, dtype=np.int32)
    for cx, cy, r in CRATERS:
        labels[np.hypot(X - cx, Y - cy) < 0.7 * r] = 1
    return Terrain(t.heights, t.cell_size, t.origin, labels, t.soils, name="crater_field")


def main(argv: list[str] | None = None) -> int:
    out = Path(argv[0]) if argv else HERE
    path = out / "crater_field.npz"
    save_npz(build_crater_field(), path, dtype=np.float32)
    print(f"wrote {path} ({path.stat().st_size / 1024:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
