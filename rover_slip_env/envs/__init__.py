"""Gymnasium environments of rover-slip-env (namespace ``RoverSlip/``), registered on import.

| id | task key (configs/envs/<key>.toml) |
|---|---|
| RoverSlip/FlatTraction-v0 | flat_traction |
| RoverSlip/SlopeClimb-v0 | slope_climb |
| RoverSlip/CrossSlope-v0 | cross_slope |
| RoverSlip/ObstacleCrossing-v0 | obstacle_crossing |
| RoverSlip/SoilRandomized-v0 | soil_randomized |
| RoverSlip/Traverse-v0 | traverse |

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

#: env id -> task key
ENV_TASKS = {
    "RoverSlip/FlatTraction-v0": "flat_traction",
    "RoverSlip/SlopeClimb-v0": "slope_climb",
    "RoverSlip/CrossSlope-v0": "cross_slope",
    "RoverSlip/ObstacleCrossing-v0": "obstacle_crossing",
    "RoverSlip/SoilRandomized-v0": "soil_randomized",
    "RoverSlip/Traverse-v0": "traverse",
}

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
            kwargs={"task": task},
        )


register_envs()
