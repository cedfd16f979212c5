# SAC hyperparameters, rl-baselines3-zoo format: one entry per env id, `default` for the rest.
# Read by train/train.py (validated: unknown keys are errors, strings are never evaluated) and
# usable as is by rl_zoo3. Plain YAML only (see ppo.yml).

default:
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]

RoverSlip/SlopeClimb-v0:
  env_kwargs:
    obs_mode: sensors
  n_envs: 8
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.995
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
