"""Soil maps: which soil lies where on a terrain grid. :func:`patchwork` (random Voronoi
patches), :func:`soil_bands` (bands along x or y), :func:`apply_soil_map` (the ``soil_map``
table of a terrain description) and :meth:`~.grid.Terrain.with_soils` (a given label map)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ._checks import TerrainError, _finite_float, _positive, _soils_tuple
from .grid import Terrain


def patchwork(
    terrain: Terrain,
    soils: Any = None,
    patch_size: float = 2.0,
    seed: int | None = 0,
    weights: Sequence[float] | None = None,
) -> Terrain:
    """A copy of ``terrain`` whose soil map is a random patchwork (Voronoi cells).

    About ``area / patch_size^2`` patch centres are scattered uniformly; every node takes the
    soil of its nearest centre. Without ``weights`` the soils are dealt to the patches in
    turn and shuffled (each soil gets a near-equal share of patches); with ``weights`` (one
    per soil, >= 0) each patch draws its soil at random with those probabilities.

    Parameters
    ----------
    soils : Soil or names, default the terrain's soils
    patch_size : float, m, > 0 (mean distance between patch centres)
    seed : int or None
    """
    from scipy.spatial import cKDTree

    soils = terrain.soils if soils is None else _soils_tuple(soils)
    ps = _positive(patch_size, "patch_size")
    xmin, xmax, ymin, ymax = terrain.extent
    n = max(1, round((xmax - xmin) * (ymax - ymin) / ps**2))
    rng = np.random.default_rng(seed)
    centres = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
    if weights is None:
        lab = rng.permutation(np.arange(n) % len(soils))
    else:
        w = np.array([_finite_float(v, f"weights[{k}]") for k, v in enumerate(weights)])
        if w.shape != (len(soils),) or (w < 0).any() or w.sum() <= 0:
            raise TerrainError(
                f"weights = {list(weights)!r} must be {len(soils)} number(s) >= 0, one per soil, not all 0"
            )
        lab = rng.choice(len(soils), size=n, p=w / w.sum())
    X, Y = np.meshgrid(terrain.xs, terrain.ys)
    _, idx = cKDTree(centres).query(np.column_stack([X.ravel(), Y.ravel()]))
    return terrain.with_soils(lab[idx].reshape(terrain.shape), soils)


def soil_bands(
    terrain: Terrain, edges: Sequence[float], labels: Sequence[int], soils: Any = None, axis: str = "x"
) -> Terrain:
    """A copy of ``terrain`` with soil bands across ``axis``: ``labels[k]`` between edges k-1 and k.

    ``edges`` (m, increasing, along x or y) split the terrain into ``len(edges) + 1`` bands; a
    node on an edge belongs to the band after it.
    """
    soils = terrain.soils if soils is None else _soils_tuple(soils)
    e = np.array([_finite_float(v, f"edges[{k}]") for k, v in enumerate(edges)])
    if (np.diff(e) <= 0).any():
        raise TerrainError(f"edges = {list(edges)!r} must be increasing (m)")
    lab = np.asarray(labels)
    if lab.shape != (e.size + 1,):
        raise TerrainError(f"labels = {list(labels)!r} must hold len(edges) + 1 = {e.size + 1} soil labels")
    if axis not in ("x", "y"):
        raise TerrainError(f"axis = {axis!r} is not allowed; allowed: 'x', 'y'")
    coord = terrain.xs[None, :] if axis == "x" else terrain.ys[:, None]
    band = np.searchsorted(e, coord, side="right")
    return terrain.with_soils(np.broadcast_to(lab[band], terrain.shape), soils)



SOIL_MAP_KEYS = {
    "uniform": {"type", "label"},
    "patchwork": {"type", "patch_size", "seed", "weights"},
    "bands": {"type", "axis", "edges", "labels"},
}

def apply_soil_map(t: Terrain, spec: Any, where: str) -> Terrain:
    """``t`` with the soil map of a terrain description's ``soil_map`` table: ``type`` =
    ``'uniform'`` (``label``), ``'patchwork'`` (the options of :func:`patchwork`) or ``'bands'``
    (``edges``, ``labels``, ``axis`` of :func:`soil_bands`); ``where`` prefixes errors."""
    if not isinstance(spec, Mapping) or "type" not in spec:
        raise TerrainError(f"{where}: soil_map must be a table with a 'type' in {sorted(SOIL_MAP_KEYS)}")
    kind = spec["type"]
    if kind not in SOIL_MAP_KEYS:
        raise TerrainError(
            f"{where}: soil_map type = {kind!r} is not allowed; allowed: {sorted(SOIL_MAP_KEYS)}"
        )
    unknown = set(spec) - SOIL_MAP_KEYS[kind]
    if unknown:
        raise TerrainError(
            f"{where}: soil_map of type {kind!r} has unknown key(s) {sorted(unknown)}; "
            f"allowed: {sorted(SOIL_MAP_KEYS[kind])}"
        )
    opts = {k: v for k, v in spec.items() if k != "type"}
    if kind == "uniform":
        return t.with_soils(np.full(t.shape, opts.get("label", 0)))
    if kind == "patchwork":
        return patchwork(t, **opts)
    if "edges" not in opts or "labels" not in opts:
        raise TerrainError(f"{where}: soil_map of type 'bands' needs 'edges' and 'labels'")
    return soil_bands(t, **opts)
