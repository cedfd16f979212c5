"""The task-agnostic batched core shared by the single env (N = 1) and the vector env.

:class:`RoverSlipCore` composes a rover, terrains, soils and a task (panda-gym / HighwayEnv
style) over ONE :class:`~rover_slip_env.physics.RoverSim` with N rovers. A step maps actions
to wheel rates (:mod:`.actions`), steps the sim, then calls the named pieces: the physics'
immobilisation rule (:func:`~rover_slip_env.physics.motion.immobilised_row`), the task's progress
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
from dataclasses import fields, replace
from typing import Any

import numpy as np
from gymnasium import spaces

from ..physics import SLIDE_SPEED, RoverSim, RoverState, load_rover
from ..physics.kernel.dispatch import BoundCall
from ..physics.kernel.layout import placement_to_records, placement_views
from ..physics.kernel.sim import InPlaceStepper
from ..physics.motion import max_hub_speed
from ..physics.stepper import SINKAGE_VALIDITY, take_rows
from . import observations as O
from .actions import ACTION_CLIP_TOL, check_actions, wheel_rates_rows
from .config import IMMOBILISED_RULES, REWARD_TERMS, EnvConfig
from .episode import EpisodeState, put_rows
from .infos import info_arrays, lean_info_arrays, lean_row_dict, reset_results, row_dict
from .observations import Bounds, bounds_arrays, groups, layout_code
from .render_data import RenderData, render_data
from .rewards import PENALTY_BASIS_CODES
from .step_kernel import RESULT_DTYPE, pack_params, post_step, trajectory_append
from .tasks import PROGRESS_MODES, Episode, Task, make_task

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
    ``trajectory``: keep each row's last ``history`` positions for rendering
    (:meth:`trajectory`; the vector env keeps them only with a render mode).
    """

    def __init__(
        self, n: int, config: EnvConfig | str = "flat_traction", *, trajectory: bool = True, **overrides: Any
    ):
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
        self._time_limit = c.max_episode_steps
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
            d_vo=d_max + math.sqrt(2.0) * v_max * self.dt * steps,
        )
        self.vo_goal = c.vo_goal_estimate
        self.lean_info = c.info == "lean"  # info: is_success and termination only
        self.obs_low, self.obs_high = bounds_arrays(
            self.obs_mode, self.bounds, self.torque_sensing, self.vo_goal
        )
        self.obs_groups = groups(self.obs_mode, self.torque_sensing, self.vo_goal)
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
        self._state = self.sim.initial_state()  # the state while the sim runs on numpy
        # the placement records the compiled step writes in place, held by the episode state
        if self.sim._use_compiled:  # (no (N, 6, K) temporaries of the numpy search, ~20x faster)
            from ..physics.kernel.placement import place as place_records

            self._pl_rec = place_records(self.sim, self._state, self.sim._compiled.terrain)
        else:
            self._pl_rec = placement_to_records(self.sim.place(self._state))
        pl_views = placement_views(self._pl_rec)
        self._ep = EpisodeState.zeros(self.n, self.task.max_waypoints, pl_views, copy=False)
        self._inplace: InPlaceStepper | None = None  # the compiled step's records (the state in them)
        self._post_call = None  # (records, post_step bound to their argument types)
        self._traj = np.zeros((self.n, self.history, 3)) if trajectory and self.history > 0 else None
        self._traj_count = np.zeros(self.n, dtype=np.int64)
        self.action_clipped = np.zeros(self.n, dtype=np.int64)  # of the last step (wheel_rates)
        self._om = np.zeros((self.n, 6))  # rad/s, the last step's commanded rates (wheel_rates)
        self._rates_call = None
        self._rate_limits = (self.v_cmd_max, self.yaw_cmd_max, self.track, self.R, self.w_max)
        self._rate_limits += (ACTION_CLIP_TOL,)
        self._clip_warned = False
        # --- what the compiled step reads (fixed for the core's life) ---------------------------
        self._all_rows = np.arange(self.n, dtype=np.int64)
        self._all_started = False
        self._obs_buf = np.empty((self.n, len(self.obs_low)), dtype=np.float32)
        self._res_buf = np.empty(self.n, RESULT_DTYPE)
        self._placement_fields = tuple(f.name for f in fields(self._ep.placement))
        self._old_pose = np.empty((self.n, 3))
        self._zero_noise = np.zeros((self.n, 3))
        self.terrain_names = np.array([t.name for t in self.terrains] + [""], dtype=object)[:-1]
        self.obs_code = layout_code(self.obs_mode, self.torque_sensing, self.vo_goal)
        self._params = pack_params(
            dt=self.dt,
            radius=self.R,
            w_max=self.w_max,
            mass=self.rover.mass,
            goal_radius=self.goal_radius,
            tip_roll=self.tip_roll,
            tip_pitch=self.tip_pitch,
            immobilised_time=self.immobilised_time,
            immobilised_speed_fraction=self.imm_frac,
            immobilised_min_command=self.imm_cmd,
            immobilised_rule=IMMOBILISED_RULES.index(c.immobilised_rule),
            penalty_basis=PENALTY_BASIS_CODES[c.penalty_basis],
            vo_std=self.vo_std,
            vo_rel=self.vo_rel,
            vo_yaw_std=self.vo_yaw_std,
            sinkage_limit=SINKAGE_VALIDITY * self.R,
            weights=[self.weights[k] for k in REWARD_TERMS],
            time_limit=0,
            obs_code=self.obs_code,
            progress_code=PROGRESS_MODES[self.task.progress_mode],
        )
        self.time_limit = self.time_limit  # packs the limit (property)

    # --- pickling -----------------------------------------------------------------------
    # RoverSim holds SoilBatch objects, which do not unpickle (immutable __slots__ class), so
    # the sim is rebuilt from its inputs and its per-rover settings restored.
    def __getstate__(self):
        d = self.__dict__.copy()
        d["_state"] = self.state  # the records' state (the compiled step's records are rebuilt)
        ip = d.pop("_inplace")
        d["_inplace"] = None
        # ... and refilled from these, so the copy steps on exactly as the original would
        d["_saved_records"] = None if ip is None else ip.saved()
        d["_post_call"] = d["_rates_call"] = None  # compiled entry points: resolved again
        sim = d.pop("sim")
        d["_sim_state"] = dict(
            terrain_index=sim.terrain_index.copy(),
            g=sim.g.copy(),
            soils=sim.soil_overrides(),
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
        # the episode's placement views the records again (pickling copied them apart)
        self._pl_rec = placement_to_records(self._ep.placement)
        self._ep = replace(self._ep, placement=placement_views(self._pl_rec))

    # ------------------------------------------------------------------------------------
    def _validate_extent(self):
        self.task.check_extent(self.rover)

    @property
    def time_limit(self) -> int | None:
        """Steps after which the core itself truncates (None: never; the single env leaves
        that to gymnasium's TimeLimit)."""
        return self._time_limit

    @time_limit.setter
    def time_limit(self, steps: int | None) -> None:
        self._time_limit = steps
        self._params[0]["time_limit"] = int(steps or 0)

    # --- state: in the compiled step's records while the sim runs on numba ----------------
    def _records(self) -> InPlaceStepper | None:
        """The compiled step's records when the sim runs compiled (bound from the numpy
        state on first use), else None (the numpy state, with the sim's memory written back)."""
        ip = self._inplace
        if self.sim._use_compiled:
            if ip is None or ip.compiled is not self.sim._compiled:
                ip = self._inplace = InPlaceStepper(self.sim._compiled, self._state, self._pl_rec)
                saved = self.__dict__.pop("_saved_records", None)  # (an unpickled core)
                if saved is not None:
                    ip.restore(saved)
            return ip
        if ip is not None:  # left the compiled path (a soil it does not cover): hand the state over
            self._state = ip.state()
            ip.sync_sim()
            self._inplace = None
        return None

    @property
    def state(self) -> RoverState:
        """The rovers' :class:`~rover_slip_env.physics.RoverState` (pose, time, dig-in): a copy
        while the sim runs compiled (the state lives in its records), else the core's own."""
        if self._inplace is not None:
            return self._inplace.state()
        return self._state

    def pose_time(self, r: int) -> tuple[np.ndarray, float]:
        """Row ``r``'s pose (3,) (x [m], y [m], yaw [rad]; a copy) and simulated time [s]."""
        src = self._inplace if self._inplace is not None else self._state
        return src.pose[r].copy(), float(src.time[r])

    def _set_state_rows(self, rows, pose, time, dig) -> None:
        ip = self._records()
        if ip is not None:
            ip.set_rows(rows, pose, time, dig)
            return
        self.sim.forget(rows)
        st = self._state
        p, t = st.pose.copy(), st.time.copy()
        p[rows], t[rows] = pose, time
        d = None
        if st.dig_in is not None:
            d = st.dig_in.copy()
            d[rows] = 0.0 if dig is None else dig
        self._state = RoverState(p, t, d)

    @property
    def episode(self) -> EpisodeState:
        """The per-row episode state, read-only (a view: it follows the episode)."""
        return self._ep.readonly()

    # --- actions -------------------------------------------------------------------------
    def wheel_rates(self, actions) -> np.ndarray:
        """(N, A) actions in [-1, 1] -> (N, 6) wheel rates [rad/s] (the core's own buffer, which
        the next call overwrites: copy it to keep it). NaN/inf raise ValueError;
        finite values outside [-1, 1] are clipped to the Box's bounds and counted: the number
        of clipped components of each row is ``self.action_clipped`` (the step's
        ``info["action_clipped"]``), and the first clipping warns once (gymnasium's logger)."""
        raw = np.asarray(actions)
        adim = self.single_action_space.shape[0]
        if raw.dtype.kind != "f" or raw.shape != (self.n, adim):
            raw = check_actions(raw, self.n, adim, self.action_mode)  # refuses, or converts ints
        a = raw if raw.dtype == np.float64 and raw.flags.c_contiguous else np.ascontiguousarray(raw, float)
        # written in place (the rates and counts of the last call; step_rows reads them at once)
        om, clipped = self._om, self.action_clipped
        args = (a, self.action_mode == "skid", *self._rate_limits, om, clipped)
        call = self._rates_call
        if call is None:  # resolve the overload once (BoundCall): only ``a`` varies between calls
            call = self._rates_call = BoundCall(wheel_rates_rows, args, check=(0,))
            n_clipped = call.first
        else:
            n_clipped = call(*args)
        if n_clipped < 0:
            check_actions(a, self.n, adim, self.action_mode)  # raises the clear error (non-finite)
        if n_clipped and not self._clip_warned:
            self._clip_warned = True
            from gymnasium import logger

            logger.warn(
                f"action outside the action space [-1, 1] ({self.action_mode} mode): clipped; "
                'info["action_clipped"] counts the clipped components of every step (warned once)'
            )
        return om

    # --- reset ---------------------------------------------------------------------------
    def reset_rows(self, rows: Sequence[int], rngs: Sequence[np.random.Generator], options=None):
        """Start new episodes on ``rows`` drawing from ``rngs`` (one per row).

        Returns (obs, results): the rows' observations and their (len(rows),)
        :data:`~.step_kernel.RESULT_DTYPE` results (zero reward and flags, the info values of
        the start; :meth:`info_dict` / :meth:`info_arrays` make the infos).
        """
        rows = np.asarray(rows, dtype=np.int64)
        ep = self._ep
        eps: list[Episode] = [self.task.sample(rng, self.soil, dict(options or {})) for rng in rngs]
        # terrain, soil and gravity set only where they change (each change re-packs the rows'
        # compiled records; a row that starts over is cleared by _set_state_rows below either way)
        sim = self.sim
        k = np.array([e.terrain_index for e in eps], dtype=np.int64)
        moved = k != sim.terrain_index[rows]
        if moved.any():
            sim.set_terrain_index(rows[moved], k[moved])
        now = sim.soil_overrides(rows)
        resoil = [j for j, e in enumerate(eps) if e.soil is not now[j]]
        if resoil:
            sim.set_soils([eps[j].soil for j in resoil], rows[resoil])
        pose = np.empty((len(rows), 3))
        g = np.empty(len(rows))
        for j, (r, e) in enumerate(zip(rows, eps, strict=True)):
            pose[j] = e.start
            ep.set_waypoints(r, e.waypoints)
            terrain = self.terrains[e.terrain_index]
            g[j] = e.soil.g if e.soil is not None else terrain.soils[0].g
            ep.soil_names[r] = e.soil.name if e.soil is not None else "+".join(s.name for s in terrain.soils)
        g = np.broadcast_to(np.asarray(g if self.g_fixed is None else self.g_fixed, dtype=float), g.shape)
        regrav = g != sim.g[rows]
        if regrav.any():
            sim.set_gravity(g[regrav], rows[regrav])
        # a new episode starts at static sinkage (no dig-in)
        self._set_state_rows(rows, pose, np.zeros(len(rows)), None)
        ep.put(rows, steps=0, stall=0.0, waypoint=0, wheel_rates=0.0, v_body=0.0, validity_warned=False)
        xy = pose[:, :2]
        ep.put(rows, segment_start=xy, odometry=xy, vo_position=xy, started=True)
        # the rover standing still: placement, statics and wheel-soil response at zero rates
        zero = np.zeros((len(rows), 6))
        ip = self._records()
        if ip is not None:  # compiled: the placement lands in the episode's records in place
            ip.evaluate(rows, zero)
            self._store(rows, None, ip.forces[rows], ip.loaded[rows], ip.slip[rows], ip.lateral_slip[rows],
                        ip.sinkage[rows], ip.torque[rows])  # fmt: skip
            origin = self._ep.placement.origin[rows]
        else:
            ev = self.sim.evaluate(self._state[rows], zero, rows)
            pl, cf, wr = ev.placement, ev.contacts, ev.wheels
            self._store(rows, pl, cf.forces, cf.loaded, wr.slip, wr.lateral_slip, wr.sinkage, ev.drive.torque)
            origin = pl.origin
        if self._traj is not None:
            self._traj_count[rows] = 0
            self._trajectory_append(rows, origin)
        obs, clipped = self.observe(rows, rngs)
        res = reset_results(self, rows)
        res["obs_clipped"] = clipped
        return obs, res

    def _store(self, rows, pl, forces, loaded, slip, lateral_slip, sinkage, torque):
        """The rows' last wheel-soil diagnostics (zero on unloaded wheels) and placement ``pl``
        (at a reset; None: already in the episode's records; a step stores them in
        :func:`~.step_kernel.post_step`)."""
        values = dict(
            slip=slip,
            lateral_slip=lateral_slip,
            sinkage=np.where(loaded, sinkage, 0.0),
            normal_load=np.where(loaded, forces[..., 0], 0.0),
            forces=np.where(loaded[..., None], forces, 0.0),
            loaded=loaded,
            torque=torque,
        )
        if pl is not None:
            values["placement"] = pl
        self._ep.put(rows, **values)

    # --- step ----------------------------------------------------------------------------
    def step_rows(self, actions, rngs: Sequence[np.random.Generator], active: np.ndarray | None = None):
        """Step the sim (all N rovers; rows not ``active`` get zero rates and are not reported).

        ``rngs``: one generator per row (all N; the sensors mode draws its noise from them).
        Returns (rows, obs, results) for the active rows: their observations and their
        (len(rows),) :data:`~.step_kernel.RESULT_DTYPE` results (``reward``, ``terminated``,
        ``truncated``, the flags and info values). With every row active both are buffers of
        the core, overwritten by the next step: copy what must outlive it.
        """
        ep = self._ep
        om = self.wheel_rates(actions)
        all_rows = active is None or active.all()
        if all_rows:
            rows = self._all_rows
            if not (self._all_started or ep.started.all()):
                raise RuntimeError("step() called before reset()")
            self._all_started = True
            obs, res = self._obs_buf, self._res_buf  # reused: the envs copy what they return
        else:
            active = np.asarray(active, dtype=bool)
            om[~active] = 0.0
            if not ep.started[active].all():
                raise RuntimeError("step() called before reset()")
            rows = np.flatnonzero(active)
            obs = np.empty((len(rows), len(self.obs_low)), dtype=np.float32)
            res = np.empty(len(rows), RESULT_DTYPE)
        old_pose = self._old_pose
        ip = self._records()
        if ip is not None:  # compiled, in place: state, placement and evaluation in its records
            np.copyto(old_pose, ip.pose)
            ip.step(om, self.dt, None if all_rows else active)
            info, pose = ip, ip.pose
        else:
            np.copyto(old_pose, self._state.pose)
            new, info = self.sim.step(self._state, om, self.dt)
            self._state = new if all_rows else RoverState.where(active, new, self._state)
            pose = self._state.pose
            pl = info.placement
            if all_rows:
                for name in self._placement_fields:
                    np.copyto(getattr(ep.placement, name), getattr(pl, name))
            else:
                put_rows(ep.placement, take_rows(pl, rows), rows)
        pl = ep.placement
        args = (
            rows, self._params, om, old_pose, pose,
            info.twist, pl.origin, pl.com, pl.rotation, pl.hubs, pl.in_reach, pl.inside,
            info.Fn, info.Ft, info.Fl, info.slip, info.lateral_slip, info.sinkage, info.loaded, info.torque,
            info.motor_power, self.sim._g, self._noise(rngs, rows),
            self.obs_low, self.obs_high,
            ep.steps, ep.stall, ep.waypoints, ep.n_waypoints, ep.waypoint, ep.segment_start, ep.odometry,
            ep.wheel_rates, ep.v_body, ep.slip, ep.lateral_slip, ep.sinkage, ep.normal_load, ep.forces,
            ep.loaded, ep.torque, obs, res, ep.vo_position, info.dig_in_capped,
        )  # fmt: skip
        if ip is None:
            post_step(*args)
        elif self._post_call is None or self._post_call[0] is not ip:
            # the in-place records keep their arrays (and types): resolve the overload once
            self._post_call = (ip, BoundCall(post_step, args, check=(0, 2, 22, 41, 42)))
        else:
            self._post_call[1](*args)
        if self._traj is not None:
            self._trajectory_append(rows, pl.origin if all_rows else pl.origin[rows])
        return rows, self.split_obs(obs), res

    # --- infos ---------------------------------------------------------------------------
    def info_dict(self, r: int, res, stepped: bool = True) -> dict[str, Any]:
        """Row ``r``'s info dict (docs/envs.md, Info) from its result record ``res``."""
        if self.lean_info:
            return lean_row_dict(self, r, res)
        return row_dict(self, r, res, bool(res["obs_clipped"]), stepped)

    def info_arrays(self, rows, res, stepped: bool = True) -> dict[str, Any]:
        """The infos of ``rows`` as arrays by key (:func:`~.infos.info_arrays`)."""
        if self.lean_info:
            return lean_info_arrays(self, rows, res)
        return info_arrays(self, rows, res, res["obs_clipped"], stepped)

    # --- trajectory (rendering) ----------------------------------------------------------
    def _trajectory_append(self, rows, origin):
        trajectory_append(self._traj, self._traj_count, np.asarray(rows, dtype=np.int64), origin)

    def trajectory(self, r: int) -> np.ndarray:
        """(M, 3) m: row ``r``'s last ``history`` positions of B, oldest first (empty when
        the core keeps none: a vector env without a render mode, or ``history = 0``)."""
        if self._traj is None:
            return np.zeros((0, 3))
        h, k = self._traj.shape[1], int(self._traj_count[r])
        if k <= h:
            return self._traj[r, :k].copy()
        return np.roll(self._traj[r], -(k % h), axis=0)

    # --- observations --------------------------------------------------------------------
    def observe(self, rows, rngs):
        """Observations of ``rows`` (float32, fresh) and whether any value was clipped."""
        return O.observe(self, rows, rngs)

    def draw_noise(self, rngs) -> np.ndarray:
        """(len(rngs), 3) standard normals of the visual odometry, one draw per row's
        generator in the sensors mode; zeros (no draw) otherwise."""
        if self.obs_code == 0:
            return np.zeros((len(rngs), 3))
        return np.array([rng.standard_normal(3) for rng in rngs]).reshape(len(rngs), 3)

    def _noise(self, rngs, rows) -> np.ndarray:
        if self.obs_code == 0:  # no draw: a fixed zero buffer
            z = self._zero_noise
            return z if len(z) == len(rows) else np.zeros((len(rows), 3))
        return self.draw_noise([rngs[r] for r in rows])

    def split_obs(self, x):
        """The flat float32 rows ``x``, split into the Dict space's groups in ``"dict"`` mode."""
        if self.obs_mode == "dict":
            return {k: x[:, s].copy() for k, s in self.obs_groups.items()}
        return x

    # --- rendering -----------------------------------------------------------------------
    def render_data(self, r: int) -> RenderData:
        return render_data(self, r)
