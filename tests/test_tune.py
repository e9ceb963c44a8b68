"""The tuner's search spaces give hyperparameters that the algorithms and the env accept."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import tune  # noqa: E402

from baselines.training import hyperparams  # noqa: E402


@pytest.mark.parametrize("space", ["ppo", "sac", "residual", "dagger"])
def test_sampled_hyperparameters_are_valid(space):
    algo = "sac" if space == "sac" else "ppo"
    aid = space if space in ("residual", "dagger") else "none"
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    sample = tune.SAMPLERS[space]
    seen = set()
    for _ in range(12):
        trial = study.ask()
        values = sample(trial)
        params = tune.to_params(algo, values, max_rollout=20_000, aid=aid)
        kwargs = hyperparams.algo_kwargs(params, algo)  # unknown keys would raise
        interval = params["env_kwargs"]["decision_interval_s"]
        assert interval in tune.DECISION_INTERVALS_S
        assert 0.99 <= params["gamma"] <= 0.9995
        if algo == "ppo":
            assert params["n_envs"] * params["n_steps"] <= 20_000 or params["n_steps"] == 16
            assert kwargs["batch_size"] <= params["n_envs"] * params["n_steps"]
        else:
            assert params["gradient_steps"] >= 1 and params["train_freq"] == 1
        if aid == "dagger":  # the imitation's keys reach the run, PPO's stay the file's
            from baselines.training.imitation import imitation_params

            assert imitation_params(params)["dagger_iterations"] == values["dagger_iterations"]
            assert interval == values["decision_interval_s"]
            seen.add(interval)
            study.tell(trial, 0.0)
            continue
        if aid == "residual":  # one residual wrapper, with the sampled authority
            residual = [e for e in params["env_wrapper"]
                        if isinstance(e, dict) and "baselines.training.aids.ResidualClassical" in e]
            assert residual == [{"baselines.training.aids.ResidualClassical": {"scale": values["scale"]}}]
            assert interval == 0.1 and kwargs["clip_range"] == values["clip_range"]
            seen.add(values["scale"])
        else:
            seen.add(interval)
        study.tell(trial, 0.0)
    assert len(seen) > 1


def test_seed_trials_are_points_of_the_space():
    for space, seeds in tune.SEEDS.items():
        for values in seeds:
            trial = optuna.trial.FixedTrial(values)
            sampled = tune.SAMPLERS[space](trial)
            if space == "dagger-arrival":
                assert sampled == values
                continue
            assert sampled["decision_interval_s"] == values.get("decision_interval_s", 0.1)


def test_the_arrival_space_searches_the_expert_margin_on_the_shipped_dagger_entry():
    from baselines.training.imitation import imitation_params

    shipped = hyperparams.load_hyperparams("ppo", tune.DEFAULT_ENV_ID, "dagger")
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    margins = set()
    for _ in range(6):
        trial = study.ask()
        values = tune.SAMPLERS["dagger-arrival"](trial)
        params = tune.to_params("ppo", values, aid="dagger", space="dagger-arrival")
        margin = imitation_params(params)["expert_terminal_margin"]
        assert 0.0 <= margin <= 0.95 and margin == values["expert_terminal_margin"]
        margins.add(margin)
        rest = {k: v for k, v in params.items() if k != "expert_terminal_margin"}
        assert rest == {k: v for k, v in shipped.items()
                        if k not in ("n_timesteps", "expert_terminal_margin")}
        study.tell(trial, 0.0)
    assert len(margins) == 6
    args = tune.argparse.Namespace(aid="dagger", space="arrival", algo="ppo")
    assert tune._space(args) == "dagger-arrival"
    assert tune._space(tune.argparse.Namespace(aid="dagger", space="full", algo="ppo")) == "dagger"
