"""SB3's own PPO throughput on this machine with the shipped default hyperparameters.

The ``default`` entry of ``train/hyperparams/ppo.yml`` (8 envs, n_steps 256, batch 256, 10 epochs,
MLP 64x64, VecNormalize; torch on one thread as ``train/train.py`` runs it) on Gymnasium's
``Pendulum-v1``, an env whose step costs a few microseconds: the env-steps per second (with the
updates) that no env can beat with these settings. Compare with the ``fps`` line of
``python train/train.py --algo ppo --env RoverSlip/FlatTraction-v0 -n 20480 ...``::

    python benchmarks/ppo_ceiling.py
"""

from __future__ import annotations

import time

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize


def main(steps: int = 20480) -> None:
    torch.set_num_threads(1)
    venv = VecNormalize(make_vec_env("Pendulum-v1", n_envs=8, seed=0))
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=10, seed=0, verbose=0)
    t = time.perf_counter()
    model.learn(steps)
    dt = time.perf_counter() - t
    print(f"Pendulum-v1 PPO (shipped default hyperparameters): {steps / dt:.0f} env-steps/s with updates "
          f"({steps} steps in {dt:.1f} s)")  # fmt: skip


if __name__ == "__main__":
    main()
