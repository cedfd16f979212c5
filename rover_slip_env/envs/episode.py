"""Per-row episode state of :class:`~rover_slip_env.envs.core.RoverSlipCore`, one dataclass.

:class:`EpisodeState` holds every per-row array the core keeps between steps (leading axis N,
one row per rover of the batched stepper): step count, stall timer, waypoints and the current
one, odometry, the last commanded wheel rates and body velocity, and the last wheel-soil
diagnostics with the placement they were evaluated at. Its layout is fixed when the core is
built (the waypoint axis is sized by the task's :attr:`~.tasks.Task.max_waypoints`); the core
writes rows in place (:meth:`EpisodeState.put`). The pose and simulated time are the
stepper's :class:`~rover_slip_env.physics.RoverState` (``core.state``).

Readers outside the core (evaluation, demo, controllers, tests) get ``core.episode``: a
read-only view (:meth:`EpisodeState.readonly`), so they cannot change an episode by accident.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass, replace
from typing import Any

import numpy as np

from ..physics.stepper import take_rows

__all__ = ["EpisodeState", "put_rows", "readonly"]


def put_rows(full: Any, part: Any, rows) -> None:
    """Write ``part`` into rows ``rows`` of ``full`` in place (an array or a nested dataclass
    of arrays; the in-place counterpart of :func:`~rover_slip_env.physics.stepper.scatter_rows`)."""
    if isinstance(full, np.ndarray):
        full[rows] = part
        return
    for f in fields(full):
        put_rows(getattr(full, f.name), getattr(part, f.name), rows)


def readonly(x: Any) -> Any:
    """A read-only view of an array or of a (nested) dataclass of arrays (no copy)."""
    if isinstance(x, np.ndarray):
        v = x.view()
        v.flags.writeable = False
        return v
    if is_dataclass(x):
        return replace(x, **{f.name: readonly(getattr(x, f.name)) for f in fields(x)})
    return x


def _copy(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.copy()
    return replace(x, **{f.name: _copy(getattr(x, f.name)) for f in fields(x)})


@dataclass(frozen=True)
class EpisodeState:
    """Per-row episode arrays (leading axis N rows), SI units; see the module docstring."""

    steps: np.ndarray  # (N,) int, env steps since the reset
    stall: np.ndarray  # (N,) s, time spent immobilised while commanding motion
    waypoints: np.ndarray  # (N, K, 2) m, visited in order (rows padded with zeros past n_waypoints)
    n_waypoints: np.ndarray  # (N,) int, waypoints of the episode (the last one is the goal)
    waypoint: np.ndarray  # (N,) int, index of the current waypoint
    segment_start: np.ndarray  # (N, 2) m, start of the current path segment (the previous waypoint)
    odometry: np.ndarray  # (N, 2) m, dead-reckoned position (wheel rates along the IMU heading)
    vo_position: np.ndarray  # (N, 2) m, dead-reckoned position (visual odometry + IMU; vo_goal_estimate)
    wheel_rates: np.ndarray  # (N, 6) rad/s, last commanded wheel rates
    v_body: np.ndarray  # (N, 3) body velocity of B (v_x, v_y [m/s]) and yaw rate [rad/s]
    slip: np.ndarray  # (N, 6) -, longitudinal slip
    lateral_slip: np.ndarray  # (N, 6) -
    sinkage: np.ndarray  # (N, 6) m (0 for unloaded wheels)
    normal_load: np.ndarray  # (N, 6) N (0 for unloaded wheels)
    forces: np.ndarray  # (N, 6, 3) N, contact forces (Fn, Ft, Fl) in each wheel frame
    loaded: np.ndarray  # (N, 6) bool
    torque: np.ndarray  # (N, 6) N m, axle torques
    placement: Any  # physics Placement of the rows' current poses
    soil_names: np.ndarray  # (N,) object: "+"-joined soil names of the episode
    started: np.ndarray  # (N,) bool, reset at least once
    validity_warned: np.ndarray  # (N,) bool, the sinkage-validity warning was given this episode

    @classmethod
    def zeros(cls, n: int, max_waypoints: int, placement: Any, copy: bool = True) -> EpisodeState:
        """A fresh state of ``n`` rows with room for ``max_waypoints`` waypoints; ``placement``
        (the stepper's placement of the initial poses) is copied, or held as it is with
        ``copy=False`` (the core's placement records, which the compiled step writes in place)."""
        z = np.zeros
        return cls(
            steps=z(n, dtype=np.int64),
            stall=z(n),
            waypoints=z((n, max(1, int(max_waypoints)), 2)),
            n_waypoints=np.ones(n, dtype=np.int64),
            waypoint=z(n, dtype=np.int64),
            segment_start=z((n, 2)),
            odometry=z((n, 2)),
            vo_position=z((n, 2)),
            wheel_rates=z((n, 6)),
            v_body=z((n, 3)),
            slip=z((n, 6)),
            lateral_slip=z((n, 6)),
            sinkage=z((n, 6)),
            normal_load=z((n, 6)),
            forces=z((n, 6, 3)),
            loaded=z((n, 6), dtype=bool),
            torque=z((n, 6)),
            placement=_copy(placement) if copy else placement,
            soil_names=np.full(n, "", dtype=object),
            started=z(n, dtype=bool),
            validity_warned=z(n, dtype=bool),
        )

    def put(self, rows, **values: Any) -> None:
        """Write fields of rows ``rows`` in place (``placement`` takes a Placement of those rows)."""
        for k, v in values.items():
            put_rows(getattr(self, k), v, rows)

    def set_waypoints(self, r: int, waypoints) -> None:
        """Row ``r``'s waypoints (K, 2) m, from the first; ``ValueError`` beyond the layout's room."""
        k = len(waypoints)
        if k > self.waypoints.shape[1]:
            raise ValueError(f"{k} waypoints exceed the task's max_waypoints = {self.waypoints.shape[1]}")
        self.waypoints[r] = 0.0
        self.waypoints[r, :k] = waypoints
        self.n_waypoints[r] = k

    def take(self, rows) -> EpisodeState:
        """A copy of rows ``rows``."""
        return take_rows(self, np.asarray(rows, dtype=np.int64))

    def readonly(self) -> EpisodeState:
        """A read-only view (writing raises ``ValueError``: assignment destination is read-only)."""
        return readonly(self)

    def current_waypoint(self, rows) -> np.ndarray:
        """(len(rows), 2) m, the current waypoint of each row."""
        return self.waypoints[rows, self.waypoint[rows]]

    def goal(self, rows) -> np.ndarray:
        """(len(rows), 2) m, the last waypoint of each row."""
        return self.waypoints[rows, self.n_waypoints[rows] - 1]
