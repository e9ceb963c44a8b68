"""Training: zoo-format hyperparameters, smoke runs through the CLI, determinism, resume, errors."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from baselines.cli import UserError, main  # noqa: E402
from baselines.scoring import splits
from baselines.training import callbacks, envs, hyperparams
from baselines.training.hyperparams import load_hyperparams  # noqa: E402
from baselines.training.loading import load_run_policy  # noqa: E402
from baselines.training.train import TrainSettings, train  # noqa: E402

pytestmark = [
    pytest.mark.filterwarnings("ignore::DeprecationWarning"),
    pytest.mark.filterwarnings("ignore:.*GPU.*:UserWarning"),
]

SMALL = {"ppo": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 2},
         "sac": {"n_envs": 2, "learning_starts": 50, "batch_size": 32, "buffer_size": 2000}}


def small_hyperparams(tmp_path: Path, algo: str) -> Path:
    """The shipped file with rollouts small enough for a few hundred steps."""
    table = yaml.safe_load((hyperparams.HYPERPARAMS_DIR / f"{algo}.yml").read_text())
    for key in table:
        table[key].update(SMALL[algo])
    path = tmp_path / f"{algo}-small.yml"
    path.write_text(yaml.safe_dump(table))
    return path


def test_hyperparams_are_zoo_format():
    for algo in ("ppo", "sac"):
        params = load_hyperparams(algo, "TerrainFollow-v0")
        assert params["policy"] == "MlpPolicy"
        assert params["n_timesteps"] > 0 and params["n_envs"] >= 1
        assert "baselines.training.aids.RandomStarts" in params["env_wrapper"]
        kwargs = hyperparams.algo_kwargs(params)
        assert isinstance(kwargs["policy_kwargs"], dict)
        residual = load_hyperparams(algo, "TerrainFollow-v0", aid="residual")
        wrappers = [e for e in residual["env_wrapper"]
                    if isinstance(e, dict) and "baselines.training.aids.ResidualClassical" in e]
        assert len(wrappers) == 1  # a file's own entry (its scale) replaces the aid's default


@pytest.mark.parametrize("name, generator", [("ppo-extreme.yml", "extreme"),
                                             ("ppo-mixed.yml", "default+extreme")])
def test_the_tier_files_are_ppos_defaults_on_their_generator(name, generator):
    # baselines/hyperparams/ppo-extreme.yml and ppo-mixed.yml copy ppo.yml's default entry:
    # they must not drift from it
    default = load_hyperparams("ppo", "TerrainFollowRandom-v0")
    extreme = load_hyperparams("ppo", "TerrainFollowRandom-v0", path=hyperparams.HYPERPARAMS_DIR / name)
    assert hyperparams.env_kwargs(extreme).pop("terrain_generator") == generator
    assert {k: v for k, v in extreme.items() if k != "env_kwargs"} == \
        {k: v for k, v in default.items() if k != "env_kwargs"}
    assert {k: v for k, v in hyperparams.env_kwargs(extreme).items() if k != "terrain_generator"} \
        == hyperparams.env_kwargs(default)


def test_a_files_residual_entry_sets_the_authority(tmp_path):
    path = tmp_path / "r.yml"
    path.write_text("TerrainFollowRandom-v0:\n  policy: MlpPolicy\n  n_timesteps: 100\n"
                    "  env_wrapper: [baselines.training.aids.RandomStarts]\n"
                    "TerrainFollowRandom-v0/residual:\n  policy: MlpPolicy\n  n_timesteps: 100\n"
                    "  env_wrapper:\n    - baselines.training.aids.RandomStarts\n"
                    "    - baselines.training.aids.ResidualClassical: {scale: 0.05}\n")
    residual = load_hyperparams("ppo", "TerrainFollowRandom-v0", aid="residual", path=path)
    assert residual["env_wrapper"] == ["baselines.training.aids.RandomStarts",
                                       {"baselines.training.aids.ResidualClassical": {"scale": 0.05}}]
    plain = load_hyperparams("ppo", "TerrainFollowRandom-v0", aid="residual",
                             path=_plain(tmp_path))
    assert plain["env_wrapper"] == ["baselines.training.aids.RandomStarts",
                                    {"baselines.training.aids.ResidualClassical": {"scale": 0.3}}]


def _plain(tmp_path):
    path = tmp_path / "plain.yml"
    path.write_text("TerrainFollowRandom-v0:\n  policy: MlpPolicy\n  n_timesteps: 100\n"
                    "  env_wrapper: [baselines.training.aids.RandomStarts]\n")
    return path


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_smoke_training_through_cli(tmp_path, algo, capsys):
    code = main(["train", "--algo", algo, "--timesteps", "256", "--out", str(tmp_path),
                 "--hyperparams", str(small_hyperparams(tmp_path, algo)),
                 "--eval-freq", "128", "--checkpoint-freq", "128"])
    assert code == 0
    run_dir = tmp_path / f"{algo}-none-seed0"
    for name in ("done.json", "model.zip", "vecnormalize.pkl", "learning_curve.csv",
                 "settings.json", "checkpoint/state.json"):
        assert (run_dir / name).exists(), name
    assert any((run_dir / "tb").iterdir())
    assert json.loads((run_dir / "done.json").read_text())["steps"] >= 256
    curve = json.loads((run_dir / "learning_curve.json").read_text())
    assert [row["steps"] for row in curve][0] >= 128
    assert "paper-1" in capsys.readouterr().out
    policy = load_run_policy(run_dir)
    import gymnasium as gym

    env = gym.make("TerrainFollow-v0")
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    assert env.action_space.contains(action.astype("float32"))


def _settings(tmp_path, name, **kw):
    base = dict(algo="ppo", seed=3, timesteps=256, out=str(tmp_path), name=name,
                hyperparams=str(small_hyperparams(tmp_path, kw.get("algo", "ppo"))),
                eval_freq=128, checkpoint_freq=128)
    base.update(kw)
    return TrainSettings(**base)


def test_twin_runs_give_identical_numbers(tmp_path):
    curves = []
    for name in ("a", "b"):
        run_dir = train(_settings(tmp_path, name, aid="residual"))
        curves.append(json.loads((run_dir / "learning_curve.json").read_text()))
    strip = [[{k: v for k, v in row.items() if k != "wall_time_s"} for row in c] for c in curves]
    assert strip[0] == strip[1]


def test_resume_after_a_killed_run(tmp_path, monkeypatch):
    original = callbacks.write_checkpoint
    calls = []

    def write_then_die(directory, model, state):
        original(directory, model, state)
        calls.append(state["steps"])
        raise KeyboardInterrupt  # killed right after the first checkpoint

    monkeypatch.setattr(callbacks, "write_checkpoint", write_then_die)
    settings = _settings(tmp_path, "killed", timesteps=512)
    with pytest.raises(KeyboardInterrupt):
        train(settings)
    run_dir = settings.run_dir
    assert not (run_dir / "done.json").exists()
    saved = json.loads((run_dir / "checkpoint" / "state.json").read_text())
    assert saved["steps"] == calls[0] >= 128
    monkeypatch.setattr(callbacks, "write_checkpoint", original)
    train(TrainSettings(**{**settings.__dict__, "resume": True}))
    done = json.loads((run_dir / "done.json").read_text())
    assert done["steps"] >= 512
    steps = [row["steps"] for row in json.loads((run_dir / "learning_curve.json").read_text())]
    assert steps == sorted(set(steps)) and steps[0] == saved["curve"][0]["steps"]
    # a finished run is reused as is
    train(TrainSettings(**{**settings.__dict__, "resume": True}))
    assert json.loads((run_dir / "done.json").read_text()) == done


def test_existing_run_needs_resume(tmp_path):
    settings = _settings(tmp_path, "twice", timesteps=128, eval_freq=0)
    train(settings)
    with pytest.raises(UserError, match="--resume"):
        train(settings)


def test_corrupt_checkpoint_is_a_clear_error(tmp_path, capsys):
    settings = _settings(tmp_path, "corrupt", timesteps=128, eval_freq=0)
    run_dir = train(settings)
    (run_dir / "done.json").unlink()
    (run_dir / "checkpoint" / "model.zip").write_bytes(b"not a zip")
    code = main(["train", "--algo", "ppo", "--seed", "3", "--timesteps", "256", "--out",
                 str(tmp_path), "--name", "corrupt", "--resume",
                 "--hyperparams", settings.hyperparams])
    assert code == 2
    assert "corrupt" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--algo", "dqn"], "unknown algo"),
    (["--algo", "ppo", "--env", "CartPole-v1"], "unknown environment"),
    (["--algo", "ppo", "--aid", "magic"], "unknown aid"),
])
def test_bad_input(tmp_path, capsys, argv, message):
    assert main(["train", *argv, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None,
                    reason="rl_zoo3 is not installed (pip install -e '.[zoo]')")
def test_rl_zoo_starts_with_our_hyperparams(tmp_path):
    # find_spec, not importorskip: importing rl_zoo3 here would patch gymnasium in this process
    # (it adds TimeLimit.truncated infos) and change what later tests see.
    import subprocess
    import sys

    conf = small_hyperparams(tmp_path, "ppo")
    result = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "TerrainFollow-v0",
         "--gym-packages", "tfenv", "--conf-file", str(conf), "-n", "256", "--log-folder",
         str(tmp_path / "zoo"), "--eval-freq", "-1"],
        capture_output=True, text=True, timeout=900)  # a cold Numba cache compiles every kernel
    assert result.returncode == 0, result.stderr[-2000:]


def test_behaviour_cloning_aid(tmp_path):
    path = small_hyperparams(tmp_path, "ppo")
    table = yaml.safe_load(path.read_text())
    table["TerrainFollowRandom-v0/bc"].update(bc_episodes=2, bc_epochs=2)
    path.write_text(yaml.safe_dump(table))
    run_dir = train(TrainSettings(algo="ppo", aid="bc", seed=0, timesteps=128, out=str(tmp_path),
                                  hyperparams=str(path), eval_freq=0, checkpoint_freq=0))
    assert run_dir.name == "ppo-bc-seed0"
    assert json.loads((run_dir / "learning_curve.json").read_text())[-1]["steps"] >= 128


def test_native_vector_env_trains_with_random_starts_and_refuses_other_wrappers(tmp_path, capsys):
    path = small_hyperparams(tmp_path, "ppo")  # its env_wrapper: RandomStarts, batched natively
    code = main(["train", "--algo", "ppo", "--seed", "0", "--timesteps", "256", "--out",
                 str(tmp_path), "--hyperparams", str(path), "--vec-env", "native",
                 "--eval-freq", "0"])
    assert code == 0
    done = json.loads((tmp_path / "ppo-none-seed0" / "done.json").read_text())
    assert done["steps"] >= 256
    curve = json.loads((tmp_path / "ppo-none-seed0" / "learning_curve.json").read_text())
    # counted by the VecMonitor: one row of its monitor file per finished episode (after the
    # file's two header lines)
    monitor = (tmp_path / "ppo-none-seed0" / "monitor" / "from0" / "monitor.csv").read_text()
    assert curve[-1]["episodes"] == len(monitor.splitlines()) - 2
    assert main(["train", "--algo", "ppo", "--aid", "residual", "--out", str(tmp_path / "w"),
                 "--hyperparams", str(path), "--vec-env", "native"]) == 2
    err = capsys.readouterr().err
    assert "ResidualClassical" in err and "env_wrapper" in err


def test_native_random_starts_draw_from_the_box():
    from baselines.training.envs import make_train_env

    params = {"n_envs": 64, "env_wrapper": [{"baselines.training.aids.RandomStarts":
                                             {"height_above_reference_ft": [50.0, 250.0],
                                              "mach": [0.6, 0.9]}}]}
    venv = make_train_env("TerrainFollow-v0", params, seed=3, vec_env="native")
    venv.reset()
    reference0 = gym.make("TerrainFollow-v0").unwrapped.reference_altitude_ft(0.0)
    for _ in range(2):  # the first reset, then the immediate resets after a crash
        info = venv.unwrapped.reset_infos
        height = np.array([i["altitude_ft"] for i in info]) - reference0
        mach = np.array([i["mach"] for i in info])
        assert np.all((height >= 50.0) & (height <= 250.0)) and np.ptp(height) > 100.0
        assert np.all((mach >= 0.6 - 1e-12) & (mach <= 0.9 + 1e-12)) and np.ptp(mach) > 0.15
        for _ in range(400):  # full nose-down: every aircraft strikes the ground
            _, _, dones, _ = venv.step(np.tile([-1.0, 1.0], (64, 1)))
            if dones.all():
                break
        assert dones.any()
    venv.close()


@pytest.mark.parametrize("aid,vec_env", [("curriculum", "native"), ("shaping", "native"),
                                         ("shaping", "dummy")])
def test_curriculum_and_shaping_aids_train(tmp_path, aid, vec_env):
    path = small_hyperparams(tmp_path, "ppo")
    params = load_hyperparams("ppo", "TerrainFollow-v0", aid=aid, path=path)
    venv = envs.make_train_env("TerrainFollow-v0", params, seed=0, vec_env=vec_env)
    if aid == "shaping":
        from baselines.training.aids import ProgressShaping

        assert isinstance(venv.venv, ProgressShaping) and venv.venv.gamma == params["gamma"]
    else:
        assert venv.unwrapped.start_options.along_reference == 0.5
    venv.close()
    assert main(["train", "--algo", "ppo", "--aid", aid, "--seed", "0", "--timesteps", "256",
                 "--out", str(tmp_path), "--hyperparams", str(path), "--vec-env", vec_env,
                 "--eval-freq", "0"]) == 0
    curve = json.loads((tmp_path / f"ppo-{aid}-seed0" / "learning_curve.json").read_text())
    assert curve[-1]["steps"] >= 256 and curve[-1]["paper-1_event"]


def test_an_aid_configured_in_the_file_needs_its_key(tmp_path, capsys):
    assert main(["train", "--algo", "sac", "--aid", "shaping", "--out", str(tmp_path)]) == 2
    assert "TerrainFollowRandom-v0/shaping" in capsys.readouterr().err


@pytest.mark.parametrize("vec_env", ["native", "dummy"])
def test_training_draws_only_the_train_split_without_its_validation_end(vec_env):
    from baselines.scoring.splits import VALIDATION_TERRAINS, validation_cases
    from baselines.training.envs import make_train_env

    params = load_hyperparams("ppo", "TerrainFollowRandom-v0", aid="curriculum")
    params["n_envs"] = 8
    venv = make_train_env("TerrainFollowRandom-v0", params, seed=0, vec_env=vec_env)
    size = tfenv_train_size()
    seen = set()
    venv.reset()
    for _ in range(200):
        _, _, dones, _ = venv.step(np.tile([-1.0, 1.0], (8, 1)))
        seen |= set(_terrain_names(venv, vec_env))
    venv.close()
    assert len(seen) > 20
    indices = {int(name.split("-")[1]) for name in seen}
    assert all(name.startswith("train-") for name in seen)
    assert max(indices) < size - VALIDATION_TERRAINS
    held_out = {case[1]["terrain"].fingerprint() for case in validation_cases()}
    test = {case[1]["terrain"].fingerprint() for case in splits.test_cases(100)}
    assert not held_out & test  # the validation and test terrains are different ground
    with pytest.raises(UserError, match="split must be 'train'"):
        make_train_env("TerrainFollowRandom-v0", {**params, "env_kwargs": {"split": "test"}},
                       seed=0, vec_env=vec_env)


def tfenv_train_size() -> int:
    import tfenv

    return tfenv.TerrainGenerator().split_size("train")


def _terrain_names(venv, vec_env):
    if vec_env == "native":
        return [t.name for t in venv.unwrapped.venv.terrains]
    return [e.unwrapped.terrain.name for e in venv.unwrapped.envs]


def test_run_env_kwargs_carry_the_decision_interval(tmp_path):
    path = small_hyperparams(tmp_path, "ppo")
    run_dir = train(TrainSettings(algo="ppo", seed=0, timesteps=128, out=str(tmp_path),
                                  hyperparams=str(path), eval_freq=0, checkpoint_freq=0,
                                  vec_env="native"))
    interval = load_hyperparams("ppo", "TerrainFollowRandom-v0", path=path)["env_kwargs"][
        "decision_interval_s"]
    assert interval == 0.5  # the shipped PPO decides every 0.5 s
    assert hyperparams.run_env_kwargs(run_dir) == {"decision_interval_s": interval}
    assert load_run_policy(run_dir).env_kwargs == {"decision_interval_s": interval}
    with pytest.raises(UserError, match="decision_interval_s"):
        load_run_policy(run_dir, env=gym.make("TerrainFollow-v0"))  # every 0.1 s: refused
    load_run_policy(run_dir, env=gym.make("TerrainFollow-v0", decision_interval_s=interval))
    curve = json.loads((run_dir / "learning_curve.json").read_text())
    assert {"score_test", "score_paper", "test-0000_score"} <= set(curve[-1])
    assert 0.0 <= curve[-1]["score_test"] <= 1.01
    progress = json.loads((run_dir / "progress.json").read_text())
    assert progress["steps"] == progress["total"] >= 128
    with pytest.raises(UserError, match="settings"):
        hyperparams.run_env_kwargs(tmp_path / "nothing")


def test_unknown_hyperparameter_keys_are_refused(tmp_path, capsys):
    path = small_hyperparams(tmp_path, "ppo")
    table = yaml.safe_load(path.read_text())
    table["TerrainFollowRandom-v0"]["gamma_typo"] = 0.9
    path.write_text(yaml.safe_dump(table))
    assert main(["train", "--algo", "ppo", "--out", str(tmp_path), "--timesteps", "64",
                 "--hyperparams", str(path)]) == 2
    assert "gamma_typo" in capsys.readouterr().err


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_shipped_variants_discount_consistently(algo):
    from baselines.training.aids import AIDS

    for aid in AIDS:
        try:
            params = load_hyperparams(algo, "TerrainFollowRandom-v0", aid=aid)
        except UserError:
            continue  # an aid this algorithm's file does not configure
        norm = hyperparams.normalize_kwargs(params.get("normalize"))
        assert norm is None or norm.get("gamma", params["gamma"]) == params["gamma"], aid
        for entry in params.get("vec_env_wrapper") or []:
            name, kwargs = next(iter(entry.items()))
            if name.endswith("ProgressShaping"):
                assert kwargs["gamma"] == params["gamma"], aid  # the theorem needs the same one
        interval = params["env_kwargs"].get("decision_interval_s")
        assert interval is None or round(interval / 0.1, 9) == round(interval / 0.1)


# ---------------------------------------------------------------- the command line is TrainSettings
def _train_parser():
    import argparse

    from baselines.training import train as train_mod

    subparsers = argparse.ArgumentParser().add_subparsers()
    return train_mod.add_parser(subparsers)


def test_every_setting_is_an_option_with_the_settings_default():
    import dataclasses

    parser = _train_parser()
    dests = {a.dest: a for a in parser._actions if a.dest != "help"}
    fields = {f.name: f for f in dataclasses.fields(TrainSettings)}
    assert set(dests) == set(fields)
    flags = {flag for a in parser._actions for flag in a.option_strings}
    assert {"--algo", "--env", "--aid", "--seed", "--timesteps", "--out", "--name", "--hyperparams",
            "--eval-freq", "--eval-split", "--eval-terrains", "--checkpoint-freq", "--resume",
            "--fresh-normalization", "--progress-bar", "--no-progress-bar", "--vec-env",
            "--torch-threads", "--optima-cache"} <= flags
    args = parser.parse_args(["--algo", "sac"])
    parsed = TrainSettings(**{name: getattr(args, name) for name in fields})
    assert parsed == TrainSettings(algo="sac")
    args = parser.parse_args(["--algo", "ppo", "--env", "TerrainFollow-v0", "--timesteps", "64",
                              "--torch-threads", "3", "--resume", "--progress-bar",
                              "--vec-env", "native", "--eval-split", "validation"])
    assert (args.env_id, args.timesteps, args.torch_threads, args.resume, args.progress_bar,
            args.vec_env, args.eval_split) == ("TerrainFollow-v0", 64, 3, True, True, "native",
                                               "validation")
    assert "held-out end of the train split" in dests["eval_split"].help  # the field's docstring


@pytest.mark.parametrize("argv, message", [
    (["--torch-threads", "0"], "--torch-threads must be a positive integer"),
    (["--torch-threads", "two"], "invalid int value"),
    (["--vec-env", "ray"], "invalid choice"),
    (["--seed", "-1"], "--seed must be an integer"),
])
def test_bad_settings_are_clear_errors(tmp_path, capsys, argv, message):
    try:
        code = main(["train", "--algo", "ppo", "--out", str(tmp_path), *argv])
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_torch_threads_reach_torch(tmp_path, monkeypatch):
    import torch

    class Reached(Exception):
        pass

    def set_num_threads(n):
        raise Reached(n)

    monkeypatch.setattr(torch, "set_num_threads", set_num_threads)
    with pytest.raises(Reached) as caught:
        main(["train", "--algo", "ppo", "--out", str(tmp_path), "--torch-threads", "3"])
    assert caught.value.args == (3,)


def test_the_documented_sac_probes_are_the_old_default_with_their_changes():
    """docs/results/sac-probes: each file is default.yml (sac.yml's default entry before the
    probes) with only the listed keys changed, each listed key a change of that default, and
    every file valid SAC hyperparameters (whatever sac.yml's default is today)."""
    root = Path(__file__).resolve().parents[1] / "docs" / "results" / "sac-probes"
    probes = json.loads((root / "probes.json").read_text())
    old = yaml.safe_load((root / "default.yml").read_text())["TerrainFollowRandom-v0"]
    assert sorted(p.stem for p in root.glob("*.yml")) == sorted(probes)
    for name, changes in probes.items():
        path = root / f"{name}.yml"
        params = load_hyperparams("sac", "TerrainFollowRandom-v0", path=path)
        hyperparams.algo_kwargs(params, "sac")  # every key is SAC's or ours
        entry = yaml.safe_load(path.read_text())["TerrainFollowRandom-v0"]
        assert entry == {**old, **changes}, name
        assert all(old.get(key) != value for key, value in changes.items()), name
