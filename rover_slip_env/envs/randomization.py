"""Soil domain randomisation: a pure function of a random generator, a soil and ranges.

``ranges`` maps a soil parameter (``c``, ``phi_deg``, ``rho``, ``n``, ``k_c``, ``k_phi``,
``K``) to ``{"mode": m, "low": lo, "high": hi}`` with mode

* ``"scale"``: the value is multiplied by ``U(lo, hi)`` (a factor, -);
* ``"log_scale"``: multiplied by ``exp(U(log lo, log hi))`` (a factor, -; even in log);
* ``"shift"``: ``U(lo, hi)`` is added (in the parameter's own unit, e.g. deg for phi_deg).

Parameters are drawn in the fixed order of :data:`rover_slip_env.physics.soil.PARAMS`
(one uniform draw per parameter present in ``ranges``), so the result depends only on the
generator's state. Results are clamped into the Soil's valid range (:data:`CLAMP`), so the
returned :class:`~rover_slip_env.physics.Soil` always validates. See
``configs/envs/soil_randomized.toml`` for the default ranges with their units.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..physics import Soil
from ..physics.soil import PARAMS, SOIL_BOUNDS, SoilError

__all__ = ["CLAMP", "MODES", "randomize_soil", "validate_ranges"]

MODES = ("scale", "log_scale", "shift")

#: Valid range each perturbed parameter is clamped into (units of the Soil fields): the
#: Soil's own physical-sanity bounds (:data:`~rover_slip_env.physics.soil.SOIL_BOUNDS`; phi_deg
#: from 1 deg, its lower bound being exclusive).
CLAMP = {p: (max(lo, 1.0) if p == "phi_deg" else lo, hi) for p, (lo, hi, _u, _w) in SOIL_BOUNDS.items()}


def check_reachable(base_soils, ranges: Mapping[str, Any]) -> None:
    """Refuse ranges that can take a base soil outside the Soil's bounds even after clamping
    (e.g. k_c and k_phi both clamped to 0: a soil that carries no load), at construction
    rather than at the first reset: every corner of the ranges (each parameter at its low or
    high end, 2^P soils per base soil) must build a valid Soil."""
    spec = validate_ranges(ranges)
    if not spec:
        return
    from itertools import product

    names = list(spec)
    for base in base_soils:
        if base is None:
            continue
        for corner in product((0, 1), repeat=len(names)):
            changes = {}
            for p, end in zip(names, corner, strict=True):
                mode, lo, hi = spec[p]
                f = (lo, hi)[end]
                v = float(getattr(base, p))
                v = v * f if mode in ("scale", "log_scale") else v + f
                a, b = CLAMP[p]
                changes[p] = min(max(v, a), b)
            try:
                base.replace(**changes)
            except SoilError as e:
                at = ", ".join(
                    f"{p} {'high' if end else 'low'} end" for p, end in zip(names, corner, strict=True)
                )
                raise ValueError(
                    f"task_options.ranges: at the corner ({at}) the soil {base.name!r} leaves its bounds: {e}"
                ) from None


def validate_ranges(ranges: Mapping[str, Any]) -> dict[str, tuple[str, float, float]]:
    """Check ``ranges`` and return ``{param: (mode, low, high)}``; errors name the bad entry."""
    out = {}
    for p, spec in ranges.items():
        if p not in PARAMS:
            raise ValueError(f"soil range for unknown parameter {p!r}; allowed: {list(PARAMS)}")
        if not isinstance(spec, Mapping) or set(spec) != {"mode", "low", "high"}:
            raise ValueError(f"soil range {p!r} = {spec!r} must be a table with keys mode, low, high")
        for k in ("low", "high"):
            x = spec[k]
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise ValueError(f"soil range {p!r}: {k} = {x!r} must be a number")
        mode, lo, hi = spec["mode"], float(spec["low"]), float(spec["high"])
        if mode not in MODES:
            raise ValueError(f"soil range {p!r}: mode = {mode!r} is not one of {list(MODES)}")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"soil range {p!r}: need finite low <= high, got low={lo!r}, high={hi!r}")
        if mode in ("scale", "log_scale") and lo <= 0:
            raise ValueError(f"soil range {p!r}: a {mode} factor must be > 0, got low={lo!r}")
        out[p] = (mode, lo, hi)
    return out


def randomize_soil(rng: np.random.Generator, base_soil: Soil, ranges: Mapping[str, Any]) -> Soil:
    """A perturbed copy of ``base_soil`` (same name with a ``~`` suffix, same body)."""
    spec = validate_ranges(ranges)
    changes: dict[str, float] = {}
    for p in PARAMS:
        if p not in spec:
            continue
        mode, lo, hi = spec[p]
        v = float(getattr(base_soil, p))
        if mode == "scale":
            v *= float(rng.uniform(lo, hi))
        elif mode == "log_scale":
            v *= math.exp(float(rng.uniform(math.log(lo), math.log(hi))))
        else:
            v += float(rng.uniform(lo, hi))
        a, b = CLAMP[p]
        changes[p] = min(max(v, a), b)
    return base_soil.replace(name=f"{base_soil.name}~", **changes)
