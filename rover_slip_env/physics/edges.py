"""Steep edges of a height grid, for the stepper's adaptive contact accuracy.

The rim-profile contact search (:func:`._kernels.contact_search`) and the sub-step length
are accurate enough on smooth ground at their coarse defaults (25 rim samples, hubs moved at
most R / 4 per sub-step), but not at a sharp edge: there the contact point and normal change
within millimetres of travel, and a rover pressed against a step has millimetre-wide bands of
zero speed that a coarse sub-step jumps over (so whether it blocks depended on dt and on the
wheel speed). :class:`RoverSim <.stepper.RoverSim>` therefore refines both only for the wheels
near an edge, found here once per terrain.

An **edge node** is a grid node where the terrain's slope changes by more than ``kink``
(dimensionless, a change of dh/dx or dh/dy) between the two cells on either side of it, along
x or along y: ``|h[i+1] - 2 h[i] + h[i-1]| / cell > kink``. A plane, whatever its slope, has
none (its second differences vanish), so flat ground and uniform slopes keep the coarse cost
exactly; the one-cell ramp of a step of height h has two, with a kink of h / cell (a 0.25 R
step of a 75 mm wheel on a 1 cm grid: 1.9). :data:`EDGE_KINK` = 0.5 (a 27 deg turn of the
profile within one cell) is far below any step the shipped scenarios hold and above the
rolling and fractal relief of the shipped terrains (measured fractions in docs/physics.md
section 4).

The result is the distance [m] from every node to its nearest edge node
(``scipy.ndimage.distance_transform_edt``), stacked like :class:`.world.TerrainStack` so a
query for the hubs of many rovers on different terrains is one gather.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt

__all__ = ["EDGE_KINK", "edge_nodes", "edge_distance", "EdgeStack"]

#: Slope change within one cell (dimensionless) above which a grid node is an edge node.
EDGE_KINK = 0.5


def edge_nodes(heights, cell: float, kink: float = EDGE_KINK) -> np.ndarray:
    """(ny, nx) bool: nodes where the slope along x or y changes by more than ``kink``."""
    h = np.asarray(heights, dtype=float)
    out = np.zeros(h.shape, dtype=bool)
    if h.shape[1] >= 3:
        out[:, 1:-1] |= np.abs(h[:, 2:] - 2.0 * h[:, 1:-1] + h[:, :-2]) > kink * cell
    if h.shape[0] >= 3:
        out[1:-1, :] |= np.abs(h[2:, :] - 2.0 * h[1:-1, :] + h[:-2, :]) > kink * cell
    return out


def edge_distance(heights, cell: float, kink: float = EDGE_KINK) -> np.ndarray:
    """(ny, nx) distance [m] from each node to the nearest edge node (inf: no edge)."""
    e = edge_nodes(heights, cell, kink)
    if not e.any():
        return np.full(e.shape, np.inf)
    return distance_transform_edt(~e) * float(cell)


class EdgeStack:
    """Edge distances of the terrains of a :class:`.world.TerrainStack` (same padding:
    nodes outside a terrain read its nearest node)."""

    def __init__(self, world, kink: float = EDGE_KINK):
        T = len(world)
        self.kink = float(kink)
        self.dist = np.full(world.heights.shape, np.inf)
        self.any = np.zeros(T, dtype=bool)
        for k, t in enumerate(world.terrains):
            d = edge_distance(t.heights, t.cell_size, kink)
            self.dist[k, : d.shape[0], : d.shape[1]] = d
            self.any[k] = np.isfinite(d).any()
        self._cell = world.cell
        self._origin = world.origin
        self._shape = world.shape

    def distance(self, k, x, y) -> np.ndarray:
        """Distance [m] from the node nearest to (x, y) on terrain ``k`` to its nearest
        edge node (inf where the terrain has none); k, x, y broadcast together."""
        k, x, y = np.broadcast_arrays(np.asarray(k), np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        out = np.full(x.shape, np.inf)
        sel = self.any[k]
        if not sel.any():
            return out
        ks, xs, ys = k[sel], x[sel], y[sel]
        cell = self._cell[ks]
        i = np.clip(np.rint((xs - self._origin[ks, 0]) / cell), 0, self._shape[ks, 1] - 1).astype(np.int64)
        j = np.clip(np.rint((ys - self._origin[ks, 1]) / cell), 0, self._shape[ks, 0] - 1).astype(np.int64)
        out[sel] = self.dist[ks, j, i]
        return out

    def near(self, k, hub_xy, reach) -> np.ndarray:
        """(N,) bool: a hub of the rover lies within ``reach`` [m] ((N,) or scalar) of an
        edge node, plus one cell for the nearest-node look-up (k (N,), hub_xy (N, W, 2))."""
        k = np.asarray(k)
        d = self.distance(k[:, None], hub_xy[..., 0], hub_xy[..., 1])
        r = np.broadcast_to(np.asarray(reach, dtype=float), k.shape) + self._cell[k]
        return np.any(d <= r[:, None], axis=-1)
