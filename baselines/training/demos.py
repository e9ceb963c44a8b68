"""``tfbench demos``: the optimal flights of train terrains as a Minari dataset.

Each episode is the exact optimum of one terrain of a split (``optimal.solve`` of the paper-1
start on ``tfenv.TerrainGenerator().sample(split, i)``, with the env's phi 0.5 and ell 30 ft),
flown by :class:`baselines.policies.optimal.OptimalPolicy` in ``TerrainFollow-v0`` at the agent's decision
interval (:func:`expert`): the observations the agent sees, the actions the optimum takes, the
env's rewards and its terminal/truncation flags. A dataset is a directory that ``minari.load_dataset`` opens::

    OUT/tfenv-optimal-<split>-v0/data/{main_data.hdf5, metadata.json}
    OUT/optima-cache/                        the solved optima, reused by later calls

    MINARI_DATASETS_PATH=OUT python -c \\
        "import minari; print(minari.load_dataset('tfenv-optimal-train-v0').total_steps)"

The dataset's metadata (``dataset.storage.metadata``) records ``tfenv_version``,
``decision_interval_s``, ``tfenv_env_id`` and ``tfenv_env_kwargs`` (how to make the env that the
flights were flown in, the terrain aside), ``terrain_ids`` (``train-0042``) and
``optimal_costs`` (J* + terminal penalty of each optimum). :func:`load_demos` refuses a dataset
of another tfenv version or decision interval (:class:`DemoMismatchError`). Per step the infos
hold ``terrain_index``, ``x_ft``, ``altitude_ft``, ``mach`` and ``cost`` (J so far).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

import tfenv
from baselines.common.errors import UserError
from tfenv.generator import terrain_id
from tfenv.settings import decision_interval_s as interval_of  # the parameter's name stays free
from tfenv.settings import env_default

__all__ = ["write_demos", "load_demos", "demo_arrays", "fly_optimum", "expert", "DemoMismatchError",
           "dataset_id", "decision_env_kwargs", "PHYSICS_DT_S", "terrain_solution",
           "check_terminal_margin"]

#: The env's physics step [s] (TerrainFollowEnv's default ``dt``): decision intervals are
#: whole multiples of it.
PHYSICS_DT_S = env_default("dt")
DEMO_ENV_ID = "TerrainFollowRandom-v0"
_INFO_KEYS = ("x_ft", "altitude_ft", "mach", "cost")


class DemoMismatchError(ValueError):
    """A dataset made by another tfenv version or at another decision interval."""


def dataset_id(split: str) -> str:
    """The Minari id of the optimal flights of ``split``."""
    return f"tfenv-optimal-{split}-v0"


def decision_env_kwargs(decision_interval_s) -> dict:
    """The env kwargs of an agent deciding every ``decision_interval_s`` [s] (None: every step).

    Raises
    ------
    ValueError
        The interval is not a positive whole multiple of the 0.1 s physics step.
    """
    if decision_interval_s is None:
        return {}
    value = float(decision_interval_s)
    k = value / PHYSICS_DT_S if math.isfinite(value) and value > 0 else float("nan")
    if not (math.isfinite(k) and abs(k - round(k)) < 1e-9 and round(k) >= 1):
        raise ValueError(f"decision_interval_s must be a whole multiple of the physics step "
                         f"{PHYSICS_DT_S} s in [{PHYSICS_DT_S}, inf), got {decision_interval_s!r}")
    if round(k) == 1:
        return {}
    return {"decision_interval_s": round(k) * PHYSICS_DT_S}


def expert(solution, env, interval_s: float, speed_feedback: bool | str = False,
           resolve_every: int = 0, terminal_margin: float = 0.0):
    """The expert of ``solution`` for an agent deciding every ``interval_s``.

    ``resolve_every`` 0: :class:`baselines.policies.optimal.OptimalPolicy` of ``solution``, the
    terrain's optimum tracked from whatever state the agent is in. Its altitude loop's bandwidth
    is lowered for long holds, omega = min(3, 0.6 / interval) rad/s: with the default 3 rad/s the
    held controls overshoot from 0.3 s on (train-0000 stalls at 0.5 s and 1.0 s; 1.5 rad/s
    arrives at 0.5 s, 0.6 rad/s at 1.0 s). ``speed_feedback``: :class:`OptimalPolicy`'s throttle
    correction by the speed error on long holds (DAgger's ``expert_speed_feedback``).

    ``resolve_every`` k >= 1: :class:`baselines.policies.mpc.MPCPolicy` starting from
    ``solution`` and re-solving the smooth optimum of the rest of the flight from the agent's
    own state every k decisions (DAgger's canonical expert: the optimal action from the state
    the learner reached; ``expert_resolve_every``), its plans over the box tightened by
    ``terminal_margin`` and tracked with the same bandwidth. An MPCPolicy is stateful: one per
    flight, shown every observation of it.
    """
    from baselines.policies.optimal import OptimalPolicy

    bandwidth = min(3.0, 0.6 / interval_s)
    if resolve_every:
        if speed_feedback:
            raise ValueError("a re-solving expert (resolve_every >= 1) takes no speed_feedback, "
                             f"got {speed_feedback!r}")
        from baselines.policies.mpc import SOLVE_OPTIONS, MPCPolicy

        return MPCPolicy(solution, scenario=env.unwrapped.scenario, every=resolve_every,
                         dt_s=interval_s, cost_model=env.unwrapped.cost_model,
                         solve_options={**SOLVE_OPTIONS, "chattering": False},
                         terminal_margin=terminal_margin,
                         tracker_options={"bandwidth_rad_s": bandwidth})
    return OptimalPolicy(solution, scenario=env.unwrapped.scenario, dt_s=interval_s,
                         bandwidth_rad_s=bandwidth, speed_feedback=speed_feedback)


def make_demo_env(split: str, index: int, env_kwargs: dict):
    """``TerrainFollow-v0`` on terrain ``index`` of ``split`` (paper-1 start), with ``env_kwargs``."""
    terrain = tfenv.TerrainGenerator().sample(split, index)
    try:
        return gym.make("TerrainFollow-v0", scenario="paper-1", terrain=terrain, **env_kwargs)
    except TypeError as exc:  # an env without the decision_interval_s kwarg
        raise UserError(f"this tfenv cannot hold an action for several physics steps "
                        f"(decision_interval_s): {exc}") from None


def terrain_solution(split: str, index: int, cache_dir=None, terminal_margin: float = 0.0):
    """The expert's optimum of terrain ``index`` of ``split`` (paper-1 start, env phi and ell).

    The smooth optimum over the environment's terminal set (``chattering=False``): the
    benchmark's J* is the relaxed optimum, whose speed brake alternates alpha between its
    g-limits from one 0.1 s step to the next (docs/optimal.md), which a deterministic policy of
    the observation cannot imitate; the smooth optimum is ~3 % above it and imitable. Solved
    and cached by :func:`baselines.scoring.solutions.optimal_solution` (the one store,
    ``cache_dir/<terrain>.smooth.<key>``, as the evaluation caches it).

    ``terminal_margin`` in [0, 1): the optimum over the environment's box with its terminal
    tolerances times ``1 - terminal_margin`` (:func:`baselines.policies.mpc.tightened_cost_model`),
    so that the expert arrives that far inside the box the learner is scored on (DAgger's
    ``expert_terminal_margin``; 0: the box itself, whose faces the optimum arrives on).

    Raises
    ------
    UserError
        The optimizer failed on that terrain.
    """
    from baselines.policies.mpc import tightened_cost_model
    from baselines.scoring.solutions import optimal_solution

    terrain = terrain_id(split, index)
    margin = check_terminal_margin(terminal_margin)
    env = make_demo_env(split, index, {})
    try:
        pricing = tightened_cost_model(env.unwrapped.cost_model, margin) if margin else None
        return optimal_solution(env, cache_dir, chattering=False, cost_model=pricing)
    except UserError as exc:
        raise UserError(f"{terrain}: {exc}") from None
    finally:
        env.close()


def check_terminal_margin(terminal_margin) -> float:
    """``terminal_margin`` as a float in [0, 1), or a ValueError naming it."""
    if isinstance(terminal_margin, bool) or not isinstance(terminal_margin, (int, float, np.number)) \
            or not 0.0 <= float(terminal_margin) < 1.0:
        raise ValueError(f"expert_terminal_margin must be a number in [0, 1), got {terminal_margin!r}")
    return float(terminal_margin)


def fly_optimum(split: str, index: int, solution, env_kwargs: dict) -> dict:
    """One optimal flight as a Minari episode buffer (a dict of its fields)."""
    from baselines.rollout.episode import rollout

    env = make_demo_env(split, index, env_kwargs)
    flight = rollout(env, expert(solution, env, interval_of(env_kwargs)), seed=index, record=True)
    env.close()
    arrays = {key: np.asarray(flight.arrays[key], dtype=np.float64) for key in _INFO_KEYS}
    arrays["terrain_index"] = np.full(flight.steps + 1, index, dtype=np.int64)
    return {**flight.transitions, "infos": arrays, "event": flight.event}


def _solve_and_fly(job):
    split, index, cache_dir, env_kwargs, margin = job
    solution = terrain_solution(split, index, cache_dir, margin)
    episode = fly_optimum(split, index, solution, env_kwargs)
    episode["optimal_cost"] = float(getattr(solution, "priced_cost", solution.cost))  # J* as priced
    return episode


def _episodes(split, indices, cache_dir, env_kwargs, jobs: int, progress: bool, margin: float = 0.0):
    from tqdm.auto import tqdm

    work = [(split, i, None if cache_dir is None else str(cache_dir), env_kwargs, margin)
            for i in indices]
    bar = dict(total=len(work), desc="optimal flights", unit="terrain",
               disable=not progress or None)
    if jobs <= 1:
        return [_solve_and_fly(job) for job in tqdm(work, **bar)]
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(jobs) as pool:
        return list(tqdm(pool.imap(_solve_and_fly, work), **bar))


def write_demos(split: str, n: int, out, decision_interval_s=None, jobs: int = 1,
                cache_dir=None, overwrite: bool = False, progress: bool = True,
                terminal_margin: float = 0.0) -> Path:
    """Solve (or reuse) the optima of terrains 0..n-1 of ``split``, fly them, write the dataset.

    ``terminal_margin``: the expert's optimum aims that share of each terminal tolerance inside
    the box (:func:`terrain_solution`; recorded in the dataset's metadata).

    Returns the dataset's directory ``out/<dataset_id(split)>``. The dataset is built beside it
    and moved in place at the end, so an interrupted call leaves no half dataset.

    Raises
    ------
    ValueError
        ``n`` outside [1, split size], a bad decision interval or ``jobs`` < 1.
    UserError
        The directory already holds a dataset (and not ``overwrite``).
    """
    import minari
    from minari.data_collector import EpisodeBuffer

    from baselines.scoring.splits import VALIDATION_TERRAINS

    size = tfenv.TerrainGenerator().split_size(split)
    if split == "train":  # the end of the train split is held out of training (validation)
        size -= VALIDATION_TERRAINS
    if not (isinstance(n, (int, np.integer)) and 1 <= n <= size):
        raise ValueError(f"n must be in [1, {size}] (the {split} split's terrains"
                         f"{', without the held-out validation end' if split == 'train' else ''}), "
                         f"got {n!r}")
    if not (isinstance(jobs, (int, np.integer)) and jobs >= 1):
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    margin = check_terminal_margin(terminal_margin)
    env_kwargs = decision_env_kwargs(decision_interval_s)
    out = Path(out).resolve()  # Minari joins a relative datasets path onto itself
    final = out / dataset_id(split)
    if final.exists() and not overwrite:
        raise UserError(f"{final} already holds a dataset; give another --out or --overwrite")
    cache_dir = Path(cache_dir) if cache_dir is not None else out / "optima-cache"
    episodes = _episodes(split, range(n), cache_dir, env_kwargs, jobs, progress, margin)
    failed = [f"{terrain_id(split, i)} ({e['event']})" for i, e in enumerate(episodes)
              if e["event"] != "arrived"]
    if failed:
        raise UserError(f"the optimal policy did not arrive on {', '.join(failed)}")
    building = out / f".building-{os.getpid()}"
    shutil.rmtree(building, ignore_errors=True)
    building.mkdir(parents=True)
    buffers = [EpisodeBuffer(id=i, seed=i, observations=e["observations"], actions=e["actions"],
                             rewards=e["rewards"], terminations=e["terminations"],
                             truncations=e["truncations"], infos=e["infos"])
               for i, e in enumerate(episodes)]
    spec_kwargs = {"random_terrain": True, "split": split, **env_kwargs}
    with _datasets_path(building), warnings.catch_warnings():
        # Minari's advice on code_permalink, author_email and eval_env (the env is recorded)
        warnings.filterwarnings("ignore", message=r"`(code_permalink|author_email|eval_env)`",
                                category=UserWarning)
        env = gym.make("TerrainFollow-v0", **env_kwargs)
        spec = _env_spec(spec_kwargs)
        dataset = minari.create_dataset_from_buffers(
            dataset_id(split), buffers, env=spec, observation_space=env.observation_space,
            action_space=env.action_space, algorithm_name="baselines.policies.optimal.OptimalPolicy",
            author="tfenv", description=f"The exact optimum of {n} {split} terrains "
            f"(paper-1 start, phi {env_default('phi'):g}, ell {env_default('length_scale_ft'):g} ft) "
            f"flown at a {interval_of(env_kwargs)} s decision "
            "interval by baselines.policies.optimal.OptimalPolicy.",
            requirements=[f"tfenv=={tfenv.__version__}"])
        env.close()
        dataset.storage.update_metadata({
            "tfenv_version": tfenv.__version__, "decision_interval_s": interval_of(env_kwargs),
            "tfenv_env_id": DEMO_ENV_ID, "tfenv_env_kwargs": spec_kwargs,
            "terrain_ids": [terrain_id(split, i) for i in range(n)],
            "optimal_costs": [e["optimal_cost"] for e in episodes],
            "expert": "smooth optimum over the env's terminal set (optimal.solve chattering=False), "
                      "flown by baselines.policies.optimal.OptimalPolicy",
            "expert_terminal_margin": margin})
    if final.exists() and not overwrite:  # another process built the same dataset meanwhile
        shutil.rmtree(building, ignore_errors=True)
        return final
    if final.exists():
        shutil.rmtree(final)
    os.replace(building / dataset_id(split), final)
    shutil.rmtree(building, ignore_errors=True)
    return final


def _env_spec(kwargs: dict):
    """The EnvSpec of ``TerrainFollowRandom-v0`` with ``kwargs`` (what the flights came from)."""
    import dataclasses

    spec = gym.spec(DEMO_ENV_ID)
    return dataclasses.replace(spec, kwargs={**spec.kwargs, **kwargs})


@contextlib.contextmanager
def _datasets_path(root: Path):
    """``MINARI_DATASETS_PATH`` set to ``root`` inside the block (no network, no ~/.minari)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def load_demos(path, decision_interval_s=None, check_version: bool = True):
    """Open a dataset of :func:`write_demos` (its directory, or the ``--out`` directory above it).

    Parameters
    ----------
    path : path
        ``OUT/tfenv-optimal-<split>-v0`` or ``OUT`` (then the one dataset in it).
    decision_interval_s : float, None
        The interval the caller's agent decides at [s]; None: accept the dataset's.
    check_version : bool
        Refuse a dataset of another tfenv version.

    Raises
    ------
    DemoMismatchError
        Another tfenv version or decision interval; the message names both.
    FileNotFoundError
        No dataset there.
    """
    import minari

    path = Path(path)
    if not (path / "data").is_dir():
        found = sorted(p.parent for p in path.glob("tfenv-optimal-*-v0/data"))
        if len(found) != 1:
            raise FileNotFoundError(f"no tfenv demonstration dataset at {path} "
                                    f"(expected {path}/tfenv-optimal-<split>-v0/data)")
        path = found[0]
    with _datasets_path(path.parent):
        dataset = minari.load_dataset(path.name)
    meta = dataset.storage.metadata
    version = meta.get("tfenv_version")
    if check_version and version != tfenv.__version__:
        raise DemoMismatchError(f"{path} was made by tfenv {version}, this is tfenv "
                                f"{tfenv.__version__}: regenerate it with tfbench demos")
    if decision_interval_s is not None:
        wanted = interval_of(decision_env_kwargs(decision_interval_s))
        have = interval_of(meta)
        if abs(wanted - have) > 1e-9:
            raise DemoMismatchError(f"{path} holds flights at a decision interval of {have} s, the "
                                    f"agent decides every {wanted} s: regenerate it with tfbench "
                                    f"demos --decision-interval {wanted}")
    return dataset


def demo_arrays(dataset) -> dict:
    """Stacked transitions of a dataset: ``obs``, ``actions``, ``rewards``, ``next_obs``,
    ``terminations``, ``episode`` (index per transition) and ``terrain_index``."""
    parts = {k: [] for k in ("obs", "actions", "rewards", "next_obs", "terminations", "episode",
                             "terrain_index")}
    for k, episode in enumerate(dataset.iterate_episodes()):
        steps = len(episode.rewards)
        parts["obs"].append(episode.observations[:-1])
        parts["next_obs"].append(episode.observations[1:])
        parts["actions"].append(episode.actions)
        parts["rewards"].append(episode.rewards)
        parts["terminations"].append(episode.terminations)
        parts["episode"].append(np.full(steps, k))
        parts["terrain_index"].append(np.asarray(episode.infos["terrain_index"][:steps]))
    return {k: np.concatenate(v) for k, v in parts.items()}


# ---------------------------------------------------------------- CLI
def add_parser(subparsers):
    parser = subparsers.add_parser(
        "demos", help="write the optimal flights of train terrains as a Minari dataset",
        description="Solve (or reuse from OUT/optima-cache) the optima of N terrains of a split, "
                    "fly them with OptimalPolicy and write a Minari dataset under OUT.")
    parser.add_argument("--split", default="train", help="terrain split (default train)")
    parser.add_argument("--n", type=int, required=True, help="number of terrains (0..N-1)")
    parser.add_argument("--out", required=True, help="directory of the dataset")
    parser.add_argument("--decision-interval", type=float, default=None,
                        help="the agent's decision interval [s], a multiple of 0.1 (default 0.1)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel solver processes")
    parser.add_argument("--cache-dir", default=None, help="optima cache (default OUT/optima-cache)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    path = write_demos(args.split, args.n, args.out, args.decision_interval, args.jobs,
                       args.cache_dir, args.overwrite)
    dataset = load_demos(path)
    costs = dataset.storage.metadata["optimal_costs"]
    print(f"wrote {dataset.total_episodes} optimal flights ({dataset.total_steps} steps, "
          f"mean J* {np.mean(costs):.3f} s) -> {path}")
    print(f"  open it: MINARI_DATASETS_PATH={path.parent} minari.load_dataset('{path.name}')")
    return 0
