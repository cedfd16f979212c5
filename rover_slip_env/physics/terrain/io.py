"""Terrain files: ESRI ASCII grids (:func:`load_asc`, :func:`save_asc`; the plain DEM format GIS
tools and planetary DEM archives export), NumPy archives (:func:`load_npz`, :func:`save_npz`,
read without pickle) and :func:`fill_nodata` for DEMs with missing cells."""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..soil import PARAMS, Soil, SoilError
from ._checks import TerrainError, _finite_float, _positive, _soils_tuple
from .grid import Terrain

FillMode = str | float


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


_NODATA_OPTIONS = "'error', 'fill_min', 'fill_mean', 'fill_nearest' or a height in m"
_ASC_KEYS = {"ncols", "nrows", "xllcorner", "xllcenter", "yllcorner", "yllcenter", "cellsize"}
_ASC_KEYS |= {"nodata_value", "dx", "dy"}


def _asc_header(lines: list[str], where: str) -> tuple[dict[str, str], int]:
    """The ``key value`` header lines of an ESRI grid (keys lower-cased) and how many lines it
    takes: it ends at the first line that starts with a number (or nan / inf)."""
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
            raise TerrainError(f"{where}: bad header line {line!r}; expected 'key value'")
        header[tok[0].lower()] = tok[1]
        n_header += 1
    unknown = set(header) - _ASC_KEYS
    if unknown:
        raise TerrainError(f"{where}: unknown header key(s) {sorted(unknown)}; allowed: {sorted(_ASC_KEYS)}")
    return header, n_header


def _asc_grid(header: dict[str, str], where: str) -> tuple[int, int, float, float, float, float | None]:
    """(nrows, ncols, cell_size m, x0 m, y0 m, NODATA value or None) from an ESRI header; the
    origin is the centre of the south-west cell (``xllcorner + cellsize / 2``)."""

    def num(key: str) -> float:
        try:
            return float(header[key])
        except ValueError:
            raise TerrainError(f"{where}: header {key} = {header[key]!r} is not a number") from None

    if "cellsize" not in header and "dx" in header and "dy" in header:
        if num("dx") != num("dy"):
            raise TerrainError(
                f"{where}: dx = {header['dx']} != dy = {header['dy']}; only square cells are supported"
            )
        header = {**header, "cellsize": header["dx"]}
    for key in ("ncols", "nrows", "cellsize"):
        if key not in header:
            raise TerrainError(f"{where}: header key {key!r} is missing")
    xs = [k for k in ("xllcorner", "xllcenter") if k in header]
    ys = [k for k in ("yllcorner", "yllcenter") if k in header]
    if len(xs) != 1 or len(ys) != 1:
        raise TerrainError(
            f"{where}: the header needs exactly one of xllcorner / xllcenter and one of "
            f"yllcorner / yllcenter, got {xs + ys}"
        )
    ncols, nrows, cell = num("ncols"), num("nrows"), num("cellsize")
    if ncols != int(ncols) or nrows != int(nrows) or ncols < 2 or nrows < 2:
        raise TerrainError(f"{where}: ncols = {ncols:g}, nrows = {nrows:g} must be integers >= 2")
    cell = _positive(cell, f"{where}: header cellsize")
    x0 = num(xs[0]) + (cell / 2 if xs[0] == "xllcorner" else 0.0)
    y0 = num(ys[0]) + (cell / 2 if ys[0] == "yllcorner" else 0.0)
    nodata_value = num("nodata_value") if "nodata_value" in header else None
    return int(nrows), int(ncols), cell, x0, y0, nodata_value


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
    where = repr(str(path))
    name = path.stem if name is None else name
    if isinstance(nodata, str) and nodata not in ("error", "fill_min", "fill_mean", "fill_nearest"):
        raise TerrainError(f"nodata = {nodata!r} is not an option; allowed: {_NODATA_OPTIONS}")
    try:
        lines = path.read_text().splitlines()
    except OSError as e:
        raise TerrainError(f"cannot read DEM file {where}: {e}") from None
    header, n_header = _asc_header(lines, where)
    nr, nc, cell, x0, y0, nodata_value = _asc_grid(header, where)
    try:
        data = np.array(" ".join(lines[n_header:]).split(), dtype=float)
    except ValueError as e:
        raise TerrainError(f"{where}: data is not all numbers: {e}") from None
    if data.size != nr * nc:
        raise TerrainError(
            f"{where}: {data.size} data values, but the header says nrows x ncols = {nr} x {nc} = {nr * nc}"
        )
    h = data.reshape(nr, nc)[::-1]  # north-first rows -> y up
    missing = ~np.isfinite(h)
    if nodata_value is not None:
        missing |= h == nodata_value
    if missing.any():
        if isinstance(nodata, str) and nodata == "error":
            j, i = np.argwhere(missing)[0]
            raise TerrainError(
                f"{where}: {int(missing.sum())} NODATA cell(s) of {h.size} (first at "
                f"x={x0 + i * cell:g} m, y={y0 + j * cell:g} m); pass nodata= one of "
                f"'fill_min', 'fill_mean', 'fill_nearest' or a height in m to fill them"
            )
        h = fill_nodata(h, nodata, missing)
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

