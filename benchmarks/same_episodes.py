"""Record fixed-seed episodes of some ids from one checkout, to compare two checkouts bit for bit
(e.g. that a branch leaves the -v0 ids' behaviour unchanged)::

    python benchmarks/same_episodes.py /path/to/checkout_a a.npz
    python benchmarks/same_episodes.py /path/to/checkout_b b.npz
    python benchmarks/same_episodes.py --compare a.npz b.npz

(run it from outside both checkouts, e.g. ``cd /tmp``, so that each imports its own package).
Each id and obs mode: 150 steps from ``reset(seed=1)``, uniform random wheel actions (generator
seed 0) with every third step a 0.05 command (under 0.1.0's immobilised_min_command), resets
on episode ends; observations, rewards and the terminated/truncated flags are recorded.
"""

from __future__ import annotations

import sys

import numpy as np

IDS = ("RoverSlip/FlatTraction-v0", "RoverSlip/ObstacleCrossing-v0", "RoverSlip/CrossSlope-v0",
       "RoverSlip/SlopeClimb-v1")  # fmt: skip


def record(root: str, out: str) -> None:
    sys.path.insert(0, root)
    import gymnasium as gym

    import rover_slip_env

    assert rover_slip_env.__file__.startswith(root), rover_slip_env.__file__
    res = {}
    for env_id in IDS:
        for mode in ("state", "sensors"):
            env = gym.make(env_id, obs_mode=mode)
            rng = np.random.default_rng(0)
            obs, _ = env.reset(seed=1)
            O, R, T = [obs], [], []
            for k in range(150):
                a = rng.uniform(-1, 1, 6).astype(np.float32) if k % 3 else np.full(6, 0.05, np.float32)
                obs, r, te, tr, _ = env.step(a)
                O.append(obs)
                R.append(r)
                T.append([te, tr])
                if te or tr:
                    obs, _ = env.reset(seed=k)
                    O.append(obs)
            res[f"{env_id}|{mode}|obs"], res[f"{env_id}|{mode}|rew"] = np.array(O), np.array(R)
            res[f"{env_id}|{mode}|term"] = np.array(T)
    np.savez(out, **res)


def compare(a: str, b: str) -> int:
    x, y = np.load(a), np.load(b)
    bad = 0
    for k in x.files:
        same = x[k].shape == y[k].shape and bool(np.array_equal(x[k], y[k]))
        bad += not same
        print(f"{k}: {'identical' if same else 'DIFFERENT'}")
    return 1 if bad else 0


if __name__ == "__main__":
    if sys.argv[1] == "--compare":
        raise SystemExit(compare(sys.argv[2], sys.argv[3]))
    record(sys.argv[1], sys.argv[2])
