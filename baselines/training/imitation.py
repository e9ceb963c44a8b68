"""Learning from the optimum: the imitation aids' runs (behaviour cloning, DAgger, fine-tuning).

Aids (``tfbench train --aid``): ``bc-optimal`` and ``dagger`` (imitation only, no RL steps),
``bc-optimal+ft`` and ``dagger+ft`` (fine-tuning from the clone: PPO, SAC, TQC or CrossQ). Their
hyperparameter keys are :data:`IMITATION_KEYS`. :func:`imitate` clones the demonstrations
(:mod:`baselines.training.cloning`: BC, then DAgger) and, for fine-tuning, prepares RL from the
clone (:mod:`baselines.training.finetuning`: the critic, the BC regularizer).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from stable_baselines3 import PPO

from baselines.training.cloning import action_error, dagger, fit_actions, normalized_obs, set_obs_stats
from baselines.training.finetuning import (
    BCRegularizer,
    finetune_off_policy,
    freeze_obs_stats,
    pretrain_critic,
)

__all__ = ["IMITATION_KEYS", "imitation_params", "demonstrations", "imitate", "check_init_run"]

#: Hyperparameter-file keys of the imitation aids (not arguments of the algorithms), defaults.
IMITATION_KEYS = {
    "demos": None,              # a dataset of tfbench demos; None: made under <out>/demos-*
    "demo_terrains": 16,        # train terrains of that dataset [-]
    "bc_optimal_epochs": 50,    # epochs of BC on the demonstrations [-]
    "dagger_iterations": 6,     # DAgger iterations after the BC on the demonstrations [-]
    "dagger_episodes": 8,       # learner episodes per iteration [-]
    "dagger_epochs": 30,        # epochs of refitting per iteration, on the aggregate [-]
    "critic_epochs": 30,        # epochs of critic fitting on the demos before RL (fine-tuning) [-]
    "bc_reg_coef": 1.0,         # initial weight of the BC regularizer in PPO [-]
    "bc_reg_fraction": 0.5,     # fraction of the run over which it decays to 0 [-]
    "ft_log_std": -2.5,         # log_std of the policy when PPO starts from the clone [-]
    "init_run": None,           # *+ft: start from this finished bc-optimal/dagger run instead
    "expert_speed_feedback": False,  # DAgger's labels: the expert corrects the throttle by the
                                     # speed error (OptimalPolicy speed_feedback; or "excess") [-]
    "bc_past_bounds": False,    # PPO's BC/DAgger targets at +-1.2 where the expert saturates [bool]
    "expert_terminal_margin": 0.0,  # the expert's optimum aims this share of each terminal
                                    # tolerance inside the box (demonstrations and DAgger) [-]
    "expert_resolve_every": 0,  # DAgger's labels: 0, the terrain's optimum tracked from the
                                # learner's state; k >= 1, re-solved from it every k decisions
                                # (baselines.policies.mpc.MPCPolicy, the smooth optimum) [-]
}


# ---------------------------------------------------------------- the aids
def imitation_params(params: dict) -> dict:
    """The :data:`IMITATION_KEYS` of ``params``, defaults filled in, checked.

    Raises
    ------
    ValueError
        A key out of its range (the message names it).
    """
    merged = {k: params.get(k, v) for k, v in IMITATION_KEYS.items()}
    for key in ("demo_terrains", "bc_optimal_epochs", "dagger_iterations", "dagger_episodes",
                "dagger_epochs", "critic_epochs", "expert_resolve_every"):
        if not (isinstance(merged[key], int) and merged[key] >= (1 if key == "demo_terrains" else 0)):
            raise ValueError(f"{key} must be an integer >= {1 if key == 'demo_terrains' else 0}, "
                             f"got {merged[key]!r}")
    if not (isinstance(merged["expert_speed_feedback"], bool) or merged["expert_speed_feedback"] == "excess"):
        raise ValueError(f"expert_speed_feedback must be true, false or 'excess', got "
                         f"{merged['expert_speed_feedback']!r}")
    from baselines.training.demos import check_terminal_margin

    merged["expert_terminal_margin"] = check_terminal_margin(merged["expert_terminal_margin"])
    if merged["expert_resolve_every"] and merged["expert_speed_feedback"]:
        raise ValueError("expert_resolve_every and expert_speed_feedback are two experts: set one, "
                         f"got expert_resolve_every={merged['expert_resolve_every']!r} and "
                         f"expert_speed_feedback={merged['expert_speed_feedback']!r}")
    if not isinstance(merged["bc_past_bounds"], bool):
        raise ValueError(f"bc_past_bounds must be true or false, got {merged['bc_past_bounds']!r}")
    return merged


def demonstrations(params: dict, out, progress: bool = False):
    """The dataset of the run (``demos`` or one made under ``out/demos-<interval>s``)."""
    from baselines.training.demos import dataset_id, decision_env_kwargs, load_demos, write_demos
    from tfenv.settings import decision_interval_s

    imitation = imitation_params(params)
    interval = (params.get("env_kwargs") or {}).get("decision_interval_s")
    if imitation["demos"]:
        return load_demos(imitation["demos"], decision_interval_s(params.get("env_kwargs")))
    seconds = decision_interval_s(decision_env_kwargs(interval))
    margin = imitation["expert_terminal_margin"]
    root = Path(out) / (f"demos-{imitation['demo_terrains']}x{seconds:g}s"
                        + (f"-margin{margin:g}" if margin else ""))
    if not (root / dataset_id("train")).exists():
        write_demos("train", imitation["demo_terrains"], root, interval,
                    cache_dir=Path(out) / "optima-cache", progress=progress,
                    terminal_margin=margin)
    return load_demos(root, seconds)


def imitate(model, venv, aid, params: dict, seed: int, out, progress: bool = False) -> dict:
    """Run an imitation aid on a fresh model in place; return its log (for the run's state).

    ``aid``: the :class:`baselines.training.aids.Aid`. BC on the demonstrations (then, for
    ``aid.dagger``, DAgger); fine-tuning (``aid.finetunes``): the same, then the critic(s)
    pre-trained and the BC regularizer attached (a model of
    :func:`baselines.training.finetuning.regularized`'s class); with ``init_run`` the clone is
    that finished run's policy (same network) instead of a new one.
    """
    from baselines.training.demos import demo_arrays

    imitation = imitation_params(params)
    dataset = demonstrations(params, out, progress)
    demos = demo_arrays(dataset)
    finetune = aid.finetunes
    if finetune and imitation["init_run"]:
        log = _load_clone(model, venv, imitation["init_run"], aid)
    else:
        log = _clone(model, venv, aid, params, demos, imitation, seed, out, progress)
    if finetune and not isinstance(model, PPO):
        log["off_policy"] = finetune_off_policy(model, venv, demos, imitation)
    if finetune and isinstance(model, BCRegularizer):
        model.set_demonstrations(normalized_obs(venv, demos["obs"]), demos["actions"],
                                 float(imitation["bc_reg_coef"]), float(imitation["bc_reg_fraction"]))
    if finetune and isinstance(model, PPO):
        freeze_obs_stats(venv)  # at the demonstrations' statistics
        import torch

        with torch.no_grad():
            model.policy.log_std.fill_(float(imitation["ft_log_std"]))
        log["critic"] = pretrain_critic(model, venv, demos, float(model.gamma),
                                        imitation["critic_epochs"], seed)
    return log


def check_init_run(params: dict, aid) -> dict | None:
    """The imitation log of the ``init_run`` of a fine-tuning aid (None: no init_run).

    ``aid``: the :class:`baselines.training.aids.Aid` of the run.

    Raises
    ------
    UserError
        It is not a finished ppo run of the aid's clone (``aid.clone``: ``bc-optimal`` or
        ``dagger``).
    """
    import json

    from baselines.common.errors import UserError

    if not aid.finetunes or not params.get("init_run"):
        return None
    run_dir = Path(params["init_run"])
    try:
        meta = json.loads((run_dir / "settings.json").read_text())
        log = json.loads((run_dir / "imitation.json").read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"init_run {run_dir} is not a finished imitation run ({exc})") from None
    wanted = aid.clone
    if meta["settings"]["aid"] != wanted or meta["settings"]["algo"] != "ppo" or \
            not (run_dir / "done.json").exists():
        raise UserError(f"init_run {run_dir} must be a finished ppo --aid {wanted} run, got "
                        f"{meta['settings']['algo']} --aid {meta['settings']['aid']}")
    return log


def _load_clone(model, venv, run_dir, aid) -> dict:
    """Copy the policy and observation statistics of a finished imitation run into ``model``."""
    from baselines.common.errors import UserError
    from baselines.training.rundir import load_run_files

    log = check_init_run({"init_run": run_dir}, aid)
    run_dir = Path(run_dir)
    clone, vecnorm = load_run_files("ppo", run_dir)
    try:
        model.policy.load_state_dict(clone.policy.state_dict())
    except RuntimeError as exc:
        raise UserError(f"init_run {run_dir} has another network than this run's policy_kwargs: "
                        f"{str(exc).splitlines()[0]}") from None
    if vecnorm is not None and hasattr(venv, "obs_rms"):
        venv.obs_rms = vecnorm.obs_rms
    return {**log, "init_run": str(run_dir)}


def _clone(model, venv, aid, params, demos, imitation, seed, out, progress) -> dict:
    """BC on the demonstrations, then (``aid.dagger``) the DAgger iterations."""
    from baselines.training.demos import decision_env_kwargs, terrain_solution

    set_obs_stats(venv, demos["obs"])
    log = {"demo_transitions": int(len(demos["obs"])),
           "action_error_initial": action_error(model, venv, demos["obs"], demos["actions"])}
    log["bc_loss"] = fit_actions(model, venv, demos["obs"], demos["actions"],
                                 imitation["bc_optimal_epochs"], seed,
                                 past_bounds=imitation["bc_past_bounds"])
    log["action_error_bc"] = action_error(model, venv, demos["obs"], demos["actions"])
    if aid.dagger:
        env_kwargs = dict(params.get("env_kwargs") or {})
        env_kwargs.update(decision_env_kwargs(env_kwargs.pop("decision_interval_s", None)))
        cache = Path(out) / "optima-cache"
        solutions = {int(i): terrain_solution("train", int(i), cache,
                                              imitation["expert_terminal_margin"])
                     for i in np.unique(demos["terrain_index"])}
        log["dagger"] = dagger(model, venv, demos, solutions, env_kwargs,
                               imitation["dagger_iterations"], imitation["dagger_episodes"],
                               imitation["dagger_epochs"], seed, progress=progress,
                               speed_feedback=imitation["expert_speed_feedback"],
                               past_bounds=imitation["bc_past_bounds"],
                               resolve_every=imitation["expert_resolve_every"],
                               terminal_margin=imitation["expert_terminal_margin"])
    return log
