"""The task-agnostic batched core shared by the single env (N = 1) and the vector env.

:class:`RoverSlipCore` composes a rover, terrains, soils and a task (panda-gym / HighwayEnv
style) over ONE :class:`~rover_slip_env.physics.RoverSim` with N rovers. A step maps actions
to wheel rates (:mod:`.actions`), steps the sim, then calls the named pieces: the physics'
immobilisation rule (:func:`~rover_slip_env.physics.motion.immobilised`), the task's progress
and waypoint advance (:class:`~.tasks.Task`), the failure flags, termination and reward terms
(:mod:`.rewards`) and the observation layouts (:mod:`.observations`). Nothing here copies
physics: every force, slip, sinkage and velocity comes from the stepper.

Per row it keeps the episode state in one :class:`~.episode.EpisodeState` (``core.episode``,
read-only) and the pose in the stepper's ``RoverState`` (``core.state``). Randomness only
comes from the generator passed for each row (the env's ``np_random``), so row i of a vector
env and a single env seeded alike produce identical episodes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from ..physics import SLIDE_SPEED, Rover, RoverSim, RoverState, load_rover
from ..physics.motion import immobilised, max_hub_speed
from ..physics.stepper import MODELS, check_sim_options, take_rows
from . import observations as O
from . import rewards as rw
from .actions import ACTION_CLIP_TOL, ACTION_MODES, check_actions, skid_wheel_rates
from .config import ENV_KEYS, REWARD_TERMS, load_env_config, merge
from .episode import EpisodeState
from .infos import row_info
from .observations import Bounds, bounds_arrays, groups, layout
from .render_data import RenderData, render_data
from .tasks import Episode, Task, make_task

__all__ = ["DEFAULT", "RoverSlipCore", "RenderData"]


class _Default:
    def __repr__(self):
        return "DEFAULT"

    def __reduce__(self):
        return "DEFAULT"


#: Sentinel "not given" (``soil=None`` means the terrain's soil map, so None cannot be it).
DEFAULT = _Default()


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
        self.soil = self.task.bind_soil(env_cfg.get("soil"))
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
        v_hub = max_hub_speed(self.R, self.w_max, float(getattr(self.sim, "slide_speed", SLIDE_SPEED)))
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

        # --- per-row episode state (one dataclass, read-only outside: core.episode) ------------
        self.state = self.sim.initial_state()
        self._ep = EpisodeState.zeros(self.n, self.task.max_waypoints, self.sim.place(self.state))
        self.trajectory: list[list[np.ndarray]] = [[] for _ in range(self.n)]
        self.action_clipped = np.zeros(self.n, dtype=np.int64)
        self._clip_warned = False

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
        self.task.check_extent(self.rover)

    @property
    def episode(self) -> EpisodeState:
        """The per-row episode state, read-only (a view: it follows the episode)."""
        return self._ep.readonly()

    # --- actions -------------------------------------------------------------------------
    def wheel_rates(self, actions) -> np.ndarray:
        """(N, A) actions in [-1, 1] -> (N, 6) wheel rates [rad/s]. NaN/inf raise ValueError;
        finite values outside [-1, 1] are clipped to the Box's bounds and counted: the number
        of clipped components of each row is ``self.action_clipped`` (the step's
        ``info["action_clipped"]``), and the first clipping warns once (gymnasium's logger)."""
        a = check_actions(actions, self.n, self.single_action_space.shape[0], self.action_mode)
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
        return skid_wheel_rates(a, self.v_cmd_max, self.yaw_cmd_max, self.track, self.R, self.w_max)

    # --- reset ---------------------------------------------------------------------------
    def reset_rows(self, rows: Sequence[int], rngs: Sequence[np.random.Generator], options=None):
        """Start new episodes on ``rows`` drawing from ``rngs`` (one per row)."""
        rows = np.asarray(rows, dtype=np.int64)
        ep = self._ep
        eps: list[Episode] = [self.task.sample(rng, self.soil, dict(options or {})) for rng in rngs]
        self.sim.set_terrain_index(rows, [e.terrain_index for e in eps])
        self.sim.set_soils([e.soil for e in eps], rows)
        pose, time = self.state.pose.copy(), self.state.time.copy()
        for r, e in zip(rows, eps, strict=True):
            pose[r], time[r] = e.start, 0.0
            ep.set_waypoints(r, e.waypoints)
            terrain = self.terrains[e.terrain_index]
            soil_g = e.soil.g if e.soil is not None else terrain.soils[0].g
            self.sim.set_gravity(soil_g if self.g_fixed is None else self.g_fixed, r)
            ep.soil_names[r] = e.soil.name if e.soil is not None else "+".join(s.name for s in terrain.soils)
        dig = None if self.state.dig_in is None else self.state.dig_in.copy()
        if dig is not None:
            dig[rows] = 0.0  # a new episode starts at static sinkage
        self.state = RoverState(pose, time, dig)
        ep.put(rows, steps=0, stall=0.0, waypoint=0, wheel_rates=0.0, v_body=0.0, validity_warned=False)
        ep.put(rows, segment_start=pose[rows, :2], odometry=pose[rows, :2], started=True)
        # the rover standing still: placement, statics and wheel-soil response at zero rates
        ev = self.sim.evaluate(self.state[rows], np.zeros((len(rows), 6)), rows)
        pl, cf, wr = ev.placement, ev.contacts, ev.wheels
        self._store(rows, pl, cf.forces, cf.loaded, wr, ev.drive.torque)
        for j, r in enumerate(rows):
            self.trajectory[r] = [pl.origin[j].copy()]
        obs, clipped = self.observe(rows, rngs)
        return obs, [self._info(r, clipped[j]) for j, r in enumerate(rows)]

    def _store(self, rows, pl, forces, loaded, w, torque):
        """The rows' last wheel-soil diagnostics (zero on unloaded wheels; ``w``: slips and
        sinkage of a WheelResponse or StepInfo) and placement."""
        self._ep.put(
            rows,
            slip=w.slip,
            lateral_slip=w.lateral_slip,
            sinkage=np.where(loaded, w.sinkage, 0.0),
            normal_load=np.where(loaded, forces[..., 0], 0.0),
            forces=np.where(loaded[..., None], forces, 0.0),
            loaded=loaded,
            torque=torque,
            placement=pl,
        )

    # --- step ----------------------------------------------------------------------------
    def step_rows(self, actions, rngs: Sequence[np.random.Generator], active: np.ndarray | None = None):
        """Step the sim (all N rovers; rows not ``active`` get zero rates and are not reported).

        ``rngs``: one generator per row (all N; the sensors mode draws its noise from them).
        Returns (rows, obs, rewards, terminated, truncated, infos) for the active rows.
        """
        active = np.ones(self.n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        om = np.where(active[:, None], self.wheel_rates(actions), 0.0)
        if not self._ep.started[active].all():
            raise RuntimeError("step() called before reset()")
        rows, ep = np.flatnonzero(active), self._ep
        old_xy = self.state.pose[rows, :2].copy()
        new, info = self.sim.step(self.state, om, self.dt)
        self.state = RoverState.where(active, new, self.state)
        info, om = take_rows(info, rows), om[rows]
        pl = info.placement
        self._record(rows, info, om)
        lever, rule = pl.hubs - pl.com[:, None], (self.R, self.w_max, self.imm_frac, self.imm_cmd)
        imm = immobilised(info.twist, lever, om, *rule)
        ep.put(rows, stall=rw.stall_time(ep.stall[rows], imm, self.dt), steps=ep.steps[rows] + 1)
        xy = self.state.pose[rows, :2]
        prog = self.task.progress(old_xy, xy, ep.current_waypoint(rows), ep.segment_start[rows])
        idx, seg, success = self.task.advance(ep, rows, xy, self.goal_radius)
        ep.put(rows, waypoint=idx, segment_start=seg)
        flags = dict(
            success=success,
            tipped=rw.tipped(pl.roll, pl.pitch, pl.in_reach, self.tip_roll, self.tip_pitch),
            out=~pl.inside,
            blocked=rw.blocked(ep.stall[rows], self.immobilised_time),
        )
        term, trunc, reason = rw.termination(**flags, steps=ep.steps[rows], time_limit=self.time_limit)
        rewards, step = self._reward(rows, info, prog, success, term & ~success)
        step.update(flags, termination=reason)
        obs, clipped = self.observe(rows, [rngs[r] for r in rows])
        infos = [self._info(r, clipped[j], step, j) for j, r in enumerate(rows)]
        return rows, obs, rewards, term, trunc, infos

    def _reward(self, rows, info, progress, success, failure):
        """(rewards, the step's per-row values for the infos) from the stepper's ``info``."""
        energy = rw.motor_energy(info.motor_power, self.dt)
        mean_slip, mean_sink = rw.loaded_means(info.slip, info.sinkage, info.loaded)
        weight = self.rover.mass * self.sim.g[rows]
        raw = rw.reward_terms(
            progress, energy, weight, mean_slip, mean_sink, self.R, self.dt, success, failure
        )
        rewards, terms = rw.weigh(raw, self.weights)
        return rewards, dict(terms=terms, energy=energy, progress=progress, mean_slip=mean_slip)

    def _record(self, rows, info, om):
        """Store the step's diagnostics (``info``: the rows' StepInfo), rates, body velocity,
        odometry and trajectory of ``rows``."""
        ep, pl = self._ep, info.placement
        self._store(rows, pl, np.stack([info.Fn, info.Ft, info.Fl], -1), info.loaded, info, info.torque)
        # velocities: twist at G (world) -> reference point B, body frame
        V, Om = info.twist[:, :3], info.twist[:, 3:]
        vB = V + np.cross(Om, pl.origin - pl.com)
        v_body = np.empty((len(rows), 3))
        v_body[:, :2] = np.einsum("nji,nj->ni", pl.rotation, vB)[:, :2]
        v_body[:, 2] = np.einsum("nji,nj->ni", pl.rotation, Om)[:, 2]
        # odometry: wheel rates along the IMU heading (projected with the IMU pitch)
        yaw = self.state.pose[rows, 2]
        v_odo = self.R * np.mean(om, axis=-1) * np.cos(pl.pitch)
        odo = ep.odometry[rows] + (v_odo * self.dt)[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], -1)
        ep.put(rows, wheel_rates=om, v_body=v_body, odometry=odo)
        for j, r in enumerate(rows):
            tr = self.trajectory[r]
            tr.append(pl.origin[j].copy())
            if len(tr) > self.history:
                del tr[0]

    # --- observations --------------------------------------------------------------------
    def observe(self, rows, rngs):
        """Observations of ``rows`` (float32, fresh) and whether any value was clipped."""
        return O.observe(self, rows, rngs)

    def _info(self, r, clipped, step=None, j=0) -> dict[str, Any]:
        return row_info(self, r, clipped, step, j)

    # --- rendering -----------------------------------------------------------------------
    def render_data(self, r: int) -> RenderData:
        return render_data(self, r)
