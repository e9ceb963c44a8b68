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
                            in a non-executable format
``config.yml``, ``args.yml`` the hyperparameters (zoo format) and the command's settings
``README.md``               a model card: algorithm, env id and kwargs, seed, steps, scores
``learning_curve.csv``      periodic evaluation: steps, wall time, training episodes so far
                            (over every resume), J, events and scores J*/(J + penalty) on
                            the paper cases and a few terrains of the test split (or the
                            held-out validation terrains of the train split)
``progress.json``           steps so far, of total, wall time (polled by ``tfbench run``)
``monitor/``, ``tb/``       SB3 Monitor files and TensorBoard logs
``done.json``               written at the end: steps, wall time
``.lock``                   while a process trains it (:mod:`baselines.common.lock`)
``imitation.json``          the imitation aids' log (BC and DAgger errors, critic losses)
==========================  ===========================================================

``--resume`` continues from ``checkpoint/`` with the step counter, the normalization
statistics, the replay buffer and the learning curve so far; a checkpoint without
normalization statistics is refused unless ``--fresh-normalization`` is given. A run of other
settings, a finished run asked for more steps and a run whose checkpoint is gone (without
``--restart``) are refused (:mod:`baselines.training.resume`). The total is rounded up to
whole rollouts (:func:`baselines.training.algos.whole_rollouts`), said, and recorded once. Run directories
hold pickles (``model.zip``'s objects, ``vecnormalize.pkl``, ``replay_buffer.pkl``): trust one
as you would a script.

Learned runs train on ``TerrainFollowRandom-v0``'s train split (the default ``--env``) without
its last :data:`baselines.scoring.splits.VALIDATION_TERRAINS` terrains, which are held out for tuning
(:func:`baselines.scoring.splits.validation_cases`); the test split is never trained on. The agent's
decision interval (``env_kwargs.decision_interval_s`` of the hyperparameters) is part of a
policy: :func:`baselines.training.hyperparams.run_env_kwargs` gives the env kwargs a trained policy must
be flown with.

Where the parts live: the settings, :func:`train` and the command line here (its options are
the fields of :class:`TrainSettings`); the hyperparameter files in
:mod:`baselines.training.hyperparams`; the training envs in :mod:`baselines.training.envs`; the
callback and checkpoints in :mod:`baselines.training.callbacks`; the learning curve in
:mod:`baselines.training.curve`; the run directory's files in :mod:`baselines.training.rundir`;
a finished run's policy in :mod:`baselines.training.loading`.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import time
from pathlib import Path

from baselines.common.errors import UserError
from baselines.common.io import write_json
from baselines.training.algos import whole_rollouts
from baselines.training.curve import EVAL_SPLITS
from baselines.training.envs import VEC_ENVS, make_train_env
from baselines.training.frameworks import FRAMEWORKS, check_framework, check_run_framework
from baselines.training.hyperparams import DEFAULT_ENV_ID, HYPERPARAMS_DIR, algo_kwargs, load_hyperparams

__all__ = ["TrainSettings", "train", "check_settings", "add_parser", "run"]


@dataclasses.dataclass
class TrainSettings:
    """Settings of one training run (the hyperparameters live in the YAML file).

    Each field is an option of ``tfbench train`` (``--eval-freq`` for ``eval_freq``; the field's
    docstring is its help, its ``metadata`` may rename it (``flag``), restrict it (``choices``)
    or make it ``required``).
    """

    algo: str = dataclasses.field(default="ppo", metadata={"required": True})
    """``ppo``, ``sac``, ``tqc`` or ``crossq`` (the last two: sb3-contrib)."""
    env_id: str = dataclasses.field(default=DEFAULT_ENV_ID, metadata={"flag": "--env"})
    """Gymnasium id of the training environment (default: random terrain of the train split)."""
    aid: str = "none"
    """Learning aid: ``none`` or another name of :data:`baselines.training.aids.AIDS` (an unknown
    name is refused with the list)."""
    seed: int = 0
    """Seed of the environments, the networks and the sampling."""
    timesteps: int | None = None
    """Environment steps in total; None: the file's ``n_timesteps``."""
    out: str = "runs"
    """Parent directory of the run directory."""
    name: str | None = None
    """Run directory name; None: ``<algo>-<aid>-seed<seed>``."""
    hyperparams: str | None = None
    """Another zoo-format YAML file; None: ``baselines/hyperparams/<algo>.yml``."""
    eval_freq: int = 50_000
    """Evaluate on the paper cases and ``eval_terrains`` terrains every this many steps (0:
    never)."""
    eval_split: str = dataclasses.field(default="test", metadata={"choices": EVAL_SPLITS})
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
    vec_env: str = dataclasses.field(default="dummy", metadata={"choices": VEC_ENVS})
    """Training environments: ``dummy`` (SB3's DummyVecEnv of single envs, with the zoo
    ``env_wrapper`` aids) or ``native`` (tfenv's batched vector env through
    :func:`baselines.training.vec_env.make_sb3_vec_env`; per-episode wrappers cannot run there)."""
    torch_threads: int = 1
    """``torch.set_num_threads``: 1 keeps runs reproducible and leaves cores to others."""
    fresh_normalization: bool = False
    """On ``--resume`` without saved normalization statistics, start new ones (else an error)."""
    restart: bool = False
    """On ``--resume`` of a run whose checkpoint is gone, train it again from step 0 (else an
    error); the earlier attempt's files are kept in ``attempt-<k>/`` of the run directory."""
    framework: str = dataclasses.field(default="torch", metadata={"choices": FRAMEWORKS})
    """``torch`` (stable-baselines3) or ``jax`` (SBX, the ``jax`` extra; the aids that only wrap
    the env): same files, loaded with the framework's class (:mod:`baselines.training.frameworks`)."""

    @property
    def run_dir(self) -> Path:
        return Path(self.out) / (self.name or f"{self.algo}-{self.aid}-seed{self.seed}")


def check_settings(settings: TrainSettings) -> None:
    """Reject settings that would misbehave later (negative frequencies, seeds, threads)."""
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
    if int(settings.torch_threads) != settings.torch_threads or settings.torch_threads < 1:
        raise UserError(f"--torch-threads must be a positive integer, got {settings.torch_threads!r}")
    check_framework(settings.framework, settings.algo, settings.aid)
    if settings.eval_split not in EVAL_SPLITS:
        raise UserError(f"eval split must be one of {', '.join(EVAL_SPLITS)}, got "
                        f"{settings.eval_split!r}")


# ---------------------------------------------------------------- training
def train(settings: TrainSettings, params: dict | None = None, on_eval=None) -> Path:
    """Train (or resume) one run; return its directory.

    ``params`` replaces the hyperparameter file's (the tuner's trials); ``on_eval(row)`` is
    called with every learning-curve row (the tuner's pruning; it may raise to stop the run).

    The run directory is locked (:class:`baselines.common.lock.DirectoryLock`) while it trains: a second
    writer gets a :class:`baselines.common.lock.LockedError` naming the holder.
    """
    from baselines.common.lock import DirectoryLock
    from baselines.training.aids import get_aid
    from baselines.training.imitation import check_init_run

    check_settings(settings)
    if params is None:
        params = load_hyperparams(settings.algo, settings.env_id, settings.aid, settings.hyperparams)
    aid = get_aid(settings.aid)
    if aid.finetunes and settings.algo != "ppo" and params.get("init_run"):
        raise UserError(f"init_run starts PPO fine-tuning from a finished clone; --algo "
                        f"{settings.algo} --aid {settings.aid} clones its own actor (drop init_run)")
    check_init_run(params, aid)
    total = int(settings.timesteps if settings.timesteps is not None else params["n_timesteps"])
    if total <= 0:
        raise UserError(f"timesteps must be > 0, got {total}")
    total = whole_rollouts(settings.algo, params, total)  # what SB3 trains: one number recorded
    settings = dataclasses.replace(settings, timesteps=total)
    algo_kwargs(params, settings.algo, settings.framework)  # unknown keys: an error before any write
    with DirectoryLock(settings.run_dir, "run directory"):
        return _train_locked(settings, params, total, on_eval)


def _train_locked(settings: TrainSettings, params: dict, total: int, on_eval=None) -> Path:
    import torch

    from baselines.training.resume import prepare_run_dir

    run_dir = settings.run_dir
    plan = prepare_run_dir(settings, total)  # refuses what would lose or mix up a run's work
    if plan == "finished":
        return run_dir
    resuming = plan == "resume"
    torch.set_num_threads(settings.torch_threads)
    model, venv, state = (_resume_model if resuming else _new_model)(settings, params)
    try:
        if not resuming:
            _pretrain(model, venv, settings, params, state)
        # written once the run has started, so that a failed start blocks no corrected rerun
        write_json(run_dir / "settings.json",
                   {"settings": dataclasses.asdict(settings) | {"timesteps": total},
                    "hyperparams": params})
        if not resuming:
            total = _imitate(model, venv, settings, params, state, total)
        _learn_and_save(model, settings, state, params, total, resuming, on_eval)
    finally:
        venv.close()
    return run_dir


def _new_model(settings: TrainSettings, params: dict):
    """A new model on a new training env; ``(model, venv, state)`` of step 0."""
    run_dir = settings.run_dir
    for name in ("checkpoint", "checkpoint.new", "checkpoint.old"):
        if run_dir.joinpath(name).exists():
            shutil.rmtree(run_dir / name)
    state = {"steps": 0, "wall_time_s": 0.0, "curve": []}
    venv = make_train_env(settings.env_id, params, seed=settings.seed,
                          monitor_dir=run_dir / "monitor" / "from0", vec_env=settings.vec_env)
    try:
        model = _run_algo_class(settings)(
            params.get("policy", "MlpPolicy"), venv, seed=settings.seed, device="cpu",
            tensorboard_log=str(run_dir / "tb"), verbose=0, **algo_kwargs(params))
    except (TypeError, ValueError, AssertionError) as exc:  # a hyperparameter SB3 refuses
        venv.close()
        raise UserError(f"{settings.algo} refuses the hyperparameters of "
                        f"{settings.hyperparams or HYPERPARAMS_DIR / (settings.algo + '.yml')}: "
                        f"{type(exc).__name__}: {exc}") from None
    return model, venv, state


def _resume_model(settings: TrainSettings, params: dict):
    """The model, training env and state of the last checkpoint, its normalization restored
    (``VecNormalize.load``) and ``model.zip`` loaded once."""
    from baselines.training.aids import get_aid
    from baselines.training.hyperparams import normalize_kwargs
    from baselines.training.rundir import load_model

    run_dir, ckpt = settings.run_dir, settings.run_dir / "checkpoint"
    check_run_framework(run_dir, settings.framework)
    state = json.loads((ckpt / "state.json").read_text())
    saved_norm = ckpt / "vecnormalize.pkl"
    if normalize_kwargs(params.get("normalize")) is not None and not saved_norm.exists() \
            and not settings.fresh_normalization:
        raise UserError(
            f"{ckpt} has no vecnormalize.pkl: resuming would restart the observation "
            "normalization statistics from zero under a policy trained on the old ones; pass "
            "--fresh-normalization to do so anyway")
    venv = make_train_env(settings.env_id, params, seed=settings.seed + state["steps"],
                          monitor_dir=run_dir / "monitor" / f"from{state['steps']}",
                          vec_env=settings.vec_env,
                          vecnormalize=saved_norm if saved_norm.exists() else None)
    try:
        model = load_model(settings.algo, ckpt / "model.zip", cls=_run_algo_class(settings),
                           env=venv, tensorboard_log=str(run_dir / "tb"))
        if get_aid(settings.aid).finetunes:
            _reattach_demonstrations(model, venv, params, settings)
        if (ckpt / "replay_buffer.pkl").exists():
            model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    except BaseException:
        venv.close()
        raise
    return model, venv, state


def _run_algo_class(settings: TrainSettings):
    """The SB3 class of a run: the algorithm's, with the BC regularizer for fine-tuning."""
    from baselines.training.aids import get_aid
    from baselines.training.algos import algo_class
    from baselines.training.finetuning import regularized

    if get_aid(settings.aid).finetunes:
        return regularized(algo_class(settings.algo))
    return algo_class(settings.algo, settings.framework)


def _pretrain(model, venv, settings: TrainSettings, params: dict, state: dict) -> None:
    """Before the first step: the aid's ``pretrain`` hook (the residual's zero correction, the
    bc aid's cloning)."""
    from baselines.training.aids import get_aid
    from baselines.training.envs import training_env_kwargs

    aid = get_aid(settings.aid)
    if aid.pretrain is not None:
        state.update(aid.pretrain(model, venv, settings, params,
                                  training_env_kwargs(settings.env_id, params)))


def _imitate(model, venv, settings: TrainSettings, params: dict, state: dict, total: int) -> int:
    """The imitation aids' cloning (and DAgger) before RL; the run's total steps after it."""
    from baselines.training.aids import get_aid
    from baselines.training.imitation import imitate

    aid = get_aid(settings.aid)
    if aid.clone is None:
        return total
    started = time.perf_counter()
    state["imitation"] = imitate(model, venv, aid, params, settings.seed,
                                 settings.out, progress=settings.progress_bar)
    state["wall_time_s"] = state["imitation"]["wall_time_s"] = round(
        time.perf_counter() - started, 2)  # the clock of the run starts with imitation
    write_json(settings.run_dir / "imitation.json", state["imitation"])
    if not aid.finetunes:  # no RL: the run is the clone
        dagger = state["imitation"].get("dagger", {})
        model.num_timesteps = total = state["steps"] = (
            state["imitation"]["demo_transitions"] + dagger.get("dagger_env_steps", 0))
    return total


def _reattach_demonstrations(model, venv, params, settings) -> None:
    """A resumed fine-tuning run gets its BC regularizer's demonstrations back."""
    from baselines.training.cloning import normalized_obs
    from baselines.training.demos import demo_arrays
    from baselines.training.imitation import IMITATION_KEYS, demonstrations

    demos = demo_arrays(demonstrations(params, settings.out))
    model.set_demonstrations(normalized_obs(venv, demos["obs"]), demos["actions"],
                             float(params.get("bc_reg_coef", IMITATION_KEYS["bc_reg_coef"])),
                             float(params.get("bc_reg_fraction", IMITATION_KEYS["bc_reg_fraction"])))


def _learn_and_save(model, settings, state, params, total, resuming, on_eval=None) -> None:
    from baselines.training.callbacks import RunCallback
    from baselines.training.curve import write_curve
    from baselines.training.rundir import save_model, write_model_files, write_progress

    run_dir = settings.run_dir
    callback = RunCallback(settings, state, params, total, on_eval)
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
    save_model(run_dir, model)
    write_curve(run_dir / "learning_curve.csv", state["curve"])
    write_json(run_dir / "learning_curve.json", state["curve"])
    write_model_files(run_dir, settings, params, state)
    write_progress(run_dir, state["steps"], total, state["wall_time_s"])
    # CPU time of this process (the budgets are sized from it: it hardly depends on the load)
    state["cpu_time_s"] = round(time.process_time() - cpu0, 2)
    write_json(run_dir / "done.json", {"steps": state["steps"], "wall_time_s": state["wall_time_s"],
                                       "cpu_time_s": state["cpu_time_s"]})


# ---------------------------------------------------------------- CLI: the fields of TrainSettings
def add_parser(subparsers):
    parser = subparsers.add_parser(
        "train", help="train a PPO, SAC, TQC or CrossQ policy",
        description="Train a stable-baselines3 policy with the zoo-format hyperparameters of "
                    "baselines/hyperparams/<algo>.yml; resumable from atomic checkpoints.")
    for flag, kwargs in settings_options(TrainSettings):
        parser.add_argument(flag, **kwargs)
    parser.set_defaults(func=run)
    return parser


def settings_options(cls) -> list[tuple[str, dict]]:
    """``(flag, add_argument kwargs)`` of every field of the dataclass ``cls``.

    The flag is ``--`` and the name with dashes (or ``metadata["flag"]``), the help the field's
    docstring; a bool is ``--flag/--no-flag``, an ``X | None`` takes an X.
    """
    import argparse
    import typing

    hints, docs = typing.get_type_hints(cls), _field_docs(cls)
    options = []
    for field in dataclasses.fields(cls):
        meta, kind = field.metadata, hints[field.name]
        kind = next((a for a in typing.get_args(kind) if a is not type(None)), kind)
        kwargs = {"dest": field.name, "default": field.default,
                  "help": docs.get(field.name, "").replace("%", "%%")}
        if kind is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        else:
            kwargs["type"] = kind
        if "choices" in meta:
            kwargs["choices"] = tuple(meta["choices"])
        if meta.get("required"):
            kwargs["required"] = True
            del kwargs["default"]
        options.append((meta.get("flag", "--" + field.name.replace("_", "-")), kwargs))
    return options


def _field_docs(cls) -> dict[str, str]:
    """The docstring under each field of ``cls`` as plain text (reST roles and quotes dropped)."""
    import ast
    import inspect
    import textwrap

    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):  # no source (frozen): no help
        return {}
    body, docs = tree.body[0].body, {}
    for node, after in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and \
                isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant):
            text = re.sub(r":\w+:`~?([^`]+)`", r"\1", str(after.value.value)).replace("``", "")
            docs[node.target.id] = " ".join(text.split())
    return docs


def _say_rounding(settings: TrainSettings, run_dir: Path) -> None:
    """Say so when the total trained is the one asked for rounded up to whole rollouts."""
    meta = json.loads((run_dir / "settings.json").read_text())
    asked = settings.timesteps or int(meta["hyperparams"]["n_timesteps"])
    recorded = int(meta["settings"]["timesteps"])
    if recorded != asked:
        rollout = whole_rollouts(settings.algo, meta["hyperparams"], 1)
        print(f"--timesteps {asked} rounded up to {recorded}: {settings.algo} trains whole "
              f"rollouts of {rollout} steps (n_envs x steps per collection)")


def run(args) -> int:
    import tfenv

    settings = TrainSettings(**{f.name: getattr(args, f.name) for f in dataclasses.fields(TrainSettings)})
    finished = settings.resume and (settings.run_dir / "done.json").exists()
    run_dir = train(settings)
    done = json.loads((run_dir / "done.json").read_text())
    if finished:
        print(f"{run_dir} is already finished ({done['steps']} steps): nothing trained")
        return 0
    _say_rounding(settings, run_dir)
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
