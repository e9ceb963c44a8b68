# SAC on TerrainFollow-v0, in rl-baselines3-zoo's format:
#   python -m rl_zoo3.train --algo sac --env TerrainFollow-v0 --gym-packages tfenv \
#       --conf-file baselines/hyperparams/sac.yml
# Throughput: 8 envs, one gradient step per 8 transitions (a replay ratio of 1/8) and 64x64
# networks keep SAC near 1,500 steps/s on one idle CPU core (2 steps and 128x128: ~250/s on a
# loaded 2-core machine).
# Training-only aids as in ppo.yml; "TerrainFollow-v0/<aid>" keys hold `--aid` variants.
TerrainFollow-v0: &sac_defaults
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.995}"
  env_kwargs:
    max_deviation_ft: 300.0
  env_wrapper:
    - baselines.aids.RandomStarts
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.995
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

TerrainFollow-v0/residual:
  <<: *sac_defaults
  n_timesteps: !!float 1e5
  learning_starts: 2000
  learning_rate: !!float 3e-4
  ent_coef: 0.001
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-3.0)"

TerrainFollow-v0/bc:
  <<: *sac_defaults
  n_timesteps: !!float 1e5
  learning_starts: 2000
  learning_rate: !!float 3e-4
  bc_episodes: 32
  bc_epochs: 30
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-3.0)"
