"""Terrain: a regular height grid (a DEM) with a soil map, bilinear heights and normals.

A :class:`Terrain` is a frozen, validated dataclass: ``heights[j, i]`` is the height (m) of
the grid node at ``x = x0 + i * cell_size``, ``y = y0 + j * cell_size`` (row j is y, column
i is x, y up, z up), and ``soil_labels[j, i]`` picks the soil ``soils[label]`` of that node.
Between nodes the surface is the bilinear interpolant of the heights; its gradient and
normal are the exact derivatives of that interpolant (see :meth:`Terrain.height`,
:meth:`Terrain.gradient`, :meth:`Terrain.normal`). Queries outside the grid are clamped to
the edge (the terrain continues as the edge value); :meth:`Terrain.contains` tells whether
points lie on the grid. The soil at a point is that of the nearest node, rounding half up
(:func:`node_index`; the stepper uses the same function).

The package, one concern a module (everything public is re-exported here, so
``from rover_slip_env.physics import terrain as T; T.step(...)`` works):

- :mod:`.grid`: :class:`GridSpec` (size, cell size, origin; validated, m), :class:`Terrain`
  and the grid rules shared with the stepper (:func:`node_index`, :func:`grid_extent`,
  :func:`inside_extent`, :func:`require_footprint`).
- :mod:`.io`: ESRI ASCII grids (:func:`load_asc`, :func:`save_asc`; the plain DEM format GIS
  tools and planetary DEM archives export), NumPy archives (:func:`load_npz`,
  :func:`save_npz`) and :func:`fill_nodata`.
- :mod:`.generators`: :func:`flat`, :func:`slope`, :func:`step`, :func:`steps`,
  :func:`rock_field`, :func:`crater`, :func:`fractal` (lengths in m, angles in deg named
  ``_deg``). Each takes ``grid=GridSpec(...)`` (the old keywords ``cell_size=, size=,
  origin=`` still work and map to it) or ``base=`` (another terrain: the relief is added onto
  its grid and soils, so features compose, e.g. ``crater(1.0, 0.4, 0.08, base=fractal(0.8,
  0.01))``). Generated grids cover ``x`` in ``[0, length]`` and ``y`` in ``[-width/2,
  width/2]`` unless an origin is given (length and width are rounded up to whole cells).
- :mod:`.soilmap`: :func:`patchwork` (random patches), :func:`soil_bands` (bands along x or
  y), :func:`apply_soil_map`; and :meth:`Terrain.with_soils`.
- :mod:`.spec`: TOML descriptions under ``terrains/`` (a generator with its parameters, or a
  stored DEM file, plus soils and a soil map) read by :func:`load_terrain`;
  :func:`available_terrains` lists them.
"""

from __future__ import annotations

# Not in __all__ (as before the split) but importable from here: the bounds, the generator
# defaults, the fill-mode type, the old grid keywords and the soil_map table reader.
from ._checks import (
    TERRAIN_BOUNDS,  # noqa: F401
    TerrainError,
)
from .generators import (
    GENERATORS,
    GRID_KEYWORDS,  # noqa: F401
    crater,
    flat,
    fractal,
    rock_field,
    slope,
    step,
    steps,
)
from .grid import (  # noqa: F401
    DEFAULT_CELL,
    DEFAULT_SIZE,
    STEP_CELL,
    GridSpec,
    Terrain,
    grid_extent,
    inside_extent,
    node_index,
    require_footprint,
)
from .io import (
    FillMode,  # noqa: F401
    fill_nodata,
    load_asc,
    load_npz,
    save_asc,
    save_npz,
)
from .soilmap import (
    apply_soil_map,  # noqa: F401
    patchwork,
    soil_bands,
)
from .spec import available_terrains, load_terrain

__all__ = [
    "Terrain",
    "TerrainError",
    "GridSpec",
    "GENERATORS",
    "available_terrains",
    "crater",
    "fill_nodata",
    "flat",
    "fractal",
    "load_asc",
    "load_npz",
    "load_terrain",
    "patchwork",
    "rock_field",
    "save_asc",
    "save_npz",
    "slope",
    "soil_bands",
    "step",
    "steps",
    "node_index",
    "grid_extent",
    "inside_extent",
    "require_footprint",
]

