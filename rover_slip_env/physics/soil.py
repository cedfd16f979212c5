"""Soil parameters: the Bekker / Mohr-Coulomb / Janosi-Hanamoto constants of one soil.

A :class:`Soil` is a frozen, validated dataclass with scalar fields in SI units. For batched
physics (a soil per wheel, e.g. from a soil map) :class:`SoilBatch` holds the same fields as
numpy arrays; every physics function accepts either, since it only reads the attributes.

Soil tables live as TOML files under ``configs/soils/`` (one soil per file, with its source
and the list of assumed values). :func:`load_soil` reads one by name or path,
:func:`available_soils` lists the shipped names.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from .._resources import config_dir, load_named_toml

__all__ = [
    "Soil",
    "SoilBatch",
    "SoilError",
    "load_soil",
    "available_soils",
    "soil_dir",
    "DEFAULT_SOIL",
    "GRAVITY",
    "LAWS",
    "WR_PARAMS",
]

DEFAULT_SOIL = "dry_sand"

#: Surface gravity of the bodies a soil can belong to [m/s^2] (see docs/physics.md, section 5).
GRAVITY = {"earth": 9.81, "mars": 3.711, "moon": 1.62}

#: Physical parameter names, in the order of :class:`SoilBatch` arrays.
PARAMS = ("c", "phi_deg", "rho", "n", "k_c", "k_phi", "K")

#: Wheel-soil laws a soil can select (``law = ...`` in a soil file).
LAWS = ("bekker_janosi", "wong_reece")

#: Parameters of the Wong-Reece stress law (:mod:`.wong_reece`), with their defaults. The
#: defaults are ASSUMED values of the order reported for dry sands (theta_m = (a0 + a1 s)
#: theta_f with a0 ~ 0.4, a1 ~ 0.15-0.3: Wong & Reece 1967, Ishigami et al. 2007; no
#: slip-sinkage, no rebound); a soil that selects ``law = "wong_reece"`` should state its own.
WR_PARAMS = {
    "a0": 0.4,  # -, theta_m / theta_f at zero slip
    "a1": 0.15,  # -, d(theta_m / theta_f)/ds for s > 0 (driving)
    "a1_brake": 0.15,  # -, d(theta_m / theta_f)/ds for s < 0 (braking)
    "n1": 0.0,  # -, slip-sinkage: n = n + n1 |s| for s > 0 (Ding et al. 2011)
    "n1_brake": 0.0,  # -, slip-sinkage: n = n + n1_brake |s| for s < 0
    "exit_ratio": 0.0,  # -, rebound behind the wheel: theta_r = -acos(1 - exit_ratio z / R)
}


class SoilError(ValueError):
    """A soil definition that breaks a physical bound or a file with an unknown key."""


#: Physical-sanity bounds of each soil field: ``field -> (low, high, unit, why)``, both ends
#: inclusive except where ``low`` is marked exclusive in :data:`SOIL_OPEN_LOW`. They enclose
#: every terrain of Wong's tables (Theory of Ground Vehicles, table 2.3: heavy clay n = 0.13 to
#: snow n = 1.6, k_phi 0.18 to 5.3 MN/m^(n+2)) and the planetary simulants with a margin of
#: about an order of magnitude; outside them the Bekker / Janosi-Hanamoto model gives
#: sinkages of metres to 1e24 m or NaN, not a soil.
SOIL_BOUNDS: dict[str, tuple[float, float, str, str]] = {
    "c": (0.0, 2.0e5, "Pa", "cohesion: dry sand 0 to heavy clay ~70 kPa"),
    "phi_deg": (0.0, 60.0, "deg", "internal friction angle (exclusive low)"),
    "rho": (100.0, 3000.0, "kg/m^3", "bulk density: fresh snow ~100 to dense rock flour ~2500"),
    "n": (0.1, 2.0, "-", "sinkage exponent: Wong 0.13 (clay) to 1.6 (snow)"),
    "k_c": (0.0, 1.0e7, "N/m^(n+1)", "cohesive modulus"),
    "k_phi": (0.0, 1.0e9, "N/m^(n+2)", "frictional modulus"),
    "K": (1.0e-4, 0.2, "m", "shear deformation modulus: 0.1 mm to 20 cm (Wong 6 mm to 4 cm)"),
}
SOIL_OPEN_LOW = ("phi_deg",)
#: the soil must carry a load: ``k_c / B_REF + k_phi`` (the pressure-sinkage modulus of a wheel
#: B_REF wide) at least K_EQ_MIN; fresh snow has 2.4e5, k_phi = 1e-300 gives NaN
B_REF = 0.1  # m
K_EQ_MIN = 1.0e4  # N/m^(n+2)


def _range_text(p: str) -> str:
    lo, hi, unit, _ = SOIL_BOUNDS[p]
    return f"{'(' if p in SOIL_OPEN_LOW else '['}{lo:g}, {hi:g}] {unit}"


@dataclass(frozen=True)
class Soil:
    """One soil, in SI units (angles in degrees only for ``phi_deg``).

    ============  ==========================  =====================================
    field         unit                        allowed (:data:`SOIL_BOUNDS`)
    ============  ==========================  =====================================
    c             Pa (cohesion)               [0, 2e5]
    phi_deg       deg (internal friction)     (0, 60]
    rho           kg/m^3 (bulk density)       [100, 3000]
    n             - (sinkage exponent)        [0.1, 2]
    k_c           N/m^(n+1) (cohesive mod.)   [0, 1e7]
    k_phi         N/m^(n+2) (frictional mod.) [0, 1e9], and k_c / 0.1 m + k_phi >= 1e4
    K             m (shear deformation mod.)  [1e-4, 0.2]
    law           wheel-soil law              "bekker_janosi" (default) | "wong_reece"
    a0            - (theta_m/theta_f at s=0)  0 <= a0 <= 1
    a1            - (d(theta_m/theta_f)/ds)   -1 <= a1 <= 1 (driving, s > 0)
    a1_brake      - (same, braking s < 0)     -1 <= a1_brake <= 1
    n1            - (slip-sinkage, driving)   -n < n1 <= 3 (n(s) = n + n1 |s| > 0)
    n1_brake      - (slip-sinkage, braking)   -n < n1_brake <= 3
    exit_ratio    - (rebound / sinkage)       0 <= exit_ratio < 1
    side_wall     bool                        side-wall bulldozing on (Wong-Reece law)
    ============  ==========================  =====================================

    The last seven fields belong to the Wong-Reece stress law (:mod:`.wong_reece`); the
    first-order law ignores them. Under that law ``n`` is the sinkage exponent at zero slip
    (Ding's n0) and ``n(s) = n + n1 |s|`` (``n1_brake`` when braking). ``a0`` and ``n`` are
    shared by both sides so that the forces stay continuous through s = 0.

    Types are checked before values (a real number, finite). Whether a wheel stays inside the
    model's validity also depends on the rover and gravity: the env flags a wheel whose sinkage
    exceeds a stated fraction of its radius (``info["wheel_invalid"]``).

    ``name``, ``source``, ``assumed`` (names of the fields that are assumptions rather than
    measurements), ``notes`` and ``body`` ("earth", "mars" or "moon": the default gravity
    :attr:`g` of a scenario on it) are metadata and do not take part in equality.
    """

    c: float  # Pa
    phi_deg: float  # deg
    rho: float  # kg/m^3
    n: float  # -
    k_c: float  # N/m^(n+1)
    k_phi: float  # N/m^(n+2)
    K: float  # m
    law: str = "bekker_janosi"  # which wheel-soil law a soil file selects
    a0: float = WR_PARAMS["a0"]  # -
    a1: float = WR_PARAMS["a1"]  # -
    a1_brake: float = WR_PARAMS["a1_brake"]  # -
    n1: float = WR_PARAMS["n1"]  # -
    n1_brake: float = WR_PARAMS["n1_brake"]  # -
    exit_ratio: float = WR_PARAMS["exit_ratio"]  # -
    side_wall: bool = True
    name: str = field(default="custom", compare=False)
    source: str = field(default="", compare=False)
    assumed: tuple[str, ...] = field(default=(), compare=False)
    notes: str = field(default="", compare=False)
    body: str = field(default="earth", compare=False)  # where the soil lies: sets the default g

    def __post_init__(self) -> None:
        for f in ("name", "source", "notes", "body"):
            if not isinstance(getattr(self, f), str):
                raise SoilError(f"soil {self.name!r}: field {f!r} = {getattr(self, f)!r} must be a string")
        if self.body not in GRAVITY:
            raise SoilError(
                f"soil {self.name!r}: field 'body' = {self.body!r} is not one of {sorted(GRAVITY)}"
            )
        if self.law not in LAWS:
            raise SoilError(f"soil {self.name!r}: field 'law' = {self.law!r} is not one of {list(LAWS)}")
        if not isinstance(self.side_wall, (bool, np.bool_)):
            raise SoilError(
                f"soil {self.name!r}: field 'side_wall' = {self.side_wall!r} must be true or false"
            )
        object.__setattr__(self, "side_wall", bool(self.side_wall))
        if isinstance(self.assumed, str) or not all(isinstance(a, str) for a in self.assumed):
            raise SoilError(
                f"soil {self.name!r}: field 'assumed' = {self.assumed!r} must be a list of field names "
                f"(e.g. ['rho']); allowed names: {list(PARAMS) + list(WR_PARAMS)}"
            )
        for p in PARAMS + tuple(WR_PARAMS):
            v = getattr(self, p)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise SoilError(f"soil {self.name!r}: field {p!r} = {v!r} must be a real number")
            if not math.isfinite(float(v)):
                raise SoilError(f"soil {self.name!r}: field {p!r} = {v!r} must be finite")
            object.__setattr__(self, p, float(v))
        wr_checks = {
            "a0": (0 <= self.a0 <= 1, "(0 <= a0 <= 1)"),
            "a1": (-1 <= self.a1 <= 1, "(-1 <= a1 <= 1)"),
            "a1_brake": (-1 <= self.a1_brake <= 1, "(-1 <= a1_brake <= 1)"),
            "n1": (-self.n < self.n1 <= 3, f"(-n = {-self.n:g} < n1 <= 3)"),
            "n1_brake": (-self.n < self.n1_brake <= 3, f"(-n = {-self.n:g} < n1_brake <= 3)"),
            "exit_ratio": (0 <= self.exit_ratio < 1, "(0 <= exit_ratio < 1)"),
        }
        for name in PARAMS + tuple(wr_checks):
            v = getattr(self, name)
            if name in wr_checks:
                ok, allowed = wr_checks[name]
            else:
                lo, hi, _unit, _why = SOIL_BOUNDS[name]
                ok = (v > lo if name in SOIL_OPEN_LOW else v >= lo) and v <= hi
                allowed = _range_text(name)
            if not ok:
                raise SoilError(
                    f"soil {self.name!r}: field {name!r} = {v!r} is outside the allowed range {allowed}"
                )
        k_eq = self.k_c / B_REF + self.k_phi
        if not k_eq >= K_EQ_MIN:
            raise SoilError(
                f"soil {self.name!r}: fields 'k_c' = {self.k_c!r} and 'k_phi' = {self.k_phi!r}: "
                f"k_c / {B_REF:g} m + k_phi = {k_eq:.4g} is outside the allowed range [{K_EQ_MIN:g}, inf) "
                "N/m^(n+2) (the soil would carry no load)"
            )
        unknown = set(self.assumed) - set(PARAMS) - set(WR_PARAMS) - {"g", "side_wall"}
        if unknown:
            raise SoilError(
                f"soil {self.name!r}: field 'assumed' names unknown parameters {sorted(unknown)}; "
                f"allowed: {list(PARAMS) + list(WR_PARAMS) + ['side_wall']}"
            )

    @property
    def phi(self) -> float:
        """Internal friction angle [rad]."""
        return math.radians(self.phi_deg)

    @property
    def g(self) -> float:
        """Gravity of the soil's body [m/s^2]: the default g of a scenario on this soil."""
        return GRAVITY[self.body]

    @property
    def tan_phi(self) -> float:
        return math.tan(self.phi)

    @property
    def K_p(self) -> float:
        """Rankine passive earth-pressure coefficient sqrt((1 + sin phi) / (1 - sin phi)) [-]."""
        s = math.sin(self.phi)
        return math.sqrt((1 + s) / (1 - s))

    def params(self) -> dict[str, float]:
        """The physical parameters as a plain dict (the keys of a soil file)."""
        return {p: getattr(self, p) for p in PARAMS}

    def law_params(self) -> dict[str, Any]:
        """The Wong-Reece law's fields (and ``law``, ``side_wall``) as a plain dict."""
        return {"law": self.law, **{p: getattr(self, p) for p in WR_PARAMS}, "side_wall": self.side_wall}

    def replace(self, **changes: Any) -> Soil:
        """A validated copy with some fields changed (e.g. for domain randomisation)."""
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        unknown = set(changes) - set(kw)
        if unknown:
            raise SoilError(f"unknown soil field(s) {sorted(unknown)}; allowed: {list(kw)}")
        kw.update(changes)
        return Soil(**kw)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], name: str = "custom") -> Soil:
        """Build a soil from a mapping with the keys of a soil file (see ``configs/soils``)."""
        meta = {"law", "side_wall", "name", "source", "assumed", "notes", "body"}
        allowed = set(PARAMS) | set(WR_PARAMS) | meta
        unknown = set(data) - allowed
        if unknown:
            raise SoilError(
                f"soil {data.get('name', name)!r}: unknown key(s) {sorted(unknown)}; "
                f"allowed keys: {sorted(allowed)}"
            )
        missing = [p for p in PARAMS if p not in data]
        if missing:
            raise SoilError(f"soil {data.get('name', name)!r}: missing key(s) {missing}")
        kw = dict(data)
        kw.setdefault("name", name)
        a = kw.get("assumed", ())
        if isinstance(a, str) or not isinstance(a, (list, tuple)):
            raise SoilError(
                f"soil {kw['name']!r}: field 'assumed' = {a!r} must be a list of field names (e.g. ['rho'])"
            )
        kw["assumed"] = tuple(a)
        return cls(**kw)


class SoilBatch:
    """Soil parameters as arrays that broadcast against the physics arrays.

    ``SoilBatch.stack([s1, s2, ...])`` gives arrays of shape (S,); ``batch.take(labels)``
    gathers per-wheel soils from an integer label array of any shape.
    """

    __slots__ = PARAMS + tuple(WR_PARAMS) + ("side_wall", "law", "phi", "tan_phi", "K_p")

    def __init__(self, **arrays: Any) -> None:
        for p in PARAMS:
            object.__setattr__(self, p, np.asarray(arrays[p], dtype=float))
        # Wong-Reece fields: default where not given (a batch built for the first-order law)
        for p, default in WR_PARAMS.items():
            object.__setattr__(self, p, np.asarray(arrays.get(p, default), dtype=float))
        object.__setattr__(self, "side_wall", np.asarray(arrays.get("side_wall", True), dtype=bool))
        # the wheel-soil law of each entry (str array); the forward law dispatches on it per row
        law = np.asarray(arrays.get("law", "bekker_janosi"), dtype=str)
        bad = sorted(set(np.unique(law).tolist()) - set(LAWS))
        if bad:
            raise SoilError(f"SoilBatch: field 'law' = {bad[0]!r} is not one of {list(LAWS)}")
        object.__setattr__(self, "law", law)
        phi = np.radians(self.phi_deg)
        object.__setattr__(self, "phi", phi)
        object.__setattr__(self, "tan_phi", np.tan(phi))
        s = np.sin(phi)
        object.__setattr__(self, "K_p", np.sqrt((1 + s) / (1 - s)))

    def __setattr__(self, key: str, value: Any) -> None:  # frozen
        raise AttributeError("SoilBatch is immutable")

    def __reduce__(self):
        return (_soil_batch_from_arrays, ({p: getattr(self, p) for p in _BATCH_FIELDS},))

    @classmethod
    def stack(cls, soils: Iterable[Soil]) -> SoilBatch:
        soils = list(soils)
        return cls(**{p: np.array([getattr(s, p) for s in soils]) for p in _BATCH_FIELDS})

    def replaced(self, index, other: SoilBatch) -> SoilBatch:
        """A copy with entries ``index`` (1-D indices into this (S,) batch) set to those of
        ``other`` (shape (len(index),)); ``law`` keeps the longer string dtype of the two."""
        index = np.asarray(index, dtype=np.int64)
        if self.c.ndim != 1 or other.shape != index.shape:
            raise ValueError(f"SoilBatch.replaced: {other.shape} entries for indices of shape {index.shape}")
        arrays = {}
        for p in _BATCH_FIELDS:
            a, b = getattr(self, p), getattr(other, p)
            out = np.array(a, dtype=np.result_type(a, b))
            out[index] = b
            arrays[p] = out
        return SoilBatch(**arrays)

    def take(self, labels: np.ndarray) -> SoilBatch:
        labels = np.asarray(labels)
        return SoilBatch(
            **{p: np.broadcast_to(getattr(self, p), self.shape)[labels] for p in _BATCH_FIELDS}
        )

    @property
    def shape(self) -> tuple[int, ...]:
        return self.c.shape

    def __repr__(self) -> str:
        return f"SoilBatch(shape={self.shape})"


_BATCH_FIELDS = PARAMS + tuple(WR_PARAMS) + ("side_wall", "law")


def _soil_batch_from_arrays(arrays: dict) -> SoilBatch:
    return SoilBatch(**arrays)


def soil_dir() -> Path:
    """Folder of the shipped soil tables."""
    return config_dir() / "soils"


def available_soils() -> list[str]:
    """Names of the shipped soils (the stems of ``configs/soils/*.toml``), sorted."""
    return sorted(p.stem for p in soil_dir().glob("*.toml"))


def load_soil(name_or_path: str | Path | Soil = DEFAULT_SOIL) -> Soil:
    """Load a soil by shipped name (see :func:`available_soils`) or from a TOML file path.

    A :class:`Soil` passes through unchanged. An unknown name raises ``SoilError`` listing
    the available soils; a file with an unknown key raises ``SoilError`` naming it.
    """
    if isinstance(name_or_path, Soil):
        return name_or_path
    if not isinstance(name_or_path, (str, Path)):
        raise SoilError(
            f"soil = {name_or_path!r} must be a soil name ({', '.join(available_soils())}), "
            "a TOML path or a Soil"
        )
    return load_named_toml(
        name_or_path, soil_dir(), "soil", SoilError, lambda data, stem: Soil.from_mapping(data, name=stem)
    )
