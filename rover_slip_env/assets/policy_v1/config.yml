hyperparams_file: /work/main/train/hyperparams/ppo.yml
hyperparams_entry: RoverSlip/SlopeClimb-v1
algo: ppo
env_id: RoverSlip/SlopeClimb-v1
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
command: python train/train.py --algo ppo --env RoverSlip/SlopeClimb-v1 --seed 0 --log-folder /work/train_v1r
  --max-minutes 95 --eval-freq 25000 --save-freq 50000 --no-progress-bar --n-threads 1
argv: [train/train.py, --algo, ppo, --env, RoverSlip/SlopeClimb-v1, --seed, '0', --log-folder, /work/train_v1r,
  --max-minutes, '95', --eval-freq, '25000', --save-freq, '50000', --no-progress-bar, --n-threads, '1']
cwd: /work/main
versions: {python: 3.11.7, platform: Linux-6.18.44-fc-v2771-x86_64-with-glibc2.36, rover_slip_env: 0.1.0,
  gymnasium: 1.4.0, stable_baselines3: 2.9.2, torch: 2.13.0+cpu, numpy: 2.4.6}
git_commit: 499201a96483e239a2aa6ed7a23169bb8a86e738
history:
- start: '2026-12-17T05:11:02'
  from_step: 0
  argv: [train/train.py, --algo, ppo, --env, RoverSlip/SlopeClimb-v1, --seed, '0', --log-folder, /work/train_v1r,
    --max-minutes, '95', --eval-freq, '25000', --save-freq, '50000', --no-progress-bar, --n-threads, '1']
  end: '2026-12-17T05:53:31'
  to_step: 1400000
  wall_s: 2541.9
created: '2026-12-17T05:11:02'
num_timesteps: 1400000
status: finished
train_wall_s: 2541.9
last_eval: {timesteps: 1399552, mean_reward: -0.08232797682285309, success_rate: 0.6428571428571429, best_mean_reward: 2.3116672039031982}
