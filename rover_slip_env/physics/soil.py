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

from .._resources import config_dir, read_named_toml

__all__ = [
    "Soil",
    "SoilBatch",
    "SoilError",
    "load_soil",
    "available_soils",
    "soil_dir",
    "DEFAULT_SOIL",
    "GRAVITY",
]

DEFAULT_SOIL = "dry_sand"

#: Surface gravity of the bodies a soil can belong to [m/s^2] (see docs/physics.md, section 5).
GRAVITY = {"earth": 9.81, "mars": 3.711, "moon": 1.62}

#: Physical parameter names, in the order of :class:`SoilBatch` arrays.
PARAMS = ("c", "phi_deg", "rho", "n", "k_c", "k_phi", "K")


class SoilError(ValueError):
    """A soil definition that breaks a physical bound or a file with an unknown key."""


@dataclass(frozen=True)
class Soil:
    """One soil, in SI units (angles in degrees only for ``phi_deg``).

    ============  ==========================  =====================================
    field         unit                        allowed
    ============  ==========================  =====================================
    c             Pa (cohesion)               >= 0
    phi_deg       deg (internal friction)     0 < phi_deg < 90
    rho           kg/m^3 (bulk density)       > 0
    n             - (sinkage exponent)        > 0
    k_c           N/m^(n+1) (cohesive mod.)   >= 0
    k_phi         N/m^(n+2) (frictional mod.) >= 0, and k_c + k_phi > 0
    K             m (shear deformation mod.)  > 0
    ============  ==========================  =====================================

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
    name: str = field(default="custom", compare=False)
    source: str = field(default="", compare=False)
    assumed: tuple[str, ...] = field(default=(), compare=False)
    notes: str = field(default="", compare=False)
    body: str = field(default="earth", compare=False)  # where the soil lies: sets the default g

    def __post_init__(self) -> None:
        if self.body not in GRAVITY:
            raise SoilError(
                f"soil {self.name!r}: field 'body' = {self.body!r} is not one of {sorted(GRAVITY)}"
            )
        for p in PARAMS:
            v = getattr(self, p)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise SoilError(f"soil {self.name!r}: field {p!r} = {v!r} must be a real number")
            if not math.isfinite(float(v)):
                raise SoilError(f"soil {self.name!r}: field {p!r} = {v!r} must be finite")
            object.__setattr__(self, p, float(v))
        checks = (
            ("c", self.c >= 0, "c >= 0 Pa"),
            ("phi_deg", 0 < self.phi_deg < 90, "0 < phi_deg < 90 deg"),
            ("rho", self.rho > 0, "rho > 0 kg/m^3"),
            ("n", self.n > 0, "n > 0"),
            ("k_c", self.k_c >= 0, "k_c >= 0 N/m^(n+1)"),
            ("k_phi", self.k_phi >= 0, "k_phi >= 0 N/m^(n+2)"),
            ("K", self.K > 0, "K > 0 m"),
        )
        for name, ok, allowed in checks:
            if not ok:
                raise SoilError(
                    f"soil {self.name!r}: field {name!r} = {getattr(self, name)!r} "
                    f"is outside the allowed range ({allowed})"
                )
        if self.k_c + self.k_phi <= 0:
            raise SoilError(
                f"soil {self.name!r}: fields 'k_c' = {self.k_c!r} and 'k_phi' = {self.k_phi!r}: "
                "at least one must be > 0 (the soil would carry no load)"
            )
        unknown = set(self.assumed) - set(PARAMS) - {"g"}
        if unknown:
            raise SoilError(
                f"soil {self.name!r}: field 'assumed' names unknown parameters {sorted(unknown)}; "
                f"allowed: {list(PARAMS)}"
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
        allowed = set(PARAMS) | {"name", "source", "assumed", "notes", "body"}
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
        kw["assumed"] = tuple(kw.get("assumed", ()))
        return cls(**kw)


class SoilBatch:
    """Soil parameters as arrays that broadcast against the physics arrays.

    ``SoilBatch.stack([s1, s2, ...])`` gives arrays of shape (S,); ``batch.take(labels)``
    gathers per-wheel soils from an integer label array of any shape.
    """

    __slots__ = ("c", "phi_deg", "rho", "n", "k_c", "k_phi", "K", "phi", "tan_phi", "K_p")

    def __init__(self, **arrays: Any) -> None:
        for p in PARAMS:
            object.__setattr__(self, p, np.asarray(arrays[p], dtype=float))
        phi = np.radians(self.phi_deg)
        object.__setattr__(self, "phi", phi)
        object.__setattr__(self, "tan_phi", np.tan(phi))
        s = np.sin(phi)
        object.__setattr__(self, "K_p", np.sqrt((1 + s) / (1 - s)))

    def __setattr__(self, key: str, value: Any) -> None:  # frozen
        raise AttributeError("SoilBatch is immutable")

    def __reduce__(self):
        return (_soil_batch_from_arrays, ({p: getattr(self, p) for p in PARAMS},))

    @classmethod
    def stack(cls, soils: Iterable[Soil]) -> SoilBatch:
        soils = list(soils)
        return cls(**{p: np.array([getattr(s, p) for s in soils]) for p in PARAMS})

    def take(self, labels: np.ndarray) -> SoilBatch:
        labels = np.asarray(labels)
        return SoilBatch(**{p: getattr(self, p)[labels] for p in PARAMS})

    @property
    def shape(self) -> tuple[int, ...]:
        return self.c.shape

    def __repr__(self) -> str:
        return f"SoilBatch(shape={self.shape})"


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
    data, stem = read_named_toml(name_or_path, soil_dir(), "soil", SoilError)
    return Soil.from_mapping(data, name=stem)
