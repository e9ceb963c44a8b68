# PPO on the mixed train splits: the default tier's 10,000 train terrains and the extreme tier's
# 10,000 (tfenv.mixture.TerrainMixture, "default+extreme": each reset draws one of the 20,000,
# so each tier half of the time; docs/terrain.md): baselines/hyperparams/ppo.yml's defaults,
# unchanged but for the generator, as ppo-extreme.yml:
#   tfbench train --algo ppo --hyperparams baselines/hyperparams/ppo-mixed.yml --vec-env native
# (env_kwargs.terrain_generator takes a difficulty name; the corridor of 300 ft holds the
# optimum, whose largest deviation from F on the first 100 extreme test terrains is 95 ft).
TerrainFollowRandom-v0:
  # Tuned with Optuna on the held-out validation terrains of the train split
  # (benchmarks/tune.py; space, trials and commands in docs/baselines.md): decisions every
  # 0.5 s (5 physics steps of 0.1 s) and gamma 0.999 (a ~500 s horizon: the whole flight)
  # won 7 trials of 500k steps (validation score 0.163 vs 0.022 for the old 0.1 s / 0.99) and
  # scored 0.163 / 0.205 / 0.332 on seeds 0 / 1 / 2 at 500k steps.
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  n_envs: 32
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.999}"
  env_kwargs:
    max_deviation_ft: 300.0
    decision_interval_s: 0.5
    terrain_generator: default+extreme  # both tiers' train splits (docs/terrain.md)
  env_wrapper:
    - baselines.training.aids.RandomStarts
  n_steps: 256
  batch_size: 1024
  gamma: 0.999
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.0)"
