# SAC on TerrainFollow-v0, in rl-baselines3-zoo's format:
#   python -m rl_zoo3.train --algo sac --env TerrainFollowRandom-v0 --gym-packages tfenv \
#       --conf-file baselines/hyperparams/sac.yml
# Throughput: 16 envs, two gradient steps per 16 transitions (a replay ratio of 1/8) and 64x64
# networks keep SAC near 1,400 steps/s on one CPU core of a busy 2-core machine (the gradient
# steps cost it all; docs/baselines.md). gamma 0.99 as PPO; a 1M buffer keeps the early crashes.
# Training-only aids as in ppo.yml; "TerrainFollowRandom-v0/<aid>" keys hold `--aid` variants.
TerrainFollowRandom-v0: &sac_defaults
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.99}"
  env_kwargs:
    max_deviation_ft: 300.0
    decision_interval_s: null  # None: every 0.1 s physics step
  env_wrapper:
    - baselines.aids.RandomStarts
  learning_rate: !!float 7.3e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 2
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

TerrainFollowRandom-v0/residual:
  <<: *sac_defaults
  # the settings these variants were tuned with (the first defaults)
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.995}"
  gamma: 0.995
  buffer_size: 300000
  gradient_steps: 1
  n_timesteps: !!float 1e5
  learning_starts: 2000
  learning_rate: !!float 3e-4
  ent_coef: 0.001
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-3.0)"

TerrainFollowRandom-v0/bc:
  <<: *sac_defaults
  # the settings these variants were tuned with (the first defaults)
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.995}"
  gamma: 0.995
  buffer_size: 300000
  gradient_steps: 1
  n_timesteps: !!float 1e5
  learning_starts: 2000
  learning_rate: !!float 3e-4
  bc_episodes: 32
  bc_epochs: 30
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-3.0)"

# The paper terrain's id takes the same settings (its aid variants: the keys above).
TerrainFollow-v0: *sac_defaults
