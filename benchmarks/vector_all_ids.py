"""Vector-env env-steps/s at one N for every RoverSlip id (the compiled stepper by default),
with Gymnasium's HalfCheetah-v5 single env timed at the start and at the end of the same run
(the machine's load drifts: the two bound the ratios).

    python benchmarks/vector_all_ids.py [--n 1024] [--backend numba|numpy] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import warnings

import gymnasium as gym

from rover_slip_env.envs import ENV_IDS
from rover_slip_env.tools import bench


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=1024)
    p.add_argument("--steps", type=int, default=3)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--backend", default="numba", choices=("numba", "numpy"))
    p.add_argument("--json", default=None)
    a = p.parse_args()
    from rover_slip_env.envs import OutsideModelWarning

    warnings.simplefilter("ignore", OutsideModelWarning)  # random actions brake -v1 wheels past the cap
    hc0 = bench._gym_env_rate(gym.make("HalfCheetah-v5"), 2000, 3, 50)
    out = {}
    print("| id | env-steps/s | ratio to HalfCheetah (start) | per core |")
    print("|---|---|---|---|")
    for env_id in ENV_IDS:
        r = out[env_id] = bench.vector_env_rate(env_id, a.n, a.steps, a.repeats, backend=a.backend)
        print(f"| {env_id} | {r:,.0f} | {r / hc0:.3g} | {r / 2 / hc0:.3g} |", flush=True)
    hc1 = bench._gym_env_rate(gym.make("HalfCheetah-v5"), 2000, 3, 50)
    print(f"HalfCheetah-v5 steps/s: {hc0:,.0f} at the start, {hc1:,.0f} at the end")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"n": a.n, "backend": a.backend, "halfcheetah": [hc0, hc1], "rates": out}, f, indent=1)


if __name__ == "__main__":
    main()
