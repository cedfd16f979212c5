"""Record an episode to MP4 with Gymnasium's RecordVideo (needs the ``render`` extra: moviepy).

python examples/record_video.py --steps 40 --out results/examples/video
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import RecordVideo

import rover_slip_env  # noqa: F401


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="RoverSlip/ObstacleCrossing-v0")
    p.add_argument("--steps", type=int, default=40, help="at most this many steps")
    p.add_argument("--out", default="results/examples/video", help="folder for the MP4 files")
    a = p.parse_args(argv)

    env = RecordVideo(
        gym.make(a.env, render_mode="rgb_array"),
        video_folder=a.out,
        episode_trigger=lambda ep: ep == 0,
        name_prefix="rover",
    )
    env.reset(seed=0)
    full = np.ones(env.action_space.shape, dtype=np.float32)
    for _ in range(a.steps):
        _, _, term, trunc, info = env.step(full)
        if term or trunc:
            break
    env.close()  # writes the video
    print(f"video of {a.env} in {a.out}/ (end: x = {info['pose'][0]:.2f} m, blocked: {info['blocked']})")


if __name__ == "__main__":
    main()
