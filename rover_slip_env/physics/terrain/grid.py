"""The terrain grid: :class:`GridSpec` (extent, spacing, placement), :class:`Terrain` (a height
grid with a soil map; bilinear heights, gradients and normals) and the grid rules that the
single-terrain queries and the stepper's :class:`~rover_slip_env.physics.world.TerrainStack`
share, each written once here:

- :func:`node_index`: the node nearest to a coordinate along one axis, rounding half up
  (``floor(u + 0.5)``, u the coordinate in cells from the origin). The soil of node i covers
  the half-open interval ``[x_i - cell/2, x_i + cell/2)``: a point exactly half way between
  two nodes takes the upper one. (The stepper used ``np.rint``, half to even, before, so the
  two disagreed at half cells; see CHANGELOG.)
- :func:`grid_extent` and :func:`inside_extent`: the node grid's box and whether points lie on
  it (closed box, NaN outside, ``margin`` m inside the edges).
- :func:`require_footprint`: whether a rover footprint fits on a grid of a given size.

``heights[j, i]`` is the height (m) of the node at ``x = x0 + i * cell_size``,
``y = y0 + j * cell_size`` (row j is y, column i is x, y up, z up), and ``soil_labels[j, i]``
picks the soil ``soils[label]`` of that node.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from .._kernels import bilinear as _kernel_bilinear
from ..soil import Soil, SoilBatch
from ._checks import (
    TERRAIN_BOUNDS,
    TerrainError,
    _cell_size,
    _check_nodes,
    _origin,
    _pair,
    _positive,
    _readonly,
    _soils_tuple,
)

DEFAULT_CELL = 0.05  # m, generators (0.01 m for step / steps)
STEP_CELL = 0.01  # m
DEFAULT_SIZE = (20.0, 8.0)  # m, (length along x, width along y)


# --------------------------------------------------------------------------------------------
# grid rules shared by Terrain and TerrainStack
# --------------------------------------------------------------------------------------------


def node_index(coord: Any, origin: Any, cell_size: Any, n: Any) -> np.ndarray:
    """Index of the node nearest to ``coord`` along one grid axis, clamped to ``[0, n - 1]``.

    ``floor((coord - origin) / cell_size + 0.5)``: round half up, so the soil of node i covers
    ``[x_i - cell/2, x_i + cell/2)`` and a point exactly half way between nodes i and i+1 takes
    i+1. All arguments broadcast (m, m, m, nodes); NaN coordinates are the caller's to refuse
    (their index is undefined). The one rounding of soil labels: :meth:`Terrain.soil_label`
    and ``TerrainStack.soil_label`` (the stepper) both call it.
    """
    u = (np.asarray(coord, dtype=float) - origin) / cell_size
    return np.clip(np.floor(u + 0.5), 0, np.asarray(n) - 1).astype(np.intp)


def grid_extent(origin_x: Any, origin_y: Any, cell_size: Any, ny: Any, nx: Any) -> tuple[Any, Any, Any, Any]:
    """(xmin, xmax, ymin, ymax) [m] of a node grid of ny x nx nodes (broadcasts)."""
    return origin_x, origin_x + (nx - 1) * cell_size, origin_y, origin_y + (ny - 1) * cell_size


def inside_extent(x: Any, y: Any, extent: tuple[Any, Any, Any, Any], margin: Any = 0.0) -> np.ndarray:
    """Whether points (x, y) [m] lie in the closed box ``extent`` = (xmin, xmax, ymin, ymax),
    at least ``margin`` (m) inside its edges (negative: widened). Broadcasts; NaN is outside."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    xmin, xmax, ymin, ymax = extent
    return (x >= xmin + margin) & (x <= xmax - margin) & (y >= ymin + margin) & (y <= ymax - margin)


def require_footprint(
    size: tuple[float, float],
    length: float,
    width: float,
    *,
    name: str,
    rover: str | None = None,
    any_heading: bool = False,
) -> None:
    """Raise :class:`TerrainError` if a rover footprint does not fit a grid of ``size`` (m).

    Parameters
    ----------
    size : (Lx, Ly), m
        The grid's length along x and width along y.
    length, width : float, m
        The footprint's extent along the rover's x (length) and y (width).
    name : str
        The terrain's name, for the message.
    rover : str, optional
        The rover's name, for the message.
    any_heading : bool
        False: the rover lies along x (``length <= Lx`` and ``width <= Ly``). True: it must fit
        whichever way it is turned along the grid axes (``max(length, width) <= min(Lx, Ly)``),
        the rule the stepper applies because a rover may be placed at any yaw.
    """
    length = _positive(length, "rover footprint length")
    width = _positive(width, "rover footprint width")
    lx, ly = size
    fits = max(length, width) <= min(lx, ly) if any_heading else (lx >= length and ly >= width)
    if fits:
        return
    who = "the rover" if rover is None else f"rover {rover!r}"
    rule = (
        f"; at any heading its longer side {max(length, width):g} m must fit the terrain's shorter "
        f"side {min(lx, ly):g} m"
        if any_heading
        else ""
    )
    raise TerrainError(
        f"terrain {name!r} is {lx:g} m x {ly:g} m (x by y), smaller than {who} (footprint "
        f"{length:g} m x {width:g} m, length by width){rule}; use a terrain at least that large"
    )


# --------------------------------------------------------------------------------------------
# the grid spec
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GridSpec:
    """The node grid a generator builds, validated with units.

    ==========  ===================  ========================================================
    field       unit                 meaning
    ==========  ===================  ========================================================
    size        m, (Lx, Ly)          length along x and width along y, each > 0; rounded UP
                                     to whole cells: ``nx = ceil(Lx / cell_size) + 1`` nodes
                                     (a 1e-9 cell tolerance keeps exact multiples exact)
    cell_size   m                    node spacing along x and y, in
                                     ``TERRAIN_BOUNDS["cell_size"]`` = [1e-4, 1e3] m
    origin      m, (x0, y0) or None  position of node (j=0, i=0), each in [-1e7, 1e7] m;
                                     None (default): ``(0, -(ny - 1) * cell_size / 2)``, x
                                     from 0 and y centred on 0 (stored resolved)
    ==========  ===================  ========================================================

    The node count ``ny * nx`` must be at most ``TERRAIN_BOUNDS["nodes"]`` (2e7). Errors name
    the field, the value and the allowed range. ``Terrain.grid`` gives a terrain's own grid,
    so ``flat(grid=t.grid)`` builds on the same nodes as ``t``.
    """

    size: tuple[float, float] = DEFAULT_SIZE  # m, (Lx, Ly)
    cell_size: float = DEFAULT_CELL  # m
    origin: tuple[float, float] | None = None  # m, (x0, y0)

    def __post_init__(self) -> None:
        cell = _cell_size(self.cell_size, "GridSpec")
        length, width = _pair(self.size, "GridSpec: field 'size'", positive=True)
        nxf, nyf = math.ceil(length / cell - 1e-9) + 1, math.ceil(width / cell - 1e-9) + 1
        _check_nodes(nyf, nxf, f"GridSpec: field 'size' = {[length, width]!r} m at cell_size = {cell:g} m")
        if self.origin is None:
            origin = (0.0, -(nyf - 1) * cell / 2)
        else:
            origin = _origin(self.origin, "GridSpec")
        object.__setattr__(self, "cell_size", cell)
        object.__setattr__(self, "size", (length, width))
        object.__setattr__(self, "origin", origin)

    @classmethod
    def from_keywords(
        cls,
        cell_size: float | None = None,
        size: tuple[float, float] | None = None,
        origin: tuple[float, float] | None = None,
        default_cell: float = DEFAULT_CELL,
    ) -> GridSpec:
        """The grid of the old generator keywords ``cell_size=, size=, origin=`` (None: the
        default cell of that generator, :data:`DEFAULT_SIZE`, the centred origin)."""
        return cls(
            size=DEFAULT_SIZE if size is None else size,
            cell_size=default_cell if cell_size is None else cell_size,
            origin=origin,
        )

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx), the number of nodes along y and x."""
        c = self.cell_size
        return math.ceil(self.size[1] / c - 1e-9) + 1, math.ceil(self.size[0] / c - 1e-9) + 1

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the nodes [m] (covers at least ``size``)."""
        return grid_extent(*self.origin, self.cell_size, *self.shape)  # type: ignore[misc]

    @property
    def xs(self) -> np.ndarray:
        """x of the node columns, (nx,) [m]."""
        return self.origin[0] + self.cell_size * np.arange(self.shape[1])  # type: ignore[index]

    @property
    def ys(self) -> np.ndarray:
        """y of the node rows, (ny,) [m]."""
        return self.origin[1] + self.cell_size * np.arange(self.shape[0])  # type: ignore[index]


def _check_height_values(h: np.ndarray, x0: float, y0: float, cell: float, where: str) -> None:
    """Refuse non-finite heights (naming the first node and how to fill) and heights outside
    ``TERRAIN_BOUNDS["heights"]``."""
    bad = ~np.isfinite(h)
    if bad.any():
        j, i = np.argwhere(bad)[0]
        raise TerrainError(
            f"{where}: field 'heights' has {int(bad.sum())} non-finite value(s) of {h.size} "
            f"(first at row j={j}, column i={i}, i.e. x={x0 + i * cell:g} m, "
            f"y={y0 + j * cell:g} m, value {h[j, i]}); fill them first, e.g. with "
            "fill_nodata(heights, 'mean' | 'min' | 'nearest' | height), or when reading a "
            "DEM with load_asc(path, nodata='fill_mean' | 'fill_min' | 'fill_nearest' | height)"
        )
    lo_h, hi_h, _u = TERRAIN_BOUNDS["heights"]
    out = (h < lo_h) | (h > hi_h)
    if out.any():
        j, i = np.argwhere(out)[0]
        raise TerrainError(
            f"{where}: field 'heights' = {float(h[j, i])!r} (row j={j}, column i={i}; "
            f"{int(out.sum())} such value(s)) is outside the allowed range [{lo_h:g}, {hi_h:g}] m"
        )


def _check_labels(
    soil_labels: Any, shape: tuple[int, ...], soils: tuple[Soil, ...], where: str
) -> np.ndarray:
    """The soil map as int32 (default all 0): the heights' shape, integers, each a soil index."""
    if soil_labels is None:
        return np.zeros(shape, dtype=np.int32)
    raw = np.asarray(soil_labels)
    if raw.shape != shape:
        raise TerrainError(
            f"{where}: field 'soil_labels' has shape {raw.shape}; it must match heights {shape}"
        )
    if raw.dtype == bool or not (
        np.issubdtype(raw.dtype, np.integer)
        or (np.issubdtype(raw.dtype, np.floating) and np.all(raw == np.round(raw)))
    ):
        raise TerrainError(f"{where}: field 'soil_labels' must hold integers, got dtype {raw.dtype}")
    labels = raw.astype(np.int32)
    lo, hi = int(labels.min()), int(labels.max())
    if lo < 0 or hi >= len(soils):
        raise TerrainError(
            f"{where}: field 'soil_labels' holds labels {lo}..{hi}; allowed range(0, "
            f"{len(soils)}) for the {len(soils)} soil(s) {[s.name for s in soils]}"
        )
    return labels


@dataclass(frozen=True, eq=False, repr=False)
class Terrain:
    """A height grid with a soil map; heights, gradients and normals bilinear.

    ===========  ==================  ==========================================================
    field        unit / shape        meaning
    ===========  ==================  ==========================================================
    heights      m, (ny, nx)         node heights; row j is y = y0 + j*cell, column i is x
    cell_size    m                   grid spacing (the same along x and y), > 0
    origin       m, (x0, y0)         position of node (j=0, i=0)
    soil_labels  -, (ny, nx) int     soil of each node, index into ``soils`` (default all 0)
    soils        tuple of Soil       label k is soils[k] (default dry_sand)
    name         str                 for messages and info
    description  str                 free text (metadata)
    ===========  ==================  ==========================================================

    Arrays are copied and made read-only. ``heights`` must be finite and at least 2 x 2. Two
    terrains are equal when their grids, labels and soils are equal (``name`` and
    ``description`` are metadata and do not take part).
    """

    heights: np.ndarray  # m, (ny, nx)
    cell_size: float  # m
    origin: tuple[float, float] = (0.0, 0.0)  # m, (x0, y0)
    soil_labels: np.ndarray | None = None  # -, (ny, nx) int
    soils: tuple[Soil, ...] | None = None
    name: str = "custom"
    description: str = field(default="")

    def __post_init__(self) -> None:
        name = str(self.name)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "description", str(self.description))
        where = f"terrain {name!r}"
        try:
            h = np.array(self.heights, dtype=float)
        except (TypeError, ValueError) as e:
            raise TerrainError(f"{where}: field 'heights' must be a 2-D array of numbers (m): {e}") from None
        if h.ndim != 2 or h.shape[0] < 2 or h.shape[1] < 2:
            raise TerrainError(
                f"{where}: field 'heights' has shape {h.shape}; it must be 2-D (ny, nx) with "
                "ny >= 2 and nx >= 2"
            )
        cell = _cell_size(self.cell_size, where)
        x0, y0 = _origin(self.origin, where)
        _check_nodes(h.shape[0], h.shape[1], f"{where}: field 'heights'")
        _check_height_values(h, x0, y0, cell, where)
        soils = _soils_tuple(self.soils, f"{where}: soils")
        labels = _check_labels(self.soil_labels, h.shape, soils, where)
        object.__setattr__(self, "heights", _readonly(h))
        object.__setattr__(self, "cell_size", cell)
        object.__setattr__(self, "origin", (x0, y0))
        object.__setattr__(self, "soil_labels", _readonly(labels))
        object.__setattr__(self, "soils", soils)

    # ---- metadata, equality, pickling ------------------------------------------------------

    def __repr__(self) -> str:
        xmin, xmax, ymin, ymax = self.extent
        return (
            f"Terrain(name={self.name!r}, shape={self.shape}, cell_size={self.cell_size:g} m, "
            f"x=[{xmin:g}, {xmax:g}] m, y=[{ymin:g}, {ymax:g}] m, "
            f"soils={[s.name for s in self.soils]})"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Terrain):
            return NotImplemented
        return (
            self.cell_size == other.cell_size
            and self.origin == other.origin
            and self.soils == other.soils
            and np.array_equal(self.heights, other.heights)
            and np.array_equal(self.soil_labels, other.soil_labels)
        )

    __hash__ = None  # type: ignore[assignment]  # holds arrays

    def __getstate__(self) -> dict[str, Any]:  # the fields only, not the cached properties
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        for k, v in state.items():
            if isinstance(v, np.ndarray):
                v = _readonly(np.array(v))
            object.__setattr__(self, k, v)

    # ---- grid geometry ---------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx), the number of nodes along y and x."""
        return self.heights.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the node grid [m]."""
        ny, nx = self.shape
        return grid_extent(self.origin[0], self.origin[1], self.cell_size, ny, nx)

    @property
    def grid(self) -> GridSpec:
        """This terrain's node grid as a :class:`GridSpec` (same nodes: ``grid.shape ==
        shape``, ``grid.origin == origin``; its ``size`` is the node span :attr:`size`, which
        is the requested size rounded up to whole cells)."""
        return GridSpec(size=self.size, cell_size=self.cell_size, origin=self.origin)

    @property
    def size(self) -> tuple[float, float]:
        """(Lx, Ly), the grid's length along x and width along y [m]."""
        ny, nx = self.shape
        return ((nx - 1) * self.cell_size, (ny - 1) * self.cell_size)

    @property
    def xs(self) -> np.ndarray:
        """x of the node columns, (nx,) [m]."""
        return self.origin[0] + self.cell_size * np.arange(self.shape[1])

    @property
    def ys(self) -> np.ndarray:
        """y of the node rows, (ny,) [m]."""
        return self.origin[1] + self.cell_size * np.arange(self.shape[0])

    @cached_property
    def soil_batch(self) -> SoilBatch:
        """``SoilBatch.stack(soils)``: the soil parameters as arrays of shape (S,)."""
        return SoilBatch.stack(self.soils)

    def contains(self, x: Any, y: Any, margin: float = 0.0) -> np.ndarray:
        """Whether points lie on the grid, at least ``margin`` (m) inside its edges.

        Broadcasts ``x`` and ``y``; NaN is outside. A negative margin widens the grid
        (:func:`inside_extent`, the rule the stepper's placement uses too).
        """
        return inside_extent(x, y, self.extent, margin)

    def require_size(
        self, length: float, width: float, *, any_heading: bool = False, rover: str | None = None
    ) -> None:
        """Raise :class:`TerrainError` if the grid is smaller than a rover footprint.

        Parameters
        ----------
        length, width : float, m
            The footprint's extent along x (the rover's length) and y (its width).
        any_heading : bool
            Require the fit at any heading along the grid axes (the stepper's rule); see
            :func:`require_footprint`.
        rover : str, optional
            The rover's name, for the message.
        """
        require_footprint(self.size, length, width, name=self.name, rover=rover, any_heading=any_heading)

    # ---- bilinear queries ------------------------------------------------------------------

    def _bilinear(self, x: Any, y: Any, grad: bool):
        """Height (and gradient) of the bilinear interpolant at (x, y), broadcast: the
        stepper's compiled lookup (:func:`._kernels.bilinear`) on this one grid."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        shape = x.shape
        ny, nx = self.heights.shape
        z, gx, gy = _kernel_bilinear(
            self.heights.reshape(1, ny, nx),
            np.array([self.cell_size]),
            np.array([self.origin], dtype=float),
            np.array([[ny, nx]], dtype=np.int64),
            np.zeros(x.size, dtype=np.int64),
            np.ascontiguousarray(x.ravel()),
            np.ascontiguousarray(y.ravel()),
        )
        if not grad:
            return z.reshape(shape)
        return z.reshape(shape), gx.reshape(shape), gy.reshape(shape)

    def height(self, x: Any, y: Any) -> np.ndarray:
        """Bilinear height at points (x, y) [m].

        ``x`` and ``y`` (m) broadcast to any shape; the result has that shape. Points outside
        the grid are clamped to its edge (the terrain continues as the edge heights; use
        :meth:`contains` to check). NaN coordinates give NaN.
        """
        return self._bilinear(x, y, False)[()]

    def height_and_gradient(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(h, dh/dx, dh/dy) in one look-up; see :meth:`height` and :meth:`gradient`."""
        z, gx, gy = self._bilinear(x, y, True)
        return z[()], gx[()], gy[()]

    def gradient(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy) of the bilinear interpolant at (x, y) [-, m/m].

        The exact derivative of :meth:`height`: within a cell, dh/dx is linear in y and dh/dy
        linear in x; on a cell edge the value of the cell above / to the right is taken (the
        last cell on the grid's far edges). Outside the grid the clamped height is constant
        across the edge, so the derivative across it is 0.
        """
        _, gx, gy = self.height_and_gradient(x, y)
        return gx, gy

    def normal(self, x: Any, y: Any) -> np.ndarray:
        """Unit upward surface normals (-dh/dx, -dh/dy, 1) / norm at (x, y), shape (..., 3)."""
        _, gx, gy = self._bilinear(x, y, True)
        inv = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
        n = np.empty(gx.shape + (3,))
        n[..., 0] = -gx * inv
        n[..., 1] = -gy * inv
        n[..., 2] = inv
        return n

    def soil_label(self, x: Any, y: Any) -> np.ndarray:
        """Soil label of the nearest node to (x, y) (clamped to the grid), int array.

        Nearest by :func:`node_index` (round half up: a point half way between two nodes
        takes the upper one along each axis). Raises :class:`TerrainError` on NaN coordinates.
        """
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        bad = np.isnan(x) | np.isnan(y)
        if bad.any():
            raise TerrainError(f"terrain {self.name!r}: soil_label got {int(bad.sum())} NaN point(s)")
        ny, nx = self.shape
        i = node_index(x, self.origin[0], self.cell_size, nx)
        j = node_index(y, self.origin[1], self.cell_size, ny)
        return self.soil_labels[j, i][()]

    def soil_at(self, x: Any, y: Any) -> SoilBatch:
        """The soils at (x, y) (nearest node), a :class:`SoilBatch` of the broadcast shape."""
        return self.soil_batch.take(self.soil_label(x, y))

    # ---- derived terrains ------------------------------------------------------------------

    def with_soils(self, soil_labels: Any = None, soils: Any = None) -> Terrain:
        """A copy with another soil map (and soil list); ``None`` keeps the present one.

        Giving only ``soils`` keeps the labels (they must stay in range); giving only labels
        keeps the soils.
        """
        return dataclasses.replace(
            self,
            soil_labels=self.soil_labels if soil_labels is None else soil_labels,
            soils=self.soils if soils is None else _soils_tuple(soils),
        )

    def with_heights(self, heights: Any) -> Terrain:
        """A copy with other heights on the same grid and soil map."""
        return dataclasses.replace(self, heights=heights)

