"""``TerrainFollowEnv``: the Gymnasium environment of the terrain-following problem."""

from __future__ import annotations

import collections
import math
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tfenv import stepper
from tfenv._jit import entry_point
from tfenv.aircraft import Aircraft, alpha_limits
from tfenv.disturbances import Disturbances, Realization
from tfenv.dynamics import EVENT_NAMES, EVENT_NONE, S_GAMMA, S_V, S_X, S_Y
from tfenv.episode import (  # noqa: F401  (re-exported: the configuration lives in tfenv.episode)
    DECISION_INTERVAL_MAX_S,
    DEFAULT_CEILING_MARGIN_FT,
    DT_RANGE_S,
    RESET_OPTIONS,
    STEP_LIMIT_MARGIN,
    SUBSTEPS_MAX,
    EnvConfig,
    EpisodeSettings,
    EpisodeSetup,
    decision_repeat,
    default_max_episode_steps,
    reset_options,
)
from tfenv.generator import TerrainGenerator
from tfenv.mixture import TerrainMixture
from tfenv.observation import observation_names
from tfenv.scenarios import Scenario
from tfenv.terrain import Terrain, terrain_eval

__all__ = ["TerrainFollowEnv", "EnvConfig", "EpisodeSettings", "EpisodeSetup", "RESET_OPTIONS",
           "as_action", "default_max_episode_steps", "decision_repeat", "DT_RANGE_S",
           "SUBSTEPS_MAX", "DECISION_INTERVAL_MAX_S", "STEP_LIMIT_MARGIN"]

_DEG = 180.0 / math.pi
INFO_KEYS = stepper.INFO_KEYS
INVALID_ACTION = stepper.INVALID_ACTION
_D = EnvConfig  # the defaults of TerrainFollowEnv's arguments (class attributes of the dataclass)
_F32, _F64 = np.dtype(np.float32), np.dtype(np.float64)
_FAST_ACTION_DTYPES = (_F32, _F64)


def as_action(action) -> np.ndarray:
    """``action`` as the C-contiguous float32/float64 array of shape (2,) that the compiled step
    reads, or ``ValueError``.

    Accepted: an array-like (numpy array, list, tuple, CPU torch tensor) of shape (2,) with a
    real numeric dtype (float or integer; converted to float64 unless float32/float64). Rejected:
    scalars, None, strings, bool and complex values and any other shape: the compiled step would
    read past the array or surface Numba's internals.
    """
    if type(action) is np.ndarray:
        dtype = action.dtype  # builtin dtypes are singletons: `is` is the cheap comparison
        if (dtype is _F32 or dtype is _F64) and action.shape == (2,):
            return action  # the fast path: what action_space.sample() and SB3 give (a strided
            # view is read through its strides by the compiled step, compiled once for it)
    expected = "an array of shape (2,) with a real numeric dtype (float32 like the action space)"
    if action is None or isinstance(action, (str, bytes, bool, np.bool_)):
        raise ValueError(f"action must be {expected}, got {type(action).__name__} {action!r}")
    if hasattr(action, "detach") and hasattr(action, "cpu"):  # a torch tensor (with grad, on GPU)
        action = action.detach().cpu().numpy()
    try:
        array = np.asarray(action)
    except Exception as exc:  # ragged lists, objects that refuse conversion
        raise ValueError(f"action must be {expected}, got {type(action).__name__} "
                         f"({type(exc).__name__}: {exc})") from None
    if array.shape != (2,) or array.dtype.kind not in "fiu":
        raise ValueError(f"action must be {expected}, got {type(action).__name__} of shape "
                         f"{array.shape} and dtype {array.dtype}")
    if array.dtype in _FAST_ACTION_DTYPES:
        return np.ascontiguousarray(array)
    return array.astype(np.float64)  # float16, integers: the same values in float64


class TerrainFollowEnv(gym.Env):
    """Fly a supersonic fighter low over terrain, fast and close to a clearance profile.

    ## Description
    A point-mass aircraft in the vertical plane (Lu & Pierson 1995, Eqs. (1)-(4); docs/model.md, section 3) starts at x = 0 and must reach the final downrange Xf with y = F(Xf),
    gamma = 0 and v = vf (Mach 1.0), minimizing the cost of Eq. (16),

    .. math:: J = \\phi t_f + (1-\\phi) \\int_0^{t_f} ((y - F(x)) / \\ell)^2 dt,

    where F = G + clearance is the terrain G plus the set clearance (docs/model.md, sections 4-5). The
    benchmark's yardstick is the exact optimum J* of the same problem (package ``optimal``).

    ## Action Space
    ``Box(-1, 1, (2,), float32)``, mapped linearly and clipped to [-1, 1] first:

    | Num | Action   | Control         | -1      | +1     | Unit |
    |-----|----------|-----------------|---------|--------|------|
    | 0   | alpha    | angle of attack | -10     | 20     | deg  |
    | 1   | throttle | throttle eta    | 0       | 1      | -    |

    A g-limiter then narrows alpha, using the state at the start of the step, so that the load
    factor L/W stays in [-3, +9] g (docs/model.md, section 2); ``info["alpha_deg"]`` is the alpha flown.
    Both controls are held over the agent's decision interval (``decision_interval_s``, k physics
    steps of dt); the g-limiter acts at the start of each physics step. A NaN or infinite action
    raises ``ValueError``, and so does anything but two real numbers (:func:`as_action`: an
    array, list, tuple or torch tensor of shape (2,) with a float or integer dtype is converted;
    scalars, bool, complex, strings, None and other shapes are refused before the compiled step
    reads them).

    ## Observation Space
    ``Box(low, high, (13 + preview_points,), float32)``; heights on a signed log scale
    ``asinh(d / scale)`` (see :mod:`tfenv.observation`):

    | Num  | Observation                       | Definition                      | Unit |
    |------|-----------------------------------|---------------------------------|------|
    | 0    | deviation from F                  | asinh((y - F) / 50 ft)          | -    |
    | 1    | height above ground               | asinh((y - G) / 500 ft)         | -    |
    | 2    | Mach number                       | v / a0                          | -    |
    | 3    | flight-path angle                 | gamma / 60 deg                  | -    |
    | 4    | gamma minus the slope angle of F  | (gamma - atan F') / 60 deg      | -    |
    | 5    | load to follow F's curvature      | asinh(v^2 F'' / g)              | g    |
    | 6    | progress                          | x / Xf                          | -    |
    | 7    | distance to go                    | asinh((Xf - x) / 5000 ft)       | -    |
    | 8    | speed error to vf                 | (v - vf) / a0                   | Mach |
    | 9    | altitude error to F(Xf)           | asinh((y - F(Xf)) / 50 ft)      | -    |
    | 10   | previous action a[0]              |                                 | -    |
    | 11   | previous action a[1]              |                                 | -    |
    | 12   | altitude (air density, thrust)    | asinh(y / 5000 ft)              | -    |
    | 13+k | preview of F, k+1 spacings ahead  | asinh((F(x+(k+1)s) - y) / 50 ft)| -    |

    ## Rewards
    Minus the increment of J over the step (RK4 on the same equations, with the deviation
    integrand riding along), so the undiscounted return of an arrival is
    ``-(J + terminal penalty)``. On the last step a penalty is subtracted (``info`` reports it as
    ``terminal_penalty``):

    - arrival: ``P_max tanh(sum_i rho_i / P_max)``, ``rho_i = 2 w d^2 (sqrt(1 + (e_i/d)^2) - 1)``
      of the excess ``e_i = max(0, |err_i| / tol_i - 1)`` of the misses of Mach (tol 0.01),
      gamma (tol 1 deg) and altitude (tol 10 ft); w = ``terminal_weight`` = 10, d = 3, P_max =
      1000 s (:func:`tfenv.cost.terminal_penalty`): zero when the terminal conditions are met,
      about ``w e^2`` just outside, linear beyond a few tolerances, below 1000 s always;
    - any other end: ``P_0 + P_max + (Xf - x) / v_ref * (phi + (1 - phi) * 2^2)`` with P_0 =
      ``crash_penalty`` = 100 s and v_ref = ``stall_mach`` a0: more than the cost to go of any
      arrival from x that flies no slower than the stall speed within an rms deviation of 2 ell,
      plus the largest terminal penalty, so crashing never pays against it
      (:func:`tfenv.cost.crash_penalty`; 1,100-1,846 s on paper-1). An arrival within tolerance
      always beats the same flight arriving outside it.

    ## Starting State
    x = 0, gamma = 0 and the scenario's altitude and speed (paper-1: y = F(0) = 200 ft,
    Mach 0.5); ``reset(options={"initial_altitude_ft": ..., "initial_mach": ...})`` overrides
    them, and ``"initial_x_ft"`` / ``"initial_flight_path_deg"`` start the flight further along
    (at t = 0 with zero cost, so the episode's J is the cost to go; without an altitude the start
    keeps the scenario's height above F). ``TerrainFollowRandom-v0`` draws a new procedural
    terrain of the ``split`` from the environment's RNG at every reset and starts on F(0).
    A reset that raises (a bad option, a start above the ceiling) changes nothing: the running
    episode, its terrain and the RNG state stay as they were.

    ## Episode End
    Termination, with ``info["event"]``:

    - ``arrived``: x reaches Xf; the final step is shortened so that x(tf) = Xf exactly;
    - ``ground_strike``: y < G(x);
    - ``stall``: Mach < ``stall_mach`` (0.2);
    - ``envelope``: |gamma| > ``max_flight_path_deg`` (60), y > ``ceiling_ft`` or Mach above the
      aerodynamic fits' validity (2.4);
    - ``corridor``: |y - F| > ``max_deviation_ft`` (off by default; a training aid).

    - ``non_finite``: the integration gave a NaN or an infinity; the state stays at the last
      finite one (bounded dt and sub-steps make this rare; it is never ``arrived``).

    Truncation after ``step_limit`` agent steps; by default ("auto")
    ``ceil(1.5 Xf / (stall_mach a0) / decision_interval_s)``, one and a half times the time to fly
    the terrain at the stall speed (:func:`default_max_episode_steps`; paper-1 at 0.1 s: 4,475
    steps), recomputed for each random terrain. ``gym.make(id, step_limit=N)`` sets it (None: no
    limit); nothing is registered as ``max_episode_steps``, so ``gym.make(id,
    max_episode_steps=N)`` adds Gymnasium's ``TimeLimit``, which can only shorten the episode.

    ## Arguments

    | Parameter                   | Type                | Default    | Description                                   |
    |-----------------------------|---------------------|------------|-----------------------------------------------|
    | scenario                    | str                 | "paper-1"  | initial and terminal conditions: paper-1..3   |
    | terrain                     | Terrain, path, None | None       | another terrain (object or CSV x_ft,ground_ft)|
    | random_terrain              | bool                | False      | a procedural terrain at every reset           |
    | split                       | str, None           | None       | split of random_terrain; None: "train"        |
    | clearance_ft                | float, None         | None       | F - G [ft]; None: the terrain's (200 ft)      |
    | phi                         | float               | 0.5        | time weight of J, in [0, 1]                   |
    | length_scale_ft             | float               | 30.0       | deviation scale ell [ft] (1 ft: the paper)    |
    | dt                          | float               | 0.1        | physics step [s], in [0.001, 1]               |
    | substeps                    | int                 | 1          | RK4 sub-steps per physics step, 1..1000       |
    | decision_interval_s         | float, None         | None       | agent step [s]: k dt, k integer; None: dt     |
    | step_limit                  | int, None, "auto"   | "auto"     | truncation [agent steps]; see Episode End     |
    | preview_points              | int                 | 8          | number of preview samples of F                |
    | preview_spacing_ft          | float               | 500.0      | spacing of the preview samples [ft]           |
    | max_deviation_ft            | float, None         | None       | corridor half-width [ft]; None: no corridor   |
    | ceiling_ft                  | float, None         | None       | ceiling [ft]; None: highest ground + 5000 ft  |
    | stall_mach                  | float               | 0.2        | stall limit [Mach]                            |
    | max_flight_path_deg         | float               | 60.0       | flight-path limit [deg]                       |
    | terminal_weight             | float               | 10.0       | weight w of the arrival penalty               |
    | crash_penalty               | float               | 100.0      | margin P_0 of the crash penalty [s]           |
    | crash_penalty_per_distance  | float               | 0.0        | extra crash penalty x fraction of Xf to go    |
    | aircraft                    | Aircraft, None      | None       | None: the paper aircraft (k = 0.815)          |
    | terrain_generator           | TerrainGenerator,str| None       | generator of random_terrain, or a difficulty  |
    |                             |                     |            | name ("extreme"), or names joined by "+" (a   |
    |                             |                     |            | TerrainMixture: "default+extreme"); None: the |
    |                             |                     |            | default generator                             |
    | gusts                       | str, None           | None       | vertical gusts: light, moderate, severe       |
    | model_mismatch              | float, dict, None   | None       | hidden weight/thrust/drag factors             |
    | observation_noise           | dict, None          | None       | noise std of x, altitude, speed, gamma        |
    | action_delay_steps          | int                 | 0          | actions flown this many decisions late        |
    | disturbance_seed            | int, None           | None       | the disturbances' realization; None: drawn    |
    | render_mode                 | str, None           | None       | "rgb_array" or "human"                        |

    All but ``render_mode`` are the fields of :class:`tfenv.episode.EnvConfig`, where their
    defaults and checks live (the vector environment takes the same, checked the same way, and
    refuses the disturbances). The disturbances (gusts, mismatch, noise, delay) and their ranges:
    docs/disturbances.md; a disturbed reset's ``info["disturbance"]`` records the realization.

    ``info`` at every step: ``x_ft``, ``altitude_ft``, ``speed_fps``, ``mach``,
    ``flight_path_deg``, ``alpha_deg`` (flown in the decision's last physics step), ``throttle``,
    ``time_s``, ``reference_altitude_ft`` (F),
    ``ground_ft`` (G), ``deviation_ft``, ``cost`` (J so far, in the optimizer's units),
    ``cost_time``, ``cost_deviation``; on the last step also ``event`` and ``terminal_penalty``.

    ## Notes
    The decision interval is the agent's setting; the physics stays on dt. A decision of k = 5
    physics steps gives bit for bit the flight, J, events and summed reward of a one-step agent
    that repeats the action 5 times (``tests/test_env.py``), so scores stay comparable.

    One RK4 step per 0.1 s physics step is accurate: replaying the classical controller's
    paper-1 actions with 1, 2 and 32 sub-steps changes J by 1e-6 relative and the final altitude
    by 2e-4 ft (``benchmarks/integration_accuracy.py``). Raise ``substeps`` for larger ``dt``.

    ## Version History
    - v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, *, scenario: str = _D.scenario, terrain: Terrain | str | os.PathLike | None = _D.terrain,
                 random_terrain: bool = _D.random_terrain, split: str | None = _D.split,
                 clearance_ft: float | None = _D.clearance_ft, phi: float = _D.phi,
                 length_scale_ft: float = _D.length_scale_ft, dt: float = _D.dt,
                 substeps: int = _D.substeps, decision_interval_s: float | None = _D.decision_interval_s,
                 step_limit: int | str | None = _D.step_limit, preview_points: int = _D.preview_points,
                 preview_spacing_ft: float = _D.preview_spacing_ft,
                 max_deviation_ft: float | None = _D.max_deviation_ft, ceiling_ft: float | None = _D.ceiling_ft,
                 stall_mach: float = _D.stall_mach, max_flight_path_deg: float = _D.max_flight_path_deg,
                 terminal_weight: float = _D.terminal_weight, crash_penalty: float = _D.crash_penalty,
                 crash_penalty_per_distance: float = _D.crash_penalty_per_distance,
                 aircraft: Aircraft | None = _D.aircraft, terrain_generator: TerrainGenerator | TerrainMixture | str | None = _D.terrain_generator,
                 gusts: str | None = _D.gusts, model_mismatch: float | dict | None = _D.model_mismatch,
                 observation_noise: dict | None = _D.observation_noise,
                 action_delay_steps: int = _D.action_delay_steps,
                 disturbance_seed: int | None = _D.disturbance_seed,
                 render_mode: str | None = None):
        # The arguments of the table above, in EnvConfig's order and with its defaults (_D is
        # EnvConfig: the defaults are written there only); EnvConfig checks them.
        arguments = locals()
        config = EnvConfig(**{name: arguments[name] for name in EnvConfig.argument_names()})
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        settings = config.settings
        #: The checked keyword arguments (:class:`tfenv.episode.EnvConfig`); the attributes
        #: below are theirs.
        self.config = config
        self.settings = settings
        self.cost_model = config.cost_model
        self.scenario_name = config.scenario
        self.random_terrain = config.random_terrain
        self.terrain_generator = config.terrain_generator
        self.split = config.split
        self.clearance_ft = config.clearance_ft
        self.dt = settings.dt
        self.substeps = settings.substeps
        self.decision_repeat = settings.decision_repeat
        #: The agent's decision interval [s]: k = ``decision_repeat`` physics steps of ``dt``.
        self.decision_interval_s = settings.decision_step_s
        self._elapsed = 0
        self.preview_points = settings.preview_points
        self.preview_spacing_ft = settings.preview_spacing_ft
        self.max_deviation_ft = config.max_deviation_ft
        self.stall_mach = settings.stall_mach
        self.max_flight_path_deg = settings.max_flight_path_deg
        self.render_mode = render_mode

        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        setup = config.setup()
        self.observation_space = spaces.Box(setup.low, setup.high, dtype=np.float32)
        self.observation_names = observation_names(self.preview_points)
        self._low, self._high = setup.low, setup.high
        self._cp = setup.cp
        self._ep = setup.ep
        self._s, self._prev, self._obs, self._out = stepper.empty_buffers(self.preview_points)
        self._info_table = np.zeros((stepper.N_INFO, 1))
        #: The disturbance settings (:class:`tfenv.disturbances.Disturbances`) and the
        #: realization of the current episode (None before the first reset or when all are off).
        self.disturbances: Disturbances = config.disturbances
        self.realization: Realization | None = None
        self._disturbed = config.disturbances.active
        self._delayed: collections.deque | None = None
        self._noise = None
        self._use(setup)
        self._done = True
        self._started = False  # reset() has not been called yet
        self._history: list[tuple[float, float]] = []
        self._figure = None

    # ------------------------------------------------------------------ set-up
    def episode_setup(self, scenario: Scenario | None = None) -> EpisodeSetup:
        """The packed set-up with which this environment flies ``scenario`` (None: the current).

        Parameters
        ----------
        scenario : Scenario, optional
            Another scenario (for instance ``get_scenario(env.scenario_name, terrain=...)``),
            flown with this environment's settings (dt, sub-steps, limits, cost, observation,
            ``aircraft`` override, ceiling rule; :meth:`tfenv.episode.EnvConfig.setup`). The
            environment itself is left unchanged.

        Returns
        -------
        EpisodeSetup
            Fresh copies of the aircraft, terrain, cost and episode arrays and of the
            observation bounds.
        """
        if scenario is None:
            return EpisodeSetup(self.flown_scenario, self._ac, self._ta, self._cp.copy(),
                                self._ep.copy(), self._low.copy(), self._high.copy())
        return self.config.setup(scenario)

    def _use(self, setup: EpisodeSetup, nominal: Scenario | None = None) -> None:
        """Fly the scenario of ``setup`` from the next reset on (its terrain and conditions).

        ``nominal``: the scenario without its disturbances' realization (the one a policy is
        told of: ``scenario`` and ``aircraft``); ``flown_scenario`` is the realized one.
        """
        #: The scenario as flown: with the realization's gust field and mismatched aircraft
        #: (the model of the hindsight optimum); ``scenario`` when undisturbed.
        self.flown_scenario = setup.scenario
        self.scenario = setup.scenario if nominal is None else self.config.flown(nominal)
        self.terrain = self.scenario.terrain
        self.aircraft = self.scenario.aircraft
        self._ac = setup.ac
        self._ta = setup.ta
        self._ep[:] = setup.ep
        self._bind()

    def _bind(self) -> None:
        """The compiled step and reset, bound to this environment's arrays: one call each, past
        Numba's dispatch (:func:`tfenv._jit.entry_point`; the arguments are the env's own)."""
        if not hasattr(self, "_info_table"):  # (pickles of older versions lack it)
            self._info_table = np.zeros((stepper.N_INFO, 1))
        self._info_values = self._info_table.reshape(-1)  # a view
        common = (tuple(self._ac), tuple(self._ta), self._cp, self._ep, self._s, self._prev,
                  self._low, self._high, self._obs, self._out, self._info_table)
        self._args = common
        self._step = entry_point(stepper.single_step, (0.0, 0.0) + common)
        self._reset = entry_point(stepper.single_reset, common + (0.0,) * 5)

    def __getstate__(self):
        state = dict(self.__dict__)
        for name in ("_step", "_reset", "_args", "_info_values"):
            state.pop(name, None)  # compiled entry points do not pickle: _bind makes them again
        return state

    def __setstate__(self, state):
        for name in ("_delayed", "_noise", "realization"):  # (pickles of older versions lack them)
            state.setdefault(name, None)
        state.setdefault("_disturbed", False)
        self.__dict__.update(state)
        self._bind()

    def episode_step_limit(self, final_downrange_ft: float | None = None) -> int | None:
        """The truncation limit [agent steps] of an episode over ``final_downrange_ft`` (None:
        the current terrain's Xf): the ``step_limit`` setting, or for "auto"
        :func:`default_max_episode_steps`. None: no limit."""
        if final_downrange_ft is None:
            final_downrange_ft = float(self._ep[stepper.E_XF])
        return self.config.step_limit_of(final_downrange_ft)

    @property
    def ceiling_ft(self) -> float:
        """Altitude ceiling of the current terrain [ft]."""
        return float(self._ep[stepper.E_CEILING])

    #: The options of :meth:`reset` (the vector env's also takes ``reset_mask``).
    RESET_OPTIONS = RESET_OPTIONS

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = reset_options(options)
        rng_before = self._rng_snapshot()
        try:  # everything is checked before anything of the running episode changes
            super().reset(seed=seed)
            scenario, ceiling = self.scenario, self.ceiling_ft
            if self.random_terrain:
                index = int(self.np_random.integers(self.terrain_generator.split_size(self.split)))
                terrain = self.terrain_generator.sample(self.split, index)
                scenario = self.config.scenario_of(terrain)
                ceiling = self.settings.ceiling_of(scenario)
                self.settings.check_reference_below_ceiling(scenario)
            start = self.settings.check_start(scenario, scenario.terrain, options, ceiling,
                                              self.aircraft.mach_max)
            if self._disturbed:  # the realization: the setting's seed, or one from the RNG
                seed_d = self.disturbances.seed
                realization_seed = int(self.np_random.integers(2**63 - 1)) if seed_d is None else seed_d
        except BaseException:
            self._rng_restore(rng_before)
            raise
        if self._disturbed:
            self._realize(scenario, realization_seed)
        elif scenario is not self.scenario:
            self._use(self.config.setup(scenario))
        x0, y0, mach0, gamma0_deg, ground0 = start
        self._reset(*self._args, float(x0), float(y0),
                    float(mach0 * self.aircraft.speed_of_sound_fps), math.radians(gamma0_deg),
                    float(ground0))
        self._done = False
        self._started = True
        self._elapsed = 0
        self._limit = self.episode_step_limit()
        if self.render_mode is not None:
            self._history = [(x0, y0)]
        if self.render_mode == "human":
            self.render()
        info = dict(zip(INFO_KEYS, self._info_values.tolist()))
        if self._disturbed:
            if self._noise is not None:
                self._measure()
            info["disturbance"] = self.realization.record()
        return self._obs.copy(), info

    def set_disturbances(self, disturbances: Disturbances | None) -> None:
        """Fly ``disturbances`` from the next :meth:`reset` on (None: none).

        The settings of the ``gusts`` ... ``disturbance_seed`` keywords as one object, for a
        wrapper that draws them per episode (domain randomization): the next reset realizes
        them on its scenario, as it does the keywords'.

        Raises
        ------
        TypeError
            ``disturbances`` is not a :class:`tfenv.disturbances.Disturbances` or None.
        ValueError
            Its ``decision_interval_s`` is not this environment's (the action delay counts
            this environment's decisions).
        """
        if disturbances is None:
            disturbances = Disturbances(decision_interval_s=self.decision_interval_s)
        if not isinstance(disturbances, Disturbances):
            raise TypeError("disturbances must be a tfenv.disturbances.Disturbances or None, got "
                            f"{type(disturbances).__name__}")
        if not math.isclose(disturbances.decision_interval_s, self.decision_interval_s,
                            rel_tol=1e-9):
            raise ValueError(f"disturbances.decision_interval_s must be this environment's "
                             f"{self.decision_interval_s:g} s, got {disturbances.decision_interval_s!r}")
        if self.realization is not None and not disturbances.active:  # back to the nominal model
            self._use(self.config.setup(self.scenario))
        self.disturbances = disturbances
        self._disturbed = disturbances.active
        self.realization = None
        self._delayed = None
        self._noise = None
        self._done = True  # the episode under way flew the former settings: reset first

    def _realize(self, scenario: Scenario, seed: int) -> None:
        """Fly ``scenario`` in the realization ``seed`` of the disturbances from this reset on
        (re-packed only when the seed or the scenario changed), with a fresh action queue and
        noise generator."""
        realization = self.realization
        if realization is None or realization.seed != seed or scenario is not self.scenario:
            realization = self.disturbances.realize(self.config.flown(scenario), seed)
            self._use(self.config.setup(scenario, realization), nominal=scenario)
            self.realization = realization
        delay = realization.action_delay_steps
        self._delayed = collections.deque([(0.0, 0.0)] * delay) if delay else None
        noise = realization.observation_noise
        self._noise = None if noise is None else (realization.noise_generator(), np.array(
            [noise["x_ft"], noise["altitude_ft"], noise["speed_fps"],
             math.radians(noise["flight_path_deg"])]))

    def _measure(self) -> None:
        """Replace the observation by that of the measured state: the state with the
        observation noise added to x, y, v and gamma (the flight itself is untouched)."""
        rng, sigma = self._noise
        state = self._s.copy()
        state[[S_X, S_Y, S_V, S_GAMMA]] += sigma * rng.standard_normal(4)
        state[S_V] = max(state[S_V], 1.0)  # a measured speed stays positive [ft/s]
        stepper.write_observation(self._args[0], self._args[1], self._ep, state, self._prev,
                                  self._low, self._high, self._obs)

    def _rng_snapshot(self):
        """The RNG and its state, so that a failed :meth:`reset` leaves them as they were."""
        rng = self._np_random
        return rng, self._np_random_seed, None if rng is None else rng.bit_generator.state

    def _rng_restore(self, snapshot) -> None:
        rng, seed, state = snapshot
        self._np_random, self._np_random_seed = rng, seed
        if rng is not None:
            rng.bit_generator.state = state

    def step(self, action):
        if self._done:
            if not getattr(self, "_started", True):  # (pickles of older versions lack it)
                raise RuntimeError("step() called before reset(); call reset() first")
            raise RuntimeError("step() called after the episode ended; call reset() first")
        a_alpha, a_throttle = as_action(action).tolist()  # two floats, as the kernel reads them
        if self._delayed is not None:  # action_delay_steps: fly the action given d steps ago
            if not (math.isfinite(a_alpha) and math.isfinite(a_throttle)):
                raise ValueError(f"action must be finite, got {np.asarray(action).tolist()}")
            self._delayed.append((a_alpha, a_throttle))
            a_alpha, a_throttle = self._delayed.popleft()
        event, reward = self._step(a_alpha, a_throttle, *self._args)
        if event == INVALID_ACTION:
            raise ValueError(f"action must be finite, got {np.asarray(action).tolist()}")
        # the info of stepper.write_info, which the compiled step has just written
        info = dict(zip(INFO_KEYS, self._info_values.tolist()))
        if self._noise is not None:
            self._measure()
        self._elapsed += 1
        truncated = self._limit is not None and self._elapsed >= self._limit
        terminated = event != EVENT_NONE
        if terminated:
            self._done = True
            info["event"] = EVENT_NAMES[event]
            info["terminal_penalty"] = float(self._out[stepper.O_PENALTY])
        if self.render_mode is not None:
            self._history.append((float(self._s[S_X]), float(self._s[S_Y])))
            if self.render_mode == "human":
                self.render()
        return self._obs.copy(), reward, terminated, truncated, info

    # ------------------------------------------------------------------ helpers
    def alpha_limits_deg(self) -> tuple[float, float]:
        """The g-limited alpha interval [deg] at the current state."""
        lo, hi = alpha_limits(self._ac, float(self._s[S_Y]), float(self._s[S_V]))
        return lo * _DEG, hi * _DEG

    def controls_to_action(self, alpha_deg: float, throttle: float) -> np.ndarray:
        """The action that commands alpha [deg] and throttle [-] (inverse of the mapping)."""
        a0, a1 = stepper.controls_to_action(self._ac, math.radians(alpha_deg), float(throttle))
        return np.array([a0, a1], dtype=np.float32)

    def reference_altitude_ft(self, x_ft: float) -> float:
        """F(x) [ft] of the current terrain."""
        return float(terrain_eval(self._ta, float(x_ft))[0]) + self.terrain.clearance_ft

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from tfenv.render import render_frame

        frame, self._figure = render_frame(self, self._figure, human=self.render_mode == "human")
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None
