"""A random agent on one RoverSlip task: the Gymnasium loop, rewards and the info dict.

python examples/random_agent.py --env RoverSlip/SlopeClimb-v0 --episodes 2
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import rover_slip_env  # registers the RoverSlip/ ids


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="RoverSlip/FlatTraction-v0", choices=rover_slip_env.ENV_IDS)
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--max-steps", type=int, default=None, help="cap each episode (default: the env's limit)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)

    env = gym.make(a.env, obs_mode="sensors")
    env.action_space.seed(a.seed)
    for ep in range(a.episodes):
        obs, info = env.reset(seed=a.seed + ep)
        ret, steps, terms = 0.0, 0, {}
        while True:
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            ret += reward
            steps += 1
            for k, v in info["reward_terms"].items():  # the weighted terms sum to the reward
                terms[k] = terms.get(k, 0.0) + v
            if terminated or truncated or (a.max_steps is not None and steps >= a.max_steps):
                break
        assert np.isclose(ret, sum(terms.values()))
        end = "goal" if info["is_success"] else "blocked" if info["blocked"] else "time/other"
        parts = ", ".join(f"{k} {v:.3f}" for k, v in terms.items())
        print(
            f"episode {ep}: {steps} steps, return {ret:.3f} ({parts}), "
            f"soil {info['soil']}, mean slip {info['mean_slip']:.2f}, end: {end}"
        )
    env.close()


if __name__ == "__main__":
    main()
