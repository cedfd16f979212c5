"""Terrain descriptions (TOML): :func:`load_terrain` (a shipped name, a ``.toml`` description,
or a ``.asc`` / ``.npz`` DEM) and :func:`available_terrains` (the shipped ``terrains/*.toml``).

A description is either a generator with its parameters and grid (top-level ``cell_size``,
``size``, ``origin``, mapped to a :class:`~.grid.GridSpec`) or a stored DEM ``file``, plus
``soils`` and an optional ``soil_map`` table (:func:`~.soilmap.apply_soil_map`).
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from ..._resources import terrain_dir
from ._checks import TerrainError, _soils_tuple
from .generators import GENERATORS, GRID_KEYWORDS
from .grid import Terrain
from .io import load_asc, load_npz
from .soilmap import apply_soil_map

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
_GRID_KEYS = GRID_KEYWORDS
_RESERVED_PARAMS = {"base", "grid", "name", "soils", "soil_labels", *_GRID_KEYS}


def available_terrains() -> list[str]:
    """Names of the shipped terrains (the stems of ``terrains/*.toml``), sorted."""
    return sorted(p.stem for p in terrain_dir().glob("*.toml"))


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
        t = apply_soil_map(t, spec["soil_map"], where)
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
