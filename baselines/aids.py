"""Learning aids: wrappers used only in training, and the policies they imply at evaluation.

Every learned policy is evaluated in the plain environment (default arguments, the env's own
reward). An aid that changes what the agent outputs (the residual action) therefore comes with
a policy class that reproduces the same mapping from observation to action outside the wrapper.

- :class:`RandomStarts`: a curriculum of start states, drawn at every reset from a box that
  contains the initial states of all three paper cases (height above F(0), Mach), so that one
  policy learns to fly paper-1, paper-2 and paper-3. The optimum of each start is unchanged.
  :class:`BatchRandomStarts` draws the same box for the batched env (``--vec-env native``).
- :func:`pretrain_bc` (aid ``bc``): behaviour cloning of the classical controller from
  :class:`RandomStarts` episodes before RL; the observation statistics of the normalization are
  set from the demonstrations. The policy is an ordinary network at evaluation.
- :class:`ResidualClassical`: the agent's action is a bounded correction added to the classical
  controller's action, ``clip(a_classical(obs) + scale * a, -1, 1)``; a zero action flies the
  classical controller exactly. :class:`ResidualPolicy` is the same mapping at evaluation.

Both wrappers can be named in the zoo's ``env_wrapper`` key of a hyperparameter file.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from baselines.classical import ClassicalController

__all__ = ["RandomStarts", "BatchRandomStarts", "draw_starts", "ResidualClassical", "ResidualPolicy",
           "AIDS", "pretrain_bc"]

# Aid name -> env_wrapper entries appended to the hyperparameter file's (zoo format).
AIDS = {
    "none": [],
    "residual": [{"baselines.aids.ResidualClassical": {"scale": 0.3}}],
    # Behaviour cloning of the classical controller before RL (no wrapper: see pretrain_bc).
    "bc": [],
}


class RandomStarts(gym.Wrapper):
    """Start each episode at a random height above F(0) and a random Mach number.

    Parameters
    ----------
    env : gym.Env
        A ``TerrainFollow`` environment.
    height_above_reference_ft : (float, float)
        Range of y0 - F(0) [ft]; the paper cases start at 0 ft (paper-1, paper-3) and 300 ft
        (paper-2).
    mach : (float, float)
        Range of the initial Mach number [-]; the paper cases start at 0.5 and 1.45.
    seed : int, None
        Seed of the wrapper's own generator (also re-seeded by ``reset(seed=...)``).
    """

    def __init__(self, env, height_above_reference_ft=(0.0, 300.0), mach=(0.5, 1.45),
                 seed: int | None = None):
        super().__init__(env)
        self.height_above_reference_ft = tuple(float(v) for v in height_above_reference_ft)
        self.mach = tuple(float(v) for v in mach)
        self._rng = np.random.default_rng(seed)

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = dict(options or {})
        if not options:
            options = {key: float(value) for key, value in
                       draw_starts(self._rng, self.env.unwrapped, self.height_above_reference_ft,
                                   self.mach, size=None).items()}
        return self.env.reset(seed=seed, options=options)


def draw_starts(rng: np.random.Generator, base, height_above_reference_ft, mach, size):
    """Reset options of random starts: ``initial_mach`` and (fixed terrain) ``initial_altitude_ft``.

    ``base`` is a :class:`tfenv.env.TerrainFollowEnv` or a
    :class:`tfenv.vector.TerrainFollowVectorEnv` (its F(0) and ``random_terrain``); ``size``
    None draws one start, an int an array of that many.
    """
    height = rng.uniform(*height_above_reference_ft, size=size)
    options = {"initial_mach": rng.uniform(*mach, size=size)}
    # A random-terrain env draws its terrain inside reset: keep its own F(0) start there.
    if not getattr(base, "random_terrain", False):
        options["initial_altitude_ft"] = base.reference_altitude_ft(0.0) + height
    return options


class BatchRandomStarts:
    """:class:`RandomStarts` for the batched environment: the options of every reset.

    Given to :class:`baselines.vec_env.TerrainFollowSB3VecEnv` as ``start_options``; called with
    the batched environment and the reset mask, it draws one start per sub-environment from the
    same box as :class:`RandomStarts` (one generator for the batch, so the starts are not those
    of N wrapped single environments, but as random and as reproducible).
    """

    def __init__(self, height_above_reference_ft=(0.0, 300.0), mach=(0.5, 1.45),
                 seed: int | None = None):
        self.height_above_reference_ft = tuple(float(v) for v in height_above_reference_ft)
        self.mach = tuple(float(v) for v in mach)
        self._rng = np.random.default_rng(seed)

    def __call__(self, venv, mask: np.ndarray) -> dict:
        return draw_starts(self._rng, venv, self.height_above_reference_ft, self.mach,
                           size=venv.num_envs)


def classical_for(env) -> ClassicalController:
    """The classical controller matched to ``env``'s aircraft and terminal speed."""
    base = env.unwrapped
    return ClassicalController(aircraft=base.aircraft,
                               final_speed_fps=base.scenario.final_speed_fps)


class ResidualClassical(gym.Wrapper):
    """The agent's action corrects the classical controller's: ``clip(a_c + scale * a, -1, 1)``.

    Parameters
    ----------
    env : gym.Env
        A ``TerrainFollow`` environment.
    scale : float
        Authority of the correction, in units of the action range [-].
    """

    def __init__(self, env, scale: float = 0.3):
        super().__init__(env)
        if not scale > 0:
            raise ValueError(f"scale must be > 0, got {scale!r}")
        self.scale = float(scale)
        self.controller = classical_for(env)
        self._obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action):
        full = residual_action(self.controller, self._obs, action, self.scale)
        obs, reward, terminated, truncated, info = self.env.step(full)
        self._obs = obs
        return obs, reward, terminated, truncated, info


def residual_action(controller, obs, action, scale: float) -> np.ndarray:
    base = controller.act(np.asarray(obs, dtype=np.float64))
    return np.clip(base + scale * np.asarray(action, dtype=np.float64), -1.0, 1.0).astype(np.float32)


class ResidualPolicy:
    """A policy trained under :class:`ResidualClassical`, flown in the plain environment."""

    def __init__(self, policy, controller: ClassicalController, scale: float):
        self.policy = policy
        self.controller = controller
        self.scale = float(scale)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        action, state = self.policy.predict(observation, state, episode_start, deterministic)
        obs = np.asarray(observation)
        if obs.ndim == 1:
            return residual_action(self.controller, obs, action, self.scale), state
        return np.stack([residual_action(self.controller, o, a, self.scale)
                         for o, a in zip(obs, action)]), state


def pretrain_bc(model, venv, env_id: str, params: dict, seed: int, episodes: int = 32,
                epochs: int = 30, batch_size: int = 256, learning_rate: float = 1e-3) -> dict:
    """Fit the policy's deterministic action to the classical controller's (MSE), in place.

    Demonstrations: ``episodes`` episodes of the classical controller from :class:`RandomStarts`
    in the training env's arguments. If ``venv`` is a VecNormalize its observation statistics
    are set from the demonstrations first, so that the cloned policy sees what it will see in
    training. Returns the final training loss and the number of samples.
    """
    import torch

    base_kwargs = dict(params.get("env_kwargs") or {})
    env = RandomStarts(gym.make(env_id, **base_kwargs), seed=seed)
    controller = classical_for(env)
    observations, actions = [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed * 10_000 + episode)
        done = False
        while not done:
            action = controller.act(np.asarray(obs, dtype=np.float64))
            observations.append(obs)
            actions.append(action)
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    env.close()
    obs = np.asarray(observations, dtype=np.float64)
    act = np.clip(np.asarray(actions, dtype=np.float32), -0.97, 0.97)
    if hasattr(venv, "obs_rms"):
        venv.obs_rms.mean = obs.mean(axis=0)
        venv.obs_rms.var = obs.var(axis=0)
        venv.obs_rms.count = float(len(obs))
        obs = venv.normalize_obs(obs)
    x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
    y = torch.as_tensor(act)
    policy = model.policy
    actor = getattr(policy, "actor", None)
    value_parts = ("value_net", "mlp_extractor.value")
    parameters = list(actor.parameters()) if actor is not None else \
        [p for name, p in policy.named_parameters() if not name.startswith(value_parts)]
    optimizer = torch.optim.Adam(parameters, lr=learning_rate)
    generator = torch.Generator().manual_seed(seed)
    loss = torch.tensor(0.0)
    policy.set_training_mode(True)
    for _ in range(epochs):
        order = torch.randperm(len(x), generator=generator)
        for start in range(0, len(x), batch_size):
            idx = order[start:start + batch_size]
            if actor is not None:  # SAC: the squashed deterministic action
                predicted = actor(x[idx], deterministic=True)
            else:  # PPO: the Gaussian's mean
                predicted = policy.get_distribution(x[idx]).distribution.mean
            loss = torch.mean((predicted - y[idx]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    policy.set_training_mode(False)
    return {"bc_loss": float(loss.detach().item()), "bc_samples": int(len(x))}
