"""Gymnasium environments of rover-slip-env (namespace ``RoverSlip/``), registered on import.

The ids are ``RoverSlip/<Name>-v0`` for each task of ``TASKS`` (``ENV_TASKS``: id -> task key;
``docs/envs.md`` tables them), e.g. ``RoverSlip/FlatTraction-v0``. Every task is also
registered as ``-v1`` (e.g. ``RoverSlip/FlatTraction-v1``): the same task with the
kinematically coupled rover model and wheel motors (``model="coupled"``,
``docs/coupled-model.md``); the ``-v0`` ids keep the paper's EDRES chain. The env keyword
``model`` overrides either. ``gymnasium.spec(id).kwargs`` holds every resolved default of the
id (common.toml -> the task's TOML), so ``gymnasium.pprint_registry`` and a saved spec show
them; a keyword given to ``make`` replaces its default (a table replaces the table, which
then merges key by key over the task's, as before).

``gymnasium.make(id, **overrides)`` builds :class:`RoverSlipEnv` (one rover) and
``gymnasium.make_vec(id, num_envs=N, **overrides)`` the native :class:`RoverSlipVectorEnv`
(N rovers in one batched stepper); both resolve one :class:`EnvConfig` (common.toml -> the
task's TOML -> the overrides). The six tasks are listed once, in ``TASKS`` (task key ->
class); the ids, the config files and this registration derive from it. Registration is
idempotent.
"""

from __future__ import annotations

import gymnasium

from .base import RoverSlipEnv
from .config import (
    TASK_NAMES,
    VERSION_MODELS,
    ConfigError,
    EnvConfig,
    RewardWeights,
    UnknownKeyError,
    load_env_config,
    resolved_defaults,
)
from .core import DEFAULT, RoverSlipCore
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
    "TASKS",
    "Episode",
    "RoverSlipCore",
    "RoverSlipEnv",
    "RoverSlipVectorEnv",
    "RewardWeights",
    "TASK_NAMES",
    "UnknownKeyError",
    "VERSION_MODELS",
    "Task",
    "load_env_config",
    "observation_table",
    "randomize_soil",
    "register_envs",
    "resolved_defaults",
]

#: env id -> task key
#: (derived from the one task registry, ``TASKS``: task key -> class, whose name is the id's)
ENV_TASKS = {f"RoverSlip/{name}-{v}": task for v in VERSION_MODELS for task, name in TASK_NAMES.items()}

#: env id -> rover model of that id
ENV_MODELS = {env_id: VERSION_MODELS[env_id.rsplit("-", 1)[1]] for env_id in ENV_TASKS}

ENV_IDS: tuple[str, ...] = tuple(ENV_TASKS)


def register_envs() -> None:
    """Register every id (skipping those already in ``gymnasium.registry``)."""
    for env_id, task in ENV_TASKS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="rover_slip_env.envs.base:RoverSlipEnv",
            vector_entry_point="rover_slip_env.envs.vector:RoverSlipVectorEnv",
            max_episode_steps=load_env_config(task)["env"]["max_episode_steps"],
            # every default visible in gymnasium.spec(id).kwargs (the resolved TOML layers)
            kwargs={**resolved_defaults(task), "task": task, "model": ENV_MODELS[env_id]},
        )


register_envs()
