"""What a training run does while it learns: the learning curve, checkpoints, the progress file.

:class:`RunCallback` evaluates the policy every ``eval_freq`` steps on the curve's cases
(:mod:`baselines.training.curve`), writes a checkpoint every ``checkpoint_freq`` steps
(:func:`write_checkpoint`: atomic parts, ``state.json`` last, swapped in whole) and
``progress.json`` about once a second.
"""

from __future__ import annotations

import io
import math
import os
import shutil
import time
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback

import tfenv
from baselines.common.io import write_json
from baselines.policies.network import NormalizedPolicy
from baselines.training.curve import case_optima, curve_cases, evaluate_cases
from baselines.training.hyperparams import agent_env_kwargs
from baselines.training.loading import flown_policy
from baselines.training.rundir import save_model, write_bytes, write_progress

__all__ = ["RunCallback", "write_checkpoint", "recover_checkpoint"]


class RunCallback(BaseCallback):
    """Periodic evaluation on the curve's cases, atomic checkpoints, the progress file.

    ``state`` (steps, wall time, episodes, the curve so far) is the run's, updated in place;
    ``on_eval(row)`` is called with every learning-curve row.
    """

    def __init__(self, settings, state: dict, params: dict, total: int, on_eval=None):
        super().__init__()
        self.settings, self.state, self.params, self.total = settings, state, params, total
        self.on_eval = on_eval
        self.t0 = time.perf_counter() - state["wall_time_s"]
        self.next_eval = _next_multiple(state["steps"], settings.eval_freq)
        self.next_ckpt = _next_multiple(state["steps"], settings.checkpoint_freq)
        self.cases = curve_cases(settings.eval_split, settings.eval_terrains)
        self.optima = None
        self.env_kwargs = agent_env_kwargs(params)
        self.next_progress = 0.0
        self.episodes_before = int(state.get("episodes", 0))  # finished before this process

    def episodes(self) -> int:
        """Training episodes finished so far, over every resume (-1: not counted)."""
        count = _episodes(self.model.get_env())
        return -1 if count < 0 else self.episodes_before + count

    def wall(self) -> float:
        return time.perf_counter() - self.t0

    def _on_step(self) -> bool:
        n, settings = self.num_timesteps, self.settings
        if time.perf_counter() >= self.next_progress:
            self.next_progress = time.perf_counter() + 1.0
            write_progress(settings.run_dir, n, self.total, self.wall())
        if settings.eval_freq and n >= self.next_eval:
            self.next_eval = _next_multiple(n, settings.eval_freq)
            self.evaluate()
        if settings.checkpoint_freq and n >= self.next_ckpt:
            self.next_ckpt = _next_multiple(n, settings.checkpoint_freq)
            self.checkpoint()
        return True

    def evaluate(self) -> None:
        """One learning-curve row: the policy as it is now, flown on the curve's cases."""
        policy = flown_policy(NormalizedPolicy.frozen(self.model, self.model.get_env()), self.params)
        if self.optima is None:
            cache = self.settings.optima_cache or Path(self.settings.out) / "optima-cache"
            self.optima = case_optima(self.cases, cache)
        row = {"steps": self.num_timesteps, "wall_time_s": round(self.wall(), 2),
               "episodes": self.episodes()}
        row.update(evaluate_cases(policy, self.cases, self.optima, self.env_kwargs))
        self.state["curve"].append(row)
        if getattr(self.model, "_logger", None) is not None:
            for case in tfenv.PAPER_CASES:
                self.logger.record(f"eval/{case}_cost", row[f"{case}_cost"])
                self.logger.record(f"eval/{case}_arrived", float(row[f"{case}_event"] == "arrived"))
            for key in row:
                if key.startswith("score_"):
                    self.logger.record(f"eval/{key}", row[key])
        if self.on_eval is not None:
            self.on_eval(row)

    def checkpoint(self) -> None:
        self.state["steps"] = int(self.num_timesteps)
        self.state["wall_time_s"] = round(self.wall(), 2)
        self.state["episodes"] = max(self.episodes(), 0)
        # first: progress.json at the checkpoint's step tells a resume that a checkpoint was
        # written, should it be gone (baselines.training.resume)
        write_progress(self.settings.run_dir, self.state["steps"], self.total, self.state["wall_time_s"])
        write_checkpoint(self.settings.run_dir / "checkpoint", self.model, self.state)


def write_checkpoint(directory: Path, model, state: dict) -> None:
    """Model, normalization statistics, replay buffer, then ``state.json`` (the commit mark),
    written beside the previous checkpoint and swapped in only once complete.

    The parts go to ``<directory>.new``; then the previous checkpoint is renamed to
    ``<directory>.old``, the new one to ``directory``, and the old one removed. A crash at any
    point leaves a complete checkpoint: the previous one until the new one is whole, and between
    the two renames ``<directory>.old``, which :func:`recover_checkpoint` puts back.
    """
    directory = Path(directory)
    staging, old = _siblings(directory)
    if staging.exists():  # the remains of a write that did not finish
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    save_model(staging, model)
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        buffer = io.BytesIO()
        model.save_replay_buffer(buffer)
        write_bytes(staging / "replay_buffer.pkl", buffer.getvalue())
    write_json(staging / "state.json", state)
    if old.exists():
        shutil.rmtree(old)
    if directory.exists():
        os.replace(directory, old)
    os.replace(staging, directory)
    if old.exists():
        shutil.rmtree(old)


def _siblings(directory: Path) -> tuple[Path, Path]:
    """(``<directory>.new``, ``<directory>.old``): the staging and the replaced checkpoint."""
    return (directory.with_name(directory.name + ".new"),
            directory.with_name(directory.name + ".old"))


def recover_checkpoint(directory: Path) -> bool:
    """Put back the checkpoint that a crash of :func:`write_checkpoint` between its two renames
    left as ``<directory>.old`` (or, were that gone, a complete ``<directory>.new``) when
    ``directory`` holds no ``state.json``; remove an incomplete staging directory. Returns
    whether a checkpoint was put back."""
    directory = Path(directory)
    staging, old = _siblings(directory)
    recovered = False
    if not (directory / "state.json").exists():
        for candidate in (old, staging):
            if (candidate / "state.json").exists():
                if directory.exists():
                    shutil.rmtree(directory)
                os.replace(candidate, directory)
                recovered = True
                break
    for leftover in (staging, old):
        if leftover.exists():
            shutil.rmtree(leftover)
    return recovered


def _episodes(venv) -> int:
    """Training episodes finished so far (-1 when no monitor counts them)."""
    inner = venv
    while inner is not None:  # the native env: a VecMonitor under the VecNormalize
        if hasattr(inner, "episode_count"):
            return int(inner.episode_count)
        inner = getattr(inner, "venv", None)
    try:  # DummyVecEnv of Monitor-wrapped single envs
        return int(sum(len(e.get_episode_rewards()) for e in venv.get_attr("env")
                       if hasattr(e, "get_episode_rewards")))
    except AttributeError:
        return -1


def _next_multiple(n: int, every: int) -> int:
    return (n // every + 1) * every if every else math.inf
