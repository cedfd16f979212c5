"""Terrain generators: :func:`flat`, :func:`slope`, :func:`step`, :func:`steps`,
:func:`rock_field`, :func:`crater`, :func:`fractal` (lengths in m, angles in deg named ``_deg``).

Every generator takes its node grid as ``grid=`` (a :class:`~.grid.GridSpec`; default
``GridSpec()``: 20 m x 8 m at 0.05 m, and 0.01 m cells for :func:`step` / :func:`steps`), or
``base=`` (another terrain, whose grid and soils it adds its relief onto, so features compose,
e.g. ``crater(1.0, 0.4, 0.08, base=fractal(0.8, 0.01))``), plus ``soils=`` (Soil or names,
default dry_sand), ``soil_labels=`` (ny, nx) and ``name=``. The older keywords ``cell_size=``,
``size=`` and ``origin=`` (m) are still accepted by every generator and mean
``grid=GridSpec.from_keywords(cell_size, size, origin)``; giving both them and ``grid`` (or
either with ``base``) is an error.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ._checks import TerrainError, _finite_float, _pair, _positive
from .grid import DEFAULT_CELL, STEP_CELL, GridSpec, Terrain

Generator = Callable[..., Terrain]

#: The grid keywords generators accepted before :class:`GridSpec` (mapped to ``grid=``).
GRID_KEYWORDS = ("cell_size", "size", "origin")


def _grid_keywords(default_cell: float = DEFAULT_CELL) -> Callable[[Generator], Generator]:
    """Let a generator taking ``grid=`` also take the old ``cell_size=, size=, origin=``
    keywords, mapped to ``GridSpec.from_keywords(..., default_cell)`` (one place for the
    mapping; ``inspect.signature`` of the result shows the generator's own parameters)."""

    def wrap(fn: Generator) -> Generator:
        @functools.wraps(fn)
        def generator(*args: Any, **kw: Any) -> Terrain:
            old = {k: kw.pop(k) for k in GRID_KEYWORDS if k in kw and kw[k] is not None}
            for k in GRID_KEYWORDS:
                kw.pop(k, None)  # an explicit None means "default", as before
            if old:
                if kw.get("grid") is not None:
                    raise TerrainError(f"give either grid or {list(old)}, not both (grid holds them)")
                if kw.get("base") is not None:
                    raise TerrainError(
                        f"give either base or {list(old)}: with base the grid is the base terrain's"
                    )
                kw["grid"] = GridSpec.from_keywords(**old, default_cell=default_cell)
            return fn(*args, **kw)

        return generator

    return wrap


def _ground(
    base: Terrain | None,
    grid: GridSpec | None,
    soils: Any,
    soil_labels: Any,
    default_cell: float = DEFAULT_CELL,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """Node coordinates X, Y (ny, nx), base heights and the Terrain keywords of a generator:
    on ``base``'s grid and soils, else on ``grid`` (default ``GridSpec(cell_size=default_cell)``)."""
    if base is not None:
        if not isinstance(base, Terrain):
            raise TerrainError(f"base = {base!r} must be a Terrain")
        if grid is not None:
            raise TerrainError("give either base or grid: with base the grid is the base terrain's")
        X, Y = np.meshgrid(base.xs, base.ys)
        kw = dict(
            cell_size=base.cell_size,
            origin=base.origin,
            soils=base.soils if soils is None else soils,
            soil_labels=(base.soil_labels if soils is None else None) if soil_labels is None else soil_labels,
        )
        return X, Y, np.array(base.heights), kw
    if grid is None:
        grid = GridSpec(cell_size=default_cell)
    elif not isinstance(grid, GridSpec):
        raise TerrainError(
            f"grid = {grid!r} must be a GridSpec(size=(Lx, Ly) m, cell_size=m, origin=(x0, y0) m)"
        )
    X, Y = np.meshgrid(grid.xs, grid.ys)
    kw = dict(cell_size=grid.cell_size, origin=grid.origin, soils=soils, soil_labels=soil_labels)
    return X, Y, np.zeros(grid.shape), kw


@_grid_keywords()
def flat(
    height: float = 0.0,
    *,
    grid: GridSpec | None = None,
    soils: Any = None,
    soil_labels: Any = None,
    name: str = "flat",
) -> Terrain:
    """Level ground at ``height`` (m).

    Common generator options: ``grid`` (a :class:`GridSpec`: ``size`` = (length along x,
    width along y) m rounded up to whole cells, ``cell_size`` m, ``origin`` m, default
    (0, -width/2): x from 0, y centred on 0; or the old keywords ``cell_size=, size=,
    origin=``), ``soils`` (Soil or names, default dry_sand) and ``soil_labels`` (ny, nx).
    """
    h0 = _finite_float(height, "height", "a finite height (m)")
    _, _, h, kw = _ground(None, grid, soils, soil_labels)
    return Terrain(h + h0, name=name, **kw)


@_grid_keywords()
def slope(
    angle_deg: float,
    direction_deg: float = 0.0,
    *,
    start: float | None = None,
    end: float | None = None,
    base: Terrain | None = None,
    grid: GridSpec | None = None,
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
    X, Y, h, kw = _ground(base, grid, soils, soil_labels)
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


@_grid_keywords(STEP_CELL)
def step(
    height: float,
    x_step: float,
    *,
    base: Terrain | None = None,
    grid: GridSpec | None = None,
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
    X, _, h, kw = _ground(base, grid, soils, soil_labels, STEP_CELL)
    xmin, xmax = X[0, 0], X[0, -1]
    if not xmin < xs <= xmax:
        raise TerrainError(
            f"x_step = {x_step!r} m is outside the terrain (allowed {xmin:g} < x_step <= {xmax:g} m)"
        )
    return Terrain(h + _edges_heights(X, [xs], [dh], kw["cell_size"]), name=name, **kw)


@_grid_keywords(STEP_CELL)
def steps(
    heights: Sequence[float],
    spacing: float,
    *,
    x_first: float | None = None,
    mode: str = "stairs",
    platform_length: float | None = None,
    base: Terrain | None = None,
    grid: GridSpec | None = None,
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
    X, _, h, kw = _ground(base, grid, soils, soil_labels, STEP_CELL)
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


@_grid_keywords()
def rock_field(
    density: float,
    max_height: float,
    seed: int | None = 0,
    *,
    min_height: float | None = None,
    aspect: float = 1.5,
    keep_out: tuple[float, float, float, float] | None = None,
    base: Terrain | None = None,
    grid: GridSpec | None = None,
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
    X, Y, h, kw = _ground(base, grid, soils, soil_labels)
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


@_grid_keywords()
def crater(
    radius: float,
    depth: float,
    rim_height: float = 0.0,
    *,
    center: tuple[float, float] | None = None,
    base: Terrain | None = None,
    grid: GridSpec | None = None,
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
    X, Y, h, kw = _ground(base, grid, soils, soil_labels)
    if center is None:
        cx, cy = (X[0, 0] + X[0, -1]) / 2, (Y[0, 0] + Y[-1, 0]) / 2
    else:
        cx, cy = _pair(center, "center")
    q = np.hypot(X - cx, Y - cy) / R
    relief = np.where(q <= 1.0, rim - d + d * q * q, rim / np.maximum(q, 1.0) ** 3)
    return Terrain(h + relief, name=name, **kw)


@_grid_keywords()
def fractal(
    hurst: float = 0.8,
    rms: float = 0.02,
    seed: int | None = 0,
    *,
    min_wavelength: float | None = None,
    max_wavelength: float | None = None,
    base: Terrain | None = None,
    grid: GridSpec | None = None,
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
    X, Y, h, kw = _ground(base, grid, soils, soil_labels)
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

