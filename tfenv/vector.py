"""``TerrainFollowVectorEnv``: N aircraft stepped by one compiled call, Gymnasium's vector API.

``gym.make_vec("TerrainFollow-v0", num_envs=N, vectorization_mode="vector_entry_point")`` (or
``"TerrainFollowRandom-v0"``) builds this class. One :meth:`~TerrainFollowVectorEnv.step` is one
call of the Numba kernel :func:`batch_step`, a loop over the aircraft (``prange``; on Numba's
threads by default from :data:`PARALLEL_MIN_ENVS` aircraft on when they run on TBB) that calls the single
environment's own step kernel,
:func:`tfenv.stepper.env_step`, on row ``i`` of 2-D state, observation and output arrays.
There is no second copy of the physics: the batch flies the very equations, integrator, cost and
observation of :class:`tfenv.env.TerrainFollowEnv`, and gives bit-for-bit the trajectories of N
single environments made by ``gym.make`` and seeded like :class:`gymnasium.vector.SyncVectorEnv`
seeds them (sub-environment i gets ``seed + i``);
``tests/test_vector.py`` checks this against ``SyncVectorEnv`` across autoresets.

Autoreset
---------
The default mode is Gymnasium's ``AutoresetMode.NEXT_STEP`` (``metadata["autoreset_mode"]``),
exactly as ``SyncVectorEnv`` does it:

- a step that ends a sub-environment's episode (``terminated`` or ``truncated``) returns that
  episode's last observation, reward and info;
- the *next* ``step`` resets that sub-environment instead of stepping it: its action is ignored,
  it returns the first observation of the new episode, reward 0, ``terminated`` and ``truncated``
  False, and the reset's info.

``AutoresetMode.DISABLED`` is also offered: stepping a finished sub-environment raises, reset it
with ``reset(options={"reset_mask": mask})``. ``reset_mask`` works in both modes (as in
``SyncVectorEnv``); :mod:`baselines.training.vec_env` uses it to give Stable-Baselines3 its immediate
resets.

Infos
-----
A dict of arrays with ``_key`` masks, as Gymnasium's vector environments build it: every step has
the 14 per-step keys of the single environment (``x_ft``, ..., ``cost_deviation``, float64, all
masks True); ``event`` (object array of str, None elsewhere) and ``terminal_penalty`` (float64)
appear when some sub-environment terminates, masked to those sub-environments.

Truncation is the single environment's: by default each episode's own
:func:`tfenv.env.default_max_episode_steps` (from its terrain's Xf, the stall speed and the
decision interval); ``gym.make_vec(..., max_episode_steps=N)`` fixes it at N; ``None`` means no
limit.

Terrains
--------
``TerrainFollowRandom-v0`` draws, at every reset of sub-environment i, the terrain index from that
sub-environment's own RNG exactly as the single environment does
(``np_random.integers(split_size)``). The terrains come from the process's
:class:`tfenv.terrain_bank.TerrainBank` of the split (padded knot and coefficient arrays, each row
generated on first use and bit for bit ``TerrainGenerator.sample``), so a reset is an array copy:
the batch keeps them padded in ``(N, K)`` / ``(N, K - 1, 4)`` arrays with a per-row knot count.
``TerrainBank.of(generator, split).fill()`` packs the whole split up front (train: ~10-20 s).
Resets without options take the scenario's start, computed for all rows at once; so do reset
options of a start at x = 0 (``initial_altitude_ft``, ``initial_mach``,
``initial_flight_path_deg``: the random starts of training), with the single environment's
checks in the same float64 operations; any other option, or a start that fails a check, goes
through the single environment's checks row by row (and its error).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from tfenv import stepper
from tfenv.batch import (  # noqa: F401  (batch_step, RESET: re-exported)
    MODE_RESET,
    MODE_SKIP,
    PARALLEL_MIN_ENVS,
    RESET,
    batch_step,
    batch_step_parallel,
    run_batch,
)
from tfenv.dynamics import EVENT_NAMES, EVENT_NONE, N_STATE
from tfenv.episode import (
    DEFAULT_CEILING_MARGIN_FT,
    RESET_OPTIONS,
    STEP_LIMIT_MARGIN,
    EnvConfig,
    check_count,
    reset_options,
)
from tfenv.generator import TerrainGenerator
from tfenv.observation import observation_names
from tfenv.scenarios import Scenario, initial_height_above_reference_ft
from tfenv.terrain import Terrain, terrain_eval
from tfenv.terrain_bank import TerrainBank

__all__ = ["TerrainFollowVectorEnv", "batch_step", "batch_step_parallel", "RESET", "NUM_ENVS_MAX",
           "PARALLEL_MIN_ENVS"]

#: The per-step ``info`` keys of :class:`tfenv.env.TerrainFollowEnv`, in its order.
INFO_KEYS = stepper.INFO_KEYS
#: Most sub-environments (docs/reliability.md, "Settings and their limits"): a row holds its
#: state, observation, episode vector and a copy of its terrain's spline: 0.9 kB (paper-1) to 1.2 kB (random
#: terrain) at N = 1024, plus 0.13 kB of infos a step (1.4 GB at the limit); at ~0.6 us a row,
#: one step of that many rows is already half a second of a core.
NUM_ENVS_MAX = 2**20
#: The info's ``event`` entry of each event code, indexed by the code: the event's name for the
#: codes that terminate (> EVENT_NONE); None for EVENT_NONE and, by the two trailing entries that
#: negative indices reach, for INVALID_ACTION (-1) and a reset row's RESET (-2).
_EVENT_NAME_OF = np.array([None] + list(EVENT_NAMES[EVENT_NONE + 1:]) + [None, None], dtype=object)


class _Episode(NamedTuple):
    """What a reset needs of one scenario: the scenario (terrain, start), its episode vector and
    its truncation limit."""

    scenario: Scenario
    ep: np.ndarray  # (N_EPISODE,) the episode vector
    limit: int  # truncation limit [agent steps]; int64 max: none

    @property
    def terrain(self) -> Terrain:
        return self.scenario.terrain


class TerrainFollowVectorEnv(VectorEnv):
    """N terrain-following aircraft in one numpy batch (see the module docstring).

    Parameters
    ----------
    num_envs : int
        Number of aircraft N.
    max_episode_steps : int, None or "auto"
        Truncation after this many steps of an episode (``gym.make_vec(...,
        max_episode_steps=N)`` passes it); "auto" (default): the single environment's
        ``step_limit`` keyword, by default each episode's
        :func:`tfenv.env.default_max_episode_steps`; None: no limit.
    autoreset_mode : AutoresetMode or str
        ``NEXT_STEP`` (default, as ``SyncVectorEnv``) or ``DISABLED``.
    parallel : bool or "auto"
        Step the rows on Numba's threads (:data:`batch_step_parallel`, as many as
        ``numba.get_num_threads()`` of the calling thread) instead of one loop
        (:data:`batch_step`). "auto" (default): threads from :data:`PARALLEL_MIN_ENVS` rows on,
        when Numba has more than one and runs on TBB (``NUMBA_THREADING_LAYER=tbb``,
        :func:`tfenv._jit.tbb_threads`); else the loop. Results are identical either way, on any number of
        threads (each row is computed on its own).
    **kwargs
        The keyword arguments of :class:`tfenv.env.TerrainFollowEnv` (``scenario``,
        ``random_terrain``, ``phi``, ...), the same for every aircraft. ``render_mode`` must be
        None: render single environments instead.

    Notes
    -----
    ``step`` takes actions of shape (N, 2); like the single environment it clips them to [-1, 1]
    and raises ``ValueError`` for a NaN or infinite action of a sub-environment that it steps.
    Observations are float32 (N, 13 + preview_points), rewards float64, terminations and
    truncations bool.
    """

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None | str = "auto",
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 parallel: bool | str = "auto", **kwargs):
        n = check_count("num_envs", num_envs, 1, NUM_ENVS_MAX)
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or DISABLED, got {mode}")
        if kwargs.get("render_mode") is not None:
            raise ValueError("TerrainFollowVectorEnv does not render; "
                             "render a single TerrainFollowEnv")
        if not (isinstance(max_episode_steps, str) and max_episode_steps == "auto"):
            if "step_limit" in kwargs and kwargs["step_limit"] != max_episode_steps:
                raise ValueError(f"give max_episode_steps ({max_episode_steps!r}) or step_limit "
                                 f"({kwargs['step_limit']!r}), not both")
            kwargs["step_limit"] = max_episode_steps  # checked by EnvConfig
        kwargs.pop("render_mode", None)
        #: The checked keyword arguments, the same for every row (:class:`tfenv.episode.EnvConfig`).
        self.config = config = EnvConfig(**kwargs)
        if config.disturbances.active:
            raise ValueError("gusts, model_mismatch, observation_noise and action_delay_steps are "
                             "single-env only: use gym.make or vectorization_mode='sync'")
        self.num_envs = n
        #: The setting: an int, None (no limit) or "auto" (per episode).
        self.max_episode_steps = config.settings.step_limit
        self._settings = config.settings
        self.decision_interval_s = config.settings.decision_step_s
        self.autoreset_mode = mode
        if not (isinstance(parallel, (bool, np.bool_)) or parallel == "auto"):
            raise ValueError(f"parallel must be True, False or 'auto', got {parallel!r}")
        if parallel == "auto":
            import numba

            from tfenv._jit import tbb_threads

            parallel = (n >= PARALLEL_MIN_ENVS and numba.config.NUMBA_NUM_THREADS > 1
                        and tbb_threads())
        #: Whether the rows are stepped on Numba's threads.
        self.parallel = bool(parallel)
        self.metadata = {"render_modes": [], "autoreset_mode": mode}
        self.render_mode = None
        self.random_terrain = config.random_terrain
        self.terrain_generator: TerrainGenerator = config.terrain_generator
        self.split = config.split

        setup = config.setup()
        self._ac = setup.ac
        self._ac_tuple = tuple(setup.ac)  # a plain tuple: Numba types it faster than a NamedTuple
        self._cp = setup.cp
        self._a0 = setup.scenario.aircraft.speed_of_sound_fps
        self._mach_max = setup.scenario.aircraft.mach_max  # the start's Mach bound, as the env's
        self._low, self._high = setup.low, setup.high
        self.single_observation_space = spaces.Box(setup.low, setup.high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_names = observation_names(config.settings.preview_points)
        self._allocate(n, setup.low.shape[0])
        # The scenario's start, the same for every terrain (see _default_start).
        sc = setup.scenario
        self._start_v0 = sc.initial_mach * self._a0  # as TerrainFollowEnv.reset
        self._start_gamma0 = math.radians(float(sc.initial_flight_path_deg))
        self._start_mach0 = float(sc.initial_mach)  # the start of every terrain, in its units
        self._start_gamma0_deg = float(sc.initial_flight_path_deg)
        self._fixed_start: tuple[float, float, float, float, float] | None = None
        self._start_checked = False
        if self.random_terrain:
            gen = config.terrain_generator
            self._bank = TerrainBank.of(gen, config.split)
            self._terrain_index = np.full(n, -1, np.int64)
            self._bank_clearance = float(gen.clearance_ft if config.clearance_ft is None
                                         else config.clearance_ft)
            self._start_offset = initial_height_above_reference_ft(config.scenario)
            self._ep_base = setup.ep.copy()  # the terrain's columns are overwritten per row
        else:
            self._fixed_terrain = (setup.ta, sc.terrain.clearance_ft)
            episode = self._episode_of(sc)
            for i in range(n):
                self._load(i, episode)

    def _allocate(self, n: int, obs_dim: int) -> None:
        """The batch's per-row arrays, zeroed (the terrains' padded arrays grow on load)."""
        self._s = np.zeros((n, N_STATE))
        self._prev = np.zeros((n, 2))
        self._obs = np.zeros((n, obs_dim), np.float32)
        self._out = np.zeros((n, stepper.N_OUT))
        self._ep = np.zeros((n, stepper.N_EPISODE))
        self._events = np.zeros(n, np.int64)
        self._x0 = np.zeros(n)
        self._y0 = np.zeros(n)
        self._v0 = np.zeros(n)
        self._gamma0 = np.zeros(n)
        self._ground0 = np.zeros(n)
        self._clearance = np.zeros(n)
        self._n_knots = np.zeros(n, np.int64)
        self._knots = np.zeros((n, 0))
        self._coeffs = np.zeros((n, 0, 4))
        self._episodes: list[_Episode | None] = [None] * n
        self._cache: dict[int, _Episode] = {}
        self._elapsed = np.zeros(n, np.int64)
        self._limits = np.full(n, np.iinfo(np.int64).max, np.int64)  # per-row truncation limit
        self._terminations = np.zeros(n, bool)
        self._truncations = np.zeros(n, bool)
        self._autoreset = np.zeros(n, bool)
        self._started = False
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._seeds: list[int | None] = [None] * n
        self._no_actions = np.zeros((n, 2))

    # ------------------------------------------------------------------ set-up
    def _episode_of(self, scenario) -> _Episode:
        setup = self.config.setup(scenario)
        limit = self.config.step_limit_of(float(setup.ep[stepper.E_XF]))
        return _Episode(setup.scenario, setup.ep, np.iinfo(np.int64).max if limit is None else limit)

    def _load(self, i: int, episode: _Episode) -> None:
        """Put an episode's terrain and conditions into row i."""
        ta = episode.terrain.arrays()
        m = ta.knots_ft.shape[0]
        if m > self._knots.shape[1]:
            knots = np.zeros((self.num_envs, m))
            coeffs = np.zeros((self.num_envs, m - 1, 4))
            k = self._knots.shape[1]
            knots[:, :k] = self._knots
            coeffs[:, :max(k - 1, 0)] = self._coeffs
            self._knots, self._coeffs = knots, coeffs
        self._knots[i, :m] = ta.knots_ft
        self._coeffs[i, :m - 1] = ta.coeffs
        self._n_knots[i] = m
        self._clearance[i] = ta.clearance_ft
        self._ep[i] = episode.ep
        self._limits[i] = episode.limit
        self._episodes[i] = episode

    def _prepare_initial(self, i: int, episode: _Episode, options: dict | None) -> None:
        """The initial state of row i, with the reset options applied and checked.

        An option is a number for every row or an array of shape (N,) of one per row; the
        checks are the single environment's (:meth:`tfenv.env.EpisodeSettings.check_start`).
        """
        row = dict(options or {})  # unknown keys are left for check_start to name
        for key in set(row) & set(RESET_OPTIONS):
            value = np.asarray(row[key])
            if value.dtype.kind not in "fiu":  # strings, bools, objects: as the single env
                raise ValueError(f"reset option {key} must be a number or an array of shape "
                                 f"({self.num_envs},) of numbers, got {row[key]!r}")
            value = value.astype(np.float64)
            if value.ndim > 0:
                if value.shape != (self.num_envs,):
                    raise ValueError(f"reset option {key!r} must be a number or an array of shape "
                                     f"({self.num_envs},), got shape {value.shape}")
                value = value[i]
            row[key] = float(value)
        x0, y0, mach0, gamma0_deg, ground0 = self._settings.check_start(
            episode.scenario, episode.terrain, row, float(episode.ep[stepper.E_CEILING]),
            self._mach_max)
        self._x0[i] = x0
        self._y0[i] = y0
        self._v0[i] = mach0 * self._a0  # as TerrainFollowEnv.reset
        self._gamma0[i] = math.radians(gamma0_deg)
        self._ground0[i] = ground0

    def _begin_episodes(self, rows: Sequence[int] | np.ndarray, options: dict | None) -> None:
        """Draw the terrain (random terrain) and set the initial state of the rows to reset."""
        rows = np.asarray(rows, np.int64)
        if self.random_terrain:
            size = self._bank.size
            indices = np.empty(rows.size, np.int64)
            for j, i in enumerate(rows.tolist()):
                if self._rngs[i] is None:
                    self._rngs[i], self._seeds[i] = seeding.np_random()
                indices[j] = self._rngs[i].integers(size)  # as TerrainFollowEnv.reset
            self._load_bank_rows(rows, indices)
            self._check_bank_ceiling(rows)
        if options:
            if not self._batch_start(rows, options):  # the per-row checks name the problem
                for i in rows.tolist():
                    self._prepare_initial(i, self._episode_of_row(i), options)
        else:
            self._default_start(rows)

    #: The reset options that :meth:`_batch_start` applies to all rows at once (a start at x = 0).
    _BATCH_START_OPTIONS = frozenset({"initial_altitude_ft", "initial_mach",
                                      "initial_flight_path_deg"})

    def _batch_start(self, rows: np.ndarray, options: dict) -> bool:
        """The initial state of ``rows`` for reset options of a start at x = 0, all rows at once.

        The values and the checks of :meth:`_prepare_initial` (the single environment's
        :meth:`~tfenv.episode.EpisodeSettings.check_start`), in the same float64 operations, with
        the terrains' G(0) and F(0) from the terrain bank (random terrain) instead of a terrain
        object per row: a training run's random starts (``RandomStarts``) reset a few rows a
        step, and building each row's terrain to check its start cost more than the step.
        Returns False, having changed nothing, for any option or value it does not take (an
        ``initial_x_ft``, a value of another kind or shape, a start that fails a check), so that
        the per-row path handles it (and raises the single environment's error).
        """
        if not set(options) <= self._BATCH_START_OPTIONS:
            return False
        values = {}
        for key, option in options.items():
            value = np.asarray(option)
            if value.dtype.kind not in "fiu" or value.ndim > 1 \
                    or (value.ndim == 1 and value.shape != (self.num_envs,)):
                return False
            value = value.astype(np.float64)
            values[key] = value[rows] if value.ndim else np.full(rows.size, float(value))
        if self.random_terrain:
            ground0, y0 = self._bank_start(rows)
        else:
            episode = self._episodes[0]
            ground0 = np.full(rows.size, float(episode.terrain.ground(0.0)))
            y0 = np.full(rows.size, float(episode.scenario.initial_altitude_ft))
        y0 = values.get("initial_altitude_ft", y0)
        mach0 = values.get("initial_mach", np.full(rows.size, self._start_mach0))
        gamma0_deg = values.get("initial_flight_path_deg",
                                np.full(rows.size, self._start_gamma0_deg))
        settings = self._settings
        with np.errstate(invalid="ignore"):  # nan fails the checks
            valid = (np.isfinite(y0) & (ground0 <= y0) & (y0 < self._ep[rows, stepper.E_CEILING])
                     & np.isfinite(mach0) & (settings.stall_mach < mach0) & (mach0 < self._mach_max)
                     & np.isfinite(gamma0_deg)
                     & (np.abs(gamma0_deg) < settings.max_flight_path_deg))
        if not valid.all():
            return False
        self._x0[rows] = 0.0
        self._y0[rows] = y0
        self._v0[rows] = mach0 * self._a0  # as TerrainFollowEnv.reset
        self._gamma0[rows] = [math.radians(g) for g in gamma0_deg.tolist()]
        self._ground0[rows] = ground0
        return True

    def fill_terrain_bank(self, progress: bool = True) -> None:
        """Pack every terrain of the split into the terrain bank now (random terrain; nothing to
        do on a fixed terrain): a few seconds once (``TerrainBank.fill``; a progress bar on a
        terminal), then read from the disk cache by later processes, and no reset generates a
        terrain. Without it each terrain is generated at its first draw (about 0.6 ms), and a
        training run draws new ones for most of its length (a split of ~10,000)."""
        if self.random_terrain:
            self._bank.fill(progress=progress)

    def start_reference_ft(self, indices) -> np.ndarray:
        """F(0) [ft] of the split's terrains ``indices`` as this environment flies them (with its
        clearance), from the terrain bank: bit for bit ``terrain.reference(0.0)``. Random terrain
        only (a fixed-terrain env: ``reference_altitude_ft(0.0)``)."""
        if not self.random_terrain:
            raise ValueError("start_reference_ft is for random terrain; a fixed-terrain env's "
                             "F(0) is reference_altitude_ft(0.0)")
        indices = np.asarray(indices, np.int64)
        if indices.size and not (0 <= indices.min() and indices.max() < self._bank.size):
            raise ValueError(f"terrain indices must be in [0, {self._bank.size}), got "
                             f"{indices.min()} .. {indices.max()}")
        self._bank.ensure(indices)
        return self._bank.ground_start_ft[indices] + self._bank_clearance

    def _load_bank_rows(self, rows: np.ndarray, indices: np.ndarray) -> None:
        """Put the bank's terrains ``indices`` and their episode vectors into ``rows``."""
        bank = self._bank
        bank.ensure(indices)
        k = bank.max_knots
        if self._knots.shape[1] != k:  # the bank's padding grew (or this is the first load)
            knots = np.zeros((self.num_envs, k))
            coeffs = np.zeros((self.num_envs, k - 1, 4))
            old = self._knots.shape[1]
            knots[:, :old] = self._knots
            coeffs[:, :max(old - 1, 0)] = self._coeffs
            self._knots, self._coeffs = knots, coeffs
        self._knots[rows] = bank.knots_ft[indices]
        self._coeffs[rows] = bank.coeffs[indices]
        self._n_knots[rows] = bank.n_knots[indices]
        self._clearance[rows] = self._bank_clearance
        xf = bank.length_ft[indices]
        ep = np.repeat(self._ep_base[None, :], rows.size, axis=0)
        # the values of TerrainFollowEnv.episode_setup for these terrains, in the same float64 ops
        ep[:, stepper.E_XF] = xf
        ep[:, stepper.E_YF] = bank.ground_end_ft[indices] + self._bank_clearance
        if self._settings.ceiling_ft is None:
            ep[:, stepper.E_CEILING] = bank.highest_ground_ft[indices] + DEFAULT_CEILING_MARGIN_FT
        self._ep[rows] = ep
        setting = self._settings.step_limit
        if isinstance(setting, str):  # "auto": per terrain, as default_max_episode_steps
            stall = self._settings.stall_mach * self._a0
            self._limits[rows] = np.ceil(STEP_LIMIT_MARGIN * xf / stall / self.decision_interval_s)
        else:
            self._limits[rows] = np.iinfo(np.int64).max if setting is None else int(setting)
        self._terrain_index[rows] = indices

    def _episode_of_row(self, i: int) -> _Episode:
        """The episode of row i (for the per-row checks of reset options)."""
        if not self.random_terrain:
            return self._episodes[i]
        index = int(self._terrain_index[i])
        episode = self._cache.get(index)
        if episode is None:
            scenario = self.config.scenario_of(self.terrain_generator.sample(self.split, index))
            episode = self._cache[index] = self._episode_of(scenario)
        return episode

    def _bank_start(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """G(0) and the scenario's start altitude y0 [ft] of ``rows``' bank terrains: get_scenario's
        y0 = float(terrain.reference(0.0)) + offset, in the same float64 operations."""
        ground0 = self._bank.ground_start_ft[self._terrain_index[rows]]
        return ground0, (ground0 + self._bank_clearance) + self._start_offset

    def _default_start(self, rows: np.ndarray) -> None:
        """The scenario's start (no reset options) for ``rows``, all at once."""
        if self.random_terrain:
            ground0, y0 = self._bank_start(rows)
            if not self._start_checked:  # the speed and angle checks, terrain-independent
                self._prepare_initial(int(rows[0]), self._episode_of_row(int(rows[0])), {})
                self._start_checked = True
            if not np.all((ground0 <= y0) & (y0 < self._ep[rows, stepper.E_CEILING])):
                for i in rows.tolist():  # raises the single environment's error
                    self._prepare_initial(i, self._episode_of_row(i), {})
            self._x0[rows] = 0.0
            self._y0[rows] = y0
            self._v0[rows] = self._start_v0
            self._gamma0[rows] = self._start_gamma0
            self._ground0[rows] = ground0
            return
        if self._fixed_start is None:
            episode = self._episodes[0]
            x0, y0, mach0, gamma0_deg, ground0 = self._settings.check_start(
                episode.scenario, episode.terrain, {}, float(episode.ep[stepper.E_CEILING]),
                self._mach_max)
            self._fixed_start = (x0, y0, mach0 * self._a0, math.radians(gamma0_deg), ground0)
        x0, y0, v0, gamma0, ground0 = self._fixed_start
        self._x0[rows] = x0
        self._y0[rows] = y0
        self._v0[rows] = v0
        self._gamma0[rows] = gamma0
        self._ground0[rows] = ground0

    #: The per-row arrays that :meth:`_begin_episodes` may change.
    _ROW_ARRAYS = ("_knots", "_coeffs", "_n_knots", "_clearance", "_ep", "_limits", "_x0", "_y0",
                   "_v0", "_gamma0", "_ground0", "_terrain_index")

    def _save_rows(self, rows: np.ndarray):
        """What :meth:`_begin_episodes` may change in ``rows``, for :meth:`_restore_rows`."""
        arrays = {name: getattr(self, name)[rows].copy() for name in self._ROW_ARRAYS
                  if hasattr(self, name)}
        shapes = (self._knots.shape, self._coeffs.shape)
        rngs = {}  # only the rows' RNGs: a reset seeds, creates or draws from no other
        for i in rows.tolist():
            rng = self._rngs[i]
            rngs[i] = (rng, None if rng is None else rng.bit_generator.state)
        return arrays, shapes, rngs, list(self._seeds), list(self._episodes)

    def _restore_rows(self, rows: np.ndarray, saved) -> None:
        arrays, shapes, rngs, seeds, episodes = saved
        if (self._knots.shape, self._coeffs.shape) != shapes:  # the padding grew: cut it back
            self._knots = np.ascontiguousarray(self._knots[:, :shapes[0][1]])
            self._coeffs = np.ascontiguousarray(self._coeffs[:, :shapes[1][1]])
        for name, values in arrays.items():
            getattr(self, name)[rows] = values
        for i, (rng, state) in rngs.items():
            self._rngs[i] = rng
            if rng is not None:
                rng.bit_generator.state = state
        self._seeds[:] = seeds
        self._episodes[:] = episodes

    def _check_bank_ceiling(self, rows: np.ndarray) -> None:
        """A ``ceiling_ft`` below the reference F of a drawn terrain: the single env's error."""
        ceiling = self._settings.ceiling_ft
        if ceiling is None:
            return
        top = self._bank.highest_ground_ft[self._terrain_index[rows]] + self._bank_clearance
        if np.all(top < float(ceiling)):
            return
        i = int(rows[int(np.argmax(top >= float(ceiling)))])
        self._settings.check_reference_below_ceiling(self._episode_of_row(i).scenario)  # raises

    def _run(self, actions: np.ndarray, mode: np.ndarray) -> np.ndarray:
        """One call of the batch kernel; returns the fresh (N_INFO, N) info table it wrote
        (the columns of skipped rows are left as allocated). The kernel also keeps the rows'
        step counts and termination and truncation flags (:func:`tfenv.batch.batch_step`); a
        row's autoreset flag is set here from them, for every row (skipped rows' flags stand)."""
        table = np.empty((stepper.N_INFO, self.num_envs))
        args = (self._ac_tuple, self._cp, self._knots, self._coeffs, self._n_knots,
                self._clearance, self._ep, self._s, self._prev, actions, self._low, self._high,
                self._obs, self._out, mode, self._x0, self._y0, self._v0, self._gamma0,
                self._ground0, self._events, table, self._elapsed, self._limits,
                self._terminations, self._truncations)
        run_batch(self.parallel, *args)
        np.logical_or(self._terminations, self._truncations, out=self._autoreset)
        return table

    # ------------------------------------------------------------------ API
    @property
    def np_random_seed(self) -> tuple[int | None, ...]:
        """The seeds of the sub-environments' RNGs (as ``SyncVectorEnv.np_random_seed``)."""
        return tuple(self._seeds)

    @property
    def np_random(self) -> tuple[np.random.Generator | None, ...]:
        """The sub-environments' RNGs (only ``TerrainFollowRandom`` draws from them)."""
        return tuple(self._rngs)

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None):
        """Reset all sub-environments, or those of ``options["reset_mask"]``.

        Parameters
        ----------
        seed : None, int or list
            None: keep (or lazily draw) each RNG; int: sub-environment i gets ``seed + i``; a
            list: one seed (or None) per sub-environment, as ``SyncVectorEnv.reset``.
        options : dict, optional
            The single environment's reset options (``initial_x_ft`` [ft],
            ``initial_altitude_ft`` [ft], ``initial_mach`` [-], ``initial_flight_path_deg``
            [deg]), each a number for every reset sub-environment or an array of shape (N,) of
            one value per sub-environment (entries of rows not reset are ignored), and
            ``reset_mask`` (bool array of shape (N,)).
        """
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"If seeds are passed as a list the length must match num_envs={n} "
                             f"but got length={len(seeds)}.")
        options = reset_options(options)
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(n, bool)
        else:
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
                raise TypeError(f"options['reset_mask'] must be a bool numpy array of shape ({n},)")
            if not mask.any():
                raise ValueError("options['reset_mask'] must have at least one True value")
        rows = np.flatnonzero(mask)
        new_rngs = {int(i): seeding.np_random(seeds[i]) for i in rows if seeds[i] is not None}
        saved = self._save_rows(rows)
        try:  # a reset that raises leaves every row, its terrain and its RNG as they were
            for i, (rng, row_seed) in new_rngs.items():
                self._rngs[i], self._seeds[i] = rng, row_seed
            self._begin_episodes(rows, options)
        except BaseException:
            self._restore_rows(rows, saved)
            raise
        table = self._run(self._no_actions, np.where(mask, MODE_RESET, MODE_SKIP).astype(np.int8))
        self._started = True
        return self._obs.copy(), self._infos(table, mask)

    def step(self, actions):
        """Step every sub-environment (NEXT_STEP: reset those that ended on the last step)."""
        if not self._started:
            raise RuntimeError("step() called before reset()")
        if hasattr(actions, "detach") and hasattr(actions, "cpu"):  # a torch tensor
            actions = actions.detach().cpu().numpy()
        try:
            actions = np.asarray(actions)
        except ValueError as exc:  # ragged nesting
            raise ValueError(f"actions must be an array of shape ({self.num_envs}, 2): {exc}") from None
        if actions.shape != (self.num_envs, 2) or actions.dtype.kind not in "fiu":
            raise ValueError(f"actions must be an array of shape ({self.num_envs}, 2) with a real "
                             f"numeric dtype (float32 like the action space), got shape "
                             f"{actions.shape} and dtype {actions.dtype}")
        # float32 and float64 actions both reach env_step as the same float64 values.
        actions = np.ascontiguousarray(actions, dtype=np.float64)
        resetting = self._autoreset
        if self.autoreset_mode == AutoresetMode.DISABLED and resetting.any():
            raise RuntimeError(
                f"sub-environment(s) {np.flatnonzero(resetting).tolist()} ended; with "
                "autoreset_mode=DISABLED reset them with reset(options={'reset_mask': ...})"
            )
        stepping = ~resetting
        # (the actions of the sub-environments being reset are ignored and may be anything)
        if not np.isfinite(actions).all() and not np.isfinite(actions[stepping]).all():
            bad = int(np.flatnonzero(stepping & ~np.isfinite(actions).all(axis=1))[0])
            raise ValueError(f"action must be finite, got {actions[bad].tolist()} "
                             f"for sub-environment {bad}")
        if resetting.any():
            self._begin_episodes(np.flatnonzero(resetting), None)
        # MODE_STEP or MODE_RESET; the kernel counts the steps and sets the two flags
        table = self._run(actions, resetting.astype(np.int8))
        terminations = self._terminations
        infos = self._infos(table, None)
        if terminations.any():
            # the event's name where a row terminated, None elsewhere (resets, steps on)
            infos["event"], infos["_event"] = _EVENT_NAME_OF[self._events], terminations.copy()
            infos["terminal_penalty"] = np.where(terminations, self._out[:, stepper.O_PENALTY], 0.0)
            infos["_terminal_penalty"] = terminations.copy()
        rewards = self._out[:, stepper.O_REWARD].copy()
        return (self._obs.copy(), rewards, terminations.copy(), self._truncations.copy(), infos)

    def _infos(self, table: np.ndarray, mask: np.ndarray | None) -> dict[str, np.ndarray]:
        """The per-step info keys of the single environment, batched (rows of ``mask``, or all).

        ``table`` is what the batch kernel wrote by the single environment's builder,
        :func:`tfenv.stepper.write_info`, row by row; each key is a row of it.
        """
        if mask is None:
            masks = np.ones(table.shape, bool)
        else:
            table[:, ~mask] = 0.0
            masks = np.empty(table.shape, bool)
            masks[:] = mask
        infos: dict[str, np.ndarray] = {}
        for k, key in enumerate(INFO_KEYS):
            infos[key] = table[k]
            infos["_" + key] = masks[k]
        return infos

    # ------------------------------------------------------------------ helpers
    def reference_altitude_ft(self, x_ft: float) -> float:
        """F(x) [ft] of the fixed terrain all sub-environments fly (not for random terrain)."""
        if self.random_terrain:
            raise ValueError("the sub-environments of a random-terrain env fly different "
                             "terrains; ask vector_env.terrains[i] for one")
        ta, clearance = self._fixed_terrain
        return float(terrain_eval(ta, float(x_ft))[0]) + clearance

    @property
    def terrains(self) -> tuple[Terrain | None, ...]:
        """The terrain each sub-environment flies now (None before its first reset)."""
        if not self.random_terrain:
            return tuple(None if e is None else e.terrain for e in self._episodes)
        clearance = self.config.clearance_ft
        terrains = []
        for index in self._terrain_index.tolist():
            if index < 0:
                terrains.append(None)
                continue
            terrain = self.terrain_generator.sample(self.split, index)
            terrains.append(terrain if clearance is None else terrain.with_clearance(clearance))
        return tuple(terrains)
