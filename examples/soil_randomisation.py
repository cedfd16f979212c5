"""Soil domain randomisation: what SoilRandomized-v0 draws, and how to pin or perturb a soil.

python examples/soil_randomisation.py --episodes 5
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import rover_slip_env  # noqa: F401
from rover_slip_env.envs import randomize_soil
from rover_slip_env.physics import load_soil


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--steps", type=int, default=4, help="full-rate steps per episode")
    a = p.parse_args(argv)

    env = gym.make("RoverSlip/SoilRandomized-v0")
    full = np.ones(env.action_space.shape, dtype=np.float32)
    for ep in range(a.episodes):
        _, info = env.reset(seed=ep)  # the seed fixes the base soil and its perturbation
        for _ in range(a.steps):
            _, _, term, trunc, info = env.step(full)
            if term or trunc:
                break
        # a perturbed soil keeps its base name with a "~" suffix and its body's gravity
        print(f"seed {ep}: soil {info['soil']}, g {info['g']:.2f} m/s^2, mean slip {info['mean_slip']:.3f}")

    # pin one soil, unperturbed, for an episode
    _, info = env.reset(seed=0, options={"soil": "marssim_sand"})
    print(f"pinned: {info['soil']} at g = {info['g']:.3f} m/s^2")
    env.close()

    # the same perturbation as a pure function: parameter -> (mode, low, high)
    rng = np.random.default_rng(0)
    ranges = {
        "phi_deg": {"mode": "shift", "low": -3.0, "high": 3.0},  # deg added
        "K": {"mode": "scale", "low": 0.7, "high": 1.4},  # factor
    }
    base = load_soil("dry_sand")
    for _ in range(3):
        s = randomize_soil(rng, base, ranges)
        print(
            f"dry_sand perturbed: phi {s.phi_deg:.2f} deg (base {base.phi_deg}), "
            f"K {1e3 * s.K:.1f} mm (base {1e3 * base.K:.1f})"
        )


if __name__ == "__main__":
    main()
