"""Evaluate your own controller with the project's harness, against a reference controller.

    python examples/custom_controller.py --episodes 3

A controller is any class with ``name``, ``obs_mode``, ``action_mode``, ``bind(env)``,
``reset(info, obs)`` and ``act(obs)`` (:class:`rover_slip_env.controllers.Controller`).
Registering it in ``CONTROLLERS`` lets :func:`rover_slip_env.tools.evaluate.evaluate` build it from
its name, so it meets the same scenarios and episode seeds as the reference controllers.
(With ``workers > 1`` the worker processes import the controller afresh: put the class in an
importable module that registers it on import.)
"""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

import numpy as np

from rover_slip_env.controllers import CONTROLLERS
from rover_slip_env.tools.evaluate import evaluate, load_scenarios


class GoalSeeker:
    """Skid steering towards the waypoint: full speed, yaw rate proportional to its bearing."""

    name = "goal_seeker"
    obs_mode = "state"
    action_mode = "skid"

    def __init__(self, gain: float = 2.0):
        self.gain = float(gain)

    def bind(self, env) -> None:
        groups = env.unwrapped.core.obs_groups  # observation layout: group -> slice
        self.bearing = groups["goal"].start + 1  # goal = (distance, bearing)

    def reset(self, env_info, obs) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        turn = np.clip(self.gain * float(obs[self.bearing]), -1.0, 1.0)
        return np.array([1.0, turn], dtype=np.float32)


SCENARIOS = """
[set]
description = "flat drive to a goal 6-10 m ahead, start heading +-10 deg"

[[scenario]]
name = "flat-dry-sand"
env_id = "RoverSlip/FlatTraction-v0"
seed = 7
"""


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--max-steps", type=int, default=None, help="cap each episode (default: the env's limit)")
    p.add_argument("--out", default="results/examples/custom_controller")
    a = p.parse_args(argv)

    CONTROLLERS["goal_seeker"] = GoalSeeker
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scenarios.toml").write_text(textwrap.dedent(SCENARIOS))
    sets = load_scenarios([out / "scenarios.toml"])
    res = evaluate(
        sets,
        ["goal_seeker", "open_loop"],
        out,
        episodes=a.episodes,
        workers=1,
        max_steps=a.max_steps,
        progress=False,
        plots=False,
    )
    print(f"{res.n_run} episodes; per-episode rows in {res.csv_path}; tables in {res.summary_path}")
    text = res.summary_path.read_text()
    table = text.split("## Per scenario set and controller")[1].split("\n\n")[1]
    print(table)


if __name__ == "__main__":
    main()
