"""``tfbench train --resume`` keeps what a run directory holds (issue 25 rows 5, 6, 7, 16): a run
whose checkpoint is gone is not restarted silently and its earlier logs are kept, a finished run
is not extended, a run of another algorithm or seed is not resumed, and the step count that
PPO rounds up to whole rollouts is said and recorded once."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3")

from baselines.cli import UserError, main  # noqa: E402
from baselines.training import callbacks, hyperparams  # noqa: E402
from baselines.training.train import TrainSettings, train  # noqa: E402

pytestmark = [pytest.mark.filterwarnings("ignore::DeprecationWarning"),
              pytest.mark.filterwarnings("ignore:.*GPU.*:UserWarning")]
OLD_RUNS = Path(__file__).parent / "data" / "old-runs"  # finished tiny runs: sac-none-seed0 (128 steps)


def small_hyperparams(tmp_path: Path, algo: str) -> Path:
    """The shipped file with rollouts of 2 envs x 64 steps (PPO: 128 steps a rollout)."""
    table = yaml.safe_load((hyperparams.HYPERPARAMS_DIR / f"{algo}.yml").read_text())
    small = {"ppo": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1},
             "sac": {"n_envs": 2, "learning_starts": 50, "batch_size": 32, "buffer_size": 2000}}
    for key in table:
        table[key].update(small[algo])
    path = tmp_path / f"{algo}-small.yml"
    path.write_text(yaml.safe_dump(table))
    return path


def _finished_sac_run(tmp_path) -> Path:
    run_dir = tmp_path / "runs" / "sac-none-seed0"
    shutil.copytree(OLD_RUNS / "sac-none-seed0", run_dir)
    return run_dir


def _resume(tmp_path, run_dir, algo="sac", **kw) -> TrainSettings:
    return TrainSettings(**{"algo": algo, "seed": 0, "timesteps": 128, "out": str(run_dir.parent),
                            "name": run_dir.name, "hyperparams": str(small_hyperparams(tmp_path, algo)),
                            "eval_freq": 0, "eval_terrains": 0, "resume": True, **kw})


@pytest.mark.parametrize("change, message", [
    ({"algo": "ppo"}, r"holds a sac run \(settings.json\); --algo ppo"),
    ({"seed": 5}, r"holds a run of seed 0 \(settings.json\); --seed 5"),
])
def test_a_run_of_another_algorithm_or_seed_is_not_resumed(tmp_path, change, message):
    """Row 7: --algo sac --resume on a PPO run said "trained sac" and trained nothing."""
    run_dir = _finished_sac_run(tmp_path)
    done = (run_dir / "done.json").read_text()
    with pytest.raises(UserError, match=message):
        train(_resume(tmp_path, run_dir, **change))
    assert (run_dir / "done.json").read_text() == done


def test_a_finished_run_is_not_extended(tmp_path, capsys):
    """Row 6: --timesteps above a finished run's said "trained ..." and trained nothing."""
    run_dir = _finished_sac_run(tmp_path)
    before = {p.name: p.read_bytes() for p in run_dir.iterdir()}
    with pytest.raises(UserError, match=r"finished run of 128 steps; finished runs are not "
                                        r"extended \(--timesteps 20000\)"):
        train(_resume(tmp_path, run_dir, timesteps=20000))
    settings = _resume(tmp_path, run_dir)  # the run's own total: nothing to train
    argv = ["train", "--algo", "sac", "--seed", "0", "--timesteps", "128", "--out",
            settings.out, "--name", settings.name, "--hyperparams", settings.hyperparams, "--resume"]
    assert main(argv) == 0
    assert f"{run_dir} is already finished (128 steps): nothing trained" in capsys.readouterr().out
    assert {p.name: p.read_bytes() for p in run_dir.iterdir()} == before


def _killed_after_first_checkpoint(tmp_path, monkeypatch) -> TrainSettings:
    original = callbacks.write_checkpoint

    def write_then_die(directory, model, state):
        original(directory, model, state)
        raise KeyboardInterrupt

    monkeypatch.setattr(callbacks, "write_checkpoint", write_then_die)
    settings = TrainSettings(algo="ppo", seed=3, timesteps=256, out=str(tmp_path), name="lost",
                             hyperparams=str(small_hyperparams(tmp_path, "ppo")), eval_freq=0,
                             eval_terrains=0, checkpoint_freq=128)
    with pytest.raises(KeyboardInterrupt):
        train(settings)
    monkeypatch.setattr(callbacks, "write_checkpoint", original)
    return dataclasses.replace(settings, resume=True)


def test_a_run_whose_checkpoint_is_gone_is_not_restarted_silently(tmp_path, monkeypatch, capsys):
    """Row 5: it started again from step 0 and overwrote the earlier attempt's episode log."""
    settings = _killed_after_first_checkpoint(tmp_path, monkeypatch)
    run_dir = settings.run_dir
    shutil.rmtree(run_dir / "checkpoint")
    earlier = {p.relative_to(run_dir): p.read_bytes() for p in run_dir.rglob("*")
               if p.is_file() and p.name != ".lock"}
    assert any(p.parts[0] == "monitor" for p in earlier)
    with pytest.raises(UserError, match=r"checkpoint .* is gone.*--restart"):
        train(settings)
    assert {p: (run_dir / p).read_bytes() for p in earlier} == earlier  # nothing touched
    train(dataclasses.replace(settings, restart=True))
    assert json.loads((run_dir / "done.json").read_text())["steps"] == 256
    kept = run_dir / "attempt-1"
    assert {p: (kept / p).read_bytes() for p in earlier} == earlier  # the earlier attempt, whole
    assert "attempt-1" in capsys.readouterr().out


def test_steps_rounded_up_to_whole_rollouts_are_said_and_recorded_once(tmp_path, capsys):
    """Row 16: --timesteps 100 trained a rollout of 128 steps; settings.json said 100, args.yml 128."""
    argv = ["train", "--algo", "ppo", "--timesteps", "100", "--out", str(tmp_path), "--name", "r",
            "--hyperparams", str(small_hyperparams(tmp_path, "ppo")), "--eval-freq", "0",
            "--eval-terrains", "0", "--checkpoint-freq", "0"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "--timesteps 100 rounded up to 128: ppo trains whole rollouts of 128 steps" in out
    run_dir = tmp_path / "r"
    assert json.loads((run_dir / "settings.json").read_text())["settings"]["timesteps"] == 128
    assert yaml.safe_load((run_dir / "args.yml").read_text())["timesteps"] == 128
    assert json.loads((run_dir / "done.json").read_text())["steps"] == 128


def test_a_crash_while_writing_a_checkpoint_leaves_the_previous_one_whole(tmp_path, monkeypatch):
    """The old write_checkpoint deleted state.json first: a crash in the middle of the next
    write left no checkpoint, and the run could only start again from step 0."""
    settings = _killed_after_first_checkpoint(tmp_path, monkeypatch)
    ckpt = settings.run_dir / "checkpoint"
    before = {p.name: p.read_bytes() for p in ckpt.iterdir()}
    assert json.loads(before["state.json"])["steps"] == 128

    def die_while_saving(directory, model):
        (Path(directory) / "model.zip").write_bytes(b"half a model")
        raise KeyboardInterrupt

    monkeypatch.setattr(callbacks, "save_model", die_while_saving)
    with pytest.raises(KeyboardInterrupt):
        callbacks.write_checkpoint(ckpt, model=None, state={"steps": 256})
    assert {p.name: p.read_bytes() for p in ckpt.iterdir()} == before  # untouched
    monkeypatch.undo()
    train(settings)  # resumes from step 128 (the staging left over is removed)
    assert json.loads((settings.run_dir / "done.json").read_text())["steps"] == 256
    assert not (settings.run_dir / "checkpoint.new").exists()


def test_a_checkpoint_left_between_the_two_renames_is_put_back(tmp_path, monkeypatch, capsys):
    settings = _killed_after_first_checkpoint(tmp_path, monkeypatch)
    run_dir = settings.run_dir
    # the crash after "checkpoint -> checkpoint.old", before "checkpoint.new -> checkpoint"
    (run_dir / "checkpoint").rename(run_dir / "checkpoint.old")
    (run_dir / "checkpoint.new").mkdir()
    (run_dir / "checkpoint.new" / "model.zip").write_bytes(b"incomplete: no state.json")
    assert callbacks.recover_checkpoint(run_dir / "checkpoint")
    assert json.loads((run_dir / "checkpoint" / "state.json").read_text())["steps"] == 128
    assert not (run_dir / "checkpoint.old").exists() and not (run_dir / "checkpoint.new").exists()
    assert not callbacks.recover_checkpoint(run_dir / "checkpoint")  # nothing to do
    (run_dir / "checkpoint").rename(run_dir / "checkpoint.old")  # the same, through --resume
    train(settings)
    assert "put back the checkpoint" in capsys.readouterr().out
    assert json.loads((run_dir / "done.json").read_text())["steps"] == 256
