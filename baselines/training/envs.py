"""The training environments of a run: vectorized, wrapped and normalized as its hyperparameters say.

``--vec-env dummy`` (SB3's DummyVecEnv of single envs with the zoo ``env_wrapper`` aids) or
``native`` (tfenv's batched vector env through :func:`baselines.training.vec_env.make_sb3_vec_env`;
per-episode wrappers cannot run there, :class:`baselines.training.aids.RandomStarts` has a batched form).
A random-terrain env trains on :func:`baselines.scoring.splits.training_terrains`.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

import tfenv  # noqa: F401  (registers the environments)
from baselines.common.errors import UserError
from baselines.scoring.splits import training_terrains
from baselines.training.hyperparams import env_kwargs, normalize_kwargs, wrapper_chain, wrapper_entries

__all__ = ["VEC_ENVS", "make_train_env", "training_env_kwargs"]

VEC_ENVS = ("dummy", "native")


def training_env_kwargs(env_id: str, params: dict) -> dict:
    """The env kwargs of training: the file's, on random terrain the held-out train split.

    Raises
    ------
    UserError
        The hyperparameters ask a random-terrain env for another split than ``train``.
    """
    kwargs = env_kwargs(params)
    if gym.spec(env_id).kwargs.get("random_terrain") or kwargs.get("random_terrain"):
        split = kwargs.get("split", "train")
        if split != "train":
            raise UserError(f"env_kwargs.split must be 'train' for training, got {split!r}: the "
                            "test split is only for evaluation")
        kwargs.setdefault("terrain_generator", training_terrains())
    return kwargs


def make_train_env(env_id: str, params: dict, seed: int, monitor_dir=None, vec_env: str = "dummy",
                   vecnormalize=None):
    """The vectorized, normalized training environment of the hyperparameters.

    ``vec_env="native"`` steps all ``n_envs`` aircraft in tfenv's batched vector env; of the
    ``env_wrapper`` entries it applies ``RandomStarts`` (batched) and refuses the others. A
    random-terrain env trains on :func:`baselines.scoring.splits.training_terrains`. ``vecnormalize``:
    a ``vecnormalize.pkl`` whose normalization (statistics and settings) the env takes over
    by ``VecNormalize.load`` (a resume); None: new statistics.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    if vec_env not in VEC_ENVS:
        raise UserError(f"unknown vec env {vec_env!r}; choose one of {', '.join(VEC_ENVS)}")
    if vec_env == "native":
        venv = _native_env(env_id, params, seed, monitor_dir)
    else:
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv

        venv = make_vec_env(env_id, n_envs=int(params.get("n_envs", 1)), seed=seed,
                            env_kwargs=training_env_kwargs(env_id, params),
                            wrapper_class=wrapper_chain(params.get("env_wrapper")),
                            monitor_dir=None if monitor_dir is None else str(monitor_dir),
                            vec_env_cls=DummyVecEnv)
    # zoo's vec_env_wrapper entries (e.g. baselines.training.aids.ProgressShaping), under the normalization
    venv = wrapper_chain(params.get("vec_env_wrapper"))(venv)
    norm = normalize_kwargs(params.get("normalize"))
    if norm is None:
        return venv
    if vecnormalize is not None:
        from baselines.training.rundir import load_vecnormalize_into

        return load_vecnormalize_into(vecnormalize, venv)
    return VecNormalize(venv, **norm)


def _native_env(env_id: str, params: dict, seed: int, monitor_dir):
    """tfenv's batched env of ``n_envs`` aircraft under a VecMonitor, its terrain bank filled."""
    from stable_baselines3.common.vec_env import VecMonitor

    from baselines.training.vec_env import make_sb3_vec_env

    env_kwargs = training_env_kwargs(env_id, params)
    start_options = _native_starts(params.get("env_wrapper"), seed)
    venv = make_sb3_vec_env(env_id, n_envs=int(params.get("n_envs", 1)), seed=seed, monitor=False,
                            start_options=start_options, **env_kwargs)
    # every terrain of the split packed up front (or read from the disk cache): a reset then
    # copies array rows instead of generating a terrain (the same terrains, bit for bit)
    venv.venv.fill_terrain_bank(progress=False)  # ~4 s once; no bar amid the pipeline's display
    if monitor_dir is not None:
        Path(monitor_dir).mkdir(parents=True, exist_ok=True)
    return VecMonitor(venv, filename=None if monitor_dir is None
                      else str(Path(monitor_dir) / "monitor.csv"))


def _native_starts(entries, seed: int):
    """The batched form of the ``env_wrapper`` entries, for ``--vec-env native``.

    Only :class:`baselines.training.aids.RandomStarts` has one
    (:class:`baselines.training.aids.BatchRandomStarts`); any other wrapper wraps single
    environments and is refused.
    """
    from baselines.training.aids import BatchRandomStarts

    starts = None
    others = []
    for name, kwargs in wrapper_entries(entries):
        if name == "baselines.training.aids.RandomStarts" and starts is None:
            starts = BatchRandomStarts(**{"seed": seed, **kwargs})
        else:
            others.append(name)
    if others:
        raise UserError(
            f"--vec-env native cannot apply the env_wrapper entries {others}: they wrap single "
            "environments (only baselines.training.aids.RandomStarts has a batched form); use --vec-env "
            "dummy or a hyperparameter file without them")
    return starts
