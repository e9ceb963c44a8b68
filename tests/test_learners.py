"""Learners that use the optimum: the Minari demonstrations, BC, DAgger, fine-tuning; TQC/CrossQ."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import optimal.optima

pytest.importorskip("stable_baselines3")
minari = pytest.importorskip("minari", reason="the demos extra (minari) is not installed")

from baselines.cli import UserError, main  # noqa: E402
from baselines.training import cloning, finetuning, hyperparams, imitation  # noqa: E402
from baselines.training import demos as demos_mod  # noqa: E402
from baselines.training.loading import load_run_policy  # noqa: E402

pytestmark = [
    pytest.mark.filterwarnings("ignore::DeprecationWarning"),
    pytest.mark.filterwarnings("ignore:.*GPU.*:UserWarning"),
]

SMALL = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 2,
         "policy_kwargs": "dict(net_arch=dict(pi=[16], vf=[16]), log_std_init=-1.0)"}
SMALL_OFF_POLICY = {"n_envs": 2, "learning_starts": 50, "batch_size": 32, "buffer_size": 2000}
SMALL_IMITATION = {"demo_terrains": 1, "bc_optimal_epochs": 5, "dagger_iterations": 1,
                   "dagger_episodes": 1, "dagger_epochs": 2, "critic_epochs": 3,
                   # the dataset fixture's interval (the shipped dagger entry decides every 0.5 s)
                   "env_kwargs": {"max_deviation_ft": 300.0, "decision_interval_s": None}}


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory) -> Path:
    """The optimal flight of train terrain 0 (one solve per test session)."""
    out = tmp_path_factory.mktemp("demos")
    return demos_mod.write_demos("train", 1, out, progress=False)


def _small_file(tmp_path: Path, algo: str, extra: dict) -> Path:
    table = yaml.safe_load((hyperparams.HYPERPARAMS_DIR / f"{algo}.yml").read_text())
    for key in table:
        table[key].update(extra)
    path = tmp_path / f"{algo}-small.yml"
    path.write_text(yaml.safe_dump(table))
    return path


def _ppo(seed: int = 0, cls=None):
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("TerrainFollow-v0")]), gamma=0.99)
    model = (cls or PPO)("MlpPolicy", venv, n_steps=64, batch_size=64, seed=seed, device="cpu",
                policy_kwargs={"net_arch": {"pi": [32], "vf": [32]}})
    return model, venv


# ---------------------------------------------------------------- the dataset
def test_dataset_round_trip(dataset_dir, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(dataset_dir.parent))
    dataset = minari.load_dataset(dataset_dir.name)
    assert dataset.total_episodes == 1
    episode = next(dataset.iterate_episodes())
    meta = dataset.storage.metadata
    assert meta["terrain_ids"] == ["train-0000"]
    assert meta["decision_interval_s"] == pytest.approx(0.1)
    assert meta["tfenv_env_id"] == "TerrainFollowRandom-v0"
    assert dataset.spec.env_spec.id == "TerrainFollowRandom-v0"
    # a re-flight of the same optimum sees the same observations and takes the same actions
    solution = demos_mod.terrain_solution("train", 0, dataset_dir.parent / "optima-cache")
    again = demos_mod.fly_optimum("train", 0, solution, {})
    np.testing.assert_array_equal(episode.observations, again["observations"])
    np.testing.assert_array_equal(episode.actions, again["actions"])
    assert episode.terminations[-1] and not episode.terminations[:-1].any()
    # the expert's (smooth) optimum is re-flown within 2 % (OptimalPolicy aims its arrival inside
    # the tolerance box: +1.1 % on train-0000), and it is no better than the benchmark's relaxed
    # J* of the same terrain
    assert -np.sum(episode.rewards) == pytest.approx(meta["optimal_costs"][0], rel=2e-2)
    assert meta["expert"].startswith("smooth")
    relaxed = optimal.optima.solve_terrain("train-0000", dataset_dir.parent / "optima-cache")[0]
    assert meta["optimal_costs"][0] >= relaxed.priced_cost * (1 - 1e-4)
    arrays = demos_mod.demo_arrays(dataset)
    assert len(arrays["obs"]) == len(arrays["actions"]) == dataset.total_steps
    np.testing.assert_array_equal(arrays["next_obs"][:-1], arrays["obs"][1:])


def test_dataset_of_another_version_or_interval_is_refused(dataset_dir, tmp_path):
    with pytest.raises(demos_mod.DemoMismatchError, match=r"0\.1 s.*every 0\.5 s"):
        demos_mod.load_demos(dataset_dir, decision_interval_s=0.5)
    copy = tmp_path / dataset_dir.name
    import shutil

    shutil.copytree(dataset_dir, copy)
    meta_path = copy / "data" / "metadata.json"
    meta = json.loads(meta_path.read_text())
    meta["tfenv_version"] = "0.0.1"
    meta_path.write_text(json.dumps(meta))
    import tfenv

    with pytest.raises(demos_mod.DemoMismatchError, match=f"0.0.1.*{tfenv.__version__}"):
        demos_mod.load_demos(tmp_path)
    with pytest.raises(FileNotFoundError, match="no tfenv demonstration dataset"):
        demos_mod.load_demos(tmp_path / "nothing")


def test_demos_at_a_longer_decision_interval(dataset_dir, tmp_path):
    path = demos_mod.write_demos("train", 1, tmp_path, decision_interval_s=0.5,
                                 cache_dir=dataset_dir.parent / "optima-cache", progress=False)
    coarse = demos_mod.load_demos(path, decision_interval_s=0.5)
    fine = demos_mod.load_demos(dataset_dir)
    assert coarse.recover_environment().unwrapped.decision_interval_s == pytest.approx(0.5)
    assert coarse.storage.metadata["tfenv_env_kwargs"]["decision_interval_s"] == pytest.approx(0.5)
    # five physics steps per decision: a fifth of the decisions, the same flight (J within 3 %)
    assert coarse.total_steps == pytest.approx(fine.total_steps / 5, abs=2)
    coarse_j = -next(coarse.iterate_episodes()).rewards.sum()
    assert coarse_j == pytest.approx(-next(fine.iterate_episodes()).rewards.sum(), rel=0.03)


def test_demos_under_a_relative_out_directory(dataset_dir, tmp_path, monkeypatch):
    # Minari joined a relative datasets path onto itself (found by `tfbench run --out DIR`)
    monkeypatch.chdir(tmp_path)
    path = demos_mod.write_demos("train", 1, Path("relative") / "demos",
                                 cache_dir=dataset_dir.parent / "optima-cache", progress=False)
    assert path == (tmp_path / "relative" / "demos" / path.name)
    assert demos_mod.load_demos(path).total_steps == demos_mod.load_demos(dataset_dir).total_steps


@pytest.mark.parametrize("interval", [0.25, 0.0, -0.1, float("nan")])
def test_decision_interval_must_be_whole_physics_steps(interval, tmp_path, capsys):
    with pytest.raises(ValueError, match=r"whole multiple of the physics step 0\.1 s"):
        demos_mod.decision_env_kwargs(interval)
    assert main(["demos", "--n", "1", "--out", str(tmp_path), "--decision-interval",
                 str(interval)]) == 2
    assert "decision_interval_s" in capsys.readouterr().err


def test_demos_refuses_bad_n_and_an_existing_dataset(dataset_dir, capsys):
    assert main(["demos", "--n", "0", "--out", str(dataset_dir.parent)]) == 2
    assert "n must be in [1," in capsys.readouterr().err
    with pytest.raises(UserError, match="already holds a dataset"):
        demos_mod.write_demos("train", 1, dataset_dir.parent, progress=False)


# ---------------------------------------------------------------- BC, DAgger, the critic
def test_bc_reduces_the_action_error_on_the_demos(dataset_dir):
    arrays = demos_mod.demo_arrays(demos_mod.load_demos(dataset_dir))
    model, venv = _ppo()
    cloning.set_obs_stats(venv, arrays["obs"])
    before = cloning.action_error(model, venv, arrays["obs"], arrays["actions"])
    cloning.fit_actions(model, venv, arrays["obs"], arrays["actions"], epochs=100, seed=0)
    after = cloning.action_error(model, venv, arrays["obs"], arrays["actions"])
    assert after < 0.25 * before


def test_bc_flies_the_expert_s_saturated_controls_exactly(dataset_dir):
    # Issue 10: BC targets are clipped to +-0.97 (a tanh actor's range), so a PPO clone flies a
    # throttle of ~0.985 / ~0.015 where the optimum's bang-bang schedule is 1 / 0;
    # bc_past_bounds fits PPO's mean past the bounds (measured: no better score, off by default).
    arrays = demos_mod.demo_arrays(demos_mod.load_demos(dataset_dir))
    model, venv = _ppo()
    cloning.set_obs_stats(venv, arrays["obs"])
    cloning.fit_actions(model, venv, arrays["obs"], arrays["actions"], epochs=100, seed=0,
                          past_bounds=True)
    flown, _ = model.predict(cloning.normalized_obs(venv, arrays["obs"]), deterministic=True)
    expert_eta = arrays["actions"][:, 1]
    for bound in (-1.0, 1.0):
        at_bound = np.abs(expert_eta - bound) <= cloning._AT_BOUND
        assert at_bound.sum() > 20, "the demonstration has bang-bang throttle arcs"
        assert np.mean(flown[at_bound, 1] == bound) > 0.75  # ~0 with the old 0.97 targets
    inside = np.abs(expert_eta) < 1.0 - cloning._AT_BOUND
    assert np.all(cloning.bc_targets(model, arrays["actions"], True)[inside, 1] == expert_eta[inside])
    assert np.abs(cloning.bc_targets(model, arrays["actions"])).max() <= cloning._ACTION_LIMIT


def _one_dagger_iteration(dataset_dir, monkeypatch, **kwargs):
    """One DAgger iteration of one flight on train-0000; (demos, solution, model, venv, log,
    [(expert, (states, labels, event)) of each labelled flight])."""
    arrays = demos_mod.demo_arrays(demos_mod.load_demos(dataset_dir))
    solution = demos_mod.terrain_solution("train", 0, dataset_dir.parent / "optima-cache")
    model, venv = _ppo()
    cloning.set_obs_stats(venv, arrays["obs"])
    seen = []
    flight = cloning._labelled_flight
    monkeypatch.setattr(cloning, "_labelled_flight",
                        lambda *a, **k: seen.append((a[1], flight(*a, **k))) or seen[-1][1])
    log = cloning.dagger(model, venv, arrays, {0: solution}, {"max_deviation_ft": 300.0},
                         iterations=1, episodes=1, epochs=1, seed=0, **kwargs)
    return arrays, solution, model, venv, log, seen


def test_dagger_aggregates_expert_labels(dataset_dir, monkeypatch):
    from baselines.policies.optimal import OptimalPolicy

    arrays, solution, model, venv, log, seen = _one_dagger_iteration(dataset_dir, monkeypatch)
    _, (states, labels, _) = seen[0]
    row = log["iterations"][0]
    assert row["aggregate"] == len(arrays["obs"]) + len(states) == len(arrays["obs"]) + row["env_steps"]
    # the labels are the expert's actions at the learner's states (a fresh expert, same order)
    env = demos_mod.make_demo_env("train", 0, {})
    expert = OptimalPolicy(solution, scenario=env.unwrapped.scenario)
    np.testing.assert_allclose(labels, [expert.predict(s)[0] for s in states], atol=1e-6)
    learner_actions = cloning._learner(model, venv).predict(states)[0]
    assert not np.allclose(learner_actions, labels, atol=1e-3)  # the learner's states, relabelled


def test_a_re_solving_dagger_expert_labels_the_optimum_from_the_learner_s_state(dataset_dir, monkeypatch):
    # expert_resolve_every k: the labels come from an MPCPolicy that re-solves the smooth optimum
    # from the learner's own state every k decisions, not from the terrain's fixed plan.
    from baselines.policies.mpc import MPCPolicy
    from baselines.policies.optimal import OptimalPolicy

    _, solution, _, _, log, seen = _one_dagger_iteration(dataset_dir, monkeypatch, resolve_every=10,
                                                         terminal_margin=0.5)
    teacher, (states, labels, _) = seen[0]
    assert isinstance(teacher, MPCPolicy) and teacher.every == 10 and teacher.terminal_margin == 0.5
    row = log["iterations"][0]
    assert row["expert_resolves"] == teacher.statistics()["resolves"] >= len(states) // 10 - 1 > 0
    assert row["expert_failures"] == teacher.statistics()["failures"]
    env = demos_mod.make_demo_env("train", 0, {})
    fixed = OptimalPolicy(solution, scenario=env.unwrapped.scenario)
    fixed_labels = np.array([fixed.predict(s)[0] for s in states])
    assert np.abs(labels - fixed_labels).max() > 1e-3  # re-solved plans, not the terrain's one
    with pytest.raises(ValueError, match="takes no speed_feedback"):
        demos_mod.expert(solution, env, 0.1, speed_feedback=True, resolve_every=2)


def test_critic_pretraining_lowers_the_value_loss(dataset_dir):
    arrays = demos_mod.demo_arrays(demos_mod.load_demos(dataset_dir))
    model, venv = _ppo()
    cloning.set_obs_stats(venv, arrays["obs"])
    log = finetuning.pretrain_critic(model, venv, arrays, gamma=0.99, epochs=200, seed=0)
    assert log["value_loss_after"] < 0.2 * log["value_loss_before"]
    # the policy is frozen: its mean action did not move
    model2, _ = _ppo()
    import torch

    x = torch.as_tensor(cloning.normalized_obs(venv, arrays["obs"][:50]))
    with torch.no_grad():
        np.testing.assert_array_equal(model.policy.get_distribution(x).distribution.mean.numpy(),
                                      model2.policy.get_distribution(x).distribution.mean.numpy())


def test_discounted_returns_restart_at_each_episode():
    returns = finetuning.discounted_returns(np.array([1.0, 1.0, 2.0, 2.0]), np.array([0, 0, 1, 1]), 0.5)
    np.testing.assert_allclose(returns, [1.5, 1.0, 3.0, 2.0])


def test_bc_regularizer_decays_to_zero():
    model, venv = _ppo(cls=finetuning.RegularizedPPO)
    model.set_demonstrations(np.zeros((4, 21)), np.zeros((4, 2)), coef=2.0, fraction=0.5)
    model._current_progress_remaining = 1.0
    assert model.bc_coefficient() == pytest.approx(2.0)
    model._current_progress_remaining = 0.75
    assert model.bc_coefficient() == pytest.approx(1.0)
    model._current_progress_remaining = 0.2
    assert model.bc_coefficient() == 0.0
    with pytest.raises(ValueError, match=r"bc_reg_fraction must be in \(0, 1\]"):
        model.set_demonstrations(np.zeros((4, 21)), np.zeros((4, 2)), coef=1.0, fraction=0.0)


@pytest.mark.parametrize("key, value, message", [
    ("expert_speed_feedback", "yes", r"expert_speed_feedback must be true, false or 'excess', got 'yes'"),
    ("bc_past_bounds", 1, r"bc_past_bounds must be true or false, got 1"),
    ("dagger_iterations", 1.5, r"dagger_iterations must be an integer >= 0, got 1.5"),
    ("expert_resolve_every", -1, r"expert_resolve_every must be an integer >= 0, got -1"),
])
def test_imitation_keys_are_checked(key, value, message):
    with pytest.raises(ValueError, match=message):
        imitation.imitation_params({key: value})


def test_a_re_solving_expert_and_speed_feedback_are_refused_together():
    with pytest.raises(ValueError, match="expert_resolve_every and expert_speed_feedback are two experts"):
        imitation.imitation_params({"expert_resolve_every": 2, "expert_speed_feedback": "excess"})
    assert imitation.imitation_params({})["expert_resolve_every"] == 0


# ---------------------------------------------------------------- through the CLI
@pytest.mark.parametrize("aid", ["bc-optimal", "dagger", "bc-optimal+ft", "dagger+ft"])
def test_imitation_aids_train_through_the_cli(aid, dataset_dir, tmp_path, capsys):
    path = _small_file(tmp_path, "ppo", {**SMALL, **SMALL_IMITATION, "demos": str(dataset_dir)})
    assert main(["train", "--algo", "ppo", "--aid", aid, "--timesteps", "256", "--out",
                 str(tmp_path), "--hyperparams", str(path), "--eval-freq", "0", "--eval-terrains", "0"]) == 0
    run_dir = tmp_path / f"ppo-{aid}-seed0"
    log = json.loads((run_dir / "imitation.json").read_text())
    assert log["action_error_bc"] < log["action_error_initial"]
    done = json.loads((run_dir / "done.json").read_text())
    if aid.endswith("+ft"):
        assert done["steps"] >= 256
        assert log["critic"]["value_loss_after"] < log["critic"]["value_loss_before"]
    else:  # imitation only: the env steps are the demonstrations and the DAgger flights
        assert done["steps"] == log["demo_transitions"] + log.get("dagger", {}).get("dagger_env_steps", 0)
    assert ("dagger" in log) == aid.startswith("dagger")
    policy = load_run_policy(run_dir)
    assert policy.predict(np.zeros(21, dtype=np.float32))[0].shape == (2,)


def test_fine_tuning_starts_from_a_finished_clone_run(dataset_dir, tmp_path, capsys):
    path = _small_file(tmp_path, "ppo", {**SMALL, **SMALL_IMITATION, "demos": str(dataset_dir)})
    base = ["train", "--algo", "ppo", "--timesteps", "128", "--out", str(tmp_path),
            "--hyperparams", str(path), "--eval-freq", "0", "--eval-terrains", "0"]
    assert main([*base, "--aid", "bc-optimal"]) == 0
    clone = tmp_path / "ppo-bc-optimal-seed0"
    init = _small_file(tmp_path, "ppo", {**SMALL, **SMALL_IMITATION, "demos": str(dataset_dir),
                                         "init_run": str(clone)})
    assert main([*base, "--aid", "bc-optimal+ft", "--hyperparams", str(init)]) == 0
    log = json.loads((tmp_path / "ppo-bc-optimal+ft-seed0" / "imitation.json").read_text())
    assert log["init_run"] == str(clone)
    assert log["action_error_bc"] == json.loads((clone / "imitation.json").read_text())["action_error_bc"]
    # a run of another aid is not a clone to start from
    assert main([*base, "--aid", "dagger+ft", "--hyperparams", str(init)]) == 2
    assert "must be a finished ppo --aid dagger run" in capsys.readouterr().err
    assert not (tmp_path / "ppo-dagger+ft-seed0").exists()  # refused before anything is written


@pytest.mark.parametrize("algo", ["sac", "crossq"])
def test_off_policy_fine_tuning_seeds_the_buffer_and_fits_the_critic_only(algo, dataset_dir,
                                                                           tmp_path, capsys):
    if algo == "crossq":
        pytest.importorskip("sb3_contrib", reason="the contrib extra (sb3-contrib) is not installed")
    extra = {**SMALL_OFF_POLICY, **SMALL_IMITATION, "demos": str(dataset_dir),
             "policy_kwargs": "dict(net_arch=[16])", "buffer_size": 5000,
             # the dataset's 0.1 s decisions (crossq.yml's default interval is 0.2 s)
             "env_kwargs": {"max_deviation_ft": 300.0, "decision_interval_s": None}}
    path = _small_file(tmp_path, algo, extra)
    base = ["train", "--algo", algo, "--aid", "bc-optimal+ft", "--timesteps", "64", "--out",
            str(tmp_path), "--hyperparams", str(path), "--eval-freq", "0", "--eval-terrains", "0"]
    assert main(base) == 0
    log = json.loads((tmp_path / f"{algo}-bc-optimal+ft-seed0" / "imitation.json").read_text())
    demos = log["demo_transitions"]
    assert log["off_policy"]["replay_demos"] == demos // 2 * 2  # 2 envs per buffer slot
    assert log["off_policy"]["q_gradient_steps"] == 3 * max(1, log["off_policy"]["replay_demos"] // 32)
    assert log["action_error_bc"] < log["action_error_initial"]
    # init_run is PPO's: an off-policy run clones its own actor
    init = _small_file(tmp_path, algo, {**extra, "init_run": str(tmp_path)})
    assert main([*base[:9], "--name", "refused", "--hyperparams", str(init)]) == 2
    assert "clones its own actor" in capsys.readouterr().err


def test_pretrain_q_moves_the_critic_and_not_the_actor(dataset_dir):
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("TerrainFollow-v0")]), gamma=0.99)
    model = SAC("MlpPolicy", venv, batch_size=32, buffer_size=5000, seed=0, device="cpu",
                policy_kwargs={"net_arch": [16]}, ent_coef="auto_0.01")
    arrays = demos_mod.demo_arrays(demos_mod.load_demos(dataset_dir))
    cloning.set_obs_stats(venv, arrays["obs"])
    assert finetuning.seed_replay_buffer(model, arrays) == len(arrays["obs"])
    assert model.replay_buffer.size() == len(arrays["obs"])
    np.testing.assert_array_equal(model.replay_buffer.observations[:3, 0], arrays["obs"][:3])
    actor = {k: v.clone() for k, v in model.actor.state_dict().items()}
    critic = {k: v.clone() for k, v in model.critic.state_dict().items()}
    alpha = model.log_ent_coef.detach().clone()
    log = finetuning.pretrain_q(model, 20)
    assert log["q_gradient_steps"] == 20 and log["critic_loss"] > 0
    for k, v in model.actor.state_dict().items():
        assert torch.equal(v, actor[k]), k
    assert torch.equal(model.log_ent_coef.detach(), alpha)
    assert any(not torch.equal(v, critic[k]) for k, v in model.critic.state_dict().items())


def test_the_off_policy_bc_regularizer_holds_the_actor_near_the_demonstrations(dataset_dir):
    """RegularizedSAC: with coef 0 it is SAC bit for bit; with coef > 0 the actor ends nearer the
    demonstrations' actions than plain SAC's after the same updates."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    arrays = demos_mod.demo_arrays(demos_mod.load_demos(dataset_dir))

    def trained(coef):
        venv = VecNormalize(DummyVecEnv([lambda: gym.make("TerrainFollow-v0")]), gamma=0.99)
        model = finetuning.regularized(SAC)(
            "MlpPolicy", venv, batch_size=32, buffer_size=5000, seed=0, device="cpu",
            learning_rate=3e-3, policy_kwargs={"net_arch": [16]}, ent_coef="auto_0.01")
        cloning.set_obs_stats(venv, arrays["obs"])
        finetuning.seed_replay_buffer(model, arrays)
        model.set_demonstrations(cloning.normalized_obs(venv, arrays["obs"]), arrays["actions"],
                                 coef=coef, fraction=1.0)
        model.set_logger(configure(None, []))
        torch.manual_seed(0)
        model.train(gradient_steps=60, batch_size=32)
        return model, venv

    plain_model, plain_venv = trained(0.0)
    reference = SAC("MlpPolicy", plain_venv, batch_size=32, buffer_size=5000, seed=0,
                    device="cpu", learning_rate=3e-3, policy_kwargs={"net_arch": [16]},
                    ent_coef="auto_0.01")
    finetuning.seed_replay_buffer(reference, arrays)
    reference.set_logger(configure(None, []))
    torch.manual_seed(0)
    reference.train(gradient_steps=60, batch_size=32)
    for k, v in reference.actor.state_dict().items():
        assert torch.equal(v, plain_model.actor.state_dict()[k]), k
    held_model, held_venv = trained(20.0)
    assert "train/bc_reg_loss" in held_model.logger.name_to_value
    held = cloning.action_error(held_model, held_venv, arrays["obs"], arrays["actions"])
    plain = cloning.action_error(plain_model, plain_venv, arrays["obs"], arrays["actions"])
    assert held < 0.5 * plain
    with pytest.raises(ValueError, match="bc_reg_coef"):
        held_model.set_demonstrations(arrays["obs"][:4], arrays["actions"][:4], coef=-1.0, fraction=1.0)


@pytest.mark.parametrize("algo", ["tqc", "crossq"])
def test_contrib_algorithms_train_through_the_cli(algo, tmp_path):
    pytest.importorskip("sb3_contrib", reason="the contrib extra (sb3-contrib) is not installed")
    net = "dict(net_arch=[16], log_std_init=-1.0)"
    path = _small_file(tmp_path, algo, {**SMALL_OFF_POLICY, "policy_kwargs": net})
    assert main(["train", "--algo", algo, "--timesteps", "200", "--out", str(tmp_path),
                 "--hyperparams", str(path), "--eval-freq", "0", "--eval-terrains", "0",
                 "--checkpoint-freq", "100"]) == 0
    run_dir = tmp_path / f"{algo}-none-seed0"
    assert (run_dir / "checkpoint" / "replay_buffer.pkl").exists()
    policy = load_run_policy(run_dir)
    assert policy.predict(np.zeros(21, dtype=np.float32))[0].shape == (2,)


def test_unknown_hyperparameter_keys_are_refused(tmp_path, capsys):
    path = _small_file(tmp_path, "ppo", {**SMALL, "learning_rat": 1e-3})
    assert main(["train", "--algo", "ppo", "--timesteps", "64", "--out", str(tmp_path),
                 "--hyperparams", str(path)]) == 2
    err = capsys.readouterr().err
    assert "['learning_rat'] are not ppo's" in err
    assert "dagger_iterations" in err  # the imitation keys are known
