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
# A first setting for the site (untuned): the Dict observation through MultiInputPolicy and
# a Dict replay buffer, the reward normalised as PPO's entry does, a long horizon (an episode
# is 3,000 steps).
SoilDozeLevel-v0:
  n_timesteps: 100000
  n_envs: 4
  policy: MultiInputPolicy
  normalize: "dict(norm_obs=False, norm_reward=True)"
  learning_rate: 3.0e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.995
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[256, 256])"
