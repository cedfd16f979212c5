"""Rover parameters (``configs/rovers/*.toml``) and their batched form.

Body frame: x forward, y left, z up, origin at the centroid of the six hubs at ride height
(the "hub plane"). Wheel order everywhere: FL, FR, ML, MR, RL, RR (front/middle/rear,
left/right).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._resources import config_dir, load_named_toml

__all__ = [
    "Rover",
    "RoverBatch",
    "RoverError",
    "load_rover",
    "available_rovers",
    "WHEEL_NAMES",
    "DEFAULT_ROVER",
]

WHEEL_NAMES = ("FL", "FR", "ML", "MR", "RL", "RR")
DEFAULT_ROVER = "iares"


class RoverError(ValueError):
    """A rover definition outside its physical bounds, or a file with an unknown key."""


#: Physical-sanity bounds of the scalar rover fields: ``field -> (low, high, unit)``, inclusive
#: (planetary rovers span ~1 kg CubeRovers to the 1025 kg Perseverance; the bounds leave an
#: order of magnitude either side). Geometry: |com| and |hub x, y| <= GEOMETRY_MAX, a track
#: (left-right hub spacing) of at least one wheel width, a wheelbase > 0.
ROVER_BOUNDS: dict[str, tuple[float, float, str]] = {
    "mass": (0.1, 1.0e4, "kg"),
    "wheel_radius": (0.01, 2.0, "m"),
    "wheel_width": (0.005, 2.0, "m"),
    "max_wheel_rate": (1.0e-3, 100.0, "rad/s"),
    "suspension_travel": (1.0e-4, 2.0, "m"),
    "nominal_speed": (1.0e-4, 10.0, "m/s"),
}
GEOMETRY_MAX = 20.0  # m


@dataclass(frozen=True)
class Rover:
    """A six-wheeled rover with an ideal passive suspension (SI units)."""

    mass: float  # kg
    com: tuple[float, float, float]  # m, centre of mass in the body frame
    wheel_radius: float  # m
    wheel_width: float  # m
    hub_xy: tuple[tuple[float, float], ...]  # m, 6 hub positions (x, y) in the body frame
    max_wheel_rate: float  # rad/s, the action scale
    suspension_travel: float  # m, +- hub travel along body z
    nominal_speed: float = 0.1  # m/s
    # wheel-motor limits (coupled model only; None: unlimited). tau_max(omega) =
    # min(stall_torque (1 - |omega| / no_load_speed), power / |omega|) at the axle.
    motor_stall_torque: float | None = None  # N m, axle torque at rest
    motor_no_load_speed: float | None = None  # rad/s, wheel rate at which the torque reaches 0
    motor_power: float | None = None  # W, largest mechanical power of one wheel motor
    name: str = field(default="custom", compare=False)
    description: str = field(default="", compare=False)
    source: str = field(default="", compare=False)
    assumed: tuple[str, ...] = field(default=(), compare=False)
    notes: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        def bad(f: str, v: Any, allowed: str) -> RoverError:
            return RoverError(
                f"rover {self.name!r}: field {f!r} = {v!r} is outside the allowed range ({allowed})"
            )

        for f in ("name", "description", "source", "notes"):
            if not isinstance(getattr(self, f), str):
                raise RoverError(f"rover {self.name!r}: field {f!r} = {getattr(self, f)!r} must be a string")
        if isinstance(self.assumed, str) or not all(isinstance(a, str) for a in self.assumed):
            raise RoverError(
                f"rover {self.name!r}: field 'assumed' = {self.assumed!r} must be a list of field names"
            )
        for f, (lo, hi, unit) in ROVER_BOUNDS.items():
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise bad(f, v, f"a real number in [{lo:g}, {hi:g}] {unit}")
            if not math.isfinite(v) or not lo <= v <= hi:
                raise bad(f, v, f"[{lo:g}, {hi:g}] {unit}")
            object.__setattr__(self, f, float(v))
        for f in ("motor_stall_torque", "motor_no_load_speed", "motor_power"):
            v = getattr(self, f)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise bad(f, v, "a finite number > 0, or absent for an unlimited motor")
            object.__setattr__(self, f, float(v))
        if self.motor_no_load_speed is not None and self.motor_no_load_speed <= self.max_wheel_rate:
            raise bad(
                "motor_no_load_speed",
                self.motor_no_load_speed,
                f"> max_wheel_rate = {self.max_wheel_rate:g} rad/s (the motor must reach every command)",
            )
        G = GEOMETRY_MAX
        try:
            com = np.asarray(self.com, dtype=float)
        except (TypeError, ValueError):
            raise bad("com", self.com, "3 finite numbers (x, y, z) in m") from None
        if com.shape != (3,) or not np.all(np.isfinite(com)) or np.any(np.abs(com) > G):
            raise bad("com", self.com, f"3 finite numbers (x, y, z), each in [-{G:g}, {G:g}] m")
        try:
            hubs = np.asarray(self.hub_xy, dtype=float)
        except (TypeError, ValueError):
            raise bad("hub_xy", self.hub_xy, "6 pairs (x, y) in m, order FL FR ML MR RL RR") from None
        if hubs.shape != (6, 2) or not np.all(np.isfinite(hubs)) or np.any(np.abs(hubs) > G):
            raise bad("hub_xy", self.hub_xy, f"6 pairs (x, y) in [-{G:g}, {G:g}] m, order FL FR ML MR RL RR")
        track = float(np.ptp(hubs[:, 1]))
        if track < self.wheel_width:
            raise RoverError(
                f"rover {self.name!r}: field 'hub_xy' = {self.hub_xy!r}: track (hub y spread) = {track:g} m "
                f"is outside the allowed range [wheel_width = {self.wheel_width:g}, {2 * G:g}] m"
            )
        if float(np.ptp(hubs[:, 0])) <= 0:
            raise RoverError(
                f"rover {self.name!r}: field 'hub_xy' = {self.hub_xy!r}: wheelbase (hub x spread) = 0 m "
                f"is outside the allowed range (0, {2 * G:g}] m"
            )
        object.__setattr__(self, "com", tuple(com.tolist()))
        object.__setattr__(self, "hub_xy", tuple(map(tuple, hubs.tolist())))

    @property
    def weight_per_wheel(self) -> float:
        """Mean wheel load on flat ground on Earth [N] (for scales and bounds)."""
        return self.mass * 9.81 / 6

    @property
    def footprint(self) -> tuple[float, float]:
        """Length and width [m] of the hub rectangle plus a wheel all round."""
        h = np.asarray(self.hub_xy)
        return (float(np.ptp(h[:, 0]) + 2 * self.wheel_radius), float(np.ptp(h[:, 1]) + self.wheel_width))

    @property
    def max_rim_speed(self) -> float:
        return self.max_wheel_rate * self.wheel_radius

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], name: str = "custom") -> Rover:
        allowed = {f for f in cls.__dataclass_fields__}
        unknown = set(data) - allowed
        if unknown:
            raise RoverError(
                f"rover {data.get('name', name)!r}: unknown key(s) {sorted(unknown)}; "
                f"allowed: {sorted(allowed)}"
            )
        kw = dict(data)
        kw.setdefault("name", name)
        a = kw.get("assumed", ())
        if isinstance(a, str) or not isinstance(a, (list, tuple)):
            raise RoverError(f"rover {kw['name']!r}: field 'assumed' = {a!r} must be a list of field names")
        kw["assumed"] = tuple(a)
        try:
            return cls(**kw)
        except TypeError as e:
            raise RoverError(f"rover {kw['name']!r}: {e}") from None


class RoverBatch:
    """Rover parameters as arrays over N rovers (leading axis)."""

    def __init__(self, rovers: Iterable[Rover]):
        rovers = list(rovers)
        if not rovers:
            raise RoverError("a RoverBatch needs at least one rover")
        self.rovers = tuple(rovers)
        self.mass = np.array([r.mass for r in rovers])  # (N,) kg
        self.com = np.array([r.com for r in rovers])  # (N, 3) m
        self.radius = np.array([r.wheel_radius for r in rovers])  # (N,) m
        self.width = np.array([r.wheel_width for r in rovers])  # (N,) m
        self.hub_xy = np.array([r.hub_xy for r in rovers])  # (N, 6, 2) m
        self.max_wheel_rate = np.array([r.max_wheel_rate for r in rovers])  # (N,) rad/s
        self.travel = np.array([r.suspension_travel for r in rovers])  # (N,) m

        def lim(v):
            return np.inf if v is None else v

        self.stall_torque = np.array([lim(r.motor_stall_torque) for r in rovers])  # (N,) N m, inf: none
        self.no_load_speed = np.array([lim(r.motor_no_load_speed) for r in rovers])  # (N,) rad/s
        self.motor_power = np.array([lim(r.motor_power) for r in rovers])  # (N,) W

    def __len__(self) -> int:
        return len(self.rovers)


def available_rovers() -> list[str]:
    return sorted(p.stem for p in (config_dir() / "rovers").glob("*.toml"))


def load_rover(name_or_path: str | Path | Rover = DEFAULT_ROVER) -> Rover:
    """Load a rover by shipped name (see :func:`available_rovers`) or TOML path."""
    if isinstance(name_or_path, Rover):
        return name_or_path
    if not isinstance(name_or_path, (str, Path)):
        raise RoverError(
            f"rover = {name_or_path!r} must be a rover name ({', '.join(available_rovers())}), "
            "a TOML path or a Rover"
        )
    return load_named_toml(
        name_or_path,
        config_dir() / "rovers",
        "rover",
        RoverError,
        lambda data, stem: Rover.from_mapping(data, name=stem),
    )
