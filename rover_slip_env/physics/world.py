"""Several terrains packed for batched queries: each rover reads its own terrain.

:class:`TerrainStack` pads T height grids into one (T, NY, NX) array with per-terrain cell
size, origin and shape, so a bilinear height, gradient or soil-label query for points of
many rovers on different terrains is one vectorised gather. Heights and labels outside a
terrain are clamped to its edge (use ``inside`` to know).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._kernels import bilinear
from .soil import SoilBatch
from .terrain.grid import grid_extent, inside_extent, node_index

__all__ = ["TerrainStack"]


class TerrainStack:
    def __init__(self, terrains: Sequence):
        terrains = list(terrains)
        if not terrains:
            raise ValueError("TerrainStack needs at least one terrain")
        self.terrains = tuple(terrains)
        T = len(terrains)
        ny = max(t.heights.shape[0] for t in terrains)
        nx = max(t.heights.shape[1] for t in terrains)
        self.heights = np.zeros((T, ny, nx))
        self.labels = np.zeros((T, ny, nx), dtype=np.int64)
        self.cell = np.empty(T)
        self.origin = np.empty((T, 2))
        self.shape = np.empty((T, 2), dtype=np.int64)  # (ny, nx)
        soils = []
        for k, t in enumerate(terrains):
            h = np.asarray(t.heights, dtype=float)
            self.heights[k, : h.shape[0], : h.shape[1]] = h
            self.labels[k, : h.shape[0], : h.shape[1]] = np.asarray(t.soil_labels) + len(soils)
            soils.extend(t.soils)
            self.cell[k] = t.cell_size
            self.origin[k] = t.origin
            self.shape[k] = h.shape
        self.soils = tuple(soils)
        self.soil_batch = SoilBatch.stack(soils)
        self.heights.setflags(write=False)
        self.labels.setflags(write=False)

    def __len__(self) -> int:
        return len(self.terrains)

    def height_and_gradient(self, k, x, y):
        """Bilinear height [m] and gradient (dh/dx, dh/dy) at (x, y) on terrain index k
        (all broadcast together; compiled: :func:`._kernels.bilinear`)."""
        k, x, y = np.broadcast_arrays(np.asarray(k), np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        shape = x.shape
        h, gx, gy = bilinear(
            self.heights,
            self.cell,
            self.origin,
            self.shape,
            np.ascontiguousarray(k.ravel(), dtype=np.int64),
            np.ascontiguousarray(x.ravel()),
            np.ascontiguousarray(y.ravel()),
        )
        return h.reshape(shape), gx.reshape(shape), gy.reshape(shape)

    def height(self, k, x, y):
        return self.height_and_gradient(k, x, y)[0]

    def inside(self, k, x, y, margin=0.0):
        """Whether (x, y) lie on terrain k's node grid, ``margin`` m inside its edges
        (:func:`.terrain.grid.inside_extent`, as :meth:`Terrain.contains`)."""
        k = np.asarray(k)
        o, n = self.origin[k], self.shape[k]
        ext = grid_extent(o[..., 0], o[..., 1], self.cell[k], n[..., 0], n[..., 1])
        return inside_extent(x, y, ext, margin)

    def soil_label(self, k, x, y):
        """Global soil index (into ``soils``) of the nearest node, rounded half up as
        :meth:`Terrain.soil_label` (:func:`.terrain.grid.node_index`)."""
        k, x, y = np.broadcast_arrays(np.asarray(k), np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        i = node_index(x, self.origin[k, 0], self.cell[k], self.shape[k, 1])
        j = node_index(y, self.origin[k, 1], self.cell[k], self.shape[k, 0])
        return self.labels[k, j, i]
