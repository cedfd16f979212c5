"""The native vector env: one RoverSim with N rovers, the same core as the single env.

Sub-env i is exactly ``RoverSlipEnv`` seeded with ``seed + i`` (its own generator, soil and
task draw); autoreset follows gymnasium 1.4's default NEXT_STEP mode, as
``gymnasium.vector.SyncVectorEnv`` does: the step after a sub-env terminates or truncates
resets it (its action is ignored) and returns the reset observation, reward 0,
``terminated = truncated = False`` and the reset info. Infos have the layout
``SyncVectorEnv`` gives them (``VectorEnv._add_info``: each key an array over the
sub-envs, then its ``_key`` mask), built once per key from the core's arrays, so the two
agree step by step.

All N rovers are stepped in one batched call; rows being reset get zero wheel rates and
their result is discarded.
"""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .base import RESET_OPTIONS, build_core, check_reset_options, override_signature
from .config import EnvConfig
from .infos import vector_info

#: reset options of the vector env: those of the single env, plus the rows to reset
VECTOR_RESET_OPTIONS = {**RESET_OPTIONS, "reset_mask": "bool array (num_envs,): reset only these rows"}

__all__ = ["RoverSlipVectorEnv"]


class RoverSlipVectorEnv(gym.vector.VectorEnv):
    """N rovers of one task in one batched stepper; keywords as :class:`RoverSlipEnv`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "flat_traction",
        *,
        render_mode: str | None = None,
        **overrides: Any,
    ):
        build_core(self, num_envs, task, render_mode, overrides, trajectory=render_mode is not None)
        self.num_envs = int(num_envs)
        self.single_action_space = self.core.single_action_space
        self.single_observation_space = self.core.single_observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._seeds: list[int | None] = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._obs = None
        self._renderers: dict[int, Any] = {}

    @property
    def config(self) -> EnvConfig:
        """The resolved configuration (frozen; ``config.to_dict()`` is its plain form)."""
        return self.core.config

    # ------------------------------------------------------------------------------------
    @property
    def sub_np_random(self) -> tuple[np.random.Generator | None, ...]:
        """The generators of the sub-envs (like SyncVectorEnv's ``np_random``)."""
        return tuple(self._rngs)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        N = self.num_envs
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
            if len(seeds) != N:
                raise ValueError(f"seed list must have length num_envs={N}, got {len(seeds)}")
        check_reset_options(options, VECTOR_RESET_OPTIONS)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(N, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (N,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({N},) with a True value"
                )
        rows = np.flatnonzero(mask)
        for i in rows:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], self._seeds[i] = seeding.np_random(seeds[i])
        obs, res = self.core.reset_rows(rows, [self._rngs[i] for i in rows], options)
        self._autoreset[rows] = False
        self._obs = self._scatter(self._obs, obs, rows)
        return self._copy(self._obs), self._info([(rows, self.core.info_arrays(rows, res, stepped=False))])

    def step(self, actions):
        N = self.num_envs
        if self._obs is None:
            raise RuntimeError("step() called before reset()")
        actions = np.asarray(actions)
        if actions.dtype.kind not in "iuf":
            raise ValueError(
                f"actions of dtype {actions.dtype}: actions must be real numbers in [-1, 1]; "
                "complex, string, boolean and object arrays are refused"
            )
        actions = actions.astype(float)
        want = (N, *self.single_action_space.shape)
        if actions.shape != want:
            raise ValueError(f"actions must have shape {want}, got {actions.shape}")
        resetting = self._autoreset.copy()
        active = ~resetting
        if not np.all(np.isfinite(actions[active])):
            self.core.wheel_rates(np.where(active[:, None], actions, 0.0))  # raises the clear error
        acts = actions if not resetting.any() else np.where(active[:, None], actions, 0.0)
        rewards = np.zeros(N)
        term = np.zeros(N, dtype=bool)
        trunc = np.zeros(N, dtype=bool)
        parts = []
        if active.any():
            rows, obs, res = self.core.step_rows(acts, self._rngs, None if active.all() else active)
            self._obs = self._scatter(self._obs, obs, rows)
            rewards[rows], term[rows], trunc[rows] = res["reward"], res["terminated"], res["truncated"]
            parts.append((rows, self.core.info_arrays(rows, res)))
        if resetting.any():
            rows = np.flatnonzero(resetting)
            obs, res = self.core.reset_rows(rows, [self._rngs[i] for i in rows], None)
            self._obs = self._scatter(self._obs, obs, rows)
            parts.append((rows, self.core.info_arrays(rows, res, stepped=False)))
        self._autoreset = term | trunc
        return self._copy(self._obs), rewards, term, trunc, self._info(parts)

    def _info(self, parts):
        """The step's (or reset's) info: every key as one array over the sub-envs with its
        ``_key`` mask (gymnasium's ``_add_info`` layout), from the rows' info arrays. A partial
        reset (``reset_mask``) reports only its rows, as ``SyncVectorEnv`` does."""
        rows = np.concatenate([r for r, _ in parts])
        if len(rows) == self.num_envs:
            return vector_info(self.num_envs, parts)
        # a partial reset: the other rows carry no info (masks False), as _add_info leaves them
        vinfo: dict[str, Any] = {}
        for r, arrays in parts:
            for j, i in enumerate(r):
                vinfo = self._add_info(vinfo, _row_of(arrays, j), int(i))
        return vinfo

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from ..render import RoverRenderer

        frames = []
        for i in range(self.num_envs):
            if i not in self._renderers:
                self._renderers[i] = RoverRenderer(mode="rgb_array")
            frames.append(self._renderers[i].render(self.core.render_data(i)))
        return tuple(frames)

    def close_extras(self, **kwargs):
        for r in self._renderers.values():
            r.close()
        self._renderers = {}

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderers"] = {}
        return d

    # ------------------------------------------------------------------------------------
    def _scatter(self, full, part, rows):
        if isinstance(part, dict):
            if full is None:
                full = {k: np.zeros((self.num_envs, *v.shape[1:]), dtype=np.float32) for k, v in part.items()}
            for k, v in part.items():
                full[k][rows] = v
            return full
        if full is None:
            full = np.zeros((self.num_envs, part.shape[1]), dtype=np.float32)
        full[rows] = part
        return full

    @staticmethod
    def _copy(obs):
        if isinstance(obs, dict):
            return {k: v.copy() for k, v in obs.items()}
        return obs.copy()


def _row_of(arrays, j):
    """Row ``j`` of :func:`~.infos.info_arrays` with the types of the single env's info."""
    out: dict[str, Any] = {}
    for k, v in arrays.items():
        if isinstance(v, dict):
            out[k] = _row_of(v, j)
        elif v.ndim > 1:
            out[k] = v[j].copy()
        else:
            out[k] = v[j].item() if v.dtype != object else v[j]
    return out


RoverSlipVectorEnv.__init__.__signature__ = override_signature(
    inspect.Parameter("num_envs", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=1),
    inspect.Parameter("task", inspect.Parameter.POSITIONAL_OR_KEYWORD, default="flat_traction"),
)
