# PPO hyperparameters per env id (rl-zoo style). A missing id is an error.
SoilDoze-v0:
  n_envs: 8
  policy: MlpPolicy
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
# The point-mass carrier's lane: SoilDoze-v0's settings.
SoilDozeBlade-v0:
  n_envs: 8
  policy: MlpPolicy
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
SoilDozeParticles-v0:
  n_envs: 2
  policy: MlpPolicy
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_steps: 256
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
