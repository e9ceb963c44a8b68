"""``tfbench train``: PPO and SAC with zoo-format hyperparameters, checkpoints and resume.

A run directory holds everything a run is, in the layout SB3 and rl-zoo3 users expect:

==========================  ===========================================================
``settings.json``           the :class:`TrainSettings` and the resolved hyperparameters
                            (written once the run has started)
``checkpoint/``             the last checkpoint: ``model.zip``, ``vecnormalize.pkl`` and
                            ``vecnormalize.json``, ``replay_buffer.pkl`` (SAC) and
                            ``state.json`` (written last: a checkpoint exists only once its
                            ``state.json`` does)
``model.zip``               the final model (``PPO.load`` / ``SAC.load``)
``vecnormalize.pkl``        its observation statistics by ``VecNormalize.save``
                            (``VecNormalize.load``); ``vecnormalize.json`` the same numbers
                            in a non-executable format, which tfbench itself reads
``config.yml``, ``args.yml`` the hyperparameters (zoo format) and the command's settings
``README.md``               a model card: algorithm, env id and kwargs, seed, steps, scores
``learning_curve.csv``      periodic evaluation: steps, wall time, training episodes so far
                            (over every resume), J, events and scores J*/(J + penalty) on
                            the paper cases and a few terrains of the test split (or the
                            held-out validation terrains of the train split)
``progress.json``           steps so far, of total, wall time (polled by ``tfbench run``)
``monitor/``, ``tb/``       SB3 Monitor files and TensorBoard logs
``done.json``               written at the end: steps, wall time
``.lock``                   while a process trains it (:mod:`baselines.lock`)
``imitation.json``          the imitation aids' log (BC and DAgger errors, critic losses)
==========================  ===========================================================

``--resume`` continues from ``checkpoint/`` with the step counter, the normalization
statistics, the replay buffer and the learning curve so far; a checkpoint without
normalization statistics is refused unless ``--fresh-normalization`` is given. Run directories
hold pickles (``model.zip``'s objects, ``vecnormalize.pkl``, ``replay_buffer.pkl``): trust one
as you would a script.

Learned runs train on ``TerrainFollowRandom-v0``'s train split (the default ``--env``) without
its last :data:`VALIDATION_TERRAINS` terrains, which are held out for tuning
(:func:`validation_cases`); the test split is never trained on. The agent's decision interval
(``env_kwargs.decision_interval_s`` of the hyperparameters) is part of a policy:
:func:`run_env_kwargs` gives the env kwargs a trained policy must be flown with.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib
import io
import json
import math
import shutil
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import tfenv  # noqa: F401  (registers the environments)
from baselines.errors import UserError
from baselines.io import atomic_path, write_json, write_text

__all__ = ["TrainSettings", "train", "load_hyperparams", "load_run_policy", "run_env_kwargs",
           "validation_cases", "test_cases", "ALGOS", "ENV_IDS", "DEFAULT_ENV_ID"]

ALGOS = ("ppo", "sac", "tqc", "crossq")
#: Algorithms of sb3-contrib (the ``contrib`` extra).
CONTRIB_ALGOS = ("tqc", "crossq")
ENV_IDS = ("TerrainFollow-v0", "TerrainFollowRandom-v0")
#: The training environment of every learned baseline: random terrain of the train split.
DEFAULT_ENV_ID = "TerrainFollowRandom-v0"
#: The last terrains of the train split, held out of training: the tuning objective's terrains.
VALIDATION_TERRAINS = 10
#: Env kwargs that belong to the agent: a policy is trained, saved and flown with them.
AGENT_ENV_KWARGS = ("decision_interval_s",)
EVAL_SPLITS = ("test", "validation")
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
_CURVE_FIELDS = ("steps", "wall_time_s", "episodes")


@dataclasses.dataclass
class TrainSettings:
    """Settings of one training run (the hyperparameters live in the YAML file)."""

    algo: str = "ppo"
    """``ppo``, ``sac``, ``tqc`` or ``crossq`` (the last two: sb3-contrib)."""
    env_id: str = DEFAULT_ENV_ID
    """Gymnasium id of the training environment (random terrain of the train split)."""
    aid: str = "none"
    """Learning aid: ``none``, ``residual``, ``bc``, ``curriculum`` or ``shaping`` (see
    :mod:`baselines.aids`)."""
    seed: int = 0
    """Seed of the environments, the networks and the sampling."""
    timesteps: int | None = None
    """Environment steps in total; None: the file's ``n_timesteps``."""
    out: str = "runs"
    """Parent directory of the run directory."""
    name: str | None = None
    """Run directory name; None: ``<algo>-<aid>-seed<seed>``."""
    hyperparams: str | None = None
    """YAML file; None: ``baselines/hyperparams/<algo>.yml``."""
    eval_freq: int = 50_000
    """Evaluate on the paper cases and ``eval_terrains`` terrains every this many steps (0:
    never)."""
    eval_split: str = "test"
    """Terrains of the learning curve: ``test`` (the first of the test split) or ``validation``
    (the held-out end of the train split; the tuner's)."""
    eval_terrains: int = 5
    """Number of those terrains (0: the paper cases only)."""
    optima_cache: str | None = None
    """Directory of the cached optima J* of the learning curve; None: ``<out>/optima-cache``."""
    checkpoint_freq: int = 50_000
    """Write a checkpoint every this many steps (0: only at the end)."""
    resume: bool = False
    """Continue from the run directory's last checkpoint."""
    progress_bar: bool = False
    """Show SB3's progress bar."""
    vec_env: str = "dummy"
    """Training environments: ``dummy`` (SB3's DummyVecEnv of single envs, with the zoo
    ``env_wrapper`` aids) or ``native`` (tfenv's batched vector env through
    :func:`baselines.vec_env.make_sb3_vec_env`; per-episode wrappers cannot run there)."""
    torch_threads: int = 1
    """``torch.set_num_threads``: 1 keeps runs reproducible and leaves cores to others."""
    fresh_normalization: bool = False
    """On ``--resume`` without saved normalization statistics, start new ones (else an error)."""

    @property
    def run_dir(self) -> Path:
        return Path(self.out) / (self.name or f"{self.algo}-{self.aid}-seed{self.seed}")


# ---------------------------------------------------------------- hyperparameters
def _eval_kwargs(text):
    """Evaluate a zoo-style ``"dict(...)"`` string (``nn`` is torch.nn)."""
    if not isinstance(text, str):
        return text
    import torch.nn as nn

    return eval(text, {"__builtins__": {}}, {"dict": dict, "nn": nn})  # noqa: S307 (our own file)


#: Aids that exist only as a "<env id>/<aid>" key of the hyperparameter file.
FILE_AIDS = ("curriculum", "shaping")


def load_hyperparams(algo: str, env_id: str, aid: str = "none", path=None) -> dict:
    """The zoo-format hyperparameters of ``algo`` on ``env_id`` with the aid's variant applied."""

    from baselines.aids import AIDS

    if algo not in ALGOS:
        raise UserError(f"unknown algo {algo!r}; choose one of {', '.join(ALGOS)}")
    if env_id not in ENV_IDS:
        raise UserError(f"unknown environment {env_id!r}; choose one of {', '.join(ENV_IDS)}")
    if aid not in AIDS:
        raise UserError(f"unknown aid {aid!r}; choose one of {', '.join(AIDS)}")
    path = Path(path) if path else HYPERPARAMS_DIR / f"{algo}.yml"
    table = _read_hyperparams_file(path)
    # The keys of the training env; a fixed-terrain id falls back on the random-terrain keys.
    ids = list(dict.fromkeys([env_id, DEFAULT_ENV_ID]))
    keys = [f"{i}/{aid}" for i in ids] if aid != "none" else []
    if aid not in FILE_AIDS or aid == "none":
        keys += ids
    key = next((k for k in keys if k in table), None)
    if key is None:
        if aid in FILE_AIDS:
            raise UserError(f"{path} has no '{env_id}/{aid}' key: the {aid} aid is configured there")
        raise UserError(f"{path} has no hyperparameters for {env_id!r}")
    if not isinstance(table[key], dict):
        raise UserError(f"{path}: the {key!r} entry must be a mapping of hyperparameters, "
                        f"got {type(table[key]).__name__}")
    params = dict(table[key])
    _check_hyperparams(path, key, params)
    params["env_wrapper"] = list(params.get("env_wrapper") or []) + AIDS[aid]
    return params


def _read_hyperparams_file(path: Path) -> dict:
    """The YAML table of a hyperparameter file; a broken file is a UserError naming it."""
    import yaml

    try:
        with open(path, encoding="utf-8") as handle:
            table = yaml.safe_load(handle)
    except FileNotFoundError:
        raise UserError(f"hyperparameter file {path} not found") from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        problem = " ".join(str(exc).split())
        raise UserError(f"{path} is not valid YAML: {problem}") from None
    if not isinstance(table, dict):
        raise UserError(f"{path} must be a YAML mapping of environment ids to hyperparameters, "
                        f"got {type(table).__name__}")
    return table


def _check_hyperparams(path: Path, key: str, params: dict) -> None:
    """The entries that tfbench reads itself, checked before anything is built."""
    for name in ("n_envs", "n_timesteps"):
        value = params.get(name, 1)
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise UserError(f"{path}: {key}: {name} must be a positive integer, got {value!r}")
    for name in ("env_wrapper", "vec_env_wrapper"):
        if not isinstance(params.get(name) or [], list):
            raise UserError(f"{path}: {key}: {name} must be a list, got {params[name]!r}")
    if not isinstance(params.get("env_kwargs") or {}, dict):
        raise UserError(f"{path}: {key}: env_kwargs must be a mapping, got {params['env_kwargs']!r}")


def check_settings(settings: TrainSettings) -> None:
    """Reject settings that would misbehave later (negative frequencies, seeds)."""
    for name in ("eval_freq", "checkpoint_freq"):
        value = getattr(settings, name)
        if int(value) != value or value < 0:
            flag = "--" + name.replace("_", "-")
            raise UserError(f"{flag} must be an integer >= 0 (0: never), got {value!r}")
    if int(settings.seed) != settings.seed or not 0 <= settings.seed < 2**31:
        raise UserError(f"--seed must be an integer in [0, 2**31), got {settings.seed!r}")
    if settings.timesteps is not None and (int(settings.timesteps) != settings.timesteps
                                           or settings.timesteps < 1):
        raise UserError(f"--timesteps must be a positive integer, got {settings.timesteps!r}")


def _wrapper_chain(entries):
    """A callable applying the zoo ``env_wrapper`` entries in order."""
    resolved = []
    for entry in entries:
        name, kwargs = (entry, {}) if isinstance(entry, str) else next(iter(entry.items()))
        module, _, attr = name.rpartition(".")
        resolved.append((getattr(importlib.import_module(module), attr), dict(kwargs or {})))

    def wrap(env):
        for cls, kwargs in resolved:
            env = cls(env, **kwargs)
        return env

    return wrap


def _normalize_kwargs(value) -> dict | None:
    if value in (None, False):
        return None
    if value is True:
        return {}
    return dict(_eval_kwargs(value))


#: Keys of a hyperparameter entry that are not the algorithm's own (zoo and tfbench keys).
NON_ALGO_KEYS = {"n_timesteps", "policy", "n_envs", "normalize", "env_kwargs", "env_wrapper",
                 "callback", "frame_stack", "vec_env_wrapper", "bc_episodes", "bc_epochs"}


def _algo_kwargs(params: dict, algo: str | None = None) -> dict:
    """The keyword arguments of the algorithm; with ``algo``, unknown keys are refused."""
    from baselines.imitation import IMITATION_KEYS

    skip = NON_ALGO_KEYS | set(IMITATION_KEYS)
    kwargs = {k: v for k, v in params.items() if k not in skip}
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = _eval_kwargs(kwargs["policy_kwargs"])
    if algo is not None:
        import inspect

        known = set(inspect.signature(_algo_class(algo).__init__).parameters)
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise UserError(f"hyperparameter key(s) {unknown} are not {algo}'s; its keys: "
                            f"{', '.join(sorted(known - {'self', 'env', 'policy'}))}, and "
                            f"{', '.join(sorted(skip))}")
    return kwargs


def agent_env_kwargs(params: dict) -> dict:
    """The agent's env kwargs in ``params["env_kwargs"]`` (:data:`AGENT_ENV_KWARGS`).

    ``decision_interval_s`` is always there (None: every physics step).
    """
    env_kwargs = dict(params.get("env_kwargs") or {})
    out = {key: env_kwargs.get(key) for key in AGENT_ENV_KWARGS}
    return out


def _env_kwargs(params: dict) -> dict:
    """``params["env_kwargs"]`` as the env takes them (an unset decision interval left out)."""
    env_kwargs = dict(params.get("env_kwargs") or {})
    for key in AGENT_ENV_KWARGS:
        if env_kwargs.get(key, 0) is None:
            del env_kwargs[key]
    return env_kwargs


def run_env_kwargs(run_dir) -> dict:
    """The env kwargs a trained policy must be flown with, from the run's ``settings.json``.

    At least ``decision_interval_s`` (None: the env's physics step, 0.1 s). Evaluation passes
    them to ``gym.make`` beside the plain env's defaults.

    Raises
    ------
    UserError
        The run directory has no readable ``settings.json``.
    """
    path = Path(run_dir) / "settings.json"
    try:
        meta = json.loads(path.read_text())
        params = meta["hyperparams"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UserError(f"cannot read the settings of {run_dir}: {type(exc).__name__}: {exc}") from None
    return agent_env_kwargs(params)


# ---------------------------------------------------------------- environments
VEC_ENVS = ("dummy", "native")


def _native_starts(entries, seed: int):
    """The batched form of the ``env_wrapper`` entries, for ``--vec-env native``.

    Only :class:`baselines.aids.RandomStarts` has one (:class:`baselines.aids.BatchRandomStarts`);
    any other wrapper wraps single environments and is refused.
    """
    from baselines.aids import BatchRandomStarts

    starts = None
    others = []
    for entry in entries:
        name, kwargs = (entry, {}) if isinstance(entry, str) else next(iter(entry.items()))
        if name == "baselines.aids.RandomStarts" and starts is None:
            starts = BatchRandomStarts(**{"seed": seed, **dict(kwargs or {})})
        else:
            others.append(name)
    if others:
        raise UserError(
            f"--vec-env native cannot apply the env_wrapper entries {others}: they wrap single "
            "environments (only baselines.aids.RandomStarts has a batched form); use --vec-env "
            "dummy or a hyperparameter file without them")
    return starts


def training_terrains():
    """The terrain generator of training: the train split without its held-out end.

    A :class:`tfenv.terrain.TerrainGenerator` (the same terrains) whose train split stops
    :data:`VALIDATION_TERRAINS` before its end, so that a random-terrain env draws only from
    ``train-0000`` .. ``train-(N - 11)``; the test split is never drawn (the training env is
    refused any other split).
    """
    return _HeldOutGenerator(held_out=VALIDATION_TERRAINS)


def _held_out_class():
    from tfenv.terrain import TerrainGenerator

    @dataclasses.dataclass(frozen=True)
    class HeldOutGenerator(TerrainGenerator):
        """The default generator with the last ``held_out`` train terrains left out."""

        held_out: int = 0

        def split_size(self, split: str) -> int:
            size = super().split_size(split)
            return size - self.held_out if split == "train" else size

    HeldOutGenerator.__qualname__ = HeldOutGenerator.__name__ = "HeldOutGenerator"
    return HeldOutGenerator


_HeldOutGenerator = _held_out_class()


def training_env_kwargs(env_id: str, params: dict) -> dict:
    """The env kwargs of training: the file's, on random terrain the held-out train split.

    Raises
    ------
    UserError
        The hyperparameters ask a random-terrain env for another split than ``train``.
    """
    env_kwargs = _env_kwargs(params)
    if gym.spec(env_id).kwargs.get("random_terrain") or env_kwargs.get("random_terrain"):
        split = env_kwargs.get("split", "train")
        if split != "train":
            raise UserError(f"env_kwargs.split must be 'train' for training, got {split!r}: the "
                            "test split is only for evaluation")
        env_kwargs.setdefault("terrain_generator", training_terrains())
    return env_kwargs


def make_train_env(env_id: str, params: dict, seed: int, monitor_dir=None, vec_env: str = "dummy"):
    """The vectorized, normalized training environment of the hyperparameters.

    ``vec_env="native"`` steps all ``n_envs`` aircraft in tfenv's batched vector env; of the
    ``env_wrapper`` entries it applies ``RandomStarts`` (batched) and refuses the others. A
    random-terrain env trains on :func:`training_terrains`.
    """
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    if vec_env not in VEC_ENVS:
        raise UserError(f"unknown vec env {vec_env!r}; choose one of {', '.join(VEC_ENVS)}")
    n_envs = int(params.get("n_envs", 1))
    env_kwargs = training_env_kwargs(env_id, params)
    if vec_env == "native":
        start_options = _native_starts(params.get("env_wrapper") or [], seed)
        from stable_baselines3.common.vec_env import VecMonitor

        from baselines.vec_env import make_sb3_vec_env

        venv = make_sb3_vec_env(env_id, n_envs=n_envs, seed=seed, monitor=False,
                                start_options=start_options, **env_kwargs)
        if monitor_dir is not None:
            Path(monitor_dir).mkdir(parents=True, exist_ok=True)
        venv = VecMonitor(venv, filename=None if monitor_dir is None
                          else str(Path(monitor_dir) / "monitor.csv"))
    else:
        venv = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs,
                            wrapper_class=_wrapper_chain(params.get("env_wrapper") or []),
                            monitor_dir=None if monitor_dir is None else str(monitor_dir),
                            vec_env_cls=DummyVecEnv)
    # zoo's vec_env_wrapper entries (e.g. baselines.aids.ProgressShaping), under the normalization
    venv = _wrapper_chain(params.get("vec_env_wrapper") or [])(venv)
    norm = _normalize_kwargs(params.get("normalize"))
    if norm is not None:
        venv = VecNormalize(venv, **norm)
    return venv


def _algo_class(algo: str):
    from stable_baselines3 import PPO, SAC

    if algo in CONTRIB_ALGOS:
        try:
            from sb3_contrib import TQC, CrossQ
        except ImportError:
            raise UserError(f"--algo {algo} needs sb3-contrib: pip install -e '.[contrib]'") from None
        return {"tqc": TQC, "crossq": CrossQ}[algo]
    if algo not in ("ppo", "sac"):
        raise UserError(f"unknown algo {algo!r}; choose one of {', '.join(ALGOS)}")
    return {"ppo": PPO, "sac": SAC}[algo]


# ---------------------------------------------------------------- policies of finished runs
class NormalizedPolicy:
    """An SB3 model plus frozen observation statistics: ``predict`` on raw observations."""

    def __init__(self, model, obs_rms=None, clip_obs: float = 10.0, epsilon: float = 1e-8):
        self.model = model
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon

    def normalize(self, obs):
        obs = np.asarray(obs, dtype=np.float32)
        if self.obs_rms is None:
            return obs
        scaled = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(scaled, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.model.predict(self.normalize(observation), state, episode_start, deterministic)


#: The normalization statistics in the project's own, non-executable format (beside the
#: ecosystem's ``vecnormalize.pkl``, which ``VecNormalize.load`` unpickles).
NORM_JSON = "vecnormalize.json"
_NORM_ATTRS = ("clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward")


def _rms_to_json(rms) -> dict:
    return {"mean": np.asarray(rms.mean).tolist(), "var": np.asarray(rms.var).tolist(),
            "count": float(rms.count)}


def _rms_from_json(data: dict):
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    mean = np.asarray(data["mean"], dtype=np.float64)
    rms = RunningMeanStd(shape=mean.shape)
    rms.mean, rms.var, rms.count = mean, np.asarray(data["var"], dtype=np.float64), float(data["count"])
    if rms.var.shape != mean.shape or not (np.isfinite(rms.mean).all() and np.isfinite(rms.var).all()):
        raise ValueError("mean and var must be finite arrays of one shape")
    return rms


def save_vecnormalize(directory: Path, vecnorm) -> None:
    """``vecnormalize.pkl`` by ``VecNormalize.save`` (for SB3/rl-zoo3 users) and the same
    statistics as ``vecnormalize.json`` (what tfbench itself reads back), both atomically."""
    with atomic_path(directory / "vecnormalize.pkl") as tmp:
        vecnorm.save(tmp)
    data = {name: getattr(vecnorm, name) for name in _NORM_ATTRS}
    data["obs_rms"] = _rms_to_json(vecnorm.obs_rms)
    data["ret_rms"] = _rms_to_json(vecnorm.ret_rms)
    write_json(directory / NORM_JSON, data)


class _FrozenNorm:
    """The statistics of a ``vecnormalize.json``: what :class:`NormalizedPolicy` and a resume read."""

    def __init__(self, data: dict):
        for name in _NORM_ATTRS:
            setattr(self, name, data[name])
        self.obs_rms = _rms_from_json(data["obs_rms"])
        self.ret_rms = _rms_from_json(data["ret_rms"])

    def apply_to(self, vecnorm) -> None:
        for name in ("obs_rms", "ret_rms", *_NORM_ATTRS):
            setattr(vecnorm, name, getattr(self, name))


def load_vecnormalize(directory: Path, env_id: str | None = None, env_kwargs: dict | None = None):
    """The normalization statistics saved in ``directory``, or None if there are none.

    Reads ``vecnormalize.json``; a directory of an older tfbench with only ``vecnormalize.pkl``
    is read through ``VecNormalize.load`` (a pickle: run directories are code, trusted like a
    script).
    """
    json_path, pkl_path = directory / NORM_JSON, directory / "vecnormalize.pkl"
    if json_path.exists():
        try:
            return _FrozenNorm(json.loads(json_path.read_text(encoding="utf-8")))
        except (ValueError, KeyError, TypeError) as exc:
            raise UserError(f"cannot load {json_path}: corrupt ({type(exc).__name__}: {exc})") from None
    if not pkl_path.exists():
        return None
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = DummyVecEnv([lambda: gym.make(env_id or "TerrainFollow-v0", **(env_kwargs or {}))])
    try:
        return VecNormalize.load(str(pkl_path), venv)
    except Exception as exc:
        raise UserError(f"cannot load {pkl_path}: corrupt ({type(exc).__name__})") from None


def _load_model(algo: str, model_path: Path, norm_path: Path, env_id: str | None = None,
                env_kwargs: dict | None = None):
    cls = _algo_class(algo)
    try:
        model = cls.load(model_path, device="cpu")
    except Exception as exc:  # zipfile, pickle, torch errors: all mean a broken file
        raise UserError(f"cannot load {model_path}: corrupt or not an SB3 {algo} model "
                        f"({type(exc).__name__}: {exc})") from None
    return model, load_vecnormalize(norm_path.parent, env_id, env_kwargs)


def load_run_policy(run_dir, env=None):
    """The deterministic policy of a finished run, flying raw observations of the plain env.

    Raises
    ------
    UserError
        The run is unfinished, missing or its files are corrupt.
    """
    from baselines.aids import ResidualPolicy, classical_for

    run_dir = Path(run_dir)
    settings_path = run_dir / "settings.json"
    if not (run_dir / "done.json").exists() or not settings_path.exists():
        raise UserError(f"{run_dir} is not a finished training run (no done.json)")
    meta = json.loads(settings_path.read_text())
    flown_with = run_env_kwargs(run_dir)
    if env is not None:
        _check_flown_with(env, flown_with, run_dir)
    model, vecnorm = _load_model(meta["settings"]["algo"], run_dir / "model.zip",
                                 run_dir / "vecnormalize.pkl", meta["settings"]["env_id"],
                                 meta["hyperparams"].get("env_kwargs"))
    policy = NormalizedPolicy(model, None if vecnorm is None else vecnorm.obs_rms,
                              *(() if vecnorm is None else (vecnorm.clip_obs, vecnorm.epsilon)))
    for entry in meta["hyperparams"].get("env_wrapper") or []:
        name, kwargs = (entry, {}) if isinstance(entry, str) else next(iter(entry.items()))
        if name.endswith("ResidualClassical"):
            if env is None:
                env = gym.make("TerrainFollow-v0")
            policy = ResidualPolicy(policy, classical_for(env), (kwargs or {}).get("scale", 0.3))
    policy.env_kwargs = flown_with  # what evaluation must pass to gym.make
    return policy


def _check_flown_with(env, flown_with: dict, run_dir) -> None:
    """Refuse an env whose agent settings (decision interval) are not the run's."""
    base = env.unwrapped
    for key, value in flown_with.items():
        have = getattr(base, key, None)
        if key == "decision_interval_s":
            want = value if value is not None else getattr(base, "dt", None)
            have = have if have is not None else getattr(base, "dt", None)
            if want is not None and have is not None and not math.isclose(have, want):
                raise UserError(f"{run_dir} was trained with decision_interval_s={value}; the env "
                                f"has {have}: make it with run_env_kwargs(run_dir)")


# ---------------------------------------------------------------- evaluation cases
def validation_cases(n: int = VALIDATION_TERRAINS) -> list[tuple[str, dict]]:
    """``(label, TerrainFollow-v0 kwargs)`` of the first ``n`` held-out train terrains.

    The terrains ``train-9990`` .. ``train-9999`` (the end of the train split that
    :func:`training_terrains` leaves out), flown as paper-1 like the test terrains: the
    tuner's objective, never the test split.
    """
    generator = tfenv.TerrainGenerator()
    size = generator.split_size("train")
    if not 0 <= n <= VALIDATION_TERRAINS:
        raise UserError(f"validation terrains must be in [0, {VALIDATION_TERRAINS}], got {n}")
    first = size - VALIDATION_TERRAINS
    return [(f"train-{i:04d}", {"scenario": "paper-1", "terrain": generator.sample("train", i)})
            for i in range(first, first + n)]


def test_cases(n: int) -> list[tuple[str, dict]]:
    """``(label, TerrainFollow-v0 kwargs)`` of the first ``n`` terrains of the test split."""
    generator = tfenv.TerrainGenerator()
    size = generator.split_size("test")
    if not 0 <= n <= size:
        raise UserError(f"test terrains must be in [0, {size}], got {n}")
    return [(f"test-{i:04d}", {"scenario": "paper-1", "terrain": generator.sample("test", i)})
            for i in range(n)]


def paper_cases() -> list[tuple[str, dict]]:
    return [(case, {"scenario": case}) for case in tfenv.PAPER_CASES]


def curve_cases(split: str, n: int) -> list[tuple[str, dict]]:
    """The learning curve's cases: ``n`` terrains of ``split`` and the three paper cases."""
    if split not in EVAL_SPLITS:
        raise UserError(f"eval split must be one of {', '.join(EVAL_SPLITS)}, got {split!r}")
    terrains = test_cases(n) if split == "test" else validation_cases(n)
    return terrains + paper_cases()


def case_optima(cases, cache_dir=None) -> dict[str, float]:
    """J* (J + terminal penalty of the optimum) of every case.

    The shipped optimum of ``optimal.optima`` where there is one (test terrains, paper cases:
    no solver run), else :func:`baselines.solutions.optimal_solution`, cached on disk.
    """
    from baselines.evaluate import make_env
    from baselines.solutions import optimal_solution

    optima = {}
    for label, kwargs in cases:
        shipped = _shipped_priced_cost(label)
        if shipped is not None:
            optima[label] = shipped
            continue
        env = make_env(kwargs)
        result = optimal_solution(env, cache_dir)
        optima[label] = float(getattr(result, "priced_cost", result.cost))
        env.close()
    return optima


def _shipped_priced_cost(label: str) -> float | None:
    try:
        from optimal import optima

        if label not in optima.shipped_ids():
            return None
        result = optima.shipped_optimum(label)
    except (ImportError, ValueError):  # no shipped table, or a stale one: solve instead
        return None
    return float(getattr(result, "priced_cost", None) or optima.priced_cost(result))


def evaluate_cases(policy, cases, optima: dict | None = None, env_kwargs: dict | None = None,
                   ) -> dict:
    """Fly every case deterministically: J, return, event and score J*/(J + penalty) of each.

    ``env_kwargs`` are the agent's (:func:`run_env_kwargs`); the rest is the plain env. The
    row also holds ``score_<group>``, the mean score of each group (``test``, ``train``
    (validation) and ``paper``), when ``optima`` is given.
    """
    from baselines.evaluate import make_env
    from baselines.rollout import rollout

    agent = {k: v for k, v in (env_kwargs or {}).items() if v is not None}
    row: dict = {}
    groups: dict[str, list[float]] = {}
    for label, kwargs in cases:
        env = make_env({**kwargs, **agent})
        trajectory = rollout(env, policy, seed=0)
        env.close()
        row[f"{label}_cost"] = round(trajectory.cost, 4)
        row[f"{label}_return"] = round(trajectory.episode_return, 4)
        row[f"{label}_event"] = trajectory.event
        if optima is not None:
            priced = trajectory.cost + trajectory.terminal_penalty
            score = optima[label] / priced if trajectory.event == "arrived" and priced > 0 else 0.0
            row[f"{label}_score"] = round(score, 4)
            groups.setdefault(label.split("-")[0], []).append(score)
    for group, values in groups.items():
        row[f"score_{group}"] = round(float(np.mean(values)), 4)
    return row


def evaluate_paper_cases(policy, env_kwargs: dict | None = None) -> dict:
    """Fly the three paper cases in the plain env: J, event and return of each."""
    return evaluate_cases(policy, paper_cases(), None, env_kwargs)


# ---------------------------------------------------------------- callbacks


def _make_callback(settings: TrainSettings, state: dict, params: dict, total: int,
                   on_eval=None):
    from stable_baselines3.common.callbacks import BaseCallback

    class RunCallback(BaseCallback):
        """Periodic evaluation on the curve's cases, atomic checkpoints, the progress file."""

        def __init__(self):
            super().__init__()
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
            n = self.num_timesteps
            if time.perf_counter() >= self.next_progress:
                self.next_progress = time.perf_counter() + 1.0
                write_progress(settings.run_dir, n, total, self.wall())
            if settings.eval_freq and n >= self.next_eval:
                self.next_eval = _next_multiple(n, settings.eval_freq)
                self.evaluate()
            if settings.checkpoint_freq and n >= self.next_ckpt:
                self.next_ckpt = _next_multiple(n, settings.checkpoint_freq)
                self.checkpoint()
            return True

        def evaluate(self):
            venv = self.model.get_env()
            rms = getattr(venv, "obs_rms", None)
            policy = _policy_from(self.model, rms, venv, params)
            if self.optima is None:
                cache = settings.optima_cache or Path(settings.out) / "optima-cache"
                self.optima = case_optima(self.cases, cache)
            row = {"steps": self.num_timesteps, "wall_time_s": round(self.wall(), 2),
                   "episodes": self.episodes()}
            row.update(evaluate_cases(policy, self.cases, self.optima, self.env_kwargs))
            state["curve"].append(row)
            if getattr(self.model, "_logger", None) is not None:
                for case in tfenv.PAPER_CASES:
                    self.logger.record(f"eval/{case}_cost", row[f"{case}_cost"])
                    self.logger.record(f"eval/{case}_arrived", float(row[f"{case}_event"] == "arrived"))
                for key in row:
                    if key.startswith("score_"):
                        self.logger.record(f"eval/{key}", row[key])
            if on_eval is not None:
                on_eval(row)

        def checkpoint(self):
            state["steps"] = int(self.num_timesteps)
            state["wall_time_s"] = round(self.wall(), 2)
            state["episodes"] = max(self.episodes(), 0)
            write_checkpoint(settings.run_dir / "checkpoint", self.model, state)

    return RunCallback()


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


def _policy_from(model, obs_rms, venv, params):
    from baselines.aids import ResidualPolicy, classical_for

    policy = NormalizedPolicy(model, None if obs_rms is None else _copy_rms(obs_rms),
                              getattr(venv, "clip_obs", 10.0), getattr(venv, "epsilon", 1e-8))
    for entry in params.get("env_wrapper") or []:
        name, kwargs = (entry, {}) if isinstance(entry, str) else next(iter(entry.items()))
        if name.endswith("ResidualClassical"):
            env = gym.make("TerrainFollow-v0")
            policy = ResidualPolicy(policy, classical_for(env), (kwargs or {}).get("scale", 0.3))
    return policy


def _copy_rms(rms):
    import copy

    return copy.deepcopy(rms)


def _next_multiple(n: int, every: int) -> int:
    return (n // every + 1) * every if every else math.inf


def _write_bytes(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        handle.write(data)


def write_checkpoint(directory: Path, model, state: dict) -> None:
    """Model, normalization statistics, replay buffer, then ``state.json`` (the commit mark)."""
    directory.mkdir(parents=True, exist_ok=True)
    state_path = directory / "state.json"
    # Invalidate the previous checkpoint before overwriting its parts.
    if state_path.exists():
        state_path.unlink()
    buffer = io.BytesIO()
    model.save(buffer)
    _write_bytes(directory / "model.zip", buffer.getvalue())
    venv = model.get_env()
    if hasattr(venv, "obs_rms"):
        save_vecnormalize(directory, venv)
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        buffer = io.BytesIO()
        model.save_replay_buffer(buffer)
        _write_bytes(directory / "replay_buffer.pkl", buffer.getvalue())
    write_json(state_path, state)


def _write_curve(path: Path, curve: list[dict]) -> None:
    if not curve:
        return
    fields = list(dict.fromkeys(k for row in curve for k in row))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    writer.writerows(curve)
    write_text(path, text.getvalue())


# ---------------------------------------------------------------- the ecosystem's files
def _yaml_safe(value):
    """``value`` with tuples as lists, so that ``yaml.safe_dump`` writes it."""
    if isinstance(value, dict):
        return {str(k): _yaml_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_yaml_safe(v) for v in value]
    return value


def write_model_files(run_dir: Path, settings: TrainSettings, params: dict, state: dict) -> None:
    """``config.yml`` (the resolved hyperparameters, zoo format), ``args.yml`` (the command's
    settings, as rl-zoo3's) and ``README.md`` (a model card) of a finished run."""
    import yaml

    env_kwargs = dict(params.get("env_kwargs") or {})
    write_text(run_dir / "config.yml", yaml.safe_dump(_yaml_safe({settings.env_id: params}),
                                                      sort_keys=False))
    args = dataclasses.asdict(settings) | {"timesteps": int(state["steps"]), "env_kwargs": env_kwargs}
    write_text(run_dir / "args.yml", yaml.safe_dump(_yaml_safe(args), sort_keys=False))
    write_text(run_dir / "README.md", model_card(settings, params, state))


def model_card(settings: TrainSettings, params: dict, state: dict) -> str:
    """A short model card: what was trained, how to fly it outside tfbench, what it scored."""
    env_kwargs = dict(params.get("env_kwargs") or {})
    cls = settings.algo.upper()
    interval = env_kwargs.get("decision_interval_s")
    lines = [
        f"# {cls} on {settings.env_id} (tfenv), aid {settings.aid}, seed {settings.seed}", "",
        f"- algorithm: {cls} (stable-baselines3), policy {params.get('policy', 'MlpPolicy')}",
        f"- environment: `{settings.env_id}`, kwargs `{json.dumps(env_kwargs, sort_keys=True)}`",
        f"- decision interval: {'dt (one physics step per action)' if interval is None else f'{interval} s'}",
        f"- seed: {settings.seed}; environment steps: {int(state['steps']):,}; "
        f"wall time {float(state['wall_time_s']):.0f} s",
        "- hyperparameters: `config.yml` (zoo format); command settings: `args.yml`",
        "- normalization: " + ("`vecnormalize.pkl` (VecNormalize.save), `vecnormalize.json`"
                               if params.get("normalize") else "none"),
        "", "## Flying it without tfbench", "", "```python",
        "import gymnasium as gym, tfenv",
        f"from stable_baselines3 import {cls}",
        "from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize", "",
        f"venv = DummyVecEnv([lambda: gym.make({settings.env_id!r}, **{env_kwargs!r})])",
    ]
    if params.get("normalize"):
        lines += ['venv = VecNormalize.load("vecnormalize.pkl", venv)',
                  "venv.training, venv.norm_reward = False, False"]
    lines += [f'model = {cls}.load("model.zip")', "obs = venv.reset()",
              "action, _ = model.predict(obs, deterministic=True)", "```", ""]
    if any("ResidualClassical" in str(e) for e in params.get("env_wrapper") or []):
        lines += ["The policy is a residual on the classical controller "
                  "(`baselines.aids.ResidualClassical`): fly it with that wrapper, or through "
                  "`baselines.train.load_run_policy`.", ""]
    if state.get("curve"):
        last = state["curve"][-1]
        lines += [f"## Evaluation at {last['steps']:,} steps (deterministic, paper cases)", "",
                  "| case | J [s] | return | event |", "|---|---|---|---|"]
        for case in tfenv.PAPER_CASES:
            if f"{case}_cost" in last:
                lines.append(f"| {case} | {last[f'{case}_cost']:.3f} | {last[f'{case}_return']:.3f} "
                             f"| {last[f'{case}_event']} |")
        lines.append("")
    lines += ["Run directories hold pickles (`model.zip`'s objects, `vecnormalize.pkl`, "
              "`replay_buffer.pkl`): load only those you trust, as you would run a script.", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------- training
def write_progress(run_dir: Path, steps: int, total: int, wall_time_s: float) -> None:
    """``progress.json`` of a run: steps so far, of total, and wall time (polled by tfbench run)."""
    write_json(Path(run_dir) / "progress.json", {"steps": int(steps), "total": int(total),
                                                 "wall_time_s": round(float(wall_time_s), 1)})


def _learn_and_save(model, settings, state, params, total, resuming, on_eval=None) -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    run_dir = settings.run_dir
    callback = _make_callback(settings, state, params, total, on_eval)
    cpu0 = time.process_time() - float(state.get("cpu_time_s", 0.0))
    remaining = total - int(state["steps"])
    if remaining > 0:
        model.learn(remaining, callback=callback, reset_num_timesteps=not resuming,
                    progress_bar=settings.progress_bar, tb_log_name="run")
    else:  # no RL steps (the imitation-only aids): the callback evaluates the model as it is
        callback.model, callback.num_timesteps = model, int(model.num_timesteps)
    state["steps"] = int(model.num_timesteps)
    state["wall_time_s"] = round(callback.wall(), 2)
    if not state["curve"] or state["curve"][-1]["steps"] != state["steps"]:
        callback.evaluate()
    buffer = io.BytesIO()
    model.save(buffer)
    _write_bytes(run_dir / "model.zip", buffer.getvalue())
    if isinstance(model.get_env(), VecNormalize):
        save_vecnormalize(run_dir, model.get_env())
    _write_curve(run_dir / "learning_curve.csv", state["curve"])
    write_json(run_dir / "learning_curve.json", state["curve"])
    write_model_files(run_dir, settings, params, state)
    write_progress(run_dir, state["steps"], total, state["wall_time_s"])
    # CPU time of this process (the budgets are sized from it: it hardly depends on the load)
    state["cpu_time_s"] = round(time.process_time() - cpu0, 2)
    write_json(run_dir / "done.json", {"steps": state["steps"], "wall_time_s": state["wall_time_s"],
                                       "cpu_time_s": state["cpu_time_s"]})


def _zero_action_layer(model) -> None:
    """Zero the last layer of the policy's mean action: a residual policy starts as the
    classical controller exactly (its deterministic correction is 0)."""
    import torch

    layer = getattr(getattr(model, "actor", None), "mu", None) or \
        getattr(model.policy, "action_net", None)
    if isinstance(layer, torch.nn.Linear):
        with torch.no_grad():
            layer.weight.zero_()
            layer.bias.zero_()


def train(settings: TrainSettings, params: dict | None = None, on_eval=None) -> Path:
    """Train (or resume) one run; return its directory.

    ``params`` replaces the hyperparameter file's (the tuner's trials); ``on_eval(row)`` is
    called with every learning-curve row (the tuner's pruning; it may raise to stop the run).

    The run directory is locked (:class:`baselines.lock.DirectoryLock`) while it trains: a second
    writer gets a :class:`baselines.lock.LockedError` naming the holder.
    """
    from baselines.lock import DirectoryLock

    check_settings(settings)
    if settings.eval_split not in EVAL_SPLITS:
        raise UserError(f"eval split must be one of {', '.join(EVAL_SPLITS)}, got "
                        f"{settings.eval_split!r}")
    if params is None:
        params = load_hyperparams(settings.algo, settings.env_id, settings.aid, settings.hyperparams)
    from baselines.imitation import FINETUNE_AIDS, check_init_run

    if settings.aid in FINETUNE_AIDS and settings.algo != "ppo" and params.get("init_run"):
        raise UserError(f"init_run starts PPO fine-tuning from a finished clone; --algo "
                        f"{settings.algo} --aid {settings.aid} clones its own actor (drop init_run)")
    check_init_run(params, settings.aid)
    total = int(settings.timesteps if settings.timesteps is not None else params["n_timesteps"])
    if total <= 0:
        raise UserError(f"timesteps must be > 0, got {total}")
    _algo_kwargs(params, settings.algo)  # unknown keys: an error before anything is written
    with DirectoryLock(settings.run_dir, "run directory"):
        return _train_locked(settings, params, total, on_eval)


def _resume_model(settings: TrainSettings, params: dict, state: dict):
    """The model and training environment of a checkpoint, its normalization statistics restored."""
    from stable_baselines3.common.vec_env import VecNormalize

    run_dir, ckpt = settings.run_dir, settings.run_dir / "checkpoint"
    _load_model(settings.algo, ckpt / "model.zip", ckpt / "vecnormalize.pkl")  # checks the file
    venv = make_train_env(settings.env_id, params, seed=settings.seed + state["steps"],
                          monitor_dir=run_dir / "monitor" / f"from{state['steps']}",
                          vec_env=settings.vec_env)
    if isinstance(venv, VecNormalize):
        saved = load_vecnormalize(ckpt, settings.env_id, params.get("env_kwargs"))
        if saved is None and not settings.fresh_normalization:
            venv.close()
            raise UserError(
                f"{ckpt} has no vecnormalize.json or vecnormalize.pkl: resuming would restart the "
                "observation normalization statistics from zero under a policy trained on the old "
                "ones; pass --fresh-normalization to do so anyway")
        if saved is not None:
            (_FrozenNorm.apply_to if isinstance(saved, _FrozenNorm) else _copy_norm)(saved, venv)
    model = _run_algo_class(settings).load(ckpt / "model.zip", env=venv, device="cpu",
                                           tensorboard_log=str(run_dir / "tb"))
    from baselines.imitation import FINETUNE_AIDS

    if settings.aid in FINETUNE_AIDS and settings.algo == "ppo":
        _reattach_demonstrations(model, venv, params, settings)  # off-policy: in the buffer
    if (ckpt / "replay_buffer.pkl").exists():
        model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    return model, venv


def _run_algo_class(settings: TrainSettings):
    """The SB3 class of a run: the algorithm's, or PPO with the BC regularizer for fine-tuning."""
    from baselines.imitation import FINETUNE_AIDS, RegularizedPPO

    if settings.aid in FINETUNE_AIDS and settings.algo == "ppo":
        return RegularizedPPO
    return _algo_class(settings.algo)


def _copy_norm(saved, vecnorm) -> None:
    """The statistics of a ``VecNormalize.load``-ed object onto the training one."""
    for name in ("obs_rms", "ret_rms", *_NORM_ATTRS):
        setattr(vecnorm, name, getattr(saved, name))


def _train_locked(settings: TrainSettings, params: dict, total: int, on_eval=None) -> Path:
    import torch

    from baselines.imitation import FINETUNE_AIDS, IMITATION_AIDS

    run_dir = settings.run_dir
    ckpt = run_dir / "checkpoint"
    if (run_dir / "done.json").exists() and settings.resume:
        return run_dir
    resuming = settings.resume and (ckpt / "state.json").exists()
    if not resuming and (run_dir / "settings.json").exists() and not settings.resume:
        raise UserError(f"{run_dir} already holds a run; use --resume or another --name")
    torch.set_num_threads(max(1, settings.torch_threads))
    if resuming:
        state = json.loads((ckpt / "state.json").read_text())
        model, venv = _resume_model(settings, params, state)
    else:
        if run_dir.joinpath("checkpoint").exists():
            shutil.rmtree(run_dir / "checkpoint")
        state = {"steps": 0, "wall_time_s": 0.0, "curve": []}
        venv = make_train_env(settings.env_id, params, seed=settings.seed,
                              monitor_dir=run_dir / "monitor" / "from0", vec_env=settings.vec_env)
        try:
            model = _run_algo_class(settings)(
                params.get("policy", "MlpPolicy"), venv, seed=settings.seed, device="cpu",
                tensorboard_log=str(run_dir / "tb"), verbose=0, **_algo_kwargs(params))
        except (TypeError, ValueError, AssertionError) as exc:  # a hyperparameter SB3 refuses
            venv.close()
            raise UserError(f"{settings.algo} refuses the hyperparameters of "
                            f"{settings.hyperparams or HYPERPARAMS_DIR / (settings.algo + '.yml')}: "
                            f"{type(exc).__name__}: {exc}") from None
    if settings.aid == "residual" and not resuming:
        _zero_action_layer(model)
    try:
        if settings.aid == "bc" and not resuming:
            from baselines.aids import pretrain_bc

            state["bc"] = pretrain_bc(model, venv, settings.env_id, params, settings.seed,
                                      episodes=int(params.get("bc_episodes", 32)),
                                      epochs=int(params.get("bc_epochs", 30)))
        # written once the run has started, so that a failed start blocks no corrected rerun
        write_json(run_dir / "settings.json",
                   {"settings": dataclasses.asdict(settings) | {"timesteps": total},
                    "hyperparams": params})
        if settings.aid in IMITATION_AIDS + FINETUNE_AIDS and not resuming:
            from baselines.imitation import imitate

            started = time.perf_counter()
            state["imitation"] = imitate(model, venv, settings.aid, params, settings.seed,
                                         settings.out, progress=settings.progress_bar)
            state["wall_time_s"] = state["imitation"]["wall_time_s"] = round(
                time.perf_counter() - started, 2)  # the clock of the run starts with imitation
            write_json(run_dir / "imitation.json", state["imitation"])
            if settings.aid in IMITATION_AIDS:  # no RL: the run is the clone
                dagger = state["imitation"].get("dagger", {})
                model.num_timesteps = total = state["steps"] = (
                    state["imitation"]["demo_transitions"] + dagger.get("dagger_env_steps", 0))
        _learn_and_save(model, settings, state, params, total, resuming, on_eval)
    finally:
        venv.close()
    return run_dir


def _reattach_demonstrations(model, venv, params, settings) -> None:
    """A resumed fine-tuning run gets its BC regularizer's demonstrations back."""
    from baselines.demos import demo_arrays
    from baselines.imitation import IMITATION_KEYS, _normalized, demonstrations

    demos = demo_arrays(demonstrations(params, settings.out))
    model.set_demonstrations(_normalized(venv, demos["obs"]), demos["actions"],
                             float(params.get("bc_reg_coef", IMITATION_KEYS["bc_reg_coef"])),
                             float(params.get("bc_reg_fraction", IMITATION_KEYS["bc_reg_fraction"])))


# ---------------------------------------------------------------- CLI
def add_parser(subparsers):
    from baselines.aids import AIDS

    parser = subparsers.add_parser(
        "train", help="train a PPO, SAC, TQC or CrossQ policy",
        description="Train a stable-baselines3 policy with the zoo-format hyperparameters of "
                    "baselines/hyperparams/<algo>.yml; resumable from atomic checkpoints.")
    parser.add_argument("--algo", required=True, help=", ".join(ALGOS))
    parser.add_argument("--env", dest="env_id", default=DEFAULT_ENV_ID,
                        help="environment id (default: random terrain of the train split)")
    parser.add_argument("--aid", default="none", help=f"learning aid: {', '.join(AIDS)}")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timesteps", type=int, default=None,
                        help="total environment steps (default: the file's n_timesteps)")
    parser.add_argument("--out", default="runs", help="parent directory of the run")
    parser.add_argument("--name", default=None, help="run directory name")
    parser.add_argument("--hyperparams", default=None, help="another zoo-format YAML file")
    parser.add_argument("--eval-freq", type=int, default=50_000)
    parser.add_argument("--eval-split", default="test", choices=EVAL_SPLITS,
                        help="terrains of the learning curve beside the paper cases: the test "
                             "split's first, or the held-out validation end of the train split")
    parser.add_argument("--eval-terrains", type=int, default=5,
                        help="number of those terrains (0: the paper cases only)")
    parser.add_argument("--checkpoint-freq", type=int, default=50_000)
    parser.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    parser.add_argument("--fresh-normalization", action="store_true",
                        help="with --resume: start new observation statistics when the checkpoint "
                             "has none (otherwise an error)")
    parser.add_argument("--progress-bar", action=argparse_bool(), default=False)
    parser.add_argument("--vec-env", default="dummy", choices=VEC_ENVS,
                        help="dummy: SB3 DummyVecEnv with the aids; native: tfenv's batched env")
    parser.set_defaults(func=run)
    return parser


def argparse_bool():
    import argparse

    return argparse.BooleanOptionalAction


def run(args) -> int:
    settings = TrainSettings(algo=args.algo, env_id=args.env_id, aid=args.aid, seed=args.seed,
                             timesteps=args.timesteps, out=args.out, name=args.name,
                             hyperparams=args.hyperparams, eval_freq=args.eval_freq,
                             eval_split=args.eval_split, eval_terrains=args.eval_terrains,
                             checkpoint_freq=args.checkpoint_freq, resume=args.resume,
                             progress_bar=args.progress_bar, vec_env=args.vec_env,
                             fresh_normalization=args.fresh_normalization)
    run_dir = train(settings)
    done = json.loads((run_dir / "done.json").read_text())
    curve = json.loads((run_dir / "learning_curve.json").read_text())
    print(f"trained {settings.algo} ({settings.aid}) seed {settings.seed}: {done['steps']} steps "
          f"in {done['wall_time_s']:.1f} s -> {run_dir}")
    if curve:
        last = curve[-1]
        means = ", ".join(f"{k[6:]} {v:.3f}" for k, v in last.items() if k.startswith("score_"))
        if means:
            print(f"  mean J*/(J + penalty): {means}")
        for case in tfenv.PAPER_CASES:
            cost, total = last[f"{case}_cost"], -last[f"{case}_return"]
            print(f"  {case}: J = {cost:.3f} s, penalty {total - cost:.3f} s (terminal or crash), "
                  f"{last[f'{case}_event']}")
    return 0
