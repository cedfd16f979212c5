"""The packed terrain that the compiled placement reads (:class:`CompiledTerrain`).

Built once per sim from its :class:`..world.TerrainStack` and edge options: the stacked
heights, soil labels, cell sizes, origins and shapes exactly as the stack holds them, the edge
distance map of :class:`..edges.EdgeStack` (its numpy construction, reused), and a
**planarity reach** map for the exact planar fast path of :mod:`.placement`.

Planarity reach. Over the bilinear patch (cell) whose lower-left node is (j, i) the height is
``h00 + a u + b v + c u v``; the patch is planar when its twist ``c`` vanishes, and then lies
on the global plane ``h = d + a I + b J`` (I, J node coordinates, ``d = h00 - a i - b j``).
A cell is *irregular* when its own ``|c|`` or the difference of (a, b, d) to any of its 8
neighbours exceeds the tolerance ``PLANAR_RTOL * scale`` (``scale`` = the terrain's largest
|height| plus one cell, so level ground at 0 m still has a finite tolerance); cells outside the
grid count as irregular (clamped heights leave the plane there). ``planar_reach[k, j, i]`` is
then the largest r such that no irregular cell lies within chessboard distance r of cell
(j, i), so every cell of that (2r+1)^2 block lies on one plane (each pair of neighbours within
the tolerance: across the block within ``2 r`` tolerances); -1 on an irregular cell. One
chessboard distance transform per terrain (``scipy.ndimage.distance_transform_cdt``). The
placement takes the fast path for a hub in cell (j, i) of a wheel of radius R only where
``planar_reach >= ceil(R / cell) + 1`` (its rim samples and contact point lie within R of the
hub, so within ceil(R / cell) cells; one more for rounding). The map does not depend on the
rover, so one terrain serves every rover size.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np
from scipy.ndimage import distance_transform_cdt

from ..edges import EdgeStack

__all__ = ["PLANAR_RTOL", "CompiledTerrain", "planarity_reach"]

#: Relative tolerance (to the terrain's height scale) of "one plane" in the planarity map.
PLANAR_RTOL = 1e-12


class CompiledTerrain(NamedTuple):
    """Arrays of the terrains a compiled step reads (a NamedTuple: numba takes it as one
    argument and reads its fields by name). Shapes: T terrains padded to NY x NX nodes, as in
    :class:`..world.TerrainStack` (which it copies)."""

    heights: np.ndarray  # (T, NY, NX) m
    labels: np.ndarray  # (T, NY, NX) int64, global soil index (into RoverSim.soils)
    cell: np.ndarray  # (T,) m
    origin: np.ndarray  # (T, 2) m, node (0, 0)
    shape: np.ndarray  # (T, 2) int64, (ny, nx) nodes of each terrain
    edge_dist: np.ndarray  # (T, NY, NX) m, distance from each node to its nearest edge node (inf: none)
    edge_any: np.ndarray  # (T,) bool, the terrain has an edge node
    planar_reach: np.ndarray  # (T, NY, NX) int64, cells (chessboard) of one plane around each cell; -1 none

    @classmethod
    def from_sim(cls, sim, planar: bool = True) -> CompiledTerrain:
        """The packed terrain of a :class:`..stepper.RoverSim` (its terrain stack and its edge
        distances ``sim._edges()``, built once per sim; ``edge_kink=None``: no edge node).
        ``planar=False`` gives an all -1 planarity map: the placement then never takes the
        fast path (for tests and timings of the general search)."""
        return cls.build(sim.world, sim._edges(), planar)

    @classmethod
    def build(cls, world, edges: EdgeStack | None, planar: bool = True) -> CompiledTerrain:
        """From a :class:`..world.TerrainStack` and its :class:`..edges.EdgeStack` (None: edge
        refinement off, no edge node anywhere)."""
        T = len(world)
        if edges is None:
            dist = np.full(world.heights.shape, np.inf)
            anye = np.zeros(T, dtype=bool)
        else:
            dist, anye = edges.dist, edges.any
        reach = np.full(world.heights.shape, -1, dtype=np.int64)
        if planar:
            for k, t in enumerate(world.terrains):
                r = planarity_reach(np.asarray(t.heights, dtype=float))
                reach[k, : r.shape[0], : r.shape[1]] = r
        arrays = (
            world.heights, world.labels, world.cell, world.origin, world.shape, dist, anye, reach,
        )
        out = []
        for a in arrays:
            a = np.ascontiguousarray(a).copy()
            a.setflags(write=False)
            out.append(a)
        return cls(*out)


@nb.njit(cache=True)
def _plane_of_cell(h, j, i):
    """(a, b, d, c) of cell (j, i): ``h = d + a I + b J + c u v`` over it."""
    h00 = h[j, i]
    a = h[j, i + 1] - h00
    b = h[j + 1, i] - h00
    c = h[j + 1, i + 1] - h[j, i + 1] - h[j + 1, i] + h00
    return a, b, h00 - a * i - b * j, c


@nb.njit(cache=True)
def _irregular_cells(h, tol):
    """(ny-1, nx-1) bool: a cell's twist |c| > tol, or its plane (a, b, d) differs by more
    than tol from one of its 8 neighbours' (each differing pair marks both cells)."""
    ny, nx = h.shape
    bad = np.zeros((ny - 1, nx - 1), dtype=np.bool_)
    for j in range(ny - 1):
        for i in range(nx - 1):
            a, b, d, c = _plane_of_cell(h, j, i)
            if abs(c) > tol:
                bad[j, i] = True
            for dj, di in ((0, 1), (1, -1), (1, 0), (1, 1)):
                jj, ii = j + dj, i + di
                if jj > ny - 2 or ii < 0 or ii > nx - 2:
                    continue
                a2, b2, d2, _ = _plane_of_cell(h, jj, ii)
                if abs(a - a2) > tol or abs(b - b2) > tol or abs(d - d2) > tol:
                    bad[j, i] = True
                    bad[jj, ii] = True
    return bad


def planarity_reach(heights: np.ndarray, rtol: float = PLANAR_RTOL) -> np.ndarray:
    """(ny, nx) int64 planarity reach of one height grid (module docstring); the last row and
    column (no cell) are -1."""
    h = np.asarray(heights, dtype=float)
    ny, nx = h.shape
    out = np.full((ny, nx), -1, dtype=np.int64)
    if ny < 2 or nx < 2:
        return out
    tol = rtol * (float(np.max(np.abs(h))) + 1.0)
    bad = _irregular_cells(h, tol)
    # cells outside the grid are irregular: pad one ring
    padded = np.zeros((ny + 1, nx + 1), dtype=bool)
    padded[1:-1, 1:-1] = ~bad
    dist = distance_transform_cdt(padded, metric="chessboard")
    out[:-1, :-1] = dist[1:-1, 1:-1] - 1
    return out
