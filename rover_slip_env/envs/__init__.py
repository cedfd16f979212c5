"""Gymnasium environments of rover-slip-env (namespace ``RoverSlip/``), registered on import.

The ids are ``RoverSlip/<Name>-v0`` for each task of ``TASKS`` (``ENV_TASKS``: id -> task key;
``docs/envs.md`` tables them), e.g. ``RoverSlip/FlatTraction-v0``. Every task is also
registered as ``-v1`` (e.g. ``RoverSlip/FlatTraction-v1``): the same task with the
kinematically coupled rover model and wheel motors (``model="coupled"``,
``docs/coupled-model.md``) and the reward with 0.1.0's loopholes closed (``penalty_basis =
"travel"``, ``immobilised_rule = "motion"``); the ``-v0`` ids keep the paper's EDRES chain
and the released 0.1.0 behaviour. A version's defaults are a TOML layer,
``configs/envs/<version>/`` (``v0`` has none), resolved by ``EnvConfig.resolve(task,
version)``; the env keywords override either. ``reward_threshold`` (the largest return
without success, :func:`reward_threshold`) is set on every id.
``gymnasium.spec(id).kwargs`` holds every resolved default of the id (common.toml -> the
task's TOML -> the version's layer, and ``version`` itself; the step limit is
``spec.max_episode_steps``), so ``gymnasium.pprint_registry`` and a saved spec show them;
a keyword given to ``make`` replaces its default (a table replaces the table, which then
merges key by key over the task's, as before).

``gymnasium.make(id, **overrides)`` builds :class:`RoverSlipEnv` (one rover) and
``gymnasium.make_vec(id, num_envs=N, **overrides)`` the native :class:`RoverSlipVectorEnv`
(N rovers in one batched stepper); both resolve one :class:`EnvConfig` (common.toml -> the
task's TOML -> the overrides). The six tasks are listed once, in ``TASKS`` (task key ->
class); the ids, the config files and this registration derive from it. Registration is
idempotent.
"""

from __future__ import annotations

import gymnasium

from .. import _numba_cache  # noqa: F401  (first: its import installs the cache locators)
from .base import RoverSlipEnv
from .config import (
    TASK_NAMES,
    VERSION_MODELS,
    VERSIONS,
    ConfigError,
    EnvConfig,
    RewardWeights,
    UnknownKeyError,
    load_env_config,
    resolved_defaults,
    task_levels,
)
from .core import DEFAULT, RoverSlipCore
from .infos import OutsideModelWarning
from .observations import observation_table
from .randomization import randomize_soil
from .tasks import TASKS, Episode, Task
from .vector import RoverSlipVectorEnv

__all__ = [
    "ConfigError",
    "DEFAULT",
    "EnvConfig",
    "ENV_IDS",
    "ENV_MODELS",
    "ENV_TASKS",
    "ENV_VERSIONS",
    "TASKS",
    "Episode",
    "OutsideModelWarning",
    "RoverSlipCore",
    "RoverSlipEnv",
    "RoverSlipVectorEnv",
    "RewardWeights",
    "TASK_NAMES",
    "UnknownKeyError",
    "VERSION_MODELS",
    "VERSIONS",
    "Task",
    "load_env_config",
    "observation_table",
    "randomize_soil",
    "register_envs",
    "resolved_defaults",
    "reward_threshold",
    "task_levels",
]

#: env id -> task key
#: (derived from the one task registry, ``TASKS``: task key -> class, whose name is the id's)
ENV_TASKS = {f"RoverSlip/{name}-{v}": task for v in VERSIONS for task, name in TASK_NAMES.items()}

#: env id -> its version (``"v0"``, ``"v1"``: the TOML layers of ``configs/envs/`` it resolves)
ENV_VERSIONS = {env_id: env_id.rsplit("-", 1)[1] for env_id in ENV_TASKS}

#: env id -> rover model of that id
ENV_MODELS = {env_id: VERSION_MODELS[v] for env_id, v in ENV_VERSIONS.items()}

ENV_IDS: tuple[str, ...] = tuple(ENV_TASKS)


def _spec_defaults(task: str, version: str) -> dict:
    d = resolved_defaults(task, version)
    d.pop("max_episode_steps")
    return d


def reward_threshold(task: str, version: str = "v0") -> float:
    """The id's ``reward_threshold``: the largest return an episode of the default config can
    collect WITHOUT success, ``progress weight x Task.progress_bound`` (the progress telescopes
    to at most the largest start-goal distance minus ``goal_radius``, or the path and waypoint
    forms of that bound; every other term is <= 0 without success: the derivation is in
    :meth:`~.tasks.Task.progress_bound`). A return above it needs a success (whose terminal
    term adds ``terminal`` weight); a success does not guarantee it (penalties can eat the
    bonus: tests/test_reward_threshold.py shows the reference controller's successes above it
    and its failures below)."""
    cfg = load_env_config(task, version)
    w = cfg["reward"]
    if min(w[k] for k in ("energy", "slip", "sinkage", "terminal")) < 0:  # pragma: no cover - a guard
        raise ValueError(f"{task} {version}: a negative penalty weight voids the bound")
    bound = TASKS[task].progress_bound(cfg["task"], cfg["env"]["goal_radius"])
    return float(w["progress"] * bound)


def register_envs() -> None:
    """Register every id (skipping those already in ``gymnasium.registry``)."""
    for env_id, task in ENV_TASKS.items():
        if env_id in gymnasium.registry:
            continue
        version = ENV_VERSIONS[env_id]
        gymnasium.register(
            id=env_id,
            entry_point="rover_slip_env.envs.base:RoverSlipEnv",
            vector_entry_point="rover_slip_env.envs.vector:RoverSlipVectorEnv",
            max_episode_steps=load_env_config(task, version)["env"]["max_episode_steps"],
            reward_threshold=reward_threshold(task, version),
            # every default visible in gymnasium.spec(id).kwargs (the resolved TOML layers,
            # with the version), but the step limit, which is gymnasium's
            # spec.max_episode_steps (TimeLimit): an env given max_episode_steps applies it
            # itself (docs/envs.md)
            kwargs={**_spec_defaults(task, version), "task": task},
        )


register_envs()
