hyperparams_file: train/hyperparams/ppo.yml
hyperparams_entry: RoverSlip/SlopeClimb-v0
algo: ppo
env_id: RoverSlip/SlopeClimb-v0
env_kwargs: {obs_mode: sensors}
seed: 0
n_timesteps: 1400000
hyperparams:
  env_kwargs: {obs_mode: sensors}
  n_envs: 16
  n_timesteps: 1400000
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true}
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -0.5
run: {vec_env: auto, eval_freq: 25000, eval_episodes: 14, n_eval_envs: 7, eval_seed: 10000, save_freq: 50000,
  device: cpu, n_threads: 1, tensorboard: true, vec_env_resolved: native}
command: python train/train.py --resume logs/ppo/RoverSlip-SlopeClimb-v0_1 -n 1400000 --max-minutes 16
  --no-progress-bar
argv: [train/train.py, --resume, logs/ppo/RoverSlip-SlopeClimb-v0_1, -n, '1400000', --max-minutes, '16',
  --no-progress-bar]
cwd: /work/main
versions: {python: 3.11.7, platform: Linux-6.18.44-fc-v1607-x86_64-with-glibc2.36, rover_slip_env: 0.1.0,
  gymnasium: 1.4.0, stable_baselines3: 2.9.2, torch: 2.13.0+cpu, numpy: 2.4.6}
git_commit: 503d49e058fb5f6f5a276dce7ef0b9f57673e01a
created: '2026-12-12T05:54:44'
train_wall_s: 1680.6
last_eval: {timesteps: 1326880, mean_reward: 10.22110652923584, success_rate: 0.9285714285714286, best_mean_reward: 10.467325210571289}
history:
- start: '2026-12-12T05:54:44'
  from_step: 0
  argv: [train/train.py, --algo, ppo, --env, RoverSlip/SlopeClimb-v0, --seed, '0', --log-folder, logs,
    --max-minutes, '28', --eval-freq, '25000', --save-freq, '50000', --no-progress-bar]
  end: '2026-12-12T06:06:46'
  to_step: 602112
  wall_s: 720.6
- start: '2026-12-12T06:07:02'
  from_step: 602112
  argv: [train/train.py, --resume, logs/ppo/RoverSlip-SlopeClimb-v0_1, -n, '1400000', --max-minutes, '16',
    --no-progress-bar]
  end: '2026-12-12T06:23:04'
  to_step: 1332160
  wall_s: 960.0
num_timesteps: 1332160
status: stopped at --max-minutes 16.0
