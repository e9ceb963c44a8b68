"""``tfbench train --framework jax``: SBX runs in SB3's layout, saved, loaded, resumed and flown.

The tests that train need SBX (the ``jax`` extra) and skip with the reason without it; the
refusals (the missing extra, an aid that reaches into PyTorch) run everywhere.
"""

from __future__ import annotations

import importlib.util
import json
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.cli import main  # noqa: E402
from baselines.training import callbacks, frameworks  # noqa: E402
from baselines.training.algos import algo_class  # noqa: E402
from baselines.training.loading import load_run_policy  # noqa: E402
from baselines.training.train import TrainSettings, train  # noqa: E402

pytestmark = [
    pytest.mark.filterwarnings("ignore::DeprecationWarning"),
    pytest.mark.filterwarnings("ignore:.*GPU.*:UserWarning"),
    pytest.mark.filterwarnings("ignore:.*[Nn]o GPU.*:UserWarning"),
]

needs_sbx = pytest.mark.skipif(importlib.util.find_spec("sbx") is None,
                               reason="SBX is not installed (the jax extra: pip install -e '.[jax]')")


def _small(tmp_path, algo):
    from tests.test_train import small_hyperparams

    return str(small_hyperparams(tmp_path, algo))


def _train_argv(tmp_path, algo, *extra):
    return ["train", "--algo", algo, "--framework", "jax", "--timesteps", "256", "--out", str(tmp_path),
            "--hyperparams", _small(tmp_path, algo), *extra]


# ---------------------------------------------------------------- refusals (no SBX needed)
def test_jax_without_the_extra_is_a_clear_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "sbx", None)  # `import sbx` raises ImportError
    code = main(_train_argv(tmp_path, "sac"))
    assert code == 2
    err = capsys.readouterr().err
    assert "--framework jax needs SBX" in err and "pip install -e '.[jax]'" in err
    assert not (tmp_path / "sac-none-seed0").exists()  # refused before anything is written


@pytest.mark.parametrize("aid", ["residual", "bc", "dagger", "bc-optimal+ft"])
def test_jax_refuses_the_aids_that_reach_into_torch(tmp_path, capsys, aid):
    code = main(_train_argv(tmp_path, "ppo", "--aid", aid))
    assert code == 2
    assert f"--aid {aid} works on PyTorch networks" in capsys.readouterr().err
    assert not (tmp_path / f"ppo-{aid}-seed0").exists()


def test_the_framework_is_a_checked_setting(tmp_path, capsys):
    with pytest.raises(SystemExit) as caught:
        main(["train", "--algo", "ppo", "--framework", "tensorflow", "--out", str(tmp_path)])
    assert caught.value.code == 2 and "invalid choice" in capsys.readouterr().err
    with pytest.raises(frameworks.UserError, match="--framework must be one of torch, jax"):
        train(TrainSettings(algo="ppo", framework="tensorflow", out=str(tmp_path)))
    assert TrainSettings(algo="ppo").framework == "torch"  # SB3 stays the default


@pytest.mark.parametrize("saved, asked", [("jax", "torch"), (None, "jax")])
def test_a_run_resumes_only_with_its_framework(tmp_path, saved, asked):
    run_dir = tmp_path / "run"
    (run_dir / "checkpoint").mkdir(parents=True)
    recorded = {"algo": "ppo"} if saved is None else {"algo": "ppo", "framework": saved}
    (run_dir / "settings.json").write_text(json.dumps({"settings": recorded, "hyperparams": {}}))
    (run_dir / "checkpoint" / "state.json").write_text(json.dumps({"steps": 128, "curve": []}))
    message = f"trained with --framework {saved or 'torch'}"
    with pytest.raises(frameworks.UserError, match=message):
        frameworks.check_run_framework(run_dir, asked)
    frameworks.check_run_framework(run_dir, saved or "torch")  # its own framework: no error
    if asked == "torch":  # through tfbench train --resume (needs no SBX)
        settings = TrainSettings(algo="ppo", resume=True, out=str(tmp_path), name="run",
                                 hyperparams=_small(tmp_path, "ppo"), timesteps=256)
        with pytest.raises(frameworks.UserError, match=message):
            train(settings)


# ---------------------------------------------------------------- SBX runs
@needs_sbx
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_a_jax_run_is_saved_loaded_and_flown(tmp_path, algo, capsys):
    import sbx

    from baselines.evaluation.evaluate import evaluate

    code = main(_train_argv(tmp_path, algo, "--eval-freq", "128", "--checkpoint-freq", "128"))
    assert code == 0, capsys.readouterr().err
    run_dir = tmp_path / f"{algo}-none-seed0"
    settings = json.loads((run_dir / "settings.json").read_text())["settings"]
    assert settings["framework"] == "jax"
    for name in ("model.zip", "vecnormalize.pkl", "checkpoint/state.json", "done.json"):
        assert (run_dir / name).exists(), name
    assert f"from sbx import {algo.upper()}" in (run_dir / "README.md").read_text()
    policy = load_run_policy(run_dir)
    assert isinstance(policy.model, getattr(sbx, algo.upper()))
    records = evaluate((), [run_dir], scenarios="paper", cache_dir=tmp_path / "cache")
    assert {r["scenario"] for r in records} == {"paper-1", "paper-2", "paper-3"}
    assert all(r["status"] == "ok" and np.isfinite(r["cost"]) for r in records), records


@needs_sbx
def test_a_jax_model_round_trips_and_sb3_is_not_its_loader(tmp_path):
    import gymnasium as gym
    import sbx

    from baselines.training.rundir import load_run_files, save_model

    env = gym.make("TerrainFollow-v0")
    model = sbx.SAC("MlpPolicy", env, seed=0, learning_starts=16, batch_size=16,
                    policy_kwargs={"net_arch": [16, 16]})
    model.learn(48)
    save_model(tmp_path, model)
    loaded, vecnorm = load_run_files("sac", tmp_path, framework="jax")
    assert isinstance(loaded, sbx.SAC) and vecnorm is None
    obs = np.stack([env.observation_space.sample() for _ in range(8)])
    expected = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
    assert algo_class("sac", "jax") is sbx.SAC and algo_class("sac") is not sbx.SAC


@needs_sbx
def test_a_jax_run_resumes_after_a_kill(tmp_path, monkeypatch):
    original = callbacks.write_checkpoint

    def write_then_die(directory, model, state):
        original(directory, model, state)
        raise KeyboardInterrupt  # killed right after the first checkpoint

    monkeypatch.setattr(callbacks, "write_checkpoint", write_then_die)
    settings = TrainSettings(algo="sac", framework="jax", timesteps=256, out=str(tmp_path),
                             hyperparams=_small(tmp_path, "sac"), eval_freq=0, checkpoint_freq=128)
    with pytest.raises(KeyboardInterrupt):
        train(settings)
    assert (settings.run_dir / "checkpoint" / "replay_buffer.pkl").exists()
    monkeypatch.setattr(callbacks, "write_checkpoint", original)
    train(TrainSettings(**{**settings.__dict__, "resume": True}))
    assert json.loads((settings.run_dir / "done.json").read_text())["steps"] >= 256


def _train_throughput():
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "train_throughput.py"
    spec = importlib.util.spec_from_file_location("train_throughput", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_train_throughput_keeps_each_env_setup_in_a_row_of_its_own():
    """Runs of two training setups (the default DummyVecEnv on TerrainFollow-v0, and the batched
    env on the train split) are never pooled, and each row's speed-up is to SB3 of its setup."""
    tt = _train_throughput()

    def run(framework, fps, **setup):
        return {"framework": framework, "algo": "ppo", "threads": 1, "steps": 100, "fps": fps,
                "steady_fps": fps, "s_per_100k": 1e5 / fps, "wall_s": 1.0, "env_s": 0.5,
                "update_s": 0.3, "rest_s": 0.2, "first_update_s": 0.1,
                "load_average": [0.5, 0.6], **setup}

    native = {"env_id": "TerrainFollowRandom-v0", "vec_env": "native"}
    runs = [run("sb3", 100.0), run("sbx", 200.0), run("sb3", 400.0, **native),
            run("sbx", 200.0, **native)]
    rows = tt.summarize(runs)
    assert len(rows) == 4
    speed = {(r["framework"], r["setup"]): r["speedup_vs_sb3"] for r in rows}
    assert speed[("sbx", "TerrainFollow-v0 dummy")] == pytest.approx(2.0)
    assert speed[("sbx", "TerrainFollowRandom-v0 native")] == pytest.approx(0.5)
    table = tt.format_table(rows)
    assert "sb3 (TerrainFollowRandom-v0 native)" in table
    assert "(TerrainFollow" not in tt.format_table(tt.summarize(runs[:2]))  # one setup: plain
