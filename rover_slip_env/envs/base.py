"""The single environment: the batched core with N = 1 (no second copy of anything)."""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from .config import DEPRECATED_KEYS, EnvConfig, UnknownKeyError, override_keys
from .core import DEFAULT, RoverSlipCore
from .observations import observation_table

__all__ = ["RESET_OPTIONS", "RoverSlipEnv", "build_core", "check_reset_options"]

#: the keys ``reset(options=...)`` accepts (anything else is refused, never ignored)
RESET_OPTIONS = {"soil": "soil name, path or Soil pinned for this episode (SoilRandomized: unperturbed)"}


def check_reset_options(options, allowed=RESET_OPTIONS) -> None:
    """Raise ``ValueError`` naming any key of ``options`` that reset does not know."""
    if options is None:
        return
    if not isinstance(options, Mapping):
        raise ValueError(
            f"reset(options={options!r}): options must be a dict; allowed keys: {sorted(allowed)}"
        )
    bad = sorted(set(options) - set(allowed))
    if bad:
        raise ValueError(f"reset(options=...): unknown key(s) {bad}; allowed: {sorted(allowed)}")


def build_core(
    env, n: int, task: str, render_mode: str | None, overrides: Mapping[str, Any], trajectory: bool = True
) -> None:
    """The one constructor of both envs: check ``render_mode``, resolve the
    :class:`~.config.EnvConfig` once (common -> task file -> ``overrides``) and build the core
    (``env.core``; ``trajectory``: keep the positions for rendering) and the settings the two
    envs share."""
    modes = type(env).metadata["render_modes"]
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode = {render_mode!r}; allowed: {modes} or None")
    try:
        config = EnvConfig.resolve(task, **overrides)
    except UnknownKeyError as e:
        if not str(e).startswith("unknown keyword"):
            raise
        raise UnknownKeyError(f"{type(env).__name__}: {e}") from None
    env.core = RoverSlipCore(n, config, trajectory=trajectory)
    env.render_mode = render_mode
    env.metadata = {**type(env).metadata, "render_fps": max(1, round(1.0 / env.core.dt))}


def override_signature(*head: inspect.Parameter) -> inspect.Signature:
    """``head`` then every keyword override as a keyword-only parameter (default None: the
    task's), so that ``help()``, IDEs and ``inspect.signature`` list the accepted keywords."""
    self = inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD)
    kw = inspect.Parameter.KEYWORD_ONLY
    params = [inspect.Parameter("render_mode", kw, default=None)]
    params += [inspect.Parameter(k, kw, default=DEFAULT) for k in override_keys()]
    params += [inspect.Parameter(k, kw, default=DEFAULT) for k in DEPRECATED_KEYS]
    return inspect.Signature([self, *head, *params])


class RoverSlipEnv(gym.Env):
    """Slip-aware locomotion of a six-wheeled planetary rover on loose soil.

    ## Description

    A task-agnostic core composes a rover (``configs/rovers``), a terrain (``terrains/`` or a
    generator), soils (``configs/soils``) and a task, over the EDRES quasi-static
    terramechanics stepper (:class:`rover_slip_env.physics.RoverSim`, here with one rover).
    Each step holds the commanded wheel rates for ``dt`` seconds; the stepper places the
    rover on the DEM, solves the contact forces, the per-wheel sinkage and slip, and moves
    the rover by the resulting rigid-body velocity.

    ======================== ====================================================== =====
    id (RoverSlip/...-v0)    task (default rover iares)                             steps
    ======================== ====================================================== =====
    FlatTraction             goal 6-10 m ahead, flat 14 x 6 m, dry_sand              300
    SlopeClimb               climb 6 m up a 1-7 deg slope (drawn), dry_sand          500
    CrossSlope               straight 12 m across a 5-17.5 deg lateral slope         400
    ObstacleCrossing         cross a 0.06 m step: blocks on dry_sand (Fig. 8)        200
    SoilRandomized           flat drive, soil drawn from 7 and perturbed             300
    Traverse                 3 waypoints on the mixed_soil DEM (its soil map)        800
    ======================== ====================================================== =====

    ## Action Space

    ``action_mode="wheels"`` (default): ``Box(-1, 1, (6,), float32)``, the wheel rates in
    wheel order FL, FR, ML, MR, RL, RR as fractions of ``rover.max_wheel_rate`` (positive
    drives forward). ``action_mode="skid"``: ``Box(-1, 1, (2,), float32)``, ``(v, yaw_rate)``
    as fractions of the rover's maximum rim speed ``v_max = R w_max`` and of
    ``yaw_max = 2 v_max / track``, mapped by skid steering (the paper's remote-control mode):
    ``w_left = (v v_max - yaw_rate yaw_max track / 2) / R``, ``w_right = (v v_max + yaw_rate
    yaw_max track / 2) / R``, scaled down together if one exceeds ``w_max``. Finite actions
    outside [-1, 1] are clipped to it and counted: ``info["action_clipped"]`` is the number of
    components beyond 1 + 1e-6 in magnitude this step (0 normally), and the first clipping of
    an env warns once through gymnasium's logger. NaN or inf raise ``ValueError``.

    ## Observation Space

    ``obs_mode="state"`` (default): a flat float32 ``Box`` of 39 values (true simulator
    quantities); ``obs_mode="sensors"``: 15 values a real rover measures (no slip or
    sinkage: they must be inferred); ``obs_mode="dict"``: a ``Dict`` of the state groups.
    Bounds are listed below (symbols are resolved per rover and terrain, see
    :func:`rover_slip_env.envs.observation_table`, which prints these tables as markdown).

    State mode:

    {state_table}

    Sensors mode:

    {sensors_table}

    Sensors mode of the coupled-model envs (``-v1``, or ``model="coupled"``): the same, plus
    the six axle torques that the motors deliver (what motor-current sensing measures):

    {sensors_v1_table}

    ## Rewards

    A dict of named terms, each weighted by the config key of the same name (``[reward]``
    in ``configs/envs/*.toml``, overridden by ``reward_weights=``); the reward is their sum, and
    ``info["reward_terms"]`` holds the weighted terms:

    * ``progress``: metres of progress towards the current waypoint this step (CrossSlope:
      advance along the path minus growth of the cross-track error);
    * ``energy``: minus the wheel work ``sum |R F_t^s w| dt`` [J] divided by the weight
      ``M g`` [N] (an equivalent lift height, m). Coupled model: the work the motors
      deliver, ``sum |tau_i w_i| dt`` with the axle torques and the actual wheel rates (no
      regeneration: a wheel the soil drives costs ``|tau w|`` too, it is not refunded);
    * ``slip``: minus the mean |slip| of the loaded wheels times ``dt`` (s; ``penalty_basis =
      "time"``, the -v0 ids) or times the wheel rim travel ``R mean|w| dt`` (m; ``"travel"``,
      the -v1 ids: charged per metre the wheels turn, not per second);
    * ``sinkage``: minus the mean sinkage / wheel radius of the loaded wheels times the same;
    * ``terminal``: +1 on success, -1 on blocked, tip-over or leaving the map, else 0.

    ## Starting State

    The task draws (from ``np_random``) the terrain (e.g. the slope angle), the start heading,
    the goal or waypoints and, for SoilRandomized, the soil; the rover stands still at the
    start, placed on the DEM.

    ## Episode End

    Termination (``terminated=True``): the last waypoint reached (``info["is_success"]``);
    immobilisation for ``immobilised_time`` s (``info["blocked"]``): under
    ``immobilised_rule = "command"`` (-v0) commanding motion (mean |w| >=
    ``immobilised_min_command`` w_max) while the mean hub speed stays below
    ``immobilised_speed_fraction`` of the mean rim speed, under ``"motion"`` (-v1) the mean hub
    speed below ``immobilised_speed_fraction`` of the max rim speed whatever the command (a
    stepper without static equilibrium, ``StepInfo.stable`` False, stalls and ends this way);
    tip-over, |roll| or |pitch| beyond ``tip_roll_deg`` / ``tip_pitch_deg`` or fewer than 3
    wheels within reach of the ground (``info["tipped"]``);
    leaving the map (``info["out_of_map"]``). Truncation (``truncated=True``) only at
    ``max_episode_steps`` (time limits are never termination).

    ## Arguments

    ``RoverSlipEnv(task, *, render_mode=None, **overrides)``, or
    ``gymnasium.make("RoverSlip/FlatTraction-v0", **overrides)``: one frozen
    :class:`~rover_slip_env.envs.config.EnvConfig` (``self.config``) is resolved from
    ``configs/envs/common.toml``, then ``configs/envs/<task>.toml``, then the overrides, key by
    key (``docs/envs.md``, "Keyword arguments"). The overrides:

    * ``rover``: name in ``configs/rovers``, path, :class:`~rover_slip_env.physics.Rover` or table;
    * ``soil``: name, path, Soil or table; ``None``: the terrain's soil map (default per task;
      SoilRandomized: the base soil(s) to randomise);
    * ``terrain``: name, path, Terrain or list of them (default: the task's terrains);
    * every other ``[env]`` key: ``dt`` (s), ``g`` (m/s^2; None: the soil's body gravity),
      ``action_mode`` (``"wheels"`` | ``"skid"``), ``obs_mode`` (``"state"`` | ``"sensors"`` |
      ``"dict"``), ``max_episode_steps``, ``immobilised_time`` (s), ``goal_radius`` (m),
      ``tip_roll_deg``, ``vo_noise_std``, ...;
    * ``reward_weights``: dict with keys progress, energy, slip, sinkage, terminal;
      ``task_options``: the task's ``[task]`` table overrides (e.g. ``{{"angles_deg": [5.0]}}``,
      ``{{"step_heights": [0.03]}}``); ``sim_options``: RoverSim keywords (each merged key by key);
    * ``model``: ``"edres"`` (the ``-v0`` ids: the paper's chain) or ``"coupled"`` (the
      ``-v1`` ids: kinematically coupled model with wheel motors, ``docs/coupled-model.md``);
      overrides the id's default;
    * ``render_mode``: ``"rgb_array"`` or ``"human"``.

    ``None`` keeps a default (except ``soil``). ``config={{...}}`` (the ``[env]`` keys as one
    table) is deprecated: it warns and maps to the same keywords.

    ``reset(options={{"soil": name}})`` pins the soil of that episode (SoilRandomized:
    unperturbed); an unknown name raises ``SoilError`` listing the available soils. Any other
    reset option raises ``ValueError`` and an unknown constructor keyword ``UnknownKeyError``
    (a ``TypeError``), each listing the valid ones; a bad value ``ConfigError`` (a
    ``ValueError``) naming the field, value and allowed range.

    ## Version History

    * v0: initial release (EDRES quasi-static stepper, six tasks, state/sensors/dict
      observations, wheels/skid actions).
    * v1: the kinematically coupled rover model with wheel motors (``model="coupled"``):
      wheel rates set the twist and the forces; wheel torques in the sensors observation;
      energy = motor work at the actual wheel rates.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 2}

    def __init__(self, task: str = "flat_traction", *, render_mode: str | None = None, **overrides: Any):
        build_core(self, 1, task, render_mode, overrides)
        if overrides.get("max_episode_steps") is None:
            # Gymnasium's TimeLimit truncates (the registered limit, or the one given to
            # gymnasium.make(..., max_episode_steps=N)); the config value only sizes bounds
            self.core.time_limit = None
        self.action_space = self.core.single_action_space
        self.observation_space = self.core.single_observation_space
        self._renderer = None

    @property
    def config(self) -> EnvConfig:
        """The resolved configuration (frozen; ``config.to_dict()`` is its plain form)."""
        return self.core.config

    # --- gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        check_reset_options(options)
        super().reset(seed=seed)
        obs, res = self.core.reset_rows(_ROW0, [self.np_random], options)
        if self.render_mode == "human":
            self.render()
        return _row(obs), self.core.info_dict(0, res[0], stepped=False)

    def step(self, action):
        a = np.asarray(action)  # the core refuses non-real dtypes (complex, strings, objects)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        _, obs, res = self.core.step_rows(a[None], [self.np_random])
        if self.render_mode == "human":
            self.render()
        r = res[0]
        info = self.core.info_dict(0, r)
        return _row(obs), float(r["reward"]), bool(r["terminated"]), bool(r["truncated"]), info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from ..render import RoverRenderer

            self._renderer = RoverRenderer(mode=self.render_mode)
        return self._renderer.render(self.core.render_data(0))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- pickling (the renderer holds a matplotlib figure: rebuilt lazily) --------------
    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderer"] = None
        return d

    @staticmethod
    def observation_table(obs_mode: str = "state", torques: bool = False) -> str:
        return observation_table(obs_mode, torques=torques)


_ROW0 = np.zeros(1, dtype=np.int64)


def _row(obs):
    if isinstance(obs, dict):
        return {k: v[0].copy() for k, v in obs.items()}
    return obs[0].copy()


RoverSlipEnv.__doc__ = RoverSlipEnv.__doc__.format(
    state_table=observation_table("state").replace("\n", "\n    "),
    sensors_table=observation_table("sensors").replace("\n", "\n    "),
    sensors_v1_table=observation_table("sensors", torques=True).replace("\n", "\n    "),
)

RoverSlipEnv.__init__.__signature__ = override_signature(
    inspect.Parameter("task", inspect.Parameter.POSITIONAL_OR_KEYWORD, default="flat_traction")
)
