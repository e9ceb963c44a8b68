# PPO on TerrainFollowRandom-v0 (the train split), in rl-baselines3-zoo's format:
#   python -m rl_zoo3.train --algo ppo --env TerrainFollowRandom-v0 --gym-packages tfenv \
#       --conf-file baselines/hyperparams/ppo.yml
# tfbench train reads the same keys. Training-only aids (evaluation always flies the plain env):
#   env_kwargs.max_deviation_ft: the deviation corridor ends an episode 300 ft off F;
#   RandomStarts: start states drawn per terrain (height above its F(0), Mach) in a box that
#   holds the three paper cases' starts.
# env_kwargs.decision_interval_s is the agent's decision interval: part of the policy, flown
# with it at evaluation (baselines.training.hyperparams.run_env_kwargs).
# Keys "TerrainFollowRandom-v0/<aid>" hold the variants of `tfbench train --aid <aid>` (the zoo
# ignores them).
TerrainFollowRandom-v0: &ppo_defaults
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

# The residual: Optuna's best of 16 trials of 300k steps (benchmarks/tune.py --aid residual;
# docs/results/tune/residual-trials.md): a correction of at most 0.1 of the action range on the
# classical controller, small steps, no reward normalization. It scored 0.9614 on the 6
# validation terrains, which is the classical controller's own 0.9614 there: every trial with
# more authority (0.2-0.5) or larger steps ended below it (0.667-0.957), so the learning adds
# nothing measurable to the controller (docs/baselines.md). Decisions at every 0.1 s physics
# step (the classical controller acts at each one).
TerrainFollowRandom-v0/residual:
  <<: *ppo_defaults
  n_timesteps: !!float 3e5
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': False, 'gamma': 0.998247911605582}"
  env_kwargs: &per_step
    max_deviation_ft: 300.0
    decision_interval_s: null
  env_wrapper:
    - baselines.training.aids.RandomStarts
    - baselines.training.aids.ResidualClassical:
        scale: 0.1
  n_steps: 512
  batch_size: 1024
  gamma: 0.998247911605582
  gae_lambda: 0.98
  n_epochs: 5
  learning_rate: !!float 1.2373375674375031e-05
  clip_range: 0.1
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.7360024381102064)"

# The bc variant keeps the settings it was tuned with: 0.1 s decisions, gamma 0.99.
# Behaviour cloning of the classical controller (bc_episodes demonstrations, bc_epochs epochs)
# before PPO; a small initial noise and learning rate keep PPO from unlearning it at once.
TerrainFollowRandom-v0/bc:
  <<: *ppo_defaults
  n_timesteps: !!float 3e5
  env_kwargs: *per_step
  gamma: 0.99
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.99}"
  learning_rate: !!float 1e-4
  bc_episodes: 32
  bc_epochs: 30
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0)"

# A curriculum of start states along the reference: half the episodes start at a random
# x0 in [0, 0.9 Xf] on F + the drawn height, flying along F (baselines.training.aids.RandomStarts).
TerrainFollowRandom-v0/curriculum:
  <<: *ppo_defaults
  env_wrapper:
    - baselines.training.aids.RandomStarts:
        along_reference: 0.5

# Potential-based progress shaping (baselines.training.aids.ProgressShaping): gamma must be the
# algorithm's, phi the env's; the optimum is unchanged (Ng et al. 1999).
TerrainFollowRandom-v0/shaping:
  <<: *ppo_defaults
  vec_env_wrapper:
    - baselines.training.aids.ProgressShaping:
        gamma: 0.999
        phi: 0.5

# Learning from the optimum (baselines.imitation). bc-optimal: BC on the optimal flights of
# demo_terrains train terrains; dagger: then dagger_iterations rounds of DAgger with each
# terrain's optimum as the expert. 256x256 networks, 6 iterations and 30 epochs per refit
# took DAgger from 0.74 (64x64, 4 iterations, 20 epochs) to 0.92 mean J*/(J + penalty) on
# test-0000..0009 (one seed; docs/learning_from_the_optimum.md).
# Measured at 0.1 s decisions and gamma 0.99 (the PPO defaults before the 0.5 s / 0.999
# tuning); the tuned interval is untried with these aids.
TerrainFollowRandom-v0/bc-optimal: &ppo_imitation
  <<: *ppo_defaults
  env_kwargs: *per_step
  gamma: 0.99
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.99}"
  demo_terrains: 16
  bc_optimal_epochs: 50
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.0)"

# DAgger: Optuna's best of 15 trials (benchmarks/tune.py --aid dagger; 10 validation terrains;
# docs/results/tune/dagger-trials.md): decisions every 0.5 s, 32 demonstration terrains, BC
# for 100 epochs, then 4 DAgger iterations of 32 flights refitted for 50 epochs: 0.929 against
# 0.811 for the previous settings (16 terrains, 6 x 8 flights, 30 and 50 epochs). The interval
# matters most: an A/B of it alone on seeds 0 and 1 (mean J*/J on test-0000..0019) gave
# 0.899 / 0.908 at 0.5 s against 0.743 / 0.623 at 0.1 s. docs/learning_from_the_optimum.md
# expert_terminal_margin: the expert's optimum aims this share of each terminal tolerance inside
# the box (its arrival on the box's faces put the learner's errors outside): Optuna's best of 10
# trials of it alone (benchmarks/tune.py --aid dagger --space arrival; 10 validation terrains,
# docs/results/tune/dagger-arrival-trials.md), 0.956 against 0.929 at 0; on the 100 test
# terrains, 5 seeds: 0.953 [0.951, 0.955] IQM, 71 % success (docs/results/dagger).
TerrainFollowRandom-v0/dagger:
  <<: *ppo_imitation
  env_kwargs:
    max_deviation_ft: 300.0
    decision_interval_s: 0.5
  demo_terrains: 32
  bc_optimal_epochs: 100
  dagger_iterations: 4
  dagger_episodes: 32
  dagger_epochs: 50
  expert_terminal_margin: 0.9288725085410241
  # 0: the labels track the terrain's optimum from the learner's state; k >= 1 re-solves it from
  # there every k decisions (MPCPolicy): 0.83 at k = 2, 0.94 with bc_past_bounds, 2 seeds, 100
  # test terrains, against 0.953 (docs/learning_from_the_optimum.md)
  expert_resolve_every: 0

# PPO fine-tuning of the clone (bc-optimal+ft) or of the DAgger policy (dagger+ft). Against
# the unlearning of ppo+bc (0.74 after cloning, 0.25 after PPO): the critic is pre-trained on
# the expert's returns-to-go first, the policy starts at log_std ft_log_std, the learning rate
# is low, the observation statistics stay those of the demonstrations, and a BC term toward
# the demonstrations decays from bc_reg_coef to 0 over the first bc_reg_fraction of the run.
# init_run: <a finished bc-optimal/dagger run> starts from that clone instead of cloning again.
TerrainFollowRandom-v0/bc-optimal+ft: &ppo_finetune
  <<: *ppo_imitation
  n_timesteps: !!float 1e6
  learning_rate: !!float 1e-4
  critic_epochs: 30
  ft_log_std: -2.5
  bc_reg_coef: 1.0
  bc_reg_fraction: 0.5

TerrainFollowRandom-v0/dagger+ft:
  <<: *ppo_finetune
  dagger_iterations: 6
  dagger_episodes: 8
  dagger_epochs: 30

# The paper terrain's id takes the same settings (its aid variants: the keys above).
TerrainFollow-v0: *ppo_defaults
