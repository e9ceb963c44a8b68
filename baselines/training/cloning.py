"""Behaviour cloning of an expert's actions, and DAgger with the exact optimum as the expert.

- :func:`fit_actions`: regress a policy's deterministic action on expert actions (MSE) — the
  Gaussian's mean for PPO, the squashed deterministic action of SAC, TQC and CrossQ actors
  (:func:`mean_action`), toward the targets of :func:`bc_targets`.
- :func:`dagger`: DAgger (Ross, Gordon & Bagnell, AISTATS 2011) with the exact optimum of each
  train terrain as the expert: roll the learner out on the demonstration terrains (the expert's
  action executed with probability beta_i = 0.5^i), label every visited state with
  :class:`baselines.policies.optimal.OptimalPolicy`'s action for that terrain's optimum, aggregate, refit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["bc_targets", "mean_action", "set_obs_stats", "normalized_obs", "fit_actions", "regress",
           "action_error", "dagger", "VALUE_HEAD"]

#: Names of PPO's value-head parameters begin so (SB3's ActorCriticPolicy); the rest is the actor.
VALUE_HEAD = ("value_net", "mlp_extractor.value")

#: Targets of a squashed (tanh) actor (SAC, TQC, CrossQ) stay this far inside the action box:
#: its mean cannot reach +-1 [-].
_ACTION_LIMIT = 0.97
#: With ``bc_past_bounds``: targets of an unsquashed Gaussian mean (PPO) where the expert's
#: action is at a bound are set this far past it [-]. SB3 clips PPO's action to the box, so a
#: mean fitted past the bound flies the bound itself; fitted to 0.97 (the default) it flies a
#: throttle of ~0.985 on the full-thrust arcs and ~0.015 on the coast. 1.2 leaves the fit's error
#: (rms ~0.05) inside the clip. Measured (docs/learning_from_the_optimum.md): the DAgger learner
#: then flies the bang-bang throttle exactly (97-98 % of its steps at a bound, against 2-11 %)
#: but scores no better (3 seeds), so the default keeps the 0.97 targets.
_PAST_BOUND = 1.2
#: An expert action this close to a bound counts as at it (5e-4 of throttle: the 0.1 s expert's
#: speed feedback trims full thrust to ~0.9999) [-].
_AT_BOUND = 1e-3


def bc_targets(model, actions, past_bounds: bool = False) -> np.ndarray:
    """The regression targets of the expert's ``actions`` for ``model``'s deterministic action:
    inside +-0.97, or (``past_bounds``, PPO only) at +-1.2 where the expert is at a bound."""
    a = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)
    if not past_bounds or getattr(model.policy, "actor", None) is not None:  # squashed: tanh range
        return np.clip(a, -_ACTION_LIMIT, _ACTION_LIMIT)
    bound = 1.0 - _AT_BOUND
    return np.where(a >= bound, _PAST_BOUND, np.where(a <= -bound, -_PAST_BOUND, a)).astype(np.float32)


# ---------------------------------------------------------------- the policy's action
def _actor_parameters(model):
    policy = model.policy
    actor = getattr(policy, "actor", None)
    if actor is not None:
        return list(actor.parameters())
    return [p for name, p in policy.named_parameters() if not name.startswith(VALUE_HEAD)]


def mean_action(model, x):
    policy = model.policy
    actor = getattr(policy, "actor", None)
    if actor is not None:  # SAC, TQC, CrossQ: the squashed deterministic action
        return actor(x, deterministic=True)
    return policy.get_distribution(x).distribution.mean  # PPO: the Gaussian's mean


def set_obs_stats(venv, obs: np.ndarray, count: float | None = None) -> None:
    """Set a VecNormalize's observation statistics from ``obs`` (no-op without one).

    ``count`` large (e.g. 1e9) freezes them in practice: later updates move them by
    batch/count.
    """
    if hasattr(venv, "obs_rms"):
        venv.obs_rms.mean = np.asarray(obs, dtype=np.float64).mean(axis=0)
        venv.obs_rms.var = np.asarray(obs, dtype=np.float64).var(axis=0)
        venv.obs_rms.count = float(len(obs) if count is None else count)


def normalized_obs(venv, obs):
    obs = np.asarray(obs, dtype=np.float64)
    return np.asarray(venv.normalize_obs(obs) if hasattr(venv, "obs_rms") else obs, dtype=np.float32)


def fit_actions(model, venv, obs, actions, epochs: int, seed: int, batch_size: int = 256,
                learning_rate: float = 1e-3, past_bounds: bool = False) -> float:
    """Fit the policy's deterministic action to ``actions`` at raw observations ``obs`` (MSE;
    targets of :func:`bc_targets`).

    Only the actor's parameters change (PPO: all but the value head). Returns the last
    minibatch loss.
    """
    import torch

    x = torch.as_tensor(normalized_obs(venv, obs))
    y = torch.as_tensor(bc_targets(model, actions, past_bounds))
    model.policy.set_training_mode(True)
    loss = regress(lambda idx: torch.mean((mean_action(model, x[idx]) - y[idx]) ** 2), len(x),
                   _actor_parameters(model), epochs, seed, batch_size, learning_rate,
                   min_batch=2)  # batch renormalization needs two samples
    model.policy.set_training_mode(False)
    return loss


def regress(batch_loss, n: int, parameters, epochs: int, seed: int, batch_size: int = 256,
            learning_rate: float = 1e-3, min_batch: int = 1) -> float:
    """Adam on ``parameters`` over ``epochs`` seeded shuffles of ``n`` samples in minibatches.

    ``batch_loss(idx)`` is the loss of the samples ``idx`` (a tensor of indices); a minibatch
    smaller than ``min_batch`` is skipped. Returns the last minibatch loss (0 if none ran).
    """
    import torch

    optimizer = torch.optim.Adam(parameters, lr=learning_rate)
    generator = torch.Generator().manual_seed(seed)
    loss = torch.tensor(0.0)
    for _ in range(epochs):
        order = torch.randperm(n, generator=generator)
        for start in range(0, n, batch_size):
            idx = order[start:start + batch_size]
            if len(idx) < min_batch:
                continue
            loss = batch_loss(idx)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    return float(loss.detach().item())


def action_error(model, venv, obs, actions) -> float:
    """Mean squared error of the flown deterministic action (clipped to the box) against ``actions``."""
    import torch

    model.policy.set_training_mode(False)
    with torch.no_grad():
        predicted = mean_action(model, torch.as_tensor(normalized_obs(venv, obs))).numpy()
    target = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)
    return float(np.mean((np.clip(predicted, -1, 1) - target) ** 2))


# ---------------------------------------------------------------- DAgger
def _learner(model, venv):
    from baselines.policies.network import NormalizedPolicy

    return NormalizedPolicy.frozen(model, venv)


def _labelled_flight(learner, expert, env, beta: float, rng, seed: int):
    """Fly one episode mixing learner and expert; the states and the expert's labels."""
    obs, _ = env.reset(seed=seed)
    states, labels = [], []
    while True:
        label, _ = expert.predict(obs)
        states.append(obs)
        labels.append(label)
        action = label if rng.uniform() < beta else learner.predict(obs)[0]
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return np.asarray(states), np.asarray(labels), info.get("event", "truncated")


def dagger(model, venv, demos: dict, solutions: dict, env_kwargs: dict, iterations: int,
           episodes: int, epochs: int, seed: int, split: str = "train", progress: bool = False,
           speed_feedback: bool | str = False, past_bounds: bool = False, resolve_every: int = 0,
           terminal_margin: float = 0.0) -> dict:
    """DAgger iterations after BC: roll out, label with the terrain's optimum, aggregate, refit.

    Parameters
    ----------
    demos : dict
        :func:`baselines.training.demos.demo_arrays` of the demonstrations (the first aggregate).
    solutions : dict
        Terrain index -> its optimal solution (the expert of that terrain).
    env_kwargs : dict
        Kwargs of ``TerrainFollow-v0`` the learner flies in (its decision interval included).
    speed_feedback : bool or "excess"
        The expert labels with a throttle corrected by the speed error (long holds; see
        :class:`baselines.policies.optimal.OptimalPolicy`).
    past_bounds : bool
        Refit with PPO's targets past the action bounds (:func:`bc_targets`).
    resolve_every, terminal_margin : int, float
        The expert re-solves the optimum from the learner's state every ``resolve_every``
        decisions (0: it tracks the terrain's optimum), over the box tightened by
        ``terminal_margin`` (:func:`baselines.training.demos.expert`).

    Returns the iteration log: per iteration the beta, the learner's arrivals, the env steps and
    the learner's action error on the new states before refitting.
    """
    from tqdm.auto import tqdm

    from baselines.training.demos import expert, make_demo_env
    from tfenv.settings import decision_interval_s

    rng = np.random.default_rng(seed)
    obs, labels = [demos["obs"]], [demos["actions"]]
    terrains = sorted(solutions)
    log = []
    for it in tqdm(range(1, iterations + 1), desc="DAgger", disable=not progress or None):
        beta = 0.5 ** it
        learner = _learner(model, venv)
        new_obs, new_labels, arrived = [], [], 0
        resolves = failures = 0
        for k in range(episodes):
            index = terrains[(k + (it - 1) * episodes) % len(terrains)]
            env = make_demo_env(split, index, env_kwargs)
            teacher = expert(solutions[index], env, decision_interval_s(env_kwargs), speed_feedback,
                             resolve_every=resolve_every, terminal_margin=terminal_margin)
            states, acts, event = _labelled_flight(learner, teacher, env, beta, rng, seed + k)
            env.close()
            if hasattr(teacher, "statistics"):  # a re-solving expert: its solves and failures
                stats = teacher.statistics()
                resolves += stats["resolves"]
                failures += stats["failures"]
            new_obs.append(states)
            new_labels.append(acts)
            arrived += event == "arrived"
        new_obs, new_labels = np.concatenate(new_obs), np.concatenate(new_labels)
        error = action_error(model, venv, new_obs, new_labels)
        obs.append(new_obs)
        labels.append(new_labels)
        loss = fit_actions(model, venv, np.concatenate(obs), np.concatenate(labels), epochs, seed + it,
                           past_bounds=past_bounds)
        log.append({"iteration": it, "beta": beta, "arrived": int(arrived), "episodes": episodes,
                    "env_steps": int(len(new_obs)), "action_error_before": error, "bc_loss": loss,
                    "aggregate": int(sum(len(o) for o in obs)),
                    "expert_resolves": int(resolves), "expert_failures": int(failures)})
    return {"iterations": log, "dagger_env_steps": int(sum(row["env_steps"] for row in log))}
