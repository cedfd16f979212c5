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
from ..physics.soil import PARAMS

__all__ = ["CLAMP", "MODES", "randomize_soil", "validate_ranges"]

MODES = ("scale", "log_scale", "shift")

#: Valid range each perturbed parameter is clamped into (units of the Soil fields).
CLAMP = {
    "c": (0.0, math.inf),  # Pa
    "phi_deg": (1.0, 80.0),  # deg
    "rho": (100.0, math.inf),  # kg/m^3
    "n": (0.05, 3.0),  # -
    "k_c": (0.0, math.inf),  # N/m^(n+1)
    "k_phi": (0.0, math.inf),  # N/m^(n+2)
    "K": (1e-4, math.inf),  # m
}


def validate_ranges(ranges: Mapping[str, Any]) -> dict[str, tuple[str, float, float]]:
    """Check ``ranges`` and return ``{param: (mode, low, high)}``; errors name the bad entry."""
    out = {}
    for p, spec in ranges.items():
        if p not in PARAMS:
            raise ValueError(f"soil range for unknown parameter {p!r}; allowed: {list(PARAMS)}")
        if not isinstance(spec, Mapping) or set(spec) != {"mode", "low", "high"}:
            raise ValueError(f"soil range {p!r} = {spec!r} must be a table with keys mode, low, high")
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
