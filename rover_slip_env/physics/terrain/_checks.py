"""Shared validation of the terrain package: the error type, the physical-sanity bounds and the
number checks every module uses (each message names the field, the value and what is allowed)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..soil import Soil, SoilError, load_soil


class TerrainError(ValueError):
    """A terrain that cannot be used: bad grid, NaN heights, too small, bad file or spec."""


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


def _cell_size(value: Any, where: str) -> float:
    """A grid's ``cell_size`` (m): a finite number > 0 within ``TERRAIN_BOUNDS["cell_size"]``."""
    cell = _positive(value, f"{where}: field 'cell_size'")
    return _in_bounds("cell_size", cell, f"{where}: field 'cell_size'")


def _origin(value: Any, where: str) -> tuple[float, float]:
    """A grid's ``origin`` (x0, y0) (m), each within ``TERRAIN_BOUNDS["origin"]``."""
    x0, y0 = _pair(value, f"{where}: field 'origin'")
    for v, k in ((x0, "origin[0]"), (y0, "origin[1]")):
        _in_bounds("origin", v, f"{where}: field '{k}'")
    return x0, y0
