"""Gymnasium environments of rover-slip-env (namespace ``RoverSlip/``), registered on import.

| id | task key (configs/envs/<key>.toml) |
|---|---|
| RoverSlip/FlatTraction-v0 | flat_traction |
| RoverSlip/SlopeClimb-v0 | slope_climb |
| RoverSlip/CrossSlope-v0 | cross_slope |
| RoverSlip/ObstacleCrossing-v0 | obstacle_crossing |
| RoverSlip/SoilRandomized-v0 | soil_randomized |
| RoverSlip/Traverse-v0 | traverse |

Every task is also registered as ``-v1`` (e.g. ``RoverSlip/FlatTraction-v1``): the same task
with the kinematically coupled rover model and wheel motors (``model="coupled"``,
``docs/coupled-model.md``); the ``-v0`` ids keep the paper's EDRES chain. The env keyword
``model`` overrides either.

``gymnasium.make(id, **kwargs)`` builds :class:`RoverSlipEnv` (one rover) and
``gymnasium.make_vec(id, num_envs=N, **kwargs)`` the native :class:`RoverSlipVectorEnv`
(N rovers in one batched stepper). Registration is idempotent.
"""

from __future__ import annotations

import gymnasium

from .base import RoverSlipEnv
from .config import load_env_config
from .core import DEFAULT, RoverSlipCore
from .observations import observation_table
from .randomization import randomize_soil
from .tasks import TASKS, Episode, Task
from .vector import RoverSlipVectorEnv

__all__ = [
    "DEFAULT",
    "ENV_IDS",
    "ENV_MODELS",
    "ENV_TASKS",
    "TASKS",
    "Episode",
    "RoverSlipCore",
    "RoverSlipEnv",
    "RoverSlipVectorEnv",
    "Task",
    "load_env_config",
    "observation_table",
    "randomize_soil",
    "register_envs",
]

_TASK_NAMES = {
    "FlatTraction": "flat_traction",
    "SlopeClimb": "slope_climb",
    "CrossSlope": "cross_slope",
    "ObstacleCrossing": "obstacle_crossing",
    "SoilRandomized": "soil_randomized",
    "Traverse": "traverse",
}

#: version suffix -> rover model
VERSION_MODELS = {"v0": "edres", "v1": "coupled"}

#: env id -> task key
ENV_TASKS = {f"RoverSlip/{name}-{v}": task for v in VERSION_MODELS for name, task in _TASK_NAMES.items()}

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
            kwargs={"task": task, "model": ENV_MODELS[env_id]},
        )


register_envs()
