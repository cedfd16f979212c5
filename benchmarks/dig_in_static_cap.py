"""How often ``DigInParams.static_cap`` would bind on the ``-v1`` ids (docs/coupled-model.md,
"Departures": why the cap is an option, not the default)::

    python benchmarks/dig_in_static_cap.py            # static_cap = 3
    python benchmarks/dig_in_static_cap.py 1.0

Per ``-v1`` id: a vector env of 32 rovers (reset seed 1), 120 steps at full rate and 120 steps of
uniform random wheel actions in [-1, 1] (generator seed 0), counting the loaded wheel-steps whose
dig-in target the cap holds (slip >= 0) and those the braking cap holds (slip < 0).
"""

from __future__ import annotations

import sys
import warnings

import numpy as np


def main(argv: list[str]) -> None:
    import gymnasium as gym

    import rover_slip_env

    cap = float(argv[0]) if argv else 3.0
    warnings.simplefilter("ignore")  # the once-per-episode validity warnings
    for env_id in (i for i in rover_slip_env.ENV_IDS if i.endswith("-v1")):
        for mode in ("full rate", "random"):
            env = gym.make_vec(
                env_id, num_envs=32, vectorization_mode="vector_entry_point",
                sim_options={"dig_in": {"static_cap": cap}},
            )  # fmt: skip
            env.reset(seed=1)
            rng = np.random.default_rng(0)
            static = braking = loaded = 0
            for _ in range(120):
                a = np.ones((32, 6)) if mode == "full rate" else rng.uniform(-1, 1, (32, 6))
                env.step(a.astype(np.float32))
                ip = env.unwrapped.core._records()  # the compiled step's records (read only)
                capped = ip.dig_in_capped & ip.loaded
                static += int((capped & (ip.slip >= 0)).sum())
                braking += int((capped & (ip.slip < 0)).sum())
                loaded += int(ip.loaded.sum())
            env.close()
            print(
                f"{env_id} {mode}: static_cap = {cap:g} holds {static / loaded:.1%} of {loaded} loaded "
                f"wheel-steps, the braking cap {braking / loaded:.1%}",
                flush=True,
            )


if __name__ == "__main__":
    main(sys.argv[1:])
