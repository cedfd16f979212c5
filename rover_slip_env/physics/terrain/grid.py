"""Terrain: a regular height grid (a DEM) with a soil map, bilinear heights and normals.

A :class:`Terrain` is a frozen, validated dataclass: ``heights[j, i]`` is the height (m) of
the grid node at ``x = x0 + i * cell_size``, ``y = y0 + j * cell_size`` (row j is y, column
i is x, y up, z up), and ``soil_labels[j, i]`` picks the soil ``soils[label]`` of that node.
Between nodes the surface is the bilinear interpolant of the heights; its gradient and
normal are the exact derivatives of that interpolant (see :meth:`Terrain.height`,
:meth:`Terrain.gradient`, :meth:`Terrain.normal`). Queries outside the grid are clamped to
the edge (the terrain continues as the edge value); :meth:`Terrain.contains` tells whether
points lie on the grid.

Files: ESRI ASCII grids (:func:`load_asc`, :func:`save_asc`; the plain DEM format GIS tools
and planetary DEM archives export) and NumPy archives (:func:`load_npz`, :func:`save_npz`).
Shipped terrains are TOML descriptions under ``terrains/`` (a generator with its parameters,
or a stored DEM file, plus soils and a soil map) read by :func:`load_terrain`;
:func:`available_terrains` lists them.

Generators (all return a :class:`Terrain`; lengths in m, angles in deg named ``_deg``):
:func:`flat`, :func:`slope`, :func:`step`, :func:`steps`, :func:`rock_field`,
:func:`crater`, :func:`fractal`. Every generator but :func:`flat` takes ``base=`` (another
terrain) and adds its relief onto that terrain's grid and soils, so features compose, e.g.
``crater(1.0, 0.4, 0.08, base=fractal(0.8, 0.01))``. Soil maps: :func:`patchwork` (random
patches), :func:`soil_bands` (bands along x or y) and :meth:`Terrain.with_soils`.

Generated grids cover ``x`` in ``[0, length]`` and ``y`` in ``[-width/2, width/2]`` unless
``origin`` is given (length and width are rounded up to whole cells).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from ..._resources import terrain_dir
from .._kernels import bilinear as _kernel_bilinear
from ..soil import PARAMS, Soil, SoilBatch, SoilError, load_soil

__all__ = [
    "Terrain",
    "TerrainError",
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
]

DEFAULT_CELL = 0.05  # m, generators (0.01 m for step / steps)
STEP_CELL = 0.01  # m
DEFAULT_SIZE = (20.0, 8.0)  # m, (length along x, width along y)

FillMode = str | float


#: Physical-sanity bounds of a terrain grid: |height| and |origin| (m, Mars' relief spans
#: ~30 km), cell size (m) and nodes per grid (memory: 2e7 nodes are ~0.5 GB of float64
#: heights, labels and caches; a 1e5 m x 1e5 m map at 2 cm would need 29 TiB).
TERRAIN_BOUNDS = {
    "heights": (-1.0e5, 1.0e5, "m"),
    "origin": (-1.0e7, 1.0e7, "m"),
    "cell_size": (1.0e-4, 1.0e3, "m"),
    "nodes": (4, 2.0e7, "nodes (ny x nx)"),
}


def _check_nodes(ny: float, nx: float, where: str) -> None:
    lo, hi, unit = TERRAIN_BOUNDS["nodes"]
    if not ny * nx <= hi:
        raise TerrainError(
            f"{where}: a grid of {ny:.4g} x {nx:.4g} = {ny * nx:.4g} {unit} is outside the allowed range "
            f"[{lo:g}, {hi:g}] (use a coarser cell_size or a smaller size)"
        )


class TerrainError(ValueError):
    """A terrain that cannot be used: bad grid, NaN heights, too small, bad file or spec."""


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def _finite_float(value: Any, what: str, allowed: str = "a finite number") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TerrainError(f"{what} = {value!r} must be {allowed}")
    v = float(value)
    if not math.isfinite(v):
        raise TerrainError(f"{what} = {value!r} must be {allowed}")
    return v


def _positive(value: Any, what: str, unit: str = "m") -> float:
    v = _finite_float(value, what, f"a finite number > 0 ({unit})")
    if v <= 0:
        raise TerrainError(f"{what} = {value!r} must be a finite number > 0 ({unit})")
    return v


def _pair(value: Any, what: str, positive: bool = False) -> tuple[float, float]:
    try:
        a, b = value
    except (TypeError, ValueError):
        raise TerrainError(f"{what} = {value!r} must be a pair of numbers (m)") from None
    if positive:
        return _positive(a, f"{what}[0]"), _positive(b, f"{what}[1]")
    return _finite_float(a, f"{what}[0]"), _finite_float(b, f"{what}[1]")


def _in_bounds(key: str, v: float, what: str) -> float:
    lo, hi, unit = TERRAIN_BOUNDS[key]
    if not lo <= v <= hi:
        raise TerrainError(f"{what} = {v!r} is outside the allowed range [{lo:g}, {hi:g}] {unit}")
    return v


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _soils_tuple(soils: Any, what: str = "soils") -> tuple[Soil, ...]:
    if soils is None:
        return (load_soil(),)
    if isinstance(soils, (Soil, str, Path)):
        soils = (soils,)
    try:
        out = tuple(load_soil(s) for s in soils)
    except SoilError as e:
        raise TerrainError(f"field {what!r}: {e}") from e
    except TypeError:
        raise TerrainError(f"field {what!r} = {soils!r} must be a sequence of Soil or soil names") from None
    if not out:
        raise TerrainError(f"field {what!r} is empty; give at least one soil")
    return out


def fill_nodata(heights: np.ndarray, fill: FillMode, missing: np.ndarray | None = None) -> np.ndarray:
    """Fill missing heights (NaN, or where ``missing`` is True) and return a new array.

    Parameters
    ----------
    heights : (ny, nx) array, m
    fill : "min" | "mean" | "nearest" | float
        ``"min"`` / ``"mean"``: the minimum / mean of the valid heights; ``"nearest"``: the
        height of the nearest valid node; a number: that height (m). The ``"fill_"`` prefix
        of :func:`load_asc`'s options (``"fill_min"``) is accepted too.
    missing : bool array of the same shape, optional
        Nodes to fill; default the non-finite ones.
    """
    h = np.array(heights, dtype=float)
    bad = ~np.isfinite(h) if missing is None else (np.asarray(missing, dtype=bool) | ~np.isfinite(h))
    if not bad.any():
        return h
    if bad.all():
        raise TerrainError(f"all {bad.size} heights are missing; nothing to fill from")
    mode = fill.removeprefix("fill_") if isinstance(fill, str) else fill
    if mode == "min":
        h[bad] = h[~bad].min()
    elif mode == "mean":
        h[bad] = h[~bad].mean()
    elif mode == "nearest":
        from scipy.ndimage import distance_transform_edt

        _, (jj, ii) = distance_transform_edt(bad, return_indices=True)
        h = h[jj, ii]
    elif isinstance(mode, str):
        raise TerrainError(
            f"fill = {fill!r} is not a fill option; allowed: 'min', 'mean', 'nearest' or a height in m"
        )
    else:
        h[bad] = _finite_float(mode, "fill", "a finite height (m) or 'min', 'mean', 'nearest'")
    return h


# --------------------------------------------------------------------------------------------
# the terrain
# --------------------------------------------------------------------------------------------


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
        cell = _positive(self.cell_size, f"{where}: field 'cell_size'")
        x0, y0 = _pair(self.origin, f"{where}: field 'origin'")
        _in_bounds("cell_size", cell, f"{where}: field 'cell_size'")
        for v, k in ((x0, "origin[0]"), (y0, "origin[1]")):
            _in_bounds("origin", v, f"{where}: field '{k}'")
        _check_nodes(h.shape[0], h.shape[1], f"{where}: field 'heights'")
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
        soils = _soils_tuple(self.soils, f"{where}: soils")
        if self.soil_labels is None:
            labels = np.zeros(h.shape, dtype=np.int32)
        else:
            raw = np.asarray(self.soil_labels)
            if raw.shape != h.shape:
                raise TerrainError(
                    f"{where}: field 'soil_labels' has shape {raw.shape}; it must match heights {h.shape}"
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
        x0, y0 = self.origin
        return (x0, x0 + (nx - 1) * self.cell_size, y0, y0 + (ny - 1) * self.cell_size)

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

        Broadcasts ``x`` and ``y``; NaN is outside. A negative margin widens the grid.
        """
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        xmin, xmax, ymin, ymax = self.extent
        return (x >= xmin + margin) & (x <= xmax - margin) & (y >= ymin + margin) & (y <= ymax - margin)

    def require_size(self, length: float, width: float) -> None:
        """Raise :class:`TerrainError` if the grid is smaller than a rover footprint.

        Parameters
        ----------
        length, width : float, m
            The footprint's extent along x (the rover's length) and y (its width).
        """
        length = _positive(length, "rover footprint length")
        width = _positive(width, "rover footprint width")
        lx, ly = self.size
        if lx < length or ly < width:
            raise TerrainError(
                f"terrain {self.name!r} is {lx:g} m x {ly:g} m (x by y), smaller than the rover "
                f"footprint {length:g} m x {width:g} m (length by width); use a terrain at least "
                "that large"
            )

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

        Raises :class:`TerrainError` on NaN coordinates.
        """
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        bad = np.isnan(x) | np.isnan(y)
        if bad.any():
            raise TerrainError(f"terrain {self.name!r}: soil_label got {int(bad.sum())} NaN point(s)")
        ny, nx = self.shape
        x0, y0 = self.origin
        i = np.clip(np.floor((x - x0) / self.cell_size + 0.5), 0, nx - 1).astype(np.intp)
        j = np.clip(np.floor((y - y0) / self.cell_size + 0.5), 0, ny - 1).astype(np.intp)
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


# --------------------------------------------------------------------------------------------
# files: ESRI ASCII grid and npz
# --------------------------------------------------------------------------------------------

_NODATA_OPTIONS = "'error', 'fill_min', 'fill_mean', 'fill_nearest' or a height in m"


def load_asc(
    path: str | Path,
    nodata: FillMode = "error",
    soils: Any = None,
    soil_labels: Any = None,
    name: str | None = None,
) -> Terrain:
    """Read an ESRI ASCII grid (``.asc``) as a :class:`Terrain`.

    Header keys (any case, any order): ``ncols``, ``nrows``, ``xllcorner`` or ``xllcenter``,
    ``yllcorner`` or ``yllcenter``, ``cellsize`` and, optionally, ``NODATA_value``. The
    values are taken as node heights at the cell centres (so ``origin = xllcorner +
    cellsize/2``). ESRI grids list rows from north to south; they are flipped so that row 0
    is the southern (lowest y) row.

    Parameters
    ----------
    path : str or Path
    nodata : "error" | "fill_min" | "fill_mean" | "fill_nearest" | float
        What to do with NODATA (and NaN) cells: refuse (default), or fill them with the
        minimum / mean of the valid heights, the nearest valid height, or a given height (m).
    soils, soil_labels : optional
        Soil list and soil map for the terrain (default: all dry_sand).
    name : str, optional
        Default: the file stem.
    """
    path = Path(path)
    name = path.stem if name is None else name
    try:
        text = path.read_text()
    except OSError as e:
        raise TerrainError(f"cannot read DEM file {str(path)!r}: {e}") from None
    lines = text.splitlines()
    header: dict[str, str] = {}
    n_header = 0
    for line in lines:
        tok = line.split()
        if not tok:
            n_header += 1
            continue
        if not tok[0][0].isalpha() or tok[0].lower() in ("nan", "inf", "-inf"):
            break
        if len(tok) != 2:
            raise TerrainError(f"{str(path)!r}: bad header line {line!r}; expected 'key value'")
        header[tok[0].lower()] = tok[1]
        n_header += 1
    allowed = {"ncols", "nrows", "xllcorner", "xllcenter", "yllcorner", "yllcenter", "cellsize"}
    allowed |= {"nodata_value", "dx", "dy"}
    unknown = set(header) - allowed
    if unknown:
        raise TerrainError(
            f"{str(path)!r}: unknown header key(s) {sorted(unknown)}; allowed: {sorted(allowed)}"
        )

    def num(key: str) -> float:
        try:
            return float(header[key])
        except ValueError:
            raise TerrainError(f"{str(path)!r}: header {key} = {header[key]!r} is not a number") from None

    if "cellsize" not in header and "dx" in header and "dy" in header:
        if num("dx") != num("dy"):
            raise TerrainError(
                f"{str(path)!r}: dx = {header['dx']} != dy = {header['dy']}; only square cells are supported"
            )
        header["cellsize"] = header["dx"]
    for key in ("ncols", "nrows", "cellsize"):
        if key not in header:
            raise TerrainError(f"{str(path)!r}: header key {key!r} is missing")
    xs = [k for k in ("xllcorner", "xllcenter") if k in header]
    ys = [k for k in ("yllcorner", "yllcenter") if k in header]
    if len(xs) != 1 or len(ys) != 1:
        raise TerrainError(
            f"{str(path)!r}: the header needs exactly one of xllcorner / xllcenter and one of "
            f"yllcorner / yllcenter, got {xs + ys}"
        )
    ncols, nrows, cell = num("ncols"), num("nrows"), num("cellsize")
    if ncols != int(ncols) or nrows != int(nrows) or ncols < 2 or nrows < 2:
        raise TerrainError(f"{str(path)!r}: ncols = {ncols:g}, nrows = {nrows:g} must be integers >= 2")
    cell = _positive(cell, f"{str(path)!r}: header cellsize")
    x0 = num(xs[0]) + (cell / 2 if xs[0] == "xllcorner" else 0.0)
    y0 = num(ys[0]) + (cell / 2 if ys[0] == "yllcorner" else 0.0)
    try:
        data = np.array(" ".join(lines[n_header:]).split(), dtype=float)
    except ValueError as e:
        raise TerrainError(f"{str(path)!r}: data is not all numbers: {e}") from None
    nr, nc = int(nrows), int(ncols)
    if data.size != nr * nc:
        raise TerrainError(
            f"{str(path)!r}: {data.size} data values, but the header says nrows x ncols = "
            f"{nr} x {nc} = {nr * nc}"
        )
    h = data.reshape(nr, nc)[::-1]  # north-first rows -> y up
    missing = ~np.isfinite(h)
    if "nodata_value" in header:
        missing |= h == num("nodata_value")
    if missing.any():
        if isinstance(nodata, str) and nodata == "error":
            j, i = np.argwhere(missing)[0]
            raise TerrainError(
                f"{str(path)!r}: {int(missing.sum())} NODATA cell(s) of {h.size} (first at "
                f"x={x0 + i * cell:g} m, y={y0 + j * cell:g} m); pass nodata= one of "
                f"'fill_min', 'fill_mean', 'fill_nearest' or a height in m to fill them"
            )
        if isinstance(nodata, str) and nodata not in ("fill_min", "fill_mean", "fill_nearest"):
            raise TerrainError(f"nodata = {nodata!r} is not an option; allowed: {_NODATA_OPTIONS}")
        h = fill_nodata(h, nodata, missing)
    elif isinstance(nodata, str) and nodata not in ("error", "fill_min", "fill_mean", "fill_nearest"):
        raise TerrainError(f"nodata = {nodata!r} is not an option; allowed: {_NODATA_OPTIONS}")
    return Terrain(h, cell, (x0, y0), soil_labels=soil_labels, soils=soils, name=name)


def save_asc(terrain: Terrain, path: str | Path, fmt: str = "%.17g") -> None:
    """Write the heights as an ESRI ASCII grid (``xllcenter`` / ``yllcenter``, north row first).

    The default format round-trips float64 exactly; ``fmt="%.4f"`` (0.1 mm) gives smaller
    files. The soil map is not stored (ESRI grids hold one band).
    """
    ny, nx = terrain.shape
    x0, y0 = terrain.origin
    with open(path, "w") as fh:
        fh.write(
            f"ncols {nx}\nnrows {ny}\nxllcenter {x0!r}\nyllcenter {y0!r}\ncellsize {terrain.cell_size!r}\n"
        )
        np.savetxt(fh, terrain.heights[::-1], fmt=fmt, delimiter=" ")


_NPZ_REQUIRED = ("heights", "cell_size", "origin")
_NPZ_OPTIONAL = ("soil_labels", "soil_names", "soil_params", "name")


def save_npz(terrain: Terrain, path: str | Path, dtype: Any = np.float64, compressed: bool = True) -> None:
    """Write a terrain as a NumPy archive.

    Keys: ``heights`` (ny, nx), ``cell_size`` (m), ``origin`` (x0, y0) m, ``soil_labels``
    (ny, nx, smallest unsigned int type), ``soil_names`` (S,), ``soil_params`` (S, 7: the
    fields c, phi_deg, rho, n, k_c, k_phi, K of each soil) and ``name``. ``dtype=np.float32``
    halves the file (heights then round-trip to ~1e-7 relative).
    """
    n_soils = len(terrain.soils)
    label_dtype = np.uint8 if n_soils <= 256 else np.uint16 if n_soils <= 65536 else np.uint32
    arrays = dict(
        heights=terrain.heights.astype(dtype),
        cell_size=np.float64(terrain.cell_size),
        origin=np.array(terrain.origin, dtype=float),
        soil_labels=terrain.soil_labels.astype(label_dtype),
        soil_names=np.array([s.name for s in terrain.soils]),
        soil_params=np.array([[getattr(s, p) for p in PARAMS] for s in terrain.soils], dtype=float),
        name=np.array(terrain.name),
    )
    (np.savez_compressed if compressed else np.savez)(path, **arrays)


def load_npz(
    path: str | Path, soils: Any = None, soil_labels: Any = None, name: str | None = None
) -> Terrain:
    """Read a terrain written by :func:`save_npz` (or any npz with those keys).

    Required keys: ``heights``, ``cell_size``, ``origin``; optional: ``soil_labels``,
    ``soil_names`` (shipped soil names, see ``available_soils()``), ``soil_params`` (the
    soil fields, used instead of looking names up when present) and ``name``. The
    ``soils`` / ``soil_labels`` arguments override the stored ones.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise TerrainError(f"cannot read terrain file {str(path)!r}: {e}") from None
    unknown = set(data) - set(_NPZ_REQUIRED) - set(_NPZ_OPTIONAL)
    if unknown:
        raise TerrainError(
            f"{str(path)!r}: unknown key(s) {sorted(unknown)}; allowed: {list(_NPZ_REQUIRED + _NPZ_OPTIONAL)}"
        )
    missing = [k for k in _NPZ_REQUIRED if k not in data]
    if missing:
        raise TerrainError(f"{str(path)!r}: missing key(s) {missing}")
    if soils is None and "soil_names" in data:
        names = [str(s) for s in data["soil_names"].ravel()]
        if "soil_params" in data:
            par = np.asarray(data["soil_params"], dtype=float)
            if par.shape != (len(names), len(PARAMS)):
                raise TerrainError(
                    f"{str(path)!r}: soil_params has shape {par.shape}, expected {(len(names), len(PARAMS))}"
                )
            try:
                soils = tuple(
                    Soil(**dict(zip(PARAMS, map(float, row), strict=True)), name=n)
                    for n, row in zip(names, par, strict=True)
                )
            except SoilError as e:
                raise TerrainError(f"{str(path)!r}: {e}") from e
        else:
            soils = names
    if soil_labels is None and "soil_labels" in data:
        soil_labels = data["soil_labels"]
    if name is None:
        name = str(data["name"]) if "name" in data else path.stem
    return Terrain(
        data["heights"],
        float(data["cell_size"]),
        tuple(np.asarray(data["origin"], dtype=float).ravel()),
        soil_labels=soil_labels,
        soils=_soils_tuple(soils, f"{str(path)!r}: soils") if soils is not None else None,
        name=name,
    )


# --------------------------------------------------------------------------------------------
# generators
# --------------------------------------------------------------------------------------------


def _grid(
    base: Terrain | None,
    cell_size: float | None,
    size: Any,
    origin: Any,
    soils: Any,
    soil_labels: Any,
    default_cell: float = DEFAULT_CELL,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """Node coordinates X, Y (ny, nx), base heights and the Terrain keywords of a generator."""
    if base is not None:
        if not isinstance(base, Terrain):
            raise TerrainError(f"base = {base!r} must be a Terrain")
        given = [
            k for k, v in (("cell_size", cell_size), ("size", size), ("origin", origin)) if v is not None
        ]
        if given:
            raise TerrainError(f"give either base or {given}: with base the grid is the base terrain's")
        X, Y = np.meshgrid(base.xs, base.ys)
        kw = dict(
            cell_size=base.cell_size,
            origin=base.origin,
            soils=base.soils if soils is None else soils,
            soil_labels=(base.soil_labels if soils is None else None) if soil_labels is None else soil_labels,
        )
        return X, Y, np.array(base.heights), kw
    cell = _positive(default_cell if cell_size is None else cell_size, "cell_size")
    length, width = _pair(DEFAULT_SIZE if size is None else size, "size", positive=True)
    _in_bounds("cell_size", cell, "cell_size")
    nxf, nyf = math.ceil(length / cell - 1e-9) + 1, math.ceil(width / cell - 1e-9) + 1
    _check_nodes(nyf, nxf, f"size = {[length, width]!r} m at cell_size = {cell:g} m")
    nx, ny = int(nxf), int(nyf)
    x0, y0 = (0.0, -(ny - 1) * cell / 2) if origin is None else _pair(origin, "origin")
    X, Y = np.meshgrid(x0 + cell * np.arange(nx), y0 + cell * np.arange(ny))
    kw = dict(cell_size=cell, origin=(x0, y0), soils=soils, soil_labels=soil_labels)
    return X, Y, np.zeros((ny, nx)), kw


def flat(
    height: float = 0.0,
    *,
    cell_size: float = DEFAULT_CELL,
    size: tuple[float, float] = DEFAULT_SIZE,
    origin: tuple[float, float] | None = None,
    soils: Any = None,
    soil_labels: Any = None,
    name: str = "flat",
) -> Terrain:
    """Level ground at ``height`` (m).

    Common generator options: ``cell_size`` (m), ``size`` = (length along x, width along y)
    (m, rounded up to whole cells), ``origin`` (m, default (0, -width/2): x from 0, y centred
    on 0), ``soils`` (Soil or names, default dry_sand) and ``soil_labels`` (ny, nx).
    """
    h0 = _finite_float(height, "height", "a finite height (m)")
    _, _, h, kw = _grid(None, cell_size, size, origin, soils, soil_labels)
    return Terrain(h + h0, name=name, **kw)


def slope(
    angle_deg: float,
    direction_deg: float = 0.0,
    *,
    start: float | None = None,
    end: float | None = None,
    base: Terrain | None = None,
    cell_size: float | None = None,
    size: tuple[float, float] | None = None,
    origin: tuple[float, float] | None = None,
    soils: Any = None,
    soil_labels: Any = None,
    name: str = "slope",
) -> Terrain:
    """A uniform plane rising at ``angle_deg`` along the heading ``direction_deg``.

    With ``s = x cos(direction) + y sin(direction)`` (m; direction counter-clockwise from +x)
    the height is ``tan(angle) * (clip(s, start, end) - start)``: level for ``s <= start``
    (a run-in), rising, then level again for ``s >= end`` (a plateau). Without ``start`` there
    is no run-in and the height is ``tan(angle) * min(s, end)``, a plane through x = y = 0.
    Bilinear heights reproduce the plane exactly; a kink at ``start`` / ``end`` is exact only
    if it lies on a grid line.

    Parameters
    ----------
    angle_deg : float, deg, -90 < angle_deg < 90
    direction_deg : float, deg
    start, end : float, m, optional
    base : Terrain, optional
        Add the slope to this terrain (its grid and soils).
    """
    a = _finite_float(angle_deg, "angle_deg", "a finite angle in deg, -90 < angle_deg < 90")
    if not -90.0 < a < 90.0:
        raise TerrainError(
            f"angle_deg = {angle_deg!r} is outside the allowed range -90 < angle_deg < 90 (deg)"
        )
    d = math.radians(_finite_float(direction_deg, "direction_deg", "a finite angle in deg"))
    lo = -np.inf if start is None else _finite_float(start, "start", "a finite distance (m)")
    hi = np.inf if end is None else _finite_float(end, "end", "a finite distance (m)")
    if lo >= hi:
        raise TerrainError(f"start = {start!r} must be < end = {end!r} (m)")
    X, Y, h, kw = _grid(base, cell_size, size, origin, soils, soil_labels)
    s = X * math.cos(d) + Y * math.sin(d)
    s = np.clip(s, lo, hi) - (0.0 if start is None else lo)
    return Terrain(h + math.tan(math.radians(a)) * s, name=name, **kw)


def _edges_heights(
    X: np.ndarray, edges: Sequence[float], heights: Sequence[float], cell: float
) -> np.ndarray:
    """Sum of up-steps heights[k] at nodes with x >= edges[k] (an edge on a grid line to 1e-6 cell
    counts as on it, whatever the rounding of the node coordinates)."""
    out = np.zeros_like(X)
    for e, dh in zip(edges, heights, strict=True):
        out += np.where(X >= e - 1e-6 * cell, dh, 0.0)
    return out


def step(
    height: float,
    x_step: float,
    *,
    base: Terrain | None = None,
    cell_size: float | None = None,
    size: tuple[float, float] | None = None,
    origin: tuple[float, float] | None = None,
    soils: Any = None,
    soil_labels: Any = None,
    name: str = "step",
) -> Terrain:
    """A straight step of ``height`` (m; negative: a down-step) across y at ``x = x_step`` (m).

    Nodes at ``x >= x_step`` are raised by ``height``. Bilinear interpolation turns the edge
    into a ramp one cell wide (over the cell that ends at the first raised node, i.e.
    ``[x_step - cell, x_step]`` when x_step is on a grid line), hence the default
    ``cell_size`` of 0.01 m: a 0.1 m step then rises at 84 deg.
    """
    dh = _finite_float(height, "height", "a finite height (m)")
    xs = _finite_float(x_step, "x_step", "a finite position (m)")
    X, _, h, kw = _grid(base, cell_size, size, origin, soils, soil_labels, STEP_CELL)
    xmin, xmax = X[0, 0], X[0, -1]
    if not xmin < xs <= xmax:
        raise TerrainError(
            f"x_step = {x_step!r} m is outside the terrain (allowed {xmin:g} < x_step <= {xmax:g} m)"
        )
    return Terrain(h + _edges_heights(X, [xs], [dh], kw["cell_size"]), name=name, **kw)


def steps(
    heights: Sequence[float],
    spacing: float,
    *,
    x_first: float | None = None,
    mode: str = "stairs",
    platform_length: float | None = None,
    base: Terrain | None = None,
    cell_size: float | None = None,
    size: tuple[float, float] | None = None,
    origin: tuple[float, float] | None = None,
    soils: Any = None,
    soil_labels: Any = None,
    name: str = "steps",
) -> Terrain:
    """A step field: straight edges across y at ``x_k = x_first + k * spacing`` (m).

    ``mode="stairs"``: successive up-steps, edge k rises by ``heights[k]`` (m) above the level
    before it. ``mode="platforms"``: separate platforms of height ``heights[k]`` from ``x_k`` to
    ``x_k + platform_length`` (default spacing / 2), ground level between them (an up-step then
    a down-step each). Edges are one-cell ramps as in :func:`step` (default cell 0.01 m).
    ``x_first`` defaults to ``spacing``.
    """
    hs = [_finite_float(v, f"heights[{k}]", "a finite height (m)") for k, v in enumerate(heights)]
    if not hs:
        raise TerrainError("heights is empty; give at least one step height (m)")
    sp = _positive(spacing, "spacing")
    x1 = sp if x_first is None else _finite_float(x_first, "x_first", "a finite position (m)")
    X, _, h, kw = _grid(base, cell_size, size, origin, soils, soil_labels, STEP_CELL)
    edges = [x1 + k * sp for k in range(len(hs))]
    if mode == "stairs":
        ups, dhs = edges, hs
    elif mode == "platforms":
        pl = sp / 2 if platform_length is None else _positive(platform_length, "platform_length")
        ups = [x for e in edges for x in (e, e + pl)]  # up edge, down edge
        dhs = [v for dh in hs for v in (dh, -dh)]
    else:
        raise TerrainError(f"mode = {mode!r} is not a step mode; allowed: 'stairs', 'platforms'")
    xmin, xmax = X[0, 0], X[0, -1]
    for k, e in enumerate(ups):
        if not xmin < e <= xmax:
            raise TerrainError(
                f"step edge {k} at x = {e:g} m is outside the terrain ({xmin:g} < x <= {xmax:g} m); "
                "reduce spacing, x_first or the number of heights, or enlarge size"
            )
    return Terrain(h + _edges_heights(X, ups, dhs, kw["cell_size"]), name=name, **kw)


def rock_field(
    density: float,
    max_height: float,
    seed: int | None = 0,
    *,
    min_height: float | None = None,
    aspect: float = 1.5,
    keep_out: tuple[float, float, float, float] | None = None,
    base: Terrain | None = None,
    cell_size: float | None = None,
    size: tuple[float, float] | None = None,
    origin: tuple[float, float] | None = None,
    soils: Any = None,
    soil_labels: Any = None,
    name: str = "rock_field",
) -> Terrain:
    """Randomly scattered rocks: semi-ellipsoids (hemispheres when ``aspect = 1``).

    The number of rocks is Poisson with mean ``density * area``; centres are uniform over
    the grid; heights uniform in ``[min_height, max_height]`` (m, default min = max / 4); the
    footprint radius is ``aspect * height``. A rock of height H and radius R raises the
    ground by ``H sqrt(1 - (r/R)^2)``; where rocks overlap the higher one counts.

    Parameters
    ----------
    density : float, rocks / m^2, >= 0
    max_height : float, m, > 0
    seed : int or None
    aspect : float, -, > 0 (footprint radius / height)
    keep_out : (xmin, xmax, ymin, ymax), m, optional
        A box no rock footprint touches (e.g. the rover's start area).
    """
    dens = _finite_float(density, "density", "a finite number >= 0 (rocks/m^2)")
    if dens < 0:
        raise TerrainError(f"density = {density!r} must be >= 0 (rocks/m^2)")
    hmax = _positive(max_height, "max_height")
    hmin = hmax / 4 if min_height is None else _positive(min_height, "min_height")
    if hmin > hmax:
        raise TerrainError(f"min_height = {min_height!r} must be <= max_height = {max_height!r} (m)")
    asp = _positive(aspect, "aspect", "-")
    X, Y, h, kw = _grid(base, cell_size, size, origin, soils, soil_labels)
    xmin, xmax, ymin, ymax = X[0, 0], X[0, -1], Y[0, 0], Y[-1, 0]
    rng = np.random.default_rng(seed)
    n = rng.poisson(dens * (xmax - xmin) * (ymax - ymin))
    cx = rng.uniform(xmin, xmax, n)
    cy = rng.uniform(ymin, ymax, n)
    hk = rng.uniform(hmin, hmax, n)
    rk = asp * hk
    if keep_out is not None:
        bx0, bx1, by0, by1 = (_finite_float(v, f"keep_out[{k}]") for k, v in enumerate(keep_out))
        dx = np.maximum(np.maximum(bx0 - cx, cx - bx1), 0.0)
        dy = np.maximum(np.maximum(by0 - cy, cy - by1), 0.0)
        ok = np.hypot(dx, dy) > rk
        cx, cy, hk, rk = cx[ok], cy[ok], hk[ok], rk[ok]
    rocks = np.zeros_like(h)
    c = kw["cell_size"]
    x0, y0 = X[0, 0], Y[0, 0]
    ny, nx = h.shape
    for x_, y_, h_, r_ in zip(cx, cy, hk, rk, strict=True):  # loop over rocks, each on its window
        i0, i1 = max(int((x_ - r_ - x0) / c), 0), min(int((x_ + r_ - x0) / c) + 2, nx)
        j0, j1 = max(int((y_ - r_ - y0) / c), 0), min(int((y_ + r_ - y0) / c) + 2, ny)
        q = ((X[j0:j1, i0:i1] - x_) ** 2 + (Y[j0:j1, i0:i1] - y_) ** 2) / (r_ * r_)
        bump = h_ * np.sqrt(np.maximum(1.0 - q, 0.0))
        np.maximum(rocks[j0:j1, i0:i1], bump, out=rocks[j0:j1, i0:i1])
    return Terrain(h + rocks, name=name, **kw)


def crater(
    radius: float,
    depth: float,
    rim_height: float = 0.0,
    *,
    center: tuple[float, float] | None = None,
    base: Terrain | None = None,
    cell_size: float | None = None,
    size: tuple[float, float] | None = None,
    origin: tuple[float, float] | None = None,
    soils: Any = None,
    soil_labels: Any = None,
    name: str = "crater",
) -> Terrain:
    """A simple bowl crater with a raised rim and ejecta.

    With r the distance from ``center`` (m, default the grid centre) and R = ``radius`` (the
    rim crest), the relief added to the ground is a parabolic bowl inside,
    ``rim_height - depth + depth (r/R)^2`` for r <= R, and an ejecta blanket decaying as
    ``rim_height (R/r)^3`` outside. So ``depth`` (m) is measured from the rim crest to the
    floor (the d of the depth/diameter ratio d/D, about 0.2 for fresh simple craters, i.e.
    depth ~ 0.4 R), the floor lies ``depth - rim_height`` below the surrounding ground and
    the rim crest ``rim_height`` (m, >= 0) above it.
    """
    R = _positive(radius, "radius")
    d = _positive(depth, "depth")
    rim = _finite_float(rim_height, "rim_height", "a finite height >= 0 (m)")
    if rim < 0:
        raise TerrainError(f"rim_height = {rim_height!r} must be >= 0 (m)")
    X, Y, h, kw = _grid(base, cell_size, size, origin, soils, soil_labels)
    if center is None:
        cx, cy = (X[0, 0] + X[0, -1]) / 2, (Y[0, 0] + Y[-1, 0]) / 2
    else:
        cx, cy = _pair(center, "center")
    q = np.hypot(X - cx, Y - cy) / R
    relief = np.where(q <= 1.0, rim - d + d * q * q, rim / np.maximum(q, 1.0) ** 3)
    return Terrain(h + relief, name=name, **kw)


def fractal(
    hurst: float = 0.8,
    rms: float = 0.02,
    seed: int | None = 0,
    *,
    min_wavelength: float | None = None,
    max_wavelength: float | None = None,
    base: Terrain | None = None,
    cell_size: float | None = None,
    size: tuple[float, float] | None = None,
    origin: tuple[float, float] | None = None,
    soils: Any = None,
    soil_labels: Any = None,
    name: str = "fractal",
) -> Terrain:
    """Self-affine random roughness by spectral synthesis, zero mean, rms exactly ``rms``.

    White Gaussian noise is filtered in Fourier space to the isotropic power spectrum of a
    self-affine surface, ``C(k) ~ k^(-2(1 + H))`` for wavelengths between ``min_wavelength``
    (default 2 cells, the grid's Nyquist limit) and ``max_wavelength`` (the roll-off, default
    the longer grid side; longer wavelengths get the roll-off level), on a grid twice as large
    (so the result is not periodic) and cropped. The result's mean is removed and it is
    scaled so that its standard deviation on the grid equals ``rms``.

    Parameters
    ----------
    hurst : float, -, 0 < hurst <= 1 (larger: smoother)
    rms : float, m, >= 0
    seed : int or None
    min_wavelength, max_wavelength : float, m, optional
    """
    H = _finite_float(hurst, "hurst", "a number with 0 < hurst <= 1")
    if not 0.0 < H <= 1.0:
        raise TerrainError(f"hurst = {hurst!r} is outside the allowed range 0 < hurst <= 1")
    sigma = _finite_float(rms, "rms", "a finite number >= 0 (m)")
    if sigma < 0:
        raise TerrainError(f"rms = {rms!r} must be >= 0 (m)")
    X, Y, h, kw = _grid(base, cell_size, size, origin, soils, soil_labels)
    c = kw["cell_size"]
    ny, nx = h.shape
    lam_min = 2 * c if min_wavelength is None else _positive(min_wavelength, "min_wavelength")
    lam_max = (
        max(nx - 1, ny - 1) * c if max_wavelength is None else _positive(max_wavelength, "max_wavelength")
    )
    if lam_min >= lam_max:
        raise TerrainError(f"min_wavelength = {lam_min:g} m must be < max_wavelength = {lam_max:g} m")
    rng = np.random.default_rng(seed)
    shape = (2 * ny, 2 * nx)
    spec = np.fft.rfft2(rng.standard_normal(shape))
    k = np.hypot(np.fft.fftfreq(shape[0], d=c)[:, None], np.fft.rfftfreq(shape[1], d=c)[None, :])
    amp = np.maximum(k, 1.0 / lam_max) ** (-(1.0 + H))
    amp[k > 1.0 / lam_min] = 0.0
    amp[0, 0] = 0.0
    z = np.fft.irfft2(spec * amp, s=shape)[:ny, :nx]
    z -= z.mean()
    std = z.std()
    z = z * (sigma / std) if std > 0 else np.zeros_like(z)
    return Terrain(h + z, name=name, **kw)


GENERATORS: dict[str, Callable[..., Terrain]] = {
    "flat": flat,
    "slope": slope,
    "step": step,
    "steps": steps,
    "rock_field": rock_field,
    "crater": crater,
    "fractal": fractal,
}


# --------------------------------------------------------------------------------------------
# soil maps
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# terrain descriptions (TOML)
# --------------------------------------------------------------------------------------------

_SPEC_KEYS = {
    "name": "terrain name (default: the file stem)",
    "description": "free text",
    "source": "where the DEM or the parameters come from",
    "notes": "free text",
    "generator": f"one of {sorted(GENERATORS)}",
    "params": "table of the generator's parameters",
    "cell_size": "grid spacing, m (generator terrains)",
    "size": "[length, width], m (generator terrains)",
    "origin": "[x0, y0], m (generator terrains)",
    "soils": "list of soil names (see available_soils())",
    "soil_map": "table: type = 'uniform' | 'patchwork' | 'bands' and its options",
    "file": "DEM file (.asc or .npz) relative to the TOML file",
    "nodata": "for .asc files: 'error', 'fill_min', 'fill_mean', 'fill_nearest' or a height",
}
_SOIL_MAP_KEYS = {
    "uniform": {"type", "label"},
    "patchwork": {"type", "patch_size", "seed", "weights"},
    "bands": {"type", "axis", "edges", "labels"},
}
_GRID_KEYS = ("cell_size", "size", "origin")
_RESERVED_PARAMS = {"base", "name", "soils", "soil_labels", *_GRID_KEYS}


def available_terrains() -> list[str]:
    """Names of the shipped terrains (the stems of ``terrains/*.toml``), sorted."""
    return sorted(p.stem for p in terrain_dir().glob("*.toml"))


def _apply_soil_map(t: Terrain, spec: Any, where: str) -> Terrain:
    if not isinstance(spec, Mapping) or "type" not in spec:
        raise TerrainError(f"{where}: soil_map must be a table with a 'type' in {sorted(_SOIL_MAP_KEYS)}")
    kind = spec["type"]
    if kind not in _SOIL_MAP_KEYS:
        raise TerrainError(
            f"{where}: soil_map type = {kind!r} is not allowed; allowed: {sorted(_SOIL_MAP_KEYS)}"
        )
    unknown = set(spec) - _SOIL_MAP_KEYS[kind]
    if unknown:
        raise TerrainError(
            f"{where}: soil_map of type {kind!r} has unknown key(s) {sorted(unknown)}; "
            f"allowed: {sorted(_SOIL_MAP_KEYS[kind])}"
        )
    opts = {k: v for k, v in spec.items() if k != "type"}
    if kind == "uniform":
        return t.with_soils(np.full(t.shape, opts.get("label", 0)))
    if kind == "patchwork":
        return patchwork(t, **opts)
    if "edges" not in opts or "labels" not in opts:
        raise TerrainError(f"{where}: soil_map of type 'bands' needs 'edges' and 'labels'")
    return soil_bands(t, **opts)


def _terrain_from_spec(spec: Mapping[str, Any], stem: str, folder: Path) -> Terrain:
    name = str(spec.get("name", stem))
    where = f"terrain {name!r}"
    unknown = set(spec) - set(_SPEC_KEYS)
    if unknown:
        raise TerrainError(
            f"{where}: unknown key(s) {sorted(unknown)}; allowed keys: "
            + "; ".join(f"{k} ({v})" for k, v in _SPEC_KEYS.items())
        )
    if ("generator" in spec) == ("file" in spec):
        raise TerrainError(f"{where}: give exactly one of 'generator' and 'file'")
    soils = _soils_tuple(spec["soils"], f"{where}: soils") if "soils" in spec else None
    if "generator" in spec:
        gen = spec["generator"]
        if gen not in GENERATORS:
            raise TerrainError(f"{where}: generator = {gen!r} is not known; allowed: {sorted(GENERATORS)}")
        if "nodata" in spec:
            raise TerrainError(f"{where}: 'nodata' is only for terrains read from an .asc file")
        params = dict(spec.get("params", {}))
        fn = GENERATORS[gen]
        allowed = [p for p in inspect.signature(fn).parameters if p not in _RESERVED_PARAMS]
        bad = sorted(set(params) - set(allowed))
        if bad:
            raise TerrainError(
                f"{where}: params has unknown key(s) {bad} for generator {gen!r}; allowed: {allowed}"
                + (" (cell_size, size and origin go at the top level)" if set(bad) & set(_GRID_KEYS) else "")
            )
        grid = {k: spec[k] for k in _GRID_KEYS if k in spec}
        try:
            t = fn(**params, **grid, soils=soils, name=name)
        except TypeError as e:  # a missing required parameter
            raise TerrainError(f"{where}: generator {gen!r}: {e}; parameters: {allowed}") from None
        except TerrainError as e:
            raise TerrainError(f"{where}: {e}") from None
    else:
        given = [k for k in (*_GRID_KEYS, "params") if k in spec]
        if given:
            raise TerrainError(
                f"{where}: keys {given} are for generator terrains; a file brings its own grid"
            )
        path = folder / spec["file"]
        if path.suffix == ".asc":
            t = load_asc(path, nodata=spec.get("nodata", "error"), soils=soils, name=name)
        elif path.suffix == ".npz":
            if "nodata" in spec:
                raise TerrainError(f"{where}: 'nodata' is only for .asc files")
            t = load_npz(path, soils=soils, name=name)
        else:
            raise TerrainError(f"{where}: file = {spec['file']!r} must end in .asc or .npz")
    if "soil_map" in spec:
        t = _apply_soil_map(t, spec["soil_map"], where)
    return dataclasses.replace(t, name=name, description=str(spec.get("description", "")))


def load_terrain(name_or_path: str | Path | Terrain) -> Terrain:
    """Load a terrain by shipped name (see :func:`available_terrains`) or from a file.

    A ``.toml`` path is a terrain description (keys: ``name``, ``description``, ``source``,
    ``notes``, ``generator`` with a ``params`` table and ``cell_size``, ``size``, ``origin``,
    or ``file`` = a DEM (.asc / .npz, relative to the TOML) with ``nodata`` for .asc; plus
    ``soils`` = list of soil names and an optional ``soil_map`` table); a ``.asc`` or ``.npz``
    path is read directly. A :class:`Terrain` passes through. Unknown names, keys or
    generator parameters raise :class:`TerrainError` naming them and what is allowed.
    """
    if isinstance(name_or_path, Terrain):
        return name_or_path
    if not isinstance(name_or_path, (str, Path)):
        raise TerrainError(
            f"terrain = {name_or_path!r} must be a terrain name ({', '.join(available_terrains())}), "
            "a .toml / .asc / .npz path or a Terrain"
        )
    p = Path(name_or_path)
    if p.suffix in (".toml", ".asc", ".npz") or p.exists():
        path = p
    else:
        path = terrain_dir() / f"{name_or_path}.toml"
        if not path.exists():
            known = ", ".join(available_terrains())
            raise TerrainError(f"unknown terrain {str(name_or_path)!r}; available terrains: {known}")
    if not path.is_file():
        raise TerrainError(f"terrain file {str(path)!r} does not exist")
    if path.suffix == ".asc":
        return load_asc(path)
    if path.suffix == ".npz":
        return load_npz(path)
    try:
        with open(path, "rb") as fh:
            spec = tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise TerrainError(f"terrain file {str(path)!r} is not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise TerrainError(f"terrain file {str(path)!r} is not a text (UTF-8 TOML) file: {e}") from None
    return _terrain_from_spec(spec, path.stem, path.parent)
