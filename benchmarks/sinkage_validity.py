"""Largest sinkage / wheel radius of IARES at full wheel command on every env id (2 episodes each):
the measurement behind the 0.8 R validity limit of info["wheel_invalid"].

    python benchmarks/sinkage_validity.py
"""

import warnings

import gymnasium as gym
import numpy as np

from rover_slip_env import ENV_IDS

warnings.simplefilter("ignore")

for eid in ENV_IDS:
    env = gym.make(eid)
    core = env.unwrapped.core
    zs = []
    for ep in range(2):
        obs, info = env.reset(seed=ep)
        for _ in range(300):
            obs, r, term, trunc, info = env.step(np.ones(env.action_space.shape, dtype=np.float32))
            zs.append(info["max_sinkage"] / core.R)
            if term or trunc:
                break
    print(eid, f"max z/R {max(zs):.3f}  p99 {np.percentile(zs, 99):.3f}", flush=True)
