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
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from ..physics import SLIDE_SPEED, RoverSim, RoverState, load_rover
from ..physics.motion import immobilised, max_hub_speed
from ..physics.stepper import take_rows
from . import observations as O
from . import rewards as rw
from .actions import ACTION_CLIP_TOL, check_actions, skid_wheel_rates
from .config import EnvConfig
from .episode import EpisodeState
from .infos import row_info
from .observations import Bounds, bounds_arrays, groups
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

    ``config``: an :class:`~rover_slip_env.envs.config.EnvConfig`, or a task key resolved
    with ``overrides`` (the keywords of :class:`~rover_slip_env.envs.base.RoverSlipEnv`).
    """

    def __init__(self, n: int, config: EnvConfig | str = "flat_traction", **overrides: Any):
        if not isinstance(config, EnvConfig):
            config = EnvConfig.resolve(config, **overrides)
        elif overrides:
            config = config.replace(**overrides)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"num_envs = {n!r} must be an integer >= 1")
        self.n = int(n)
        self.config = c = config  # the resolved EnvConfig (frozen)
        self.task_key = c.task
        self.weights = c.reward_weights.as_dict()
        # --- settings (validated by EnvConfig; angles to rad) ---------------------------------
        self.dt = c.dt
        self.immobilised_time = c.immobilised_time
        self.imm_frac = c.immobilised_speed_fraction
        self.imm_cmd = c.immobilised_min_command
        self.tip_roll = math.radians(c.tip_roll_deg)
        self.tip_pitch = math.radians(c.tip_pitch_deg)
        self.goal_radius = c.goal_radius
        self.vo_std, self.vo_rel, self.vo_yaw_std = c.vo_noise_std, c.vo_noise_rel, c.vo_yaw_rate_noise_std
        self.history = c.history
        self.max_episode_steps = c.max_episode_steps
        # steps after which the core itself truncates (the vector env); the single env leaves
        # that to gymnasium's TimeLimit (registration or make(max_episode_steps=...))
        self.time_limit = c.max_episode_steps
        self.action_mode, self.obs_mode, self.model = c.action_mode, c.obs_mode, c.model
        # the coupled model's sensors include the wheel torques (motor current sensing)
        self.torque_sensing = self.model == "coupled"
        self.g_fixed = c.g

        # --- rover, task, soils, sim ------------------------------------------------------
        self.rover = load_rover(c.rover)
        self.task: Task = make_task(c.task, c.task_options.to_dict(), c.terrain)
        self.soil = self.task.bind_soil(c.soil)
        self.terrains = self.task.terrains
        self._validate_extent()
        self._sim_options = {**c.sim_options.to_dict(), "model": self.model}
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
