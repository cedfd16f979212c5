# PPO hyperparameters, rl-baselines3-zoo format: one entry per env id, `default` for the rest.
# Read by train/train.py (validated: unknown keys are errors, strings are never evaluated) and
# usable as is by rl_zoo3 (`python -m rl_zoo3.train -conf train/hyperparams/ppo.yml ...`).
# Plain YAML only: policy_kwargs is a mapping (net_arch: [64, 64]); train/train.py also takes
# `activation_fn: tanh|relu|...` (looked up in a whitelist), which rl_zoo3 would pass on as a
# string, so the entries below keep SB3's default activation (tanh for PPO).
# Schedules: `lin_<float>` decays linearly to 0 (the zoo's notation).

default:
  n_envs: 8
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]

# Slip-aware traction for slope climbing on what a real rover measures (obs_mode sensors:
# IMU, encoders, visual odometry, odometry-estimated goal; no slip or sinkage).
RoverSlip/SlopeClimb-v0:
  env_kwargs:
    obs_mode: sensors
  n_envs: 16
  n_timesteps: !!float 6e5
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

# The same task on the coupled model (-v1: wheel rates set the slip; sinkage is state). Its
# sensors observation adds the six axle torques (21 values), the lever a slip- or
# sinkage-aware policy can read. Same hyperparameters as -v0 (issue 11: retrained policy).
RoverSlip/SlopeClimb-v1:
  env_kwargs:
    obs_mode: sensors
  n_envs: 16
  n_timesteps: !!float 1.4e6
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
