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
        """The packed terrain of a :class:`..stepper.RoverSim` (its terrain stack and edge
        option ``edge_kink``; None: no edge node anywhere). ``planar=False`` gives an
        all -1 planarity map: the placement then never takes the fast path (for tests and
        timings of the general search)."""
        return cls.build(sim.world, sim.edge_kink, planar)

    @classmethod
    def build(cls, world, edge_kink, planar: bool = True) -> CompiledTerrain:
        """From a :class:`..world.TerrainStack` and the edge kink (None: edge refinement off)."""
        T = len(world)
        if edge_kink is None:
            dist = np.full(world.heights.shape, np.inf)
            anye = np.zeros(T, dtype=bool)
        else:
            es = EdgeStack(world, edge_kink)
            dist, anye = es.dist, es.any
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


def planarity_reach(heights: np.ndarray, rtol: float = PLANAR_RTOL) -> np.ndarray:
    """(ny, nx) int64 planarity reach of one height grid (module docstring); the last row and
    column (no cell) are -1."""
    h = np.asarray(heights, dtype=float)
    ny, nx = h.shape
    out = np.full((ny, nx), -1, dtype=np.int64)
    if ny < 2 or nx < 2:
        return out
    h00, h10, h01, h11 = h[:-1, :-1], h[:-1, 1:], h[1:, :-1], h[1:, 1:]
    a = h10 - h00
    b = h01 - h00
    c = h11 - h10 - h01 + h00
    J, I = np.mgrid[0 : ny - 1, 0 : nx - 1]
    d = h00 - a * I - b * J
    tol = rtol * (float(np.max(np.abs(h))) + 1.0)
    bad = np.abs(c) > tol
    for v in (a, b, d):
        diff = np.zeros(v.shape, dtype=bool)
        # any of the 8 neighbours differs (each pair marks both cells)
        for dj, di in ((0, 1), (1, 0), (1, 1), (1, -1)):
            sj = slice(dj, None) if dj >= 0 else slice(None, dj)
            si = slice(di, None) if di >= 0 else slice(None, di)
            tj = slice(None, v.shape[0] - dj) if dj >= 0 else slice(-dj, None)
            ti = slice(None, v.shape[1] - di) if di >= 0 else slice(-di, None)
            dd = np.abs(v[sj, si] - v[tj, ti]) > tol
            diff[sj, si] |= dd
            diff[tj, ti] |= dd
        bad |= diff
    # cells outside the grid are irregular: pad one ring
    padded = np.zeros((ny + 1, nx + 1), dtype=bool)
    padded[1:-1, 1:-1] = ~bad
    dist = distance_transform_cdt(padded, metric="chessboard")
    out[:-1, :-1] = dist[1:-1, 1:-1] - 1
    return out
