"""What the renderer needs for one rover, gathered from a core's row (plain arrays, SI units)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["RenderData", "render_data"]


@dataclass(frozen=True)
class RenderData:
    """What the renderer needs for one rover (plain arrays and names, SI units)."""

    terrain: Any  # Terrain
    pose: np.ndarray  # (3,) x, y, yaw
    trajectory: np.ndarray  # (T, 3) past positions of B (x, y, z)
    hubs: np.ndarray  # (6, 3)
    contacts: np.ndarray  # (6, 3)
    frames: np.ndarray  # (6, 3, 3) rows n, t, l
    origin: np.ndarray  # (3,)
    rotation: np.ndarray  # (3, 3)
    forces: np.ndarray  # (6, 3) Fn, Ft, Fl [N]
    slip: np.ndarray  # (6,)
    lateral_slip: np.ndarray  # (6,)
    sinkage: np.ndarray  # (6,) m
    loaded: np.ndarray  # (6,) bool
    waypoints: np.ndarray  # (K, 2)
    waypoint_index: int
    wheel_radius: float
    weight: float  # N
    time: float  # s (simulated)
    soil_names: tuple[str, ...]
    title: str


def render_data(core: Any, r: int) -> RenderData:
    """Row ``r`` of a :class:`~rover_slip_env.envs.core.RoverSlipCore` (copies)."""
    ep = core.episode.take([r])
    pl = ep.placement
    t = core.terrains[int(core.sim.terrain_index[r])]
    soils = str(ep.soil_names[0])
    return RenderData(
        terrain=t,
        pose=core.state.pose[r].copy(),
        trajectory=core.trajectory(r),
        hubs=pl.hubs[0],
        contacts=pl.contacts[0],
        frames=pl.frames[0],
        origin=pl.origin[0],
        rotation=pl.rotation[0],
        forces=ep.forces[0],
        slip=ep.slip[0],
        lateral_slip=ep.lateral_slip[0],
        sinkage=ep.sinkage[0],
        loaded=ep.loaded[0],
        waypoints=ep.waypoints[0, : ep.n_waypoints[0]],
        waypoint_index=int(ep.waypoint[0]),
        wheel_radius=core.R,
        weight=float(core.rover.mass * core.sim.g[r]),
        time=float(core.state.time[r]),
        soil_names=tuple(soils.split("+")),
        title=f"{core.task_key}  {core.rover.name} on {soils}  terrain {t.name}",
    )
