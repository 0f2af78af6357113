# PPO hyperparameters per env id, in rl-zoo3's format: `python -m rl_zoo3.train --algo ppo
# --env SoilDoze-v0 --gym-packages soildoze -conf training/hyperparams/ppo.yml` and
# training/train.py read the same file. A missing id is an error. n_timesteps is the
# training budget (both take -n / --timesteps over it).
# SoilDoze-v0: the reward scaled by its running return (the progress reward is a few
# thousandths per step); a small initial action noise (std 0.08), as a random walk of the
# grade-hold target digs trenches; the learning rate falling linearly to 0, which settles
# the final policy, and a short horizon (gamma 0.97), with which the edge rides closer to
# the grade: 88 % of the scripted return on held-out terrain, against 76 % at a constant
# 3e-4 and gamma 0.99. Scaling the observations too made it worse (README, "Training").
SoilDoze-v0:
  n_timesteps: 1200000
  n_envs: 8
  policy: MlpPolicy
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: lin_3.0e-4
  gamma: 0.97
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.5)"
# The point-mass carrier's lane: reward scaling only, initial action noise std 0.22 (the
# settings of its figures in README, "Training").
SoilDozeBlade-v0:
  n_timesteps: 1200000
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
# The loader with particles: SoilDoze-v0's settings (the particles' task is the same
# lane), a third of its budget (README, "Training").
SoilDozeParticles-v0:
  n_timesteps: 400000
  n_envs: 8
  policy: MlpPolicy
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: lin_3.0e-4
  gamma: 0.97
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.5)"
# The site to level: a Dict observation (MultiInputPolicy, its maps flattened), 5-minute
# episodes of 3,000 steps, so a long horizon (gamma 0.995) and rollouts of 512 steps per
# env; larger layers for the 368 inputs. A first setting, not tuned (README,
# "SoilDozeLevel-v0").
SoilDozeLevel-v0:
  n_timesteps: 600000
  n_envs: 8
  policy: MultiInputPolicy
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[256, 256], log_std_init=-1.0)"
