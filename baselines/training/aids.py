"""Learning aids: the registry of ``tfbench train --aid``, the wrappers used only in training,
and the policies they imply at evaluation.

:data:`AIDS` holds one :class:`Aid` per aid: its wrapper entries, whether the hyperparameter
file configures it, whether it trains on the batched env, its imitation and fine-tuning, and its
hooks (before the first step; the policy flown at evaluation). A run stores the aid's name;
every consumer (hyperparameters, training, loading, the pipeline, the model card) asks the
object, so that an aid is added by one entry here.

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
- ``randomized``: domain randomization (:class:`baselines.training.randomization.DomainRandomization`),
  the disturbances of docs/disturbances.md drawn per training episode; an ordinary network at
  evaluation, which the robustness tracks measure against the plain learner.
- :class:`ResidualClassical`: the agent's action is a bounded correction added to the classical
  controller's action, ``clip(a_classical(obs) + scale * a, -1, 1)``; a zero action flies the
  classical controller exactly. :class:`ResidualPolicy` is the same mapping at evaluation.

The wrappers can be named in the zoo's ``env_wrapper`` key of a hyperparameter file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env import VecEnvWrapper

from baselines.common.errors import UserError
from baselines.policies.residual import classical_for, residual_action
from baselines.training.wrappers import wrapper_entries
from tfenv.scenarios import paper_aircraft
from tfenv.settings import env_default

__all__ = ["Aid", "AIDS", "NO_AID", "get_aid", "label_aid", "wrapper_aid", "RESIDUAL_SCALE", "RandomStarts",
           "BatchRandomStarts", "ProgressShaping", "draw_starts", "next_terrain", "next_terrains",
           "ResidualClassical", "pretrain_bc"]

#: Authority of the residual's correction, in units of the action range [-]: the default of
#: :class:`ResidualClassical` and of the residual aid's wrapper entry.
RESIDUAL_SCALE = 0.3


class _StartBox:
    """The box random starts are drawn from (shared by the single and the batched form)."""

    def _init_box(self, height_above_reference_ft, mach, along_reference, along_max_fraction):
        self.height_above_reference_ft = tuple(float(v) for v in height_above_reference_ft)
        self.mach = tuple(float(v) for v in mach)
        lo, hi = self.height_above_reference_ft
        if not lo <= hi:
            raise ValueError(f"height_above_reference_ft must be (low, high), got {(lo, hi)}")
        lo, hi = self.mach
        if not 0.0 < lo <= hi:
            raise ValueError(f"mach must be (low, high) with 0 < low <= high, got {(lo, hi)}")
        if not 0.0 <= along_reference <= 1.0:
            raise ValueError(f"along_reference must be a probability in [0, 1], got "
                             f"{along_reference!r}")
        if not 0.0 < along_max_fraction < 1.0:
            raise ValueError(f"along_max_fraction must be in (0, 1), got {along_max_fraction!r}")
        self.along_reference = float(along_reference)
        self.along_max_fraction = float(along_max_fraction)

    def _draw(self, rng, terrains, size):
        return draw_starts(rng, terrains, self.height_above_reference_ft, self.mach, size,
                           self.along_reference, self.along_max_fraction)


def next_terrain(base, seed: int | None = None):
    """The terrain that the next ``reset(seed=seed)`` of the single env ``base`` will fly.

    A fixed-terrain env flies its own; a random-terrain env (``TerrainFollowRandom-v0``) draws
    the index from its RNG at reset (``np_random.integers(split_size)``, after re-seeding with
    ``seed``): the same draw on that RNG, its state put back, names the terrain before the
    reset, so that the start can be drawn relative to that terrain's F
    (``tests/test_baselines_aids.py`` checks that the prediction is the terrain flown).
    """
    if not getattr(base, "random_terrain", False):
        return base.terrain
    generator = base.terrain_generator
    rng = None if seed is not None else base.np_random
    return generator.sample(base.split, _next_index(seed, rng, generator.split_size(base.split)))


def next_terrains(venv, rows, seeds=None) -> list:
    """:func:`next_terrain` for the rows of a :class:`tfenv.vector.TerrainFollowVectorEnv`.

    ``seeds[i]`` (or None) is the seed row i is reset with; a row whose RNG does not exist yet
    needs one (:class:`baselines.training.vec_env.TerrainFollowSB3VecEnv` gives every row a seed).
    """
    if not venv.random_terrain:
        terrain = venv.terrains[0]
        return [terrain] * len(rows)
    generator, split = venv.terrain_generator, venv.split
    return [generator.sample(split, int(index))
            for index in next_terrain_indices(venv, rows, seeds)]


def next_terrain_indices(venv, rows, seeds=None) -> np.ndarray:
    """The split index of the terrain each of ``rows`` of a random-terrain batched env draws at
    its next reset (``np_random.integers(split_size)``), without drawing it: the draw on a fresh
    RNG of the row's seed, or on the row's RNG whose state is put back after it."""
    rngs = venv.np_random
    size = venv.terrain_generator.split_size(venv.split)
    indices = np.empty(len(rows), np.int64)
    for j, i in enumerate(rows):
        seed = None if seeds is None else seeds[i]
        if seed is None and rngs[i] is None:
            raise ValueError(f"row {i} of the batched env has no RNG yet: seed it to draw starts "
                             "relative to its terrain")
        indices[j] = _next_index(seed, rngs[i], size)
    return indices


def _next_index(seed: int | None, rng: np.random.Generator | None, size: int) -> int:
    """The terrain index a reset draws (``integers(size)``): on a fresh RNG of ``seed`` (a
    reset with a seed re-seeds), else on ``rng``, left as it was (:func:`_peek_integers`)."""
    if seed is not None:
        return int(seeding.np_random(seed)[0].integers(size))
    return _peek_integers(rng, size)


def _peek_integers(rng: np.random.Generator, size: int) -> int:
    """``rng.integers(size)`` with ``rng`` left as it was (its bit generator's state restored:
    a Generator keeps no other state), for a fraction of a deep copy's cost."""
    state = rng.bit_generator.state
    try:
        return int(rng.integers(size))
    finally:
        rng.bit_generator.state = state


class RandomStarts(_StartBox, gym.Wrapper):
    """Start each episode at a random height above F and a random Mach number.

    The height is drawn above F(x0) of the terrain the episode flies: on
    ``TerrainFollowRandom-v0`` that is the terrain the reset draws (:func:`next_terrain`), so
    every procedural terrain gets the same box relative to its own F(0).

    With ``along_reference`` > 0 this is also a curriculum of start states along the reference
    (aid ``curriculum``): that fraction of the episodes starts at a random downrange
    x0 in [0, ``along_max_fraction`` Xf], at the drawn height above F(x0), with the flight path
    along F (gamma0 = atan F'(x0)), so that the late parts of the flight (the coast, the
    arrival) are practised from the first updates instead of only after the early parts are
    learned. The episode then flies the cost to go from x0.

    Parameters
    ----------
    env : gym.Env
        A ``TerrainFollow`` environment (fixed or random terrain).
    height_above_reference_ft : (float, float)
        Range of y0 - F(x0) [ft]; the paper cases start at 0 ft (paper-1, paper-3) and 300 ft
        (paper-2).
    mach : (float, float)
        Range of the initial Mach number [-]; the paper cases start at 0.5 and 1.45.
    along_reference : float
        Probability of a start along the reference instead of at x = 0 [-]; 0: always x = 0.
    along_max_fraction : float
        The starts along the reference lie in [0, along_max_fraction * Xf] [-].
    seed : int, None
        Seed of the wrapper's own generator (also re-seeded by ``reset(seed=...)``).
    """

    def __init__(self, env, height_above_reference_ft=(0.0, 300.0), mach=(0.5, 1.45),
                 along_reference: float = 0.0, along_max_fraction: float = 0.9,
                 seed: int | None = None):
        gym.Wrapper.__init__(self, env)
        self._init_box(height_above_reference_ft, mach, along_reference, along_max_fraction)
        self._rng = np.random.default_rng(seed)

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = dict(options or {})
        if not options:
            terrain = next_terrain(self.env.unwrapped, seed)
            options = {key: float(value) for key, value in
                       self._draw(self._rng, [terrain], size=None).items()}
        return self.env.reset(seed=seed, options=options)


def draw_starts(rng: np.random.Generator, terrains, height_above_reference_ft, mach, size,
                along_reference: float = 0.0, along_max_fraction: float = 0.9,
                start_references_ft=None):
    """Reset options of random starts (see :class:`RandomStarts`).

    ``terrains`` holds the terrain of each start (one for ``size`` None, else ``size`` of them,
    or one for all); ``size`` None draws one start, an int an array of that many. Gives
    ``initial_mach``, ``initial_altitude_ft`` (the drawn height above F(x0) of each start's
    terrain) and, when ``along_reference`` > 0, ``initial_x_ft`` and ``initial_flight_path_deg``.
    ``start_references_ft`` (starts at x = 0 only): F(0) of each start's terrain [ft] in place
    of ``terrains`` (None), the same draws.
    """
    count = 1 if size is None else int(size)
    if start_references_ft is not None:
        if along_reference > 0.0:
            raise ValueError("start_references_ft is for starts at x = 0 (along_reference 0)")
        f0 = np.asarray(start_references_ft, np.float64).reshape(-1)
        if f0.size not in (1, count):
            raise ValueError(f"draw_starts needs 1 or {count} start references, got {f0.size}")
        f0 = np.broadcast_to(f0, (count,))
        terrains = None
    else:
        terrains = list(terrains)
        if len(terrains) == 1:
            terrains = terrains * count
        if len(terrains) != count:
            raise ValueError(f"draw_starts needs 1 or {count} terrains, got {len(terrains)}")
    height = rng.uniform(*height_above_reference_ft, size=size)
    options = {"initial_mach": rng.uniform(*mach, size=size)}
    if along_reference <= 0.0:
        if terrains is not None:
            f0 = np.array([float(t.reference(0.0)) for t in terrains])
        options["initial_altitude_ft"] = (f0[0] if size is None else f0) + height
        return options
    along = rng.uniform(size=size) < along_reference
    lengths = np.array([t.length_ft for t in terrains])
    x0 = np.where(along, rng.uniform(0.0, 1.0, size=size) * along_max_fraction
                  * (lengths[0] if size is None else lengths), 0.0)
    x0_rows = np.atleast_1d(x0)
    f = np.array([float(t.reference(x)) for t, x in zip(terrains, x0_rows)])
    slope = np.array([float(t.reference(x, 1)) for t, x in zip(terrains, x0_rows)])
    if size is None:
        f, slope = f[0], slope[0]
    options["initial_x_ft"] = x0
    options["initial_altitude_ft"] = f + height
    options["initial_flight_path_deg"] = np.degrees(np.arctan(slope))
    return options


class BatchRandomStarts(_StartBox):
    """:class:`RandomStarts` for the batched environment: the options of every reset.

    Given to :class:`baselines.training.vec_env.TerrainFollowSB3VecEnv` as ``start_options``; called with
    the batched environment, the reset mask and the seeds of the reset, it draws one start per
    sub-environment from the same box as :class:`RandomStarts`, relative to the terrain each
    reset row will fly (:func:`next_terrains`; one generator for the batch, so the starts are
    not those of N wrapped single environments, but as random and as reproducible). Starts
    along the reference work on random terrain too: each row's x0, F(x0) and F'(x0) are its own
    terrain's.
    """

    def __init__(self, height_above_reference_ft=(0.0, 300.0), mach=(0.5, 1.45),
                 along_reference: float = 0.0, along_max_fraction: float = 0.9,
                 seed: int | None = None):
        self._init_box(height_above_reference_ft, mach, along_reference, along_max_fraction)
        self._rng = np.random.default_rng(seed)

    def __call__(self, venv, mask: np.ndarray, seeds=None) -> dict:
        rows = np.flatnonzero(mask)
        if venv.random_terrain and self.along_reference <= 0.0:
            # starts at x = 0 need F(0) of each row's next terrain only: the batch's terrain bank
            # has it, bit for bit, without building the terrains
            references = np.empty(venv.num_envs)
            references[rows] = venv.start_reference_ft(next_terrain_indices(venv, rows, seeds))
            references[~mask] = references[rows[0]]  # rows not reset: ignored
            return draw_starts(self._rng, None, self.height_above_reference_ft, self.mach,
                               venv.num_envs, start_references_ft=references)
        terrains = [None] * venv.num_envs
        fixed = not venv.random_terrain
        for i, terrain in zip(rows, next_terrains(venv, rows, seeds)):
            terrains[i] = terrain
        if fixed:
            terrains = [terrains[rows[0]]]
        else:  # rows not reset take any terrain (their entries are ignored)
            terrains = [t if t is not None else terrains[rows[0]] for t in terrains]
        return self._draw(self._rng, terrains, size=venv.num_envs)


class ProgressShaping(VecEnvWrapper):
    """Potential-based progress shaping (aid ``shaping``), on any SB3 VecEnv of tfenv envs.

    The reward becomes :math:`r + \\gamma \\Phi(s') - \\Phi(s)` with the potential
    :math:`\\Phi(s) = \\phi\\, x / a_0` [s of J] (the time cost that flying at Mach 1 would have
    saved over the distance flown) and :math:`\\Phi = 0` at a terminal state (arrival, crash);
    at a truncation the last state keeps its potential (it is bootstrapped, not terminal). By
    Ng, Harada & Russell (ICML 1999) the optimal policies of the discounted problem are those
    of the plain reward: progress is paid at once instead of through the time cost, and taken
    back at the end. Evaluation flies the plain env (its J).

    Parameters
    ----------
    venv : VecEnv
        Training envs whose infos carry ``x_ft`` (every tfenv env does).
    gamma : float
        The discount of the learning algorithm (the theorem needs the same one) [-].
    phi : float
        The env's time weight phi [-]; default the env's (:func:`tfenv.settings.env_default`).
    speed_fps : float
        a0, the speed whose time cost the potential counts [ft/s]; default Mach 1 at the paper
        aircraft's speed of sound (``tfenv.scenarios.paper_aircraft().speed_of_sound_fps``).
    """

    def __init__(self, venv, gamma: float, phi: float | None = None, speed_fps: float | None = None):
        super().__init__(venv)
        phi = env_default("phi") if phi is None else phi
        speed_fps = paper_aircraft().speed_of_sound_fps if speed_fps is None else speed_fps
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma!r}")
        if not 0.0 <= phi <= 1.0:
            raise ValueError(f"phi must be in [0, 1], got {phi!r}")
        if not speed_fps > 0:
            raise ValueError(f"speed_fps must be > 0 ft/s, got {speed_fps!r}")
        self.gamma = float(gamma)
        self.scale = float(phi) / float(speed_fps)
        self._potential = np.zeros(self.num_envs)

    def _start_potentials(self, rows) -> None:
        for i in rows:
            self._potential[i] = self.scale * float(self.unwrapped.reset_infos[i].get("x_ft", 0.0))

    def reset(self):
        obs = self.venv.reset()
        self._start_potentials(range(self.num_envs))
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        shaped = np.asarray(rewards, dtype=np.float64).copy()
        for i, info in enumerate(infos):
            terminal = dones[i] and not info.get("TimeLimit.truncated", False)
            following = 0.0 if terminal else self.scale * float(info["x_ft"])
            shaped[i] += self.gamma * following - self._potential[i]
            self._potential[i] = following
        done_rows = np.flatnonzero(dones)
        self._start_potentials(done_rows)  # the new episodes' first states
        return obs, shaped.astype(np.asarray(rewards).dtype), dones, infos


class ResidualClassical(gym.Wrapper):
    """The agent's action corrects the classical controller's: ``clip(a_c + scale * a, -1, 1)``.

    Parameters
    ----------
    env : gym.Env
        A ``TerrainFollow`` environment.
    scale : float
        Authority of the correction, in units of the action range [-].
    """

    def __init__(self, env, scale: float = RESIDUAL_SCALE):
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


def pretrain_bc(model, venv, env_id: str, env_kwargs: dict, seed: int, episodes: int = 32,
                epochs: int = 30, batch_size: int = 256, learning_rate: float = 1e-3) -> dict:
    """Fit the policy's deterministic action to the classical controller's (MSE), in place.

    Demonstrations: ``episodes`` episodes of the classical controller from :class:`RandomStarts`
    in the training env (``env_id`` with ``env_kwargs``:
    :func:`baselines.training.envs.training_env_kwargs`). If ``venv`` is a VecNormalize its
    observation statistics are set from the demonstrations first, so that the cloned policy sees
    what it will see in training. Returns the final training loss and the number of samples.
    """
    from baselines.training.cloning import fit_actions, set_obs_stats

    env = RandomStarts(gym.make(env_id, **env_kwargs), seed=seed)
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
    set_obs_stats(venv, obs)
    loss = fit_actions(model, venv, obs, np.asarray(actions), epochs, seed, batch_size, learning_rate)
    return {"bc_loss": loss, "bc_samples": int(len(obs))}


# ---------------------------------------------------------------- the registry
@dataclasses.dataclass(frozen=True)
class Aid:
    """A learning aid of ``tfbench train --aid``: what it adds to training and what it implies
    at evaluation. Runs store its :attr:`name` (``settings.json``); every consumer asks this
    object, so that an aid is added by one entry of :data:`AIDS`.

    Parameters
    ----------
    name : str
        The name the command line takes and a run's settings store.
    summary : str
        What it does, in one line.
    env_wrapper : tuple
        Zoo ``env_wrapper`` entries appended to the hyperparameter file's (unless the file's
        entry names the same wrapper itself).
    file_entry : bool
        Configured only by the ``"<env id>/<name>"`` entry of the hyperparameter file (its
        starts, its shaping): without that entry the aid is refused, where the others fall back
        on the env id's own entry.
    batched : bool
        Its training runs on tfenv's batched env; False: its wrapper acts on single envs (the
        residual's classical controller acts on one observation at a time).
    clone : str, None
        The imitation aid whose clone of the optimum the run is or starts from (``bc-optimal`` or
        ``dagger``, :func:`baselines.training.imitation.imitate`); None: no imitation.
    dagger : bool
        The clone is refined by DAgger iterations after the BC on the demonstrations.
    finetunes : bool
        RL from the clone, by the BC-regularized algorithm
        (:func:`baselines.training.finetuning.regularized`); a clone that does not fine-tune is
        the run (no RL steps).
    pretrain : callable, None
        ``pretrain(model, venv, settings, params, env_kwargs) -> dict``, run on a new model before
        its first step (``env_kwargs``: the training env's); the dict's entries join the run's
        state.
    flown : callable, None
        ``flown(policy, wrapper_kwargs, env) -> policy``: the policy as flown in the plain env
        by a run trained under this aid's wrapper (``env``: the env whose aircraft it flies, None:
        the plain ``TerrainFollow-v0``).
    card_note : str
        The model card's note on flying such a run outside tfbench ('' for none).
    controller_in_loop : bool
        The policy flown at evaluation contains the hand-written classical controller (the
        residual's correction is added to its action): the leaderboard's learner targets do not
        count such a row as a learned policy beating that controller.
    """

    name: str
    summary: str
    env_wrapper: tuple = ()
    file_entry: bool = False
    batched: bool = True
    clone: str | None = None
    dagger: bool = False
    finetunes: bool = False
    pretrain: Callable | None = None
    flown: Callable | None = None
    card_note: str = ""
    controller_in_loop: bool = False

    def __post_init__(self):
        if self.finetunes and self.clone is None:
            raise ValueError(f"aid {self.name!r}: fine-tuning needs a clone to start from")

    @property
    def wrapper_names(self) -> tuple[str, ...]:
        """The dotted class names of :attr:`env_wrapper`."""
        return tuple(name for name, _ in wrapper_entries(self.env_wrapper))


def _zero_correction(model, venv, settings, params, env_kwargs) -> dict:
    """Zero the last layer of the policy's mean action: a residual policy starts as the
    classical controller exactly (its deterministic correction is 0)."""
    import torch

    layer = getattr(getattr(model, "actor", None), "mu", None) or \
        getattr(model.policy, "action_net", None)
    if isinstance(layer, torch.nn.Linear):
        with torch.no_grad():
            layer.weight.zero_()
            layer.bias.zero_()
    return {}


def _clone_classical(model, venv, settings, params, env_kwargs) -> dict:
    """The bc aid: :func:`pretrain_bc` with the file's ``bc_episodes`` and ``bc_epochs``."""
    return {"bc": pretrain_bc(model, venv, settings.env_id, env_kwargs, settings.seed,
                              episodes=int(params.get("bc_episodes", 32)),
                              epochs=int(params.get("bc_epochs", 30)))}


def _residual_flown(policy, wrapper_kwargs: dict, env=None):
    """The residual's correction added to the classical controller of ``env``'s aircraft."""
    from baselines.policies.residual import ResidualPolicy

    env = env if env is not None else gym.make("TerrainFollow-v0")
    return ResidualPolicy(policy, classical_for(env), wrapper_kwargs.get("scale", RESIDUAL_SCALE))


_AID_LIST = (
    Aid("none", "no aid: the algorithm on the plain reward"),
    Aid("residual", "a bounded correction of the classical controller's action",
        env_wrapper=({f"{__name__}.ResidualClassical": {"scale": RESIDUAL_SCALE}},), batched=False,
        pretrain=_zero_correction, flown=_residual_flown, controller_in_loop=True,
        card_note="The policy is a residual on the classical controller "
                  f"(`{__name__}.ResidualClassical`): fly it with that wrapper, or through "
                  "`baselines.training.loading.load_run_policy`."),
    Aid("bc", "behaviour cloning of the classical controller before RL (no wrapper)",
        pretrain=_clone_classical),
    # domain randomization over the train split (baselines.training.randomization; the
    # batched env refuses disturbances): gusts, mismatch, noise and delay drawn per episode
    Aid("randomized", "domain randomization: gusts, mismatch, noise and delay drawn per episode",
        env_wrapper=({"baselines.training.randomization.DomainRandomization": {}},),
        batched=False),
    # the "TerrainFollow-v0/<aid>" keys of the hyperparameter files set them (RandomStarts'
    # along_reference; vec_env_wrapper)
    Aid("curriculum", "starts along the reference", file_entry=True),
    Aid("shaping", "potential-based progress shaping", file_entry=True),
    # learning from the optimum (baselines.training.imitation; no wrapper): BC on the optimal
    # flights of train terrains, DAgger with each terrain's optimum as the expert, and
    # fine-tuning of either (critic pre-trained, decaying BC regularizer)
    Aid("bc-optimal", "behaviour cloning of the optimum (no RL)", clone="bc-optimal"),
    Aid("dagger", "DAgger with the optimum as the expert (no RL)", clone="dagger", dagger=True),
    Aid("bc-optimal+ft", "RL fine-tuning of the bc-optimal clone", clone="bc-optimal",
        finetunes=True),
    Aid("dagger+ft", "RL fine-tuning of the dagger clone", clone="dagger", dagger=True,
        finetunes=True),
)
#: Every aid by name, in the order of the command line's help.
AIDS: dict[str, Aid] = {aid.name: aid for aid in _AID_LIST}
#: The absence of an aid.
NO_AID = AIDS["none"]


def get_aid(name: str) -> Aid:
    """The aid called ``name``.

    Raises
    ------
    UserError
        No aid has that name (the message lists them).
    """
    if name not in AIDS:
        raise UserError(f"unknown aid {name!r}; choose one of {', '.join(AIDS)}")
    return AIDS[name]


def label_aid(label: str) -> Aid | None:
    """The aid of a learned policy's label (``ppo`` -> none, ``ppo+dagger+ft`` -> dagger+ft);
    None where the part after the algorithm names no aid (a reference policy such as
    ``optimal-smooth``, or a label of another tool)."""
    _, plus, aid = str(label).partition("+")
    return AIDS.get(aid if plus else "none")


def wrapper_aid(class_name: str) -> Aid | None:
    """The aid whose ``env_wrapper`` names the wrapper class ``class_name``; None if none."""
    return next((aid for aid in AIDS.values() if class_name in aid.wrapper_names), None)
