# SAC hyperparameters per env id, in rl-zoo3's format (see ppo.yml). A missing id is an
# error. The budget is train.py's former default (untuned: on SoilDoze-v0 SAC dug in,
# README, "Training").
SoilDoze-v0:
  n_timesteps: 200000
  n_envs: 4
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[128, 128])"
SoilDozeBlade-v0:
  n_timesteps: 200000
  n_envs: 4
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[128, 128])"
