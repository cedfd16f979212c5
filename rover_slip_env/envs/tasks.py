"""Tasks: what an episode is (terrain, soil, start and goal draws), how progress counts and
when it succeeds (panda-gym's Task/Robot split: the task knows goals, the core the rover).

A task builds its candidate terrains once, at construction (so that the batched stepper
holds them all and a reset only switches an index), and draws an :class:`Episode` at reset
from the env's ``np_random``. During an episode the core asks it for the step's progress
(:meth:`Task.progress`) and for the waypoint advance and success (:meth:`Task.advance`);
both are plain per-row functions compiled by numba (:func:`progress_row`,
:func:`advance_waypoints_row`), with batched forms on (N, ...) arrays
(:func:`progress_distance`, :func:`progress_path`, :func:`advance_waypoints`); the env's
compiled step calls the row forms. Observations, reward weighting and failures live in :mod:`.core`
and :mod:`.rewards`.

Progress (the ``progress`` reward term, m per step):

* ``"distance"`` (default): decrease of the horizontal distance to the current waypoint;
* ``"path"`` (CrossSlope): advance along the straight path from the segment start to the
  waypoint, minus the growth of the cross-track error |e| (drifting sideways costs).

Success: every waypoint reached in turn (within ``goal_radius``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from ..physics import Soil, available_soils, load_soil
from ..physics.terrain import Terrain, flat, load_terrain, slope, step
from .randomization import check_reachable, randomize_soil, validate_ranges

__all__ = [
    "Episode",
    "PROGRESS_MODES",
    "Task",
    "TASKS",
    "advance_waypoints",
    "advance_waypoints_row",
    "make_task",
    "progress_distance",
    "progress_distance_row",
    "progress_path",
    "progress_path_row",
    "progress_row",
]


@dataclass(frozen=True)
class Episode:
    """One episode's draw."""

    terrain_index: int  # index into Task.terrains
    soil: Soil | None  # soil override for the whole rover (None: the terrain's soil map)
    start: tuple[float, float, float]  # x [m], y [m], yaw [rad] of the body reference point
    waypoints: np.ndarray  # (K, 2) m, visited in order; the last one is the goal


def _pair(opts, key, what="m"):
    v = opts[key]
    if not (isinstance(v, Sequence) and len(v) == 2):
        raise ValueError(f"task option {key!r} = {v!r} must be a pair [low, high] ({what})")
    lo, hi = float(v[0]), float(v[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"task option {key!r} = {v!r} must be finite with low <= high ({what})")
    return lo, hi


def resolve_soil(soil: Any) -> Soil | None:
    """A Soil from a name, path or Soil (None stays None: the terrain's soil map).

    An unknown name raises :class:`~rover_slip_env.physics.SoilError` listing the available soils.
    """
    if soil is None or isinstance(soil, Soil):
        return soil
    return load_soil(soil)


#: ``progress_mode`` -> the code the compiled step takes (:func:`progress_row`)
PROGRESS_MODES = {"distance": 0, "path": 1}


@nb.njit(cache=True)
def progress_distance_row(ox, oy, nx, ny, wx, wy):
    """m: decrease of the horizontal distance to the waypoint (wx, wy) from the position
    (ox, oy) to (nx, ny) (all m)."""
    ax, ay, bx, by = wx - ox, wy - oy, wx - nx, wy - ny
    return math.sqrt(ax * ax + ay * ay) - math.sqrt(bx * bx + by * by)


@nb.njit(cache=True)
def progress_path_row(ox, oy, nx, ny, wx, wy, sx, sy):
    """m: advance from (ox, oy) to (nx, ny) along the segment (sx, sy) -> (wx, wy) minus the
    growth of the cross-track error |e| (all m)."""
    dx, dy = wx - sx, wy - sy
    d = max(math.sqrt(dx * dx + dy * dy), 1e-9)
    ux, uy = dx / d, dy / d
    along = (nx - ox) * ux + (ny - oy) * uy
    cross_old = abs(ux * (oy - sy) - uy * (ox - sx))
    cross_new = abs(ux * (ny - sy) - uy * (nx - sx))
    return along - (cross_new - cross_old)


@nb.njit(cache=True)
def progress_row(mode, old, new, wp, seg0):
    """m, one row's progress in ``mode`` (:data:`PROGRESS_MODES`) from ``old`` to ``new``
    towards ``wp`` on the segment from ``seg0`` (each (2,) m)."""
    if mode == 0:
        return progress_distance_row(old[0], old[1], new[0], new[1], wp[0], wp[1])
    return progress_path_row(old[0], old[1], new[0], new[1], wp[0], wp[1], seg0[0], seg0[1])


@nb.njit(cache=True)
def advance_waypoints_row(waypoints, n_waypoints, index, segment_start, x, y, radius):
    """One row's waypoint switching: (index, success), ``segment_start`` (2,) updated in
    place. ``waypoints`` (K, 2) m, ``n_waypoints``, current ``index``, position (x, y) m,
    ``radius`` m. Within ``radius`` of the current waypoint the row moves on to the next one
    (whose segment starts at the reached waypoint); reaching the last one is a success (the
    index stays on it)."""
    wx, wy = waypoints[index, 0], waypoints[index, 1]
    dx, dy = wx - x, wy - y
    reached = math.sqrt(dx * dx + dy * dy) < radius
    success = reached and index + 1 >= n_waypoints
    if reached and not success:
        segment_start[0], segment_start[1] = wx, wy
        return index + 1, False
    return index, success


@nb.njit(cache=True)
def _progress(mode, old, new, wp, seg0):
    out = np.empty(old.shape[0])
    for i in range(out.shape[0]):
        out[i] = progress_row(mode, old[i], new[i], wp[i], seg0[i])
    return out


def _xy(a):
    return np.ascontiguousarray(np.atleast_2d(np.asarray(a, dtype=float)))


def progress_distance(old, new, wp):
    """(N,) m: decrease of the horizontal distance to the waypoint ``wp`` (N, 2) from the
    position ``old`` to ``new`` (N, 2)."""
    old = _xy(old)
    return _progress(0, old, _xy(new), _xy(wp), old)


def progress_path(old, new, wp, seg0):
    """(N,) m: advance from ``old`` to ``new`` along the segment ``seg0`` -> ``wp`` minus the
    growth of the cross-track error |e| (all (N, 2) m)."""
    return _progress(1, _xy(old), _xy(new), _xy(wp), _xy(seg0))


@nb.njit(cache=True)
def _advance(waypoints, n_waypoints, index, segment_start, xy, radius):
    n = index.shape[0]
    idx, ok = np.empty(n, np.int64), np.empty(n, np.bool_)
    seg = segment_start.copy()
    for i in range(n):
        idx[i], ok[i] = advance_waypoints_row(
            waypoints[i], n_waypoints[i], index[i], seg[i], xy[i, 0], xy[i, 1], radius
        )
    return idx, seg, ok


def advance_waypoints(waypoints, n_waypoints, index, segment_start, xy, radius):
    """Waypoint switching of one step, per row: (index, segment_start, success).

    ``waypoints`` (N, K, 2) m, ``n_waypoints`` (N,), current ``index`` (N,), ``segment_start``
    (N, 2) m, position ``xy`` (N, 2) m, ``radius`` m (:func:`advance_waypoints_row`).
    """
    return _advance(
        np.asarray(waypoints, float),
        np.asarray(n_waypoints, np.int64),
        np.asarray(index, np.int64),
        _xy(segment_start),
        _xy(xy),
        float(radius),
    )


#: the type of every task option (checked before any value is used): "pair" = 2 finite
#: numbers, "range" = 2 finite numbers low <= high, "numbers" = a non-empty list of finite
#: numbers, "number" = one finite number, "names" = a list of strings, "ranges" = a table
OPTION_KINDS = {
    "size": "pair",
    "start": "pair",
    "start_yaw_deg": "range",
    "goal_distance": "range",
    "goal_lateral": "range",
    "angles_deg": "numbers",
    "ramp_start": "number",
    "step_heights": "numbers",
    "step_x": "number",
    "soils": "names",
    "avoid_soils": "names",
    "avoid_radius": "number",
    "ranges": "table",
    "progress": "progress",
    "waypoints": "waypoints",
}
#: physical-sanity ranges of numeric task options (inclusive)
OPTION_BOUNDS = {
    "angles_deg": (-60.0, 60.0, "deg"),
    "start_yaw_deg": (-180.0, 180.0, "deg"),
    "step_heights": (-5.0, 5.0, "m"),
    "avoid_radius": (0.0, 100.0, "m"),
}


def _is_num(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def check_task_options(task: str, options: Mapping[str, Any]) -> None:
    """Types (then bounds) of task options; errors name the option, value and what is allowed."""
    for k, v in options.items():
        kind = OPTION_KINDS.get(k)
        where = f"task {task!r}: task_options.{k} = {v!r}"
        if kind in ("pair", "range"):
            if (
                isinstance(v, (str, bytes))
                or not isinstance(v, (list, tuple))
                or len(v) != 2
                or not all(_is_num(x) for x in v)
            ):
                raise ValueError(f"{where} must be a list of 2 finite numbers")
            if kind == "range" and v[0] > v[1]:
                raise ValueError(f"{where} must be [low, high] with low <= high")
        elif kind == "numbers":
            if isinstance(v, (str, bytes)) or not isinstance(v, (list, tuple)) or not v:
                raise ValueError(f"{where} must be a non-empty list of finite numbers (e.g. [5.0])")
            for x in v:
                if not _is_num(x):
                    raise ValueError(f"{where}: element {x!r} is not a finite number")
        elif kind == "number" and not _is_num(v):
            raise ValueError(f"{where} must be a finite number")
        elif kind == "names" and (
            isinstance(v, str) or not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v)
        ):
            raise ValueError(f"{where} must be a list of names (e.g. ['dry_sand'])")
        elif kind == "table" and not isinstance(v, Mapping):
            raise ValueError(f"{where} must be a table")
        elif kind == "progress" and v not in ("distance", "path"):
            raise ValueError(f"{where} is not allowed; allowed: 'distance', 'path'")
        b = OPTION_BOUNDS.get(k)
        if b is not None:
            vals = v if isinstance(v, (list, tuple)) else [v]
            for x in vals:
                if not b[0] <= x <= b[1]:
                    raise ValueError(
                        f"task {task!r}: task_options.{k} value {x!r} is outside the allowed range "
                        f"[{b[0]:g}, {b[1]:g}] {b[2]}"
                    )


class Task:
    """Base task: start pose and a goal straight ahead, drawn per episode."""

    key = "task"
    progress_mode = "distance"
    allowed_options: tuple[str, ...] = ("size", "start", "start_yaw_deg", "goal_distance", "goal_lateral")

    def __init__(self, options: Mapping[str, Any], terrain: Any = None):
        if not isinstance(options, Mapping):
            raise ValueError(f"task {self.key!r}: task_options = {options!r} must be a table (mapping)")
        check_task_options(self.key, options)
        unknown = set(options) - set(self.allowed_options) - {"progress"}
        if unknown:
            raise ValueError(
                f"task {self.key!r}: unknown option(s) {sorted(unknown)}; "
                f"allowed: {sorted(self.allowed_options)}"
            )
        self.options = dict(options)
        self.progress_mode = str(self.options.get("progress", self.progress_mode))
        if self.progress_mode not in ("distance", "path"):
            raise ValueError(
                f"task {self.key!r}: progress = {self.progress_mode!r}; allowed: 'distance', 'path'"
            )
        if terrain is None:
            self.terrains = list(self.build_terrains())
        else:
            ts = terrain if isinstance(terrain, (list, tuple)) else [terrain]
            self.terrains = [load_terrain(t) for t in ts]
        if not self.terrains:
            raise ValueError(f"task {self.key!r}: no terrain")

    # --- episode logic (per-row arrays, called by the core every step) ----------------------
    @property
    def max_waypoints(self) -> int:
        """The most waypoints an episode can have (sizes the core's waypoint arrays)."""
        return 1

    def progress(self, old, new, wp, seg0) -> np.ndarray:
        """(N,) m, the step's progress from ``old`` to ``new`` towards the current waypoint
        ``wp`` (segment from ``seg0``) in this task's ``progress_mode``."""
        if self.progress_mode == "distance":
            return progress_distance(old, new, wp)
        return progress_path(old, new, wp, seg0)

    def advance(self, ep, rows, xy, radius):
        """(index, segment_start, success) of ``rows`` of the episode state ``ep`` (an
        :class:`~.episode.EpisodeState`) at positions ``xy`` (N, 2) m: the waypoint advance of
        :func:`advance_waypoints` with goal radius ``radius`` m."""
        return advance_waypoints(
            ep.waypoints[rows], ep.n_waypoints[rows], ep.waypoint[rows], ep.segment_start[rows], xy, radius
        )

    def bind_soil(self, soil: Any) -> Soil | None:
        """The soil every episode starts from (None: the terrain's soil map), from the
        configured ``soil`` (a name, path, Soil or None). A task that draws its own soils
        (SoilRandomized) takes it as its base soils instead and returns None."""
        return resolve_soil(soil)

    # --- to override ---------------------------------------------------------------------
    def build_terrains(self) -> list[Terrain]:
        return [flat(size=tuple(self.options.get("size", (14.0, 6.0))), name="flat")]

    def draw_soil(
        self, rng: np.random.Generator, soil: Soil | None, options: Mapping[str, Any]
    ) -> Soil | None:
        if "soil" in options:
            return resolve_soil(options["soil"])
        return soil

    def draw_waypoints(self, rng: np.random.Generator, x0: float, y0: float) -> np.ndarray:
        d = rng.uniform(*_pair(self.options, "goal_distance"))
        lat = rng.uniform(*_pair(self.options, "goal_lateral"))
        return np.array([[x0 + d, y0 + lat]])

    # --- shared --------------------------------------------------------------------------
    def sample(
        self, rng: np.random.Generator, soil: Soil | None, options: Mapping[str, Any] | None
    ) -> Episode:
        """Draw an episode: terrain, start yaw, waypoints, then the soil (in that order)."""
        options = {} if options is None else options
        k = int(rng.integers(len(self.terrains))) if len(self.terrains) > 1 else 0
        self._k = k
        x0, y0 = (float(v) for v in self.options.get("start", (1.5, 0.0)))
        yaw = math.radians(rng.uniform(*_pair(self.options, "start_yaw_deg", "deg")))
        wps = self.draw_waypoints(rng, x0, y0)
        s = self.draw_soil(rng, soil, options)
        return Episode(k, s, (x0, y0, yaw), wps)

    def check_extent(self, rover: Any) -> None:
        """``ValueError`` unless the start leaves room for ``rover``'s footprint and every goal
        or waypoint the task can draw lies on each of its terrains."""
        pts = self.goal_extent()
        fl, fw = rover.footprint
        for t in self.terrains:
            x0, x1, y0, y1 = t.extent
            sx, sy = pts[0]
            if not (x0 + fl / 2 <= sx <= x1 - fl / 2 and y0 + fw / 2 <= sy <= y1 - fw / 2):
                raise ValueError(
                    f"task {self.key!r}: start ({sx:g}, {sy:g}) m leaves no room for rover "
                    f"{rover.name!r} ({fl:.3g} x {fw:.3g} m) on terrain {t.name!r} "
                    f"(x {x0:g}..{x1:g} m, y {y0:g}..{y1:g} m)"
                )
            for gx, gy in pts[1:]:
                if not (x0 <= gx <= x1 and y0 <= gy <= y1):
                    raise ValueError(
                        f"task {self.key!r}: a goal/waypoint can lie at ({gx:g}, {gy:g}) m, outside "
                        f"terrain {t.name!r} (x {x0:g}..{x1:g} m, y {y0:g}..{y1:g} m)"
                    )

    def goal_extent(self) -> np.ndarray:
        """(M, 2) m: corners of every point a start or goal can take (for validation/bounds)."""
        x0, y0 = (float(v) for v in self.options.get("start", (1.5, 0.0)))
        dlo, dhi = _pair(self.options, "goal_distance")
        llo, lhi = _pair(self.options, "goal_lateral")
        return np.array([[x0, y0]] + [[x0 + d, y0 + lat] for d in (dlo, dhi) for lat in (llo, lhi)])


    # --- the largest return without success (reward_threshold) ------------------------------
    @classmethod
    def progress_bound(cls, options: Mapping[str, Any], goal_radius: float, extents=None) -> float:
        """m: the most progress (the sum of the ``progress`` term) an episode of this task with
        ``options`` can collect WITHOUT succeeding, with waypoints reached within
        ``goal_radius`` [m]. ``extents``: the terrains' (x0, x1, y0, y1) [m] (only the
        ``"path"`` progress needs them; default: the generated terrains', x 0..size[0] and
        y -size[1]/2..size[1]/2).

        Derivation. ``"distance"`` progress telescopes: over an episode it sums to d0 - d_end
        (start and final distance to the goal). Without success the rover never ends a step
        within ``goal_radius`` r of the goal, so d_end >= r and the sum is at most
        max d0 - r, d0 the start-goal distance, largest at a corner of the goal draw box.
        ``"path"`` progress (CrossSlope) telescopes to a_end - |e_end| (advance along the
        start-goal line minus the final cross-track error; both 0 at the start); a_end is at
        most the farthest terrain point along the line (the rover that overshoots beside the
        goal disc keeps its along-track advance), so the sum is at most
        max(max d0 - r, a_max). Waypoints (Traverse, :meth:`Traverse.progress_bound`) add
        the legs. The other reward terms are never positive (penalties, and the terminal term
        is -1 or 0 without success), so with non-negative weights the return of an episode
        without success is at most ``progress weight x progress_bound``; a success adds the
        terminal weight.
        """
        opts = dict(options)
        x0, y0 = (float(v) for v in opts.get("start", (1.5, 0.0)))
        dlo, dhi = _pair(opts, "goal_distance")
        llo, lhi = _pair(opts, "goal_lateral")
        goals = [(d, lat) for d in (dlo, dhi) for lat in (llo, lhi)]
        d0 = max(math.hypot(d, lat) for d, lat in goals)
        bound = d0 - goal_radius
        if str(opts.get("progress", cls.progress_mode)) == "path":
            if extents is None:
                sx, sy = (float(v) for v in opts["size"])
                extents = [(0.0, sx, -sy / 2, sy / 2)]
            corners = [(cx, cy) for ex0, ex1, ey0, ey1 in extents for cx in (ex0, ex1) for cy in (ey0, ey1)]
            if llo == lhi == 0.0 and (dlo > 0 or dhi < 0):  # one fixed direction, +x or -x
                ux = 1.0 if dlo > 0 else -1.0
                a_max = max((cx - x0) * ux for cx, _ in corners)
            else:  # the direction varies with the draw: the farthest terrain corner bounds it
                a_max = max(math.hypot(cx - x0, cy - y0) for cx, cy in corners)
            bound = max(bound, a_max)
        return float(bound)


class FlatTraction(Task):
    """Drive a distance on flat loose soil with little slip and energy."""

    key = "flat_traction"


class SlopeClimb(Task):
    """Climb a slope (rising along +x) whose angle is drawn per episode from ``angles_deg``."""

    key = "slope_climb"
    allowed_options = Task.allowed_options + ("angles_deg", "ramp_start")

    def build_terrains(self):
        size = tuple(self.options.get("size", (14.0, 6.0)))
        x1 = float(self.options.get("ramp_start", 0.0))
        return [
            slope(float(a), start=x1, size=size, name=f"slope_{a:g}deg") for a in self.options["angles_deg"]
        ]


class CrossSlope(Task):
    """Hold a straight path along +x across a lateral slope (rising along +y)."""

    key = "cross_slope"
    progress_mode = "path"
    allowed_options = Task.allowed_options + ("angles_deg",)

    def build_terrains(self):
        size = tuple(self.options.get("size", (16.0, 8.0)))
        return [
            slope(float(a), direction_deg=90.0, size=size, name=f"cross_slope_{a:g}deg")
            for a in self.options["angles_deg"]
        ]


class ObstacleCrossing(Task):
    """Cross a straight step across the path (the paper's blocking scenario by default)."""

    key = "obstacle_crossing"
    allowed_options = Task.allowed_options + ("step_heights", "step_x")

    def build_terrains(self):
        size = tuple(self.options.get("size", (12.0, 6.0)))
        xs = float(self.options.get("step_x", 4.0))
        return [step(float(h), xs, size=size, name=f"step_{h:g}m") for h in self.options["step_heights"]]


class SoilRandomized(Task):
    """Flat drive on a soil drawn from ``soils`` and perturbed within ``ranges`` per episode.

    ``reset(options={"soil": name_or_Soil})`` pins that soil, unperturbed.
    """

    key = "soil_randomized"
    allowed_options = Task.allowed_options + ("soils", "ranges")

    def __init__(self, options, terrain=None):
        super().__init__(options, terrain)
        names = self.options.get("soils") or available_soils()
        self.base_soils = [resolve_soil(s) for s in names]
        self.ranges = dict(self.options.get("ranges", {}))
        validate_ranges(self.ranges)
        check_reachable(self.base_soils, self.ranges)

    def bind_soil(self, soil):
        """A configured ``soil`` (one, or a list) replaces the base soils (each episode still
        perturbs it within ``ranges``); the episodes then carry their own soil (None)."""
        if soil is None:
            return None
        self.set_base_soils(list(soil) if isinstance(soil, (list, tuple)) else [soil])
        return None

    def set_base_soils(self, soils: Sequence[Any]) -> None:
        self.base_soils = [resolve_soil(s) for s in soils]
        check_reachable(self.base_soils, self.ranges)

    def draw_soil(self, rng, soil, options):
        if "soil" in options:
            return resolve_soil(options["soil"])
        base = self.base_soils[int(rng.integers(len(self.base_soils)))]
        return randomize_soil(rng, base, self.ranges)


class Traverse(Task):
    """Reach waypoints in order on a shipped DEM with a mixed-soil map."""

    key = "traverse"
    allowed_options = ("start", "start_yaw_deg", "waypoints", "avoid_soils", "avoid_radius")
    max_tries = 200

    @property
    def max_waypoints(self):
        return len(self._boxes())

    def build_terrains(self):
        return [load_terrain("mixed_soil")]

    def _bad_labels(self, terrain: Terrain) -> set[int]:
        avoid = set(self.options.get("avoid_soils", ()))
        return {k for k, s in enumerate(terrain.soils) if s.name in avoid}

    def _ok(self, terrain: Terrain, x: float, y: float) -> bool:
        bad = self._bad_labels(terrain)
        if not bad:
            return True
        r = float(self.options.get("avoid_radius", 0.0))
        ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        px = np.concatenate([[x], x + r * np.cos(ang), x + 0.5 * r * np.cos(ang)])
        py = np.concatenate([[y], y + r * np.sin(ang), y + 0.5 * r * np.sin(ang)])
        return not np.isin(terrain.soil_label(px, py), list(bad)).any()

    def _boxes(self):
        return self._boxes_of(self.options)

    @staticmethod
    def _boxes_of(options):
        boxes = []
        for k, w in enumerate(options["waypoints"]):
            try:
                (xa, xb), (ya, yb) = w
            except (TypeError, ValueError):
                raise ValueError(
                    f"task option waypoints[{k}] = {w!r} must be [[x_lo, x_hi], [y_lo, y_hi]] (m)"
                ) from None
            boxes.append((float(xa), float(xb), float(ya), float(yb)))
        if not boxes:
            raise ValueError("task option waypoints is empty")
        return boxes

    def draw_waypoints(self, rng, x0, y0):
        t = self.terrains[self._k]
        out = []
        for xa, xb, ya, yb in self._boxes():
            for _ in range(self.max_tries):  # rejection sampling: deterministic given rng
                x, y = rng.uniform(xa, xb), rng.uniform(ya, yb)
                if self._ok(t, x, y):
                    break
            out.append([x, y])
        return np.array(out)

    @classmethod
    def progress_bound(cls, options, goal_radius, extents=None):
        """m: the most progress without success (see :meth:`Task.progress_bound`) over the
        waypoints: leg k's progress telescopes to its start distance minus its end distance;
        a leg after the first starts within r = ``goal_radius`` of the previous waypoint
        (adding at most r to the leg's length L_k, the largest distance between the two
        draw boxes) and a reached leg ends at >= 0, the unfinished last one at >= r. The most
        is with every leg but the last reached: max sum_k L_k + (K - 1) r - r, the maximum over
        the draws of the path length start -> waypoints. The path length is convex in the
        waypoints (a sum of norms of affine maps), so its maximum over the product of the draw
        boxes lies at a vertex: one corner per box, 4^K combinations."""
        import itertools

        x0, y0 = (float(v) for v in options.get("start", (1.5, 0.0)))
        boxes = cls._boxes_of(options)
        corners = [[(x, y) for x in (xa, xb) for y in (ya, yb)] for xa, xb, ya, yb in boxes]
        best = 0.0
        for path in itertools.product(*corners):
            pts = [(x0, y0), *path]
            best = max(best, sum(math.dist(p, q) for p, q in itertools.pairwise(pts)))
        return float(best + (len(boxes) - 2) * goal_radius)

    def goal_extent(self):
        x0, y0 = (float(v) for v in self.options.get("start", (1.5, 0.0)))
        pts = [[x0, y0]]
        for xa, xb, ya, yb in self._boxes():
            pts += [[x, y] for x in (xa, xb) for y in (ya, yb)]
        return np.array(pts)


TASKS: dict[str, type[Task]] = {
    t.key: t for t in (FlatTraction, SlopeClimb, CrossSlope, ObstacleCrossing, SoilRandomized, Traverse)
}


def make_task(key: str, options: Mapping[str, Any], terrain: Any = None) -> Task:
    if key not in TASKS:
        raise ValueError(f"unknown task {key!r}; available tasks: {', '.join(TASKS)}")
    return TASKS[key](options, terrain)
