"""The task-agnostic batched core shared by the single env (N = 1) and the vector env.

:class:`RoverSlipCore` composes a rover, terrains, soils and a task (panda-gym / HighwayEnv
style) over ONE :class:`~rover_slip_env.physics.RoverSim` with N rovers. It maps actions to
wheel rates, steps the sim, and computes observations, reward terms, termination and infos
for any subset of rows. Nothing here copies physics: every force, slip, sinkage and velocity
comes from the stepper.

Per row it keeps the episode state: pose (``RoverState``), step count, stall timer,
waypoints, odometry estimate, and the last diagnostics (for observations and rendering).
Randomness only comes from the generator passed for each row (the env's ``np_random``), so
row i of a vector env and a single env seeded alike produce identical episodes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from ..physics import SLIDE_SPEED, Rover, RoverSim, RoverState, load_rover
from ..physics.kinematics import BRAKE_FLOOR
from ..physics.stepper import MODELS, SINKAGE_VALIDITY, check_sim_options, scatter_rows, take_rows
from .config import ENV_KEYS, REWARD_TERMS, load_env_config, merge
from .observations import Bounds, bounds_arrays, groups, layout
from .tasks import Episode, SoilRandomized, Task, make_task, resolve_soil

__all__ = ["DEFAULT", "RoverSlipCore", "RenderData"]


class _Default:
    def __repr__(self):
        return "DEFAULT"

    def __reduce__(self):
        return "DEFAULT"


#: Sentinel "not given" (``soil=None`` means the terrain's soil map, so None cannot be it).
DEFAULT = _Default()

ACTION_MODES = ("wheels", "skid")
#: an action component beyond [-1 - tol, 1 + tol] counts as clipped (float32 round-off does not)
ACTION_CLIP_TOL = 1e-6
LEFT, RIGHT = [0, 2, 4], [1, 3, 5]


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


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


class RoverSlipCore:
    """Batched env logic over one RoverSim of ``n`` rovers; see the module docstring.

    Keywords are those of :class:`~rover_slip_env.envs.base.RoverSlipEnv` (defaults from
    ``configs/envs/common.toml`` and ``configs/envs/<task>.toml``).
    """

    def __init__(
        self,
        n: int,
        task: str = "flat_traction",
        *,
        rover: str | Rover | None = None,
        soil: Any = DEFAULT,
        terrain: Any = None,
        dt: float | None = None,
        g: float | None = None,
        action_mode: str | None = None,
        obs_mode: str | None = None,
        reward_weights: Mapping[str, float] | None = None,
        max_episode_steps: int | None = None,
        immobilised_time: float | None = None,
        task_options: Mapping[str, Any] | None = None,
        config: Mapping[str, Any] | None = None,
        sim_options: Mapping[str, Any] | None = None,
        model: str | None = None,
    ):
        for kw_name, kw_val in (
            ("config", config),
            ("reward_weights", reward_weights),
            ("task_options", task_options),
            ("sim_options", sim_options),
        ):
            if kw_val is not None and not isinstance(kw_val, Mapping):
                raise ValueError(f"{kw_name} = {kw_val!r} must be a table (mapping) or None")
        cfg = load_env_config(task)
        env_cfg = dict(cfg.get("env", {}))
        for k, v in (config or {}).items():
            if k not in ENV_KEYS:
                raise ValueError(f"config: unknown key {k!r}; allowed: {sorted(ENV_KEYS)}")
            env_cfg[k] = v
        given = dict(
            rover=rover,
            terrain=terrain,
            dt=dt,
            g=g,
            action_mode=action_mode,
            obs_mode=obs_mode,
            max_episode_steps=max_episode_steps,
            immobilised_time=immobilised_time,
            model=model,
        )
        for k, v in given.items():
            if v is not None:
                env_cfg[k] = v
        if soil is not DEFAULT:
            env_cfg["soil"] = soil
        weights = dict(cfg.get("reward", {}))
        for k, v in (reward_weights or {}).items():
            if k not in REWARD_TERMS:
                raise ValueError(f"reward_weights: unknown term {k!r}; allowed: {list(REWARD_TERMS)}")
            weights[k] = v
        for k in REWARD_TERMS:
            w = weights.get(k, 0.0)
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w):
                raise ValueError(f"reward weight {k!r} = {w!r} must be a finite number")
            weights[k] = float(w)
        self.n = int(n)
        if self.n < 1:
            raise ValueError(f"num_envs = {n!r} must be >= 1")
        self.task_key = task
        self.config = env_cfg
        self.weights = {k: weights[k] for k in REWARD_TERMS}

        # --- settings ---------------------------------------------------------------------
        def num(key, lo=0.0, strict=True):
            v = env_cfg[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{key} = {v!r} must be a finite number")
            if (v <= lo) if strict else (v < lo):
                raise ValueError(f"{key} = {v!r} must be {'>' if strict else '>='} {lo}")
            return float(v)

        self.dt = num("dt")
        self.immobilised_time = num("immobilised_time")
        self.imm_frac = num("immobilised_speed_fraction", strict=False)
        self.imm_cmd = num("immobilised_min_command", strict=False)
        self.tip_roll = math.radians(num("tip_roll_deg"))
        self.tip_pitch = math.radians(num("tip_pitch_deg"))
        self.goal_radius = num("goal_radius")
        self.vo_std = num("vo_noise_std", strict=False)
        self.vo_rel = num("vo_noise_rel", strict=False)
        self.vo_yaw_std = num("vo_yaw_rate_noise_std", strict=False)
        self.history = int(env_cfg.get("history", 2000))
        mes = env_cfg.get("max_episode_steps")
        if mes is not None and (isinstance(mes, bool) or not isinstance(mes, int) or mes < 1):
            raise ValueError(f"max_episode_steps = {mes!r} must be an int >= 1 or None")
        self.max_episode_steps = mes
        # steps after which the core itself truncates (the vector env); the single env leaves
        # that to gymnasium's TimeLimit (registration or make(max_episode_steps=...))
        self.time_limit = mes
        self.action_mode = env_cfg.get("action_mode", "wheels")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(
                f"action_mode = {self.action_mode!r} is not allowed; allowed: {list(ACTION_MODES)}"
            )
        self.obs_mode = env_cfg.get("obs_mode", "state")
        layout(self.obs_mode)  # validates
        self.model = env_cfg.get("model", "edres")
        if self.model not in MODELS:
            raise ValueError(f"model = {self.model!r} is not a rover model; allowed: {list(MODELS)}")
        # the coupled model's sensors include the wheel torques (motor current sensing)
        self.torque_sensing = self.model == "coupled"
        g_fixed = env_cfg.get("g")
        if g_fixed is not None:
            g_fixed = num("g")
        self.g_fixed = g_fixed

        # --- rover, task, soils, sim ------------------------------------------------------
        self.rover = load_rover(env_cfg.get("rover", "iares"))
        topts = merge(cfg.get("task", {}), dict(task_options or {}))
        self.task: Task = make_task(task, topts, env_cfg.get("terrain"))
        self.soil = resolve_soil(env_cfg.get("soil"))
        if isinstance(self.task, SoilRandomized) and soil is not DEFAULT and soil is not None:
            self.task.set_base_soils(soil if isinstance(soil, (list, tuple)) else [soil])
            self.soil = None
        self.terrains = self.task.terrains
        self._validate_extent()
        self._sim_options = {**dict(sim_options or {}), "model": self.model}
        check_sim_options(self._sim_options)
        self.sim = RoverSim([self.rover] * self.n, self.terrains, **self._sim_options)
        self.R = self.rover.wheel_radius
        self.w_max = self.rover.max_wheel_rate
        hub = np.asarray(self.rover.hub_xy)
        self.track = float(np.ptp(hub[:, 1]))
        self.v_cmd_max = self.rover.max_rim_speed
        self.yaw_cmd_max = 2.0 * self.v_cmd_max / self.track

        # --- spaces -----------------------------------------------------------------------
        v_hub = self.v_cmd_max / BRAKE_FLOOR + float(getattr(self.sim, "slide_speed", SLIDE_SPEED))
        v_max = 3.0 * v_hub
        diag = max(math.hypot(*t.size) for t in self.terrains)
        d_max = diag + self.rover.footprint[0] + v_max * self.dt
        steps = self.max_episode_steps if self.max_episode_steps is not None else 10**6
        self.bounds = Bounds(
            v_max=v_max,
            r_max=3.0 * v_hub / (self.track / 2),
            d_max=d_max,
            d_odo=d_max + self.v_cmd_max * self.dt * steps,
            z_max=2.0 * self.R,
        )
        self.obs_low, self.obs_high = bounds_arrays(self.obs_mode, self.bounds, self.torque_sensing)
        self.obs_groups = groups(self.obs_mode, self.torque_sensing)
        if self.obs_mode == "dict":
            self.single_observation_space = spaces.Dict(
                {
                    k: spaces.Box(self.obs_low[s], self.obs_high[s], dtype=np.float32)
                    for k, s in self.obs_groups.items()
                }
            )
        else:
            self.single_observation_space = spaces.Box(self.obs_low, self.obs_high, dtype=np.float32)
        adim = 6 if self.action_mode == "wheels" else 2
        self.single_action_space = spaces.Box(-1.0, 1.0, (adim,), dtype=np.float32)

        # --- per-row episode state --------------------------------------------------------
        N = self.n
        self.state = self.sim.initial_state()
        self.steps = np.zeros(N, dtype=np.int64)
        self.stall = np.zeros(N)
        self.kmax = 1
        self.waypoints = np.zeros((N, 1, 2))
        self.n_wp = np.ones(N, dtype=np.int64)
        self.wp_idx = np.zeros(N, dtype=np.int64)
        self.seg_start = np.zeros((N, 2))
        self.odo = np.zeros((N, 2))
        self.rates = np.zeros((N, 6))
        self.v_body = np.zeros((N, 3))
        self.slip = np.zeros((N, 6))
        self.lat_slip = np.zeros((N, 6))
        self.sinkage = np.zeros((N, 6))
        self.Fn = np.zeros((N, 6))
        self.forces = np.zeros((N, 6, 3))
        self.loaded = np.zeros((N, 6), dtype=bool)
        self.torque = np.zeros((N, 6))
        self.placement = self.sim.place(self.state)
        self.soil_names = [""] * N
        self.traj: list[list[np.ndarray]] = [[] for _ in range(N)]
        self.started = np.zeros(N, dtype=bool)
        self.action_clipped = np.zeros(N, dtype=np.int64)
        self._clip_warned = False
        self.validity_warned = np.zeros(N, dtype=bool)  # one warning per episode and row

    # --- pickling -----------------------------------------------------------------------
    # RoverSim holds SoilBatch objects, which do not unpickle (immutable __slots__ class), so
    # the sim is rebuilt from its inputs and its per-rover settings restored.
    def __getstate__(self):
        d = self.__dict__.copy()
        sim = d.pop("sim")
        d["_sim_state"] = dict(
            terrain_index=sim.terrain_index.copy(),
            g=sim.g.copy(),
            soils=[s if o else None for s, o in zip(sim._override_soils, sim._override, strict=True)],
        )
        return d

    def __setstate__(self, d):
        st = d.pop("_sim_state")
        self.__dict__.update(d)
        self.sim = RoverSim(
            [self.rover] * self.n,
            self.terrains,
            terrain_index=st["terrain_index"],
            soils=st["soils"],
            g=st["g"],
            **self._sim_options,
        )

    # ------------------------------------------------------------------------------------
    def _validate_extent(self):
        pts = self.task.goal_extent()
        fl, fw = self.rover.footprint
        for t in self.terrains:
            x0, x1, y0, y1 = t.extent
            sx, sy = pts[0]
            if not (x0 + fl / 2 <= sx <= x1 - fl / 2 and y0 + fw / 2 <= sy <= y1 - fw / 2):
                raise ValueError(
                    f"task {self.task_key!r}: start ({sx:g}, {sy:g}) m leaves no room for rover "
                    f"{self.rover.name!r} ({fl:.3g} x {fw:.3g} m) on terrain {t.name!r} "
                    f"(x {x0:g}..{x1:g} m, y {y0:g}..{y1:g} m)"
                )
            for gx, gy in pts[1:]:
                if not (x0 <= gx <= x1 and y0 <= gy <= y1):
                    raise ValueError(
                        f"task {self.task_key!r}: a goal/waypoint can lie at ({gx:g}, {gy:g}) m, outside "
                        f"terrain {t.name!r} (x {x0:g}..{x1:g} m, y {y0:g}..{y1:g} m)"
                    )

    # --- actions -------------------------------------------------------------------------
    def wheel_rates(self, actions) -> np.ndarray:
        """(N, A) actions in [-1, 1] -> (N, 6) wheel rates [rad/s]. NaN/inf raise ValueError;
        finite values outside [-1, 1] are clipped to the Box's bounds and counted: the number
        of clipped components of each row is ``self.action_clipped`` (the step's
        ``info["action_clipped"]``), and the first clipping warns once (gymnasium's logger)."""
        raw = np.asarray(actions)
        if raw.dtype.kind not in "iuf":
            raise ValueError(
                f"action of dtype {raw.dtype} ({raw.dtype.kind!r}): actions must be real numbers in [-1, 1] "
                f"({self.action_mode} mode); complex, string, boolean and object arrays are refused"
            )
        a = raw.astype(float)
        adim = self.single_action_space.shape[0]
        if a.shape != (self.n, adim):
            raise ValueError(
                f"action must have shape {(adim,) if self.n == 1 else (self.n, adim)}, "
                f"got {np.shape(actions)}"
            )
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))[0]
            where = f"[{bad[1]}]" if self.n == 1 else f"[{bad[0]}, {bad[1]}]"
            raise ValueError(
                f"action{where} = {float(a[tuple(bad)])!r}: actions must be finite numbers in [-1, 1] "
                f"({self.action_mode} mode)"
            )
        self.action_clipped = np.sum(np.abs(a) > 1.0 + ACTION_CLIP_TOL, axis=1)
        if self.action_clipped.any() and not self._clip_warned:
            self._clip_warned = True
            from gymnasium import logger

            logger.warn(
                f"action outside the action space [-1, 1] ({self.action_mode} mode): clipped; "
                'info["action_clipped"] counts the clipped components of every step (warned once)'
            )
        a = np.clip(a, -1.0, 1.0)
        if self.action_mode == "wheels":
            return a * self.w_max
        v = a[:, 0] * self.v_cmd_max
        yr = a[:, 1] * self.yaw_cmd_max
        om = np.empty((self.n, 6))
        om[:, LEFT] = ((v - yr * self.track / 2) / self.R)[:, None]
        om[:, RIGHT] = ((v + yr * self.track / 2) / self.R)[:, None]
        peak = np.max(np.abs(om), axis=1, keepdims=True)
        return om * np.where(peak > self.w_max, self.w_max / np.maximum(peak, 1e-300), 1.0)

    # --- reset ---------------------------------------------------------------------------
    def reset_rows(self, rows: Sequence[int], rngs: Sequence[np.random.Generator], options=None):
        """Start new episodes on ``rows`` drawing from ``rngs`` (one per row)."""
        rows = np.asarray(rows, dtype=np.int64)
        self.validity_warned[rows] = False
        options = dict(options or {})
        eps: list[Episode] = [self.task.sample(rng, self.soil, options) for rng in rngs]
        kmax = max(max(len(e.waypoints) for e in eps), self.kmax)
        if kmax > self.kmax:
            wp = np.zeros((self.n, kmax, 2))
            wp[:, : self.kmax] = self.waypoints
            self.waypoints, self.kmax = wp, kmax
        self.sim.set_terrain_index(rows, [e.terrain_index for e in eps])
        self.sim.set_soils([e.soil for e in eps], rows)
        pose = self.state.pose.copy()
        time = self.state.time.copy()
        for r, e in zip(rows, eps, strict=True):
            pose[r] = e.start
            time[r] = 0.0
            k = len(e.waypoints)
            self.waypoints[r] = 0.0
            self.waypoints[r, :k] = e.waypoints
            self.n_wp[r] = k
            terrain = self.terrains[e.terrain_index]
            soil_g = e.soil.g if e.soil is not None else terrain.soils[0].g
            self.sim.set_gravity(soil_g if self.g_fixed is None else self.g_fixed, r)
            names = (e.soil.name,) if e.soil is not None else tuple(s.name for s in terrain.soils)
            self.soil_names[r] = "+".join(names)
        dig = None if self.state.dig_in is None else self.state.dig_in.copy()
        if dig is not None:
            dig[rows] = 0.0  # a new episode starts at static sinkage
        self.state = RoverState(pose, time, dig)
        self.steps[rows] = 0
        self.stall[rows] = 0.0
        self.wp_idx[rows] = 0
        self.seg_start[rows] = pose[rows, :2]
        self.odo[rows] = pose[rows, :2]
        self.rates[rows] = 0.0
        self.v_body[rows] = 0.0
        # the rover standing still: placement, statics and wheel-soil response at zero rates
        sub = self.state[rows]
        ev = self.sim.evaluate(sub, np.zeros((len(rows), 6)), rows)
        pl, cf, wr = ev.placement, ev.contacts, ev.wheels
        self._store(rows, pl, cf.forces, cf.loaded, wr.slip, wr.lateral_slip, wr.sinkage)
        self.torque[rows] = ev.drive.torque
        for j, r in enumerate(rows):
            self.traj[r] = [pl.origin[j].copy()]
        self.started[rows] = True
        obs, clipped = self.observe(rows, rngs)
        infos = [self._info(r, j, clipped[j], None) for j, r in enumerate(rows)]
        return obs, infos

    def _store(self, rows, pl, forces, loaded, slip, lat, sink):
        self.slip[rows] = slip
        self.lat_slip[rows] = lat
        self.sinkage[rows] = np.where(loaded, sink, 0.0)
        self.Fn[rows] = np.where(loaded, forces[..., 0], 0.0)
        self.forces[rows] = np.where(loaded[..., None], forces, 0.0)
        self.loaded[rows] = loaded
        self.placement = scatter_rows(self.placement, pl, rows)

    # --- step ----------------------------------------------------------------------------
    def step_rows(self, actions, rngs: Sequence[np.random.Generator], active: np.ndarray | None = None):
        """Step the sim (all N rovers; rows not ``active`` get zero rates and are not reported).

        ``rngs``: one generator per row (all N; the sensors mode draws its noise from them).
        Returns (rows, obs, rewards, terminated, truncated, infos) for the active rows.
        """
        om = self.wheel_rates(actions)
        N = self.n
        active = np.ones(N, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if not self.started[active].all():
            raise RuntimeError("step() called before reset()")
        om = np.where(active[:, None], om, 0.0)
        rows = np.flatnonzero(active)
        old_xy = self.state.pose[:, :2].copy()
        new, info = self.sim.step(self.state, om, self.dt)
        self.state = RoverState.where(active, new, self.state)
        pl = info.placement
        pl_rows = take_rows(pl, rows)
        self._store(
            rows,
            pl_rows,
            np.stack([info.Fn, info.Ft, info.Fl], -1)[rows],
            info.loaded[rows],
            info.slip[rows],
            info.lateral_slip[rows],
            info.sinkage[rows],
        )
        self.rates[rows] = om[rows]
        self.torque[rows] = info.torque[rows]
        # velocities: twist at G (world) -> reference point B, body frame
        rot = pl.rotation[rows]
        V, Om = info.twist[rows, :3], info.twist[rows, 3:]
        vB = V + np.cross(Om, pl.origin[rows] - pl.com[rows])
        self.v_body[rows, :2] = np.einsum("nji,nj->ni", rot, vB)[:, :2]
        self.v_body[rows, 2] = np.einsum("nji,nj->ni", rot, Om)[:, 2]
        # immobilisation: commanding motion but the rigid-body hub speeds stay ~0
        r_hub = pl.hubs[rows] - pl.com[rows][:, None]
        v_fit = V[:, None] + np.cross(Om[:, None], r_hub)
        hub_speed = np.mean(np.linalg.norm(v_fit, axis=-1), axis=-1)
        rim = np.mean(np.abs(om[rows]), axis=-1) * self.R
        commanding = np.mean(np.abs(om[rows]), axis=-1) >= self.imm_cmd * self.w_max
        still = hub_speed < self.imm_frac * rim
        self.stall[rows] = np.where(commanding & still, self.stall[rows] + self.dt, 0.0)
        blocked = self.stall[rows] >= self.immobilised_time - 1e-9
        # progress towards the current waypoint, waypoint switching
        new_xy = self.state.pose[rows, :2]
        wp = self.waypoints[rows, self.wp_idx[rows]]
        prog = self._progress(old_xy[rows], new_xy, wp, self.seg_start[rows])
        dist = np.linalg.norm(wp - new_xy, axis=-1)
        reached = dist < self.goal_radius
        success = np.zeros(len(rows), dtype=bool)
        for j, r in enumerate(rows):
            if reached[j]:
                self.wp_idx[r] += 1
                if self.wp_idx[r] >= self.n_wp[r]:
                    self.wp_idx[r] = self.n_wp[r] - 1
                    success[j] = True
                else:
                    self.seg_start[r] = self.waypoints[r, self.wp_idx[r] - 1]
        # odometry: wheel rates along the IMU heading (projected with the IMU pitch)
        yaw = self.state.pose[rows, 2]
        pitch = pl.pitch[rows]
        v_odo = self.R * np.mean(om[rows], axis=-1) * np.cos(pitch)
        self.odo[rows] += (v_odo * self.dt)[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], -1)
        # failure modes
        roll = pl.roll[rows]
        # tip-over: attitude beyond the limits, or fewer than 3 wheels within reach of the
        # ground. (RoverSim's stable=False with >= 3 wheels in reach means "no static
        # equilibrium": the rover stalls, which the immobilisation rule catches as blocked.)
        in_reach = pl.in_reach[rows].sum(-1)
        tipped = (np.abs(roll) > self.tip_roll) | (np.abs(pitch) > self.tip_pitch) | (in_reach < 3)
        out = ~pl.inside[rows]
        terminated = success | tipped | out | blocked
        failure = ~success & (tipped | out | blocked)
        self.steps[rows] += 1
        truncated = (
            np.zeros(len(rows), dtype=bool)
            if self.time_limit is None
            else self.steps[rows] >= self.time_limit
        )
        # reward terms (weighted)
        loaded = info.loaded[rows]
        nl = np.maximum(loaded.sum(-1), 1)
        if self.model == "coupled":
            # the work the motors deliver, sum |tau_i omega_i| dt (no regeneration), at the
            # actual wheel rates (slower than commanded where a motor limit binds)
            energy = np.sum(np.abs(info.motor_power[rows]), axis=-1) * self.dt  # J
        else:
            Fts = np.where(loaded, info.Ft[rows] + info.R_r[rows] * np.sign(om[rows]), 0.0)
            energy = np.sum(np.abs(Fts * self.R * om[rows]), axis=-1) * self.dt  # J
        weight = self.rover.mass * self.sim.g[rows]
        mean_slip = np.sum(np.abs(info.slip[rows]) * loaded, -1) / nl
        mean_sink = np.sum(info.sinkage[rows] * loaded, -1) / nl
        raw = {
            "progress": prog,
            "energy": -energy / weight,
            "slip": -mean_slip * self.dt,
            "sinkage": -mean_sink / self.R * self.dt,
            "terminal": success.astype(float) - failure.astype(float),
        }
        w = self.weights
        terms = {k: w[k] * raw[k] for k in REWARD_TERMS}
        rewards = np.zeros(len(rows))
        for k in REWARD_TERMS:
            rewards = rewards + terms[k]
        for r in rows:
            tr = self.traj[r]
            tr.append(pl.origin[r].copy())
            if len(tr) > self.history:
                del tr[0]
        obs, clipped = self.observe(rows, [rngs[r] for r in rows])
        infos = []
        for j, r in enumerate(rows):
            extra = dict(
                terms={k: float(terms[k][j]) for k in REWARD_TERMS},
                success=bool(success[j]),
                blocked=bool(blocked[j]),
                tipped=bool(tipped[j]),
                out=bool(out[j]),
                energy=float(energy[j]),
                progress=float(prog[j]),
                mean_slip=float(mean_slip[j]),
            )
            infos.append(self._info(r, j, clipped[j], extra))
        return rows, obs, rewards, terminated, truncated, infos

    def _progress(self, old, new, wp, seg0):
        if self.task.progress_mode == "distance":
            return np.linalg.norm(wp - old, axis=-1) - np.linalg.norm(wp - new, axis=-1)
        d = wp - seg0
        u = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
        along = np.sum((new - old) * u, -1)
        cross_old = np.abs(u[:, 0] * (old[:, 1] - seg0[:, 1]) - u[:, 1] * (old[:, 0] - seg0[:, 0]))
        cross_new = np.abs(u[:, 0] * (new[:, 1] - seg0[:, 1]) - u[:, 1] * (new[:, 0] - seg0[:, 0]))
        return along - (cross_new - cross_old)

    # --- observations --------------------------------------------------------------------
    def observe(self, rows, rngs):
        """Observations of ``rows`` (float32, fresh) and whether any value was clipped."""
        rows = np.asarray(rows, dtype=np.int64)
        pl = self.placement
        roll, pitch = pl.roll[rows], pl.pitch[rows]
        pose = self.state.pose[rows]
        yaw = pose[:, 2]
        wp = self.waypoints[rows, self.wp_idx[rows]]
        if self.obs_mode in ("state", "dict"):
            rel = wp - pose[:, :2]
            Fref = self.rover.mass * self.sim.g[rows] / 6.0
            parts = [
                roll[:, None],
                pitch[:, None],
                np.sin(yaw)[:, None],
                np.cos(yaw)[:, None],
                self.v_body[rows],
                np.linalg.norm(rel, axis=-1)[:, None],
                _wrap(np.arctan2(rel[:, 1], rel[:, 0]) - yaw)[:, None],
                self.rates[rows] / self.w_max,
                self.slip[rows],
                self.lat_slip[rows],
                self.sinkage[rows],
                self.Fn[rows] / Fref[:, None],
            ]
        else:
            v = self.v_body[rows]
            noise = np.stack([rng.standard_normal(3) for rng in rngs])
            sd = np.empty_like(v)
            sd[:, :2] = self.vo_std + self.vo_rel * np.abs(v[:, :2])
            sd[:, 2] = self.vo_yaw_std
            rel = wp - self.odo[rows]
            parts = [
                roll[:, None],
                pitch[:, None],
                np.sin(yaw)[:, None],
                np.cos(yaw)[:, None],
                self.rates[rows] / self.w_max,
                v + sd * noise,
                np.linalg.norm(rel, axis=-1)[:, None],
                _wrap(np.arctan2(rel[:, 1], rel[:, 0]) - yaw)[:, None],
            ]
            if self.torque_sensing:
                tref = self.R * self.rover.mass * self.sim.g[rows] / 6.0
                parts.append(self.torque[rows] / tref[:, None])
        x = np.concatenate(parts, axis=-1).astype(np.float32)
        clipped = np.any((x < self.obs_low) | (x > self.obs_high), axis=-1)
        x = np.clip(x, self.obs_low, self.obs_high)
        if self.obs_mode == "dict":
            return {k: x[:, s].copy() for k, s in self.obs_groups.items()}, clipped
        return x, clipped

    # --- info ----------------------------------------------------------------------------
    def _info(self, r, j, clipped, extra) -> dict[str, Any]:
        wp = self.waypoints[r, self.wp_idx[r]]
        xy = self.state.pose[r, :2]
        loaded = self.loaded[r]
        zero = {k: 0.0 for k in REWARD_TERMS}
        e = extra or {}
        invalid = loaded & (self.sinkage[r] > SINKAGE_VALIDITY * self.R)
        if invalid.any() and not self.validity_warned[r]:
            import warnings

            self.validity_warned[r] = True
            z = float(np.max(self.sinkage[r]))
            warnings.warn(
                f"{self.rover.name} on {self.soil_names[r]}: wheel sinkage {z:.3g} m "
                f"= {z / self.R:.2f} R exceeds {SINKAGE_VALIDITY:g} R, the limit of "
                "the contact model's validity (info['wheel_invalid']); results of this episode are "
                "outside the model (warned once per episode)",
                RuntimeWarning,
                stacklevel=2,
            )
        return {
            "reward_terms": e.get("terms", zero),
            "is_success": e.get("success", False),
            "blocked": e.get("blocked", False),
            "tipped": e.get("tipped", False),
            "out_of_map": e.get("out", False),
            "distance_to_goal": float(np.linalg.norm(wp - xy)),
            "waypoint": int(self.wp_idx[r]),
            "progress": e.get("progress", 0.0),
            "energy": e.get("energy", 0.0),
            "mean_slip": e.get("mean_slip", 0.0),
            "max_sinkage": float(np.max(np.where(loaded, self.sinkage[r], 0.0))),
            "stall_time": float(self.stall[r]),
            "pose": self.state.pose[r].copy(),
            "sim_time": float(self.state.time[r]),
            "soil": self.soil_names[r],
            "terrain": self.terrains[int(self.sim.terrain_index[r])].name,
            "g": float(self.sim.g[r]),
            "obs_clipped": bool(clipped),
            "action_clipped": int(self.action_clipped[r]) if extra is not None else 0,
            "wheel_invalid": invalid.copy(),
        }

    # --- rendering -----------------------------------------------------------------------
    def render_data(self, r: int) -> RenderData:
        pl = self.placement
        t = self.terrains[int(self.sim.terrain_index[r])]
        env_name = self.task_key
        return RenderData(
            terrain=t,
            pose=self.state.pose[r].copy(),
            trajectory=np.array(self.traj[r]) if self.traj[r] else np.zeros((0, 3)),
            hubs=pl.hubs[r].copy(),
            contacts=pl.contacts[r].copy(),
            frames=pl.frames[r].copy(),
            origin=pl.origin[r].copy(),
            rotation=pl.rotation[r].copy(),
            forces=self.forces[r].copy(),
            slip=self.slip[r].copy(),
            lateral_slip=self.lat_slip[r].copy(),
            sinkage=self.sinkage[r].copy(),
            loaded=self.loaded[r].copy(),
            waypoints=self.waypoints[r, : self.n_wp[r]].copy(),
            waypoint_index=int(self.wp_idx[r]),
            wheel_radius=self.R,
            weight=float(self.rover.mass * self.sim.g[r]),
            time=float(self.state.time[r]),
            soil_names=tuple(self.soil_names[r].split("+")),
            title=f"{env_name}  {self.rover.name} on {self.soil_names[r]}  terrain {t.name}",
        )
