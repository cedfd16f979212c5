"""Train PPO for a few hundred steps on the native vector env (N rovers in one batched stepper).

    python examples/ppo_vector.py --n-envs 8 --steps 2048

``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` builds the native vector
env; Stable-Baselines3 needs its own VecEnv interface, which ``rover_slip_env.wrappers.sb3``
provides (``make_vec_env``: the same adapter the training script uses). Needs the ``train`` extra.
For real training use ``python train/train.py --algo ppo --env ...``.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="RoverSlip/FlatTraction-v0")
    p.add_argument("--n-envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=512, help="total environment steps")
    p.add_argument("--n-steps", type=int, default=64, help="PPO rollout length per env")
    p.add_argument("--out", default="results/examples/ppo_flat.zip")
    a = p.parse_args(argv)

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    import rover_slip_env  # noqa: F401
    from rover_slip_env.serialization import save_vecnormalize_stats
    from rover_slip_env.wrappers.sb3 import make_vec_env  # the SB3 adapter of the native vector env

    venv, kind = make_vec_env(a.env, a.n_envs, {"obs_mode": "sensors"})
    venv = VecNormalize(VecMonitor(venv), norm_obs=True, norm_reward=True)
    model = PPO("MlpPolicy", venv, n_steps=a.n_steps, batch_size=a.n_steps, n_epochs=2, seed=0, verbose=0)
    model.learn(total_timesteps=a.steps)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    model.save(a.out)
    # the normalisation statistics beside the model, pickle-free (what train.py and the
    # evaluation's ppo:PATH controller read)
    save_vecnormalize_stats(venv, Path(a.out).with_name("vecnormalize.npz"))
    print(f"PPO on {a.env} ({kind} vector env, {a.n_envs} envs): {model.num_timesteps} steps, saved {a.out}")
    venv.close()


if __name__ == "__main__":
    main()
