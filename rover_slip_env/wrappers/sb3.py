"""Stable-Baselines3 adapter of the native vector env (needs the ``train`` extra).

:class:`GymVecToSB3` presents a gymnasium ``VectorEnv`` with NEXT_STEP autoreset (the native
:class:`~rover_slip_env.envs.RoverSlipVectorEnv`: N rovers in one batched stepper) as an SB3
``VecEnv``; :func:`make_vec_env` builds it for a RoverSlip id (or SB3's DummyVecEnv /
SubprocVecEnv for any id). ``train/train.py``, ``examples/ppo_vector.py`` and the tests use
these. Importing this module without stable-baselines3 installed raises
``ModuleNotFoundError`` naming the extra (``pip install 'rover-slip-env[train]'``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

try:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv
except ModuleNotFoundError as e:  # pragma: no cover - exercised with the train extra missing
    raise ModuleNotFoundError(
        f"rover_slip_env.wrappers.sb3 needs stable-baselines3 ({e.name!r} is not installed); "
        "install it with: pip install 'rover-slip-env[train]'",
        name=e.name,
    ) from e

__all__ = ["GymVecToSB3", "make_vec_env", "split_infos"]


def split_infos(info: Mapping[str, Any], n: int) -> list[dict[str, Any]]:
    """gymnasium's batched info dict (``key`` + mask ``_key``) -> one dict per sub-env
    (numpy scalars as Python scalars; rows of 2-d arrays as views)."""
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    for k, v in info.items():
        if k.startswith("_"):
            continue
        if isinstance(v, Mapping):
            vals = split_infos(v, n)
        elif isinstance(v, np.ndarray) and v.ndim == 1 and v.dtype != object:
            vals = v.tolist()  # Python scalars in one call
        else:
            vals = v
        mask = info.get(f"_{k}")
        if mask is None or np.all(mask):
            for o, x in zip(out, vals, strict=True):
                o[k] = x.item() if isinstance(x, np.generic) else x
        else:
            for i in np.flatnonzero(mask):
                x = vals[i]
                out[i][k] = x.item() if isinstance(x, np.generic) else x
    return out


def _take(obs, i):
    if isinstance(obs, dict):
        return {k: v[i].copy() for k, v in obs.items()}
    return obs[i].copy()


def _put(obs, new, mask):
    if isinstance(obs, dict):
        for k in obs:
            obs[k][mask] = new[k][mask]
    else:
        obs[mask] = new[mask]


class GymVecToSB3(VecEnv):
    """A gymnasium ``VectorEnv`` with NEXT_STEP autoreset (RoverSlip's native vector env)
    seen as an SB3 ``VecEnv``: a sub-env that terminates or truncates is reset in the
    same step (``reset(options={"reset_mask": done})``), its final observation is in
    ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` marks a
    time limit, exactly as SB3's DummyVecEnv reports them. Seeds set by ``seed()`` go
    to the next ``reset()`` (sub-env i gets ``seed + i``, as in DummyVecEnv)."""

    def __init__(self, venv: gym.vector.VectorEnv):
        mode = venv.metadata.get("autoreset_mode")
        if mode is not None and getattr(mode, "name", str(mode)) != "NEXT_STEP":
            raise ValueError(f"GymVecToSB3 needs a NEXT_STEP autoreset vector env, got {mode}")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = None
        self._needs_reset = True

    def reset(self):
        seeds = list(self._seeds)
        opts = self._options
        if any(o != opts[0] for o in opts):
            raise ValueError("GymVecToSB3: per-env reset options must be equal for a native vector env")
        obs, info = self.venv.reset(
            seed=None if all(s is None for s in seeds) else seeds, options=dict(opts[0]) or None
        )
        self.reset_infos = split_infos(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        self._needs_reset = False
        return obs

    def step_async(self, actions) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._needs_reset:
            raise RuntimeError("GymVecToSB3: reset() must be called before step()")
        acts = self._actions
        if acts.ndim == 1 and isinstance(self.action_space, gym.spaces.Discrete):
            acts = acts.astype(np.int64)
        obs, rew, term, trunc, info = self.venv.step(acts)
        infos = split_infos(info, self.num_envs)
        term, trunc = np.asarray(term, bool), np.asarray(trunc, bool)
        dones = term | trunc
        if dones.any():
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = _take(obs, i)
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            r_obs, r_info = self.venv.reset(options={"reset_mask": dones})
            _put(obs, r_obs, dones)
            r_infos = split_infos(r_info, self.num_envs)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = r_infos[i]
        return obs, np.asarray(rew, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices):
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        target = self.venv if hasattr(self.venv, attr_name) else self.venv.unwrapped
        value = getattr(target, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        if indices is not None and self._indices(indices) != list(range(self.num_envs)):
            raise ValueError(
                "GymVecToSB3.set_attr: a native vector env only sets attributes for all envs"
            )
        setattr(self.venv.unwrapped, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        res = getattr(self.venv.unwrapped, method_name)(*method_args, **method_kwargs)
        return [res for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self):
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs


def make_vec_env(env_id: str, n_envs: int, env_kwargs: Mapping[str, Any], vec_env: str = "auto"):
    """``(VecEnv, kind)``: ``n_envs`` copies of ``env_id`` as an SB3 VecEnv (add VecMonitor yourself).

    ``vec_env``: ``"native"`` (the id's ``vector_entry_point``, one batched env, through
    :class:`GymVecToSB3`), ``"dummy"`` / ``"subproc"`` (SB3's DummyVecEnv / SubprocVecEnv of
    ``gymnasium.make``), or ``"auto"``: native where the id has one, else dummy. ``kind`` is
    the one chosen.
    """
    spec = gym.spec(env_id)
    if vec_env == "auto":
        vec_env = "native" if spec.vector_entry_point is not None else "dummy"
    if vec_env == "native":
        if spec.vector_entry_point is None:
            raise ValueError(
                f"{env_id} has no native vector env (vector_entry_point); use vec_env='dummy' "
                "(train.py: --vec-env dummy)"
            )
        venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        return GymVecToSB3(venv), vec_env

    def make():
        return gym.make(env_id, **env_kwargs)

    cls = DummyVecEnv if vec_env == "dummy" else SubprocVecEnv
    return cls([make] * n_envs), vec_env
