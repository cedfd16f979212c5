"""Environment defaults: ``configs/envs/common.toml`` merged with ``configs/envs/<task>.toml``.

Each file has three tables: ``[env]`` (constructor keywords of :class:`RoverSlipEnv`),
``[reward]`` (reward weights, one per named term) and ``[task]`` (the task's own options).
A task file overrides the common file key by key. Unknown keys raise ``ValueError`` naming
the key, the file and the allowed keys, so a typo never passes silently.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from functools import cache
from typing import Any

import tomllib

from .._resources import config_dir

__all__ = ["ENV_KEYS", "REWARD_TERMS", "TASK_FILES", "load_env_config", "env_config_dir", "merge"]

#: The named reward terms, in the order of ``info["reward_terms"]``.
REWARD_TERMS = ("progress", "energy", "slip", "sinkage", "terminal")

#: The keys allowed in ``[env]`` (with their meaning, for error messages).
ENV_KEYS = {
    "rover": "rover name (configs/rovers) ",
    "soil": "soil name (configs/soils); absent: the terrain's soil map",
    "terrain": "terrain name (terrains/); absent: the task's generated terrains",
    "dt": "s, env step",
    "g": "m/s^2, gravity; absent: the soil's body gravity",
    "action_mode": "'wheels' or 'skid'",
    "obs_mode": "'state', 'sensors' or 'dict'",
    "max_episode_steps": "steps before truncation",
    "immobilised_time": "s",
    "immobilised_speed_fraction": "-",
    "immobilised_min_command": "-",
    "tip_roll_deg": "deg",
    "tip_pitch_deg": "deg",
    "goal_radius": "m",
    "vo_noise_std": "m/s",
    "vo_noise_rel": "-",
    "vo_yaw_rate_noise_std": "rad/s",
    "history": "poses kept for rendering",
    "model": "rover model: 'edres' (the -v0 ids) or 'coupled' (the -v1 ids)",
}

#: Task key -> config file stem (the task key is also the file stem).
TASK_FILES = (
    "flat_traction",
    "slope_climb",
    "cross_slope",
    "obstacle_crossing",
    "soil_randomized",
    "traverse",
)


def env_config_dir():
    return config_dir() / "envs"


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Deep merge of two tables (``over`` wins; sub-tables merge)."""
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


@cache
def _read(stem: str) -> dict[str, Any]:
    path = env_config_dir() / f"{stem}.toml"
    if not path.exists():
        raise ValueError(f"unknown task {stem!r}; available tasks: {', '.join(TASK_FILES)}")
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    bad = set(data) - {"env", "reward", "task"}
    if bad:
        raise ValueError(f"{path}: unknown table(s) {sorted(bad)}; allowed: env, reward, task")
    for k in data.get("env", {}):
        if k not in ENV_KEYS:
            raise ValueError(f"{path}: unknown key [env] {k!r}; allowed: {sorted(ENV_KEYS)}")
    for k in data.get("reward", {}):
        if k not in REWARD_TERMS:
            raise ValueError(f"{path}: unknown reward weight {k!r}; allowed: {list(REWARD_TERMS)}")
    return data


def load_env_config(task: str) -> dict[str, Any]:
    """The merged defaults of ``task`` (a fresh dict: callers may modify it)."""
    if task not in TASK_FILES:
        raise ValueError(f"unknown task {task!r}; available tasks: {', '.join(TASK_FILES)}")
    return merge(_read("common"), _read(task))
