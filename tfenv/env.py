"""``TerrainFollowEnv``: the Gymnasium environment of the terrain-following problem."""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tfenv import stepper
from tfenv.aircraft import Aircraft, AircraftArrays, alpha_limits
from tfenv.cost import CostModel
from tfenv.dynamics import EVENT_NAMES, EVENT_NONE, S_V, S_X, S_Y
from tfenv.observation import observation_bounds, observation_names
from tfenv.scenarios import PAPER_CASES, Scenario, get_scenario, paper_aircraft
from tfenv.terrain import Terrain, TerrainArrays, TerrainGenerator, terrain_eval

__all__ = ["TerrainFollowEnv", "EpisodeSettings", "EpisodeSetup", "RESET_OPTIONS", "as_action", "default_max_episode_steps",
           "decision_repeat", "DT_RANGE_S", "SUBSTEPS_MAX", "DECISION_INTERVAL_MAX_S",
           "STEP_LIMIT_MARGIN"]

_DEG = 180.0 / math.pi
#: Height of the default ceiling above the terrain's highest ground [ft].
DEFAULT_CEILING_MARGIN_FT = 5000.0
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

#: Allowed physics step dt [s]: RK4 on these equations stays accurate up to ~0.5 s with one
#: sub-step (docs/performance.md); beyond 1 s a step spans too much terrain to be meaningful.
DT_RANGE_S = (1e-3, 1.0)
#: Most RK4 sub-steps per physics step (more only costs time: 1 s in 1,000 sub-steps is 1 ms).
SUBSTEPS_MAX = 1000
#: Longest agent decision interval [s].
DECISION_INTERVAL_MAX_S = 10.0
#: Factor on the time to fly Xf at the stall speed in the default step limit.
STEP_LIMIT_MARGIN = 1.5
_MULTIPLE_TOLERANCE = 1e-9


def decision_repeat(decision_interval_s, dt: float) -> int:
    """k = decision_interval_s / dt, the physics steps per agent decision, checked.

    ``decision_interval_s`` None means dt (k = 1). Otherwise it must be in
    [dt, DECISION_INTERVAL_MAX_S] s and an integer multiple of dt to within 1e-9 relative.
    """
    if decision_interval_s is None:
        return 1
    try:
        value = float(decision_interval_s)
    except (TypeError, ValueError):
        raise ValueError(f"decision_interval_s must be a number of seconds or None, "
                         f"got {decision_interval_s!r}") from None
    if not (math.isfinite(value) and dt * (1 - _MULTIPLE_TOLERANCE) <= value <= DECISION_INTERVAL_MAX_S):
        raise ValueError(f"decision_interval_s must be in [dt = {dt:g}, {DECISION_INTERVAL_MAX_S:g}] s, "
                         f"got {decision_interval_s!r}")
    k = round(value / dt)
    if abs(k * dt - value) > _MULTIPLE_TOLERANCE * value:
        raise ValueError(f"decision_interval_s must be an integer multiple of dt = {dt:g} s, "
                         f"got {decision_interval_s!r} ({value / dt:.6g} dt)")
    return int(k)


def default_max_episode_steps(final_downrange_ft: float, stall_speed_fps: float,
                              decision_interval_s: float) -> int:
    """The default truncation limit in agent decisions.

    .. math:: N = \\lceil m \\, X_f / (v_{stall} \\, \\Delta t_d) \\rceil

    with the margin m = :data:`STEP_LIMIT_MARGIN` (1.5): one and a half times the time to fly the
    whole terrain at the stall speed, the slowest admissible flight (a slower one stalls), in
    decisions of ``decision_interval_s``. Paper-1 (Xf = 66,520 ft, stall Mach 0.2) at 0.1 s: 4,475.
    """
    return math.ceil(STEP_LIMIT_MARGIN * final_downrange_ft / stall_speed_fps / decision_interval_s)


class EpisodeSetup(NamedTuple):
    """An episode packed for the compiled step :func:`tfenv.stepper.env_step`.

    ``env_step(setup.ac, setup.ta, setup.cp, setup.ep, s, previous_action, action, setup.low,
    setup.high, obs, out)`` flies the episode exactly as :meth:`TerrainFollowEnv.step` does
    (:class:`tfenv.vector.TerrainFollowVectorEnv` does so for every row of its batch). Returned by
    :meth:`TerrainFollowEnv.episode_setup`; the arrays are the caller's own copies.
    """

    scenario: Scenario  # the scenario as flown (the env's ``aircraft`` override applied)
    ac: AircraftArrays  # the aircraft, packed (Aircraft.arrays)
    ta: TerrainArrays  # the terrain, packed (Terrain.arrays)
    cp: np.ndarray  # the cost model, packed (CostModel.arrays)
    ep: np.ndarray  # (N_EPISODE,) episode vector, slots tfenv.stepper.E_*
    low: np.ndarray  # float32 lower bounds of the observation
    high: np.ndarray  # float32 upper bounds of the observation


@dataclasses.dataclass(frozen=True)
class EpisodeSettings:
    """The terrain-independent settings of an episode, checked on construction.

    The keyword arguments of :class:`TerrainFollowEnv` of the same names (see its table), the
    same for every sub-environment of :class:`tfenv.vector.TerrainFollowVectorEnv`.
    :meth:`arrays` packs them into the episode vector of :func:`tfenv.stepper.env_step` (as
    :meth:`Aircraft.arrays` and :meth:`CostModel.arrays` pack theirs); :meth:`episode_arrays`
    adds a scenario's slots. The checks of an episode's start and ceiling, which both
    environments run, are methods here.
    """

    dt: float = 0.1  # physics step [s]
    substeps: int = 1  # RK4 sub-steps per physics step [-]
    decision_interval_s: float | None = None  # the agent's decision interval [s]; None: dt
    step_limit: int | None | str = "auto"  # truncation [agent steps]; None: none; "auto"
    preview_points: int = 8  # preview samples of F [-]
    preview_spacing_ft: float = 500.0  # their spacing [ft]
    max_deviation_ft: float | None = None  # corridor half-width [ft]; None: no corridor
    ceiling_ft: float | None = None  # altitude ceiling [ft]; None: highest ground + 5000 ft
    clearance_ft: float | None = None  # F - G [ft]; None: the terrain's
    stall_mach: float = 0.2  # stall limit [-]
    max_flight_path_deg: float = 60.0  # |gamma| limit [deg]
    #: k = decision_interval_s / dt, the physics steps per agent decision (derived).
    decision_repeat: int = dataclasses.field(init=False, default=1)

    def __post_init__(self):
        dt, substeps, step_limit = self.dt, self.substeps, self.step_limit
        if not (isinstance(dt, (int, float, np.floating, np.integer)) and not isinstance(dt, bool)
                and DT_RANGE_S[0] <= dt <= DT_RANGE_S[1]):
            raise ValueError(f"dt must be in [{DT_RANGE_S[0]:g}, {DT_RANGE_S[1]:g}] s, got {dt!r}")
        if not (isinstance(substeps, (int, float, np.integer, np.floating))
                and not isinstance(substeps, bool) and 1 <= substeps <= SUBSTEPS_MAX
                and int(substeps) == substeps):
            raise ValueError(f"substeps must be an integer in [1, {SUBSTEPS_MAX}], got {substeps!r}")
        repeat = decision_repeat(self.decision_interval_s, float(dt))
        if not ((isinstance(step_limit, str) and step_limit == "auto") or step_limit is None
                or (isinstance(step_limit, (int, np.integer)) and not isinstance(step_limit, bool)
                    and step_limit >= 1)):
            raise ValueError(f"step_limit must be a positive integer, None or 'auto', got {step_limit!r}")
        preview_points, preview_spacing_ft = self.preview_points, self.preview_spacing_ft
        if int(preview_points) != preview_points or preview_points < 0:
            raise ValueError(f"preview_points must be an integer >= 0, got {preview_points!r}")
        if not (math.isfinite(preview_spacing_ft) and preview_spacing_ft > 0):
            raise ValueError(f"preview_spacing_ft must be > 0, got {preview_spacing_ft!r}")
        max_deviation_ft = self.max_deviation_ft
        if max_deviation_ft is not None and not (max_deviation_ft > 0 and math.isfinite(max_deviation_ft)):
            raise ValueError(f"max_deviation_ft must be > 0 or None, got {max_deviation_ft!r}")
        if not (0 < self.stall_mach < 1):
            raise ValueError(f"stall_mach must be in (0, 1), got {self.stall_mach!r}")
        if not (0 < self.max_flight_path_deg < 90):
            raise ValueError(f"max_flight_path_deg must be in (0, 90), got {self.max_flight_path_deg!r}")
        for name, value in (("dt", float(dt)), ("substeps", int(substeps)),
                            ("decision_repeat", repeat), ("preview_points", int(preview_points)),
                            ("preview_spacing_ft", float(preview_spacing_ft)),
                            ("stall_mach", float(self.stall_mach)),
                            ("max_flight_path_deg", float(self.max_flight_path_deg))):
            object.__setattr__(self, name, value)

    def check_clearance_and_ceiling(self) -> None:
        """Reject a clearance or a ceiling that leaves no room to fly between F and the ceiling."""
        clearance_ft, ceiling_ft = self.clearance_ft, self.ceiling_ft
        if clearance_ft is None:
            pass
        elif not (isinstance(clearance_ft, numbers.Real) and math.isfinite(clearance_ft)
                  and clearance_ft >= 0):
            raise ValueError(f"clearance_ft must be a finite number >= 0 [ft] or None, got {clearance_ft!r}")
        elif ceiling_ft is None and clearance_ft >= DEFAULT_CEILING_MARGIN_FT:
            raise ValueError(
                f"clearance_ft must be in [0, {DEFAULT_CEILING_MARGIN_FT:g}) ft (the default ceiling "
                f"lies {DEFAULT_CEILING_MARGIN_FT:g} ft above the highest ground; set ceiling_ft for "
                f"more), got {clearance_ft!r}")
        if ceiling_ft is not None and not (isinstance(ceiling_ft, numbers.Real)
                                           and math.isfinite(ceiling_ft)):
            raise ValueError(f"ceiling_ft must be a finite altitude [ft] or None, got {ceiling_ft!r}")

    @property
    def decision_step_s(self) -> float:
        """The agent's decision interval [s]: ``decision_repeat`` physics steps of ``dt``."""
        return self.decision_repeat * self.dt

    def arrays(self) -> np.ndarray:
        """The episode vector (slots :data:`tfenv.stepper.E_*`) with these settings' slots; the
        scenario's (Xf, terminal conditions, ceiling) are 0 (:meth:`episode_arrays`)."""
        ep = np.zeros(stepper.N_EPISODE)
        ep[stepper.E_DT] = self.dt
        ep[stepper.E_SUBSTEPS] = self.substeps
        ep[stepper.E_REPEAT] = self.decision_repeat
        ep[stepper.E_STALL_MACH] = self.stall_mach
        ep[stepper.E_GAMMA_MAX] = math.radians(self.max_flight_path_deg)
        ep[stepper.E_MAX_DEVIATION] = self.max_deviation_ft or 0.0
        ep[stepper.E_PREVIEW_SPACING] = self.preview_spacing_ft
        return ep

    def episode_arrays(self, scenario: Scenario) -> np.ndarray:
        """:meth:`arrays` with the scenario's slots: Xf, the terminal conditions, the ceiling."""
        ep = self.arrays()
        ep[stepper.E_XF] = scenario.final_downrange_ft
        ep[stepper.E_VF] = scenario.final_speed_fps
        ep[stepper.E_GAMMA_F] = math.radians(scenario.final_flight_path_deg)
        ep[stepper.E_YF] = scenario.final_altitude_ft
        ep[stepper.E_CEILING] = self.ceiling_of(scenario)
        return ep

    def ceiling_of(self, scenario: Scenario) -> float:
        """The altitude ceiling [ft] over the scenario's terrain: ``ceiling_ft``, or the highest
        ground plus 5000 ft."""
        if self.ceiling_ft is None:
            return scenario.terrain.highest_ground_ft + DEFAULT_CEILING_MARGIN_FT
        return float(self.ceiling_ft)

    def episode_step_limit(self, final_downrange_ft: float, speed_of_sound_fps: float) -> int | None:
        """The truncation limit [agent steps] of an episode over ``final_downrange_ft``: the
        ``step_limit`` setting, or for "auto" :func:`default_max_episode_steps`. None: no limit."""
        setting = self.step_limit
        if not isinstance(setting, str):
            return None if setting is None else int(setting)
        return default_max_episode_steps(final_downrange_ft, self.stall_mach * speed_of_sound_fps,
                                         self.decision_step_s)

    def check_reference_below_ceiling(self, scenario: Scenario) -> None:
        """The reference F and the scenario's start must lie below the ceiling."""
        terrain = scenario.terrain
        top = terrain.highest_ground_ft + terrain.clearance_ft
        ceiling = self.ceiling_of(scenario)
        start = scenario.initial_altitude_ft
        if top < ceiling and start < ceiling:
            return
        if self.ceiling_ft is not None:
            raise ValueError(
                f"ceiling_ft must lie above the highest reference altitude F = ground + clearance "
                f"({top:g} ft) and the start ({start:g} ft) of {terrain.name}, got {ceiling:g}")
        raise ValueError(
            f"clearance_ft {terrain.clearance_ft:g} ft puts the reference F ({top:g} ft) or the "
            f"start ({start:g} ft) of {terrain.name} above the default ceiling ({ceiling:g} ft = "
            f"highest ground + {DEFAULT_CEILING_MARGIN_FT:g} ft); lower it or set ceiling_ft")

    def check_start(self, sc: Scenario, terrain: Terrain, options: dict, ceiling_ft: float,
                    mach_max: float):
        """(x0 [ft], y0 [ft], Mach, gamma0 [deg], ground(x0) [ft]) of a reset, checked.

        ``options`` maps :data:`RESET_OPTIONS` to numbers; missing ones take the scenario's
        start, with the altitude at the scenario's height above F carried to x0. ``ceiling_ft``
        is the terrain's altitude ceiling, ``mach_max`` the aircraft's fastest Mach number.
        """
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; known: "
                             + ", ".join(RESET_OPTIONS))
        x_final = terrain.length_ft
        x0 = float(options.get("initial_x_ft", 0.0))
        if not (math.isfinite(x0) and 0.0 <= x0 < x_final):
            raise ValueError(f"initial_x_ft must be in [0, {x_final:g}) ft, got {x0!r}")
        if "initial_altitude_ft" in options:
            y0 = float(options["initial_altitude_ft"])
        elif x0 == 0.0:
            y0 = float(sc.initial_altitude_ft)
        else:  # the scenario's height above F, carried to x0
            y0 = float(terrain.reference(x0)) + sc.initial_altitude_ft - float(terrain.reference(0.0))
        mach0 = float(options.get("initial_mach", sc.initial_mach))
        gamma0 = float(options.get("initial_flight_path_deg", sc.initial_flight_path_deg))
        ground0 = float(terrain.ground(x0))
        if not (math.isfinite(y0) and ground0 <= y0 < ceiling_ft):
            if "initial_altitude_ft" not in options:
                raise ValueError(
                    f"the start altitude {y0:g} ft (scenario {sc.name}, clearance_ft "
                    f"{terrain.clearance_ft:g}) must lie between the ground ({ground0:g} ft) and "
                    f"the ceiling ({ceiling_ft:g} ft); set ceiling_ft, clearance_ft or "
                    "reset(options={'initial_altitude_ft': ...})")
            raise ValueError(
                f"initial_altitude_ft must be between the ground ({ground0:g} ft) and the ceiling "
                f"({ceiling_ft:g} ft), got {y0!r}"
            )
        if not (math.isfinite(mach0) and self.stall_mach < mach0 < mach_max):
            raise ValueError(
                f"initial_mach must be in ({self.stall_mach:g}, {mach_max:g}), got {mach0!r}"
            )
        if not (math.isfinite(gamma0) and abs(gamma0) < self.max_flight_path_deg):
            raise ValueError(f"initial_flight_path_deg must be within +-{self.max_flight_path_deg:g} "
                             f"deg, got {gamma0!r}")
        return x0, y0, mach0, gamma0, ground0


#: The options of :meth:`TerrainFollowEnv.reset` (the vector env's also takes ``reset_mask``).
RESET_OPTIONS = ("initial_x_ft", "initial_altitude_ft", "initial_mach", "initial_flight_path_deg")


class TerrainFollowEnv(gym.Env):
    """Fly a supersonic fighter low over terrain, fast and close to a clearance profile.

    ## Description
    A point-mass aircraft in the vertical plane (Lu & Pierson 1995, Eqs. (1)-(4); SPEC
    section 3) starts at x = 0 and must reach the final downrange Xf with y = F(Xf),
    gamma = 0 and v = vf (Mach 1.0), minimizing the cost of Eq. (16),

    .. math:: J = \\phi t_f + (1-\\phi) \\int_0^{t_f} ((y - F(x)) / \\ell)^2 dt,

    where F = G + clearance is the terrain G plus the set clearance (SPEC sections 4-5). The
    benchmark's yardstick is the exact optimum J* of the same problem (package ``optimal``).

    ## Action Space
    ``Box(-1, 1, (2,), float32)``, mapped linearly and clipped to [-1, 1] first:

    | Num | Action   | Control         | -1      | +1     | Unit |
    |-----|----------|-----------------|---------|--------|------|
    | 0   | alpha    | angle of attack | -10     | 20     | deg  |
    | 1   | throttle | throttle eta    | 0       | 1      | -    |

    A g-limiter then narrows alpha, using the state at the start of the step, so that the load
    factor L/W stays in [-3, +9] g (SPEC section 2); ``info["alpha_deg"]`` is the alpha flown.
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
    | terrain_generator           | TerrainGenerator    | None       | generator of random_terrain; None: default    |
    | render_mode                 | str, None           | None       | "rgb_array" or "human"                        |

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

    def __init__(
        self,
        scenario: str = "paper-1",
        terrain: Terrain | str | os.PathLike | None = None,
        random_terrain: bool = False,
        split: str | None = None,
        clearance_ft: float | None = None,
        phi: float = 0.5,
        length_scale_ft: float = 30.0,
        dt: float = 0.1,
        substeps: int = 1,
        decision_interval_s: float | None = None,
        step_limit: int | None | str = "auto",
        preview_points: int = 8,
        preview_spacing_ft: float = 500.0,
        max_deviation_ft: float | None = None,
        ceiling_ft: float | None = None,
        stall_mach: float = 0.2,
        max_flight_path_deg: float = 60.0,
        terminal_weight: float = 10.0,
        crash_penalty: float = 100.0,
        crash_penalty_per_distance: float = 0.0,
        aircraft: Aircraft | None = None,
        terrain_generator: TerrainGenerator | None = None,
        render_mode: str | None = None,
    ):
        if scenario not in PAPER_CASES:
            raise ValueError(f"unknown scenario {scenario!r}; choose one of {', '.join(PAPER_CASES)}")
        if isinstance(terrain, (str, os.PathLike)):
            terrain = Terrain.from_csv(terrain)
        elif terrain is not None and not isinstance(terrain, Terrain):
            raise ValueError(f"terrain must be a Terrain, a CSV path or None, got {type(terrain).__name__}")
        if not isinstance(random_terrain, (bool, np.bool_)):
            raise ValueError(f"random_terrain must be True or False, got {random_terrain!r}")
        if random_terrain and terrain is not None:
            raise ValueError("give either terrain or random_terrain=True, not both")
        if split is not None and not random_terrain:
            raise ValueError(f"split={split!r} applies only to random_terrain=True; a fixed terrain "
                             "has no split")
        settings = EpisodeSettings(
            dt=dt, substeps=substeps, decision_interval_s=decision_interval_s,
            step_limit=step_limit, preview_points=preview_points,
            preview_spacing_ft=preview_spacing_ft, max_deviation_ft=max_deviation_ft,
            ceiling_ft=ceiling_ft, clearance_ft=clearance_ft, stall_mach=stall_mach,
            max_flight_path_deg=max_flight_path_deg)
        speed_of_sound = (aircraft or paper_aircraft()).speed_of_sound_fps
        self.cost_model = CostModel(
            phi=phi, length_scale_ft=length_scale_ft, terminal_weight=terminal_weight,
            crash_penalty=crash_penalty, crash_penalty_per_distance=crash_penalty_per_distance,
            crash_reference_speed_fps=settings.stall_mach * speed_of_sound,  # the slowest flight
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")

        self.scenario_name = scenario
        self.random_terrain = bool(random_terrain)
        self.terrain_generator = terrain_generator or TerrainGenerator()
        self.split = "train" if split is None else split
        if self.random_terrain:
            self.terrain_generator.split_size(self.split)  # validates the split name
        #: The checked settings (:class:`EpisodeSettings`); the attributes below are theirs.
        self.settings = settings
        self.clearance_ft = clearance_ft
        self.dt = settings.dt
        self.substeps = settings.substeps
        self.decision_repeat = settings.decision_repeat
        #: The agent's decision interval [s]: k = ``decision_repeat`` physics steps of ``dt``.
        self.decision_interval_s = settings.decision_step_s
        self._step_limit_setting = step_limit
        self._elapsed = 0
        self.preview_points = settings.preview_points
        self.preview_spacing_ft = settings.preview_spacing_ft
        self.max_deviation_ft = max_deviation_ft
        self._ceiling_ft = ceiling_ft
        self.stall_mach = settings.stall_mach
        self.max_flight_path_deg = settings.max_flight_path_deg
        self.render_mode = render_mode

        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        low, high = observation_bounds(self.preview_points)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.observation_names = observation_names(self.preview_points)
        self._low, self._high = low, high

        self._cp = self.cost_model.arrays()
        self._ep = settings.arrays()
        self._s, self._prev, self._obs, self._out = stepper.empty_buffers(self.preview_points)
        self._aircraft_override = aircraft
        settings.check_clearance_and_ceiling()
        self._set_scenario(get_scenario(scenario, terrain=terrain, clearance_ft=clearance_ft))
        if not self.random_terrain:
            settings.check_reference_below_ceiling(self.scenario)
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
            ``aircraft`` override, ceiling rule). The environment itself is left unchanged.

        Returns
        -------
        EpisodeSetup
            Fresh copies of the aircraft, terrain, cost and episode arrays and of the
            observation bounds.
        """
        if scenario is None:
            return EpisodeSetup(self.scenario, self._ac, self._ta, self._cp.copy(),
                                self._ep.copy(), self._low.copy(), self._high.copy())
        if self._aircraft_override is not None:
            scenario = scenario.replace(aircraft=self._aircraft_override)
        ep = self.settings.episode_arrays(scenario)
        return EpisodeSetup(scenario, scenario.aircraft.arrays(), scenario.terrain.arrays(),
                            self._cp.copy(), ep, self._low.copy(), self._high.copy())

    def _set_scenario(self, scenario: Scenario) -> None:
        setup = self.episode_setup(scenario)
        self.scenario = setup.scenario
        self.terrain = setup.scenario.terrain
        self.aircraft = setup.scenario.aircraft
        self._ac = setup.ac
        self._ta = setup.ta
        self._ep[:] = setup.ep

    def episode_step_limit(self, final_downrange_ft: float | None = None) -> int | None:
        """The truncation limit [agent steps] of an episode over ``final_downrange_ft`` (None:
        the current terrain's Xf): the ``step_limit`` setting, or for "auto"
        :func:`default_max_episode_steps`. None: no limit."""
        if final_downrange_ft is None:
            final_downrange_ft = float(self._ep[stepper.E_XF])
        return self.settings.episode_step_limit(final_downrange_ft, self.aircraft.speed_of_sound_fps)

    @property
    def ceiling_ft(self) -> float:
        """Altitude ceiling of the current terrain [ft]."""
        return float(self._ep[stepper.E_CEILING])

    #: The options of :meth:`reset` (the vector env's also takes ``reset_mask``).
    RESET_OPTIONS = RESET_OPTIONS

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        rng_before = self._rng_snapshot()
        try:  # everything is checked before anything of the running episode changes
            super().reset(seed=seed)
            scenario, ceiling = self.scenario, self.ceiling_ft
            if self.random_terrain:
                index = int(self.np_random.integers(self.terrain_generator.split_size(self.split)))
                terrain = self.terrain_generator.sample(self.split, index)
                scenario = get_scenario(self.scenario_name, terrain=terrain,
                                        clearance_ft=self.clearance_ft)
                ceiling = self.settings.ceiling_of(scenario)
                self.settings.check_reference_below_ceiling(scenario)
            start = self.settings.check_start(scenario, scenario.terrain, options, ceiling,
                                              self.aircraft.mach_max)
        except BaseException:
            self._rng_restore(rng_before)
            raise
        if scenario is not self.scenario:
            self._set_scenario(scenario)
        x0, y0, mach0, gamma0_deg, ground0 = start
        stepper.reset_episode(self._ac, self._ta, self._ep, self._s, self._prev, self._low,
                              self._high, self._obs, self._out, x0, y0,
                              mach0 * self.aircraft.speed_of_sound_fps, math.radians(gamma0_deg),
                              ground0)
        self._done = False
        self._started = True
        self._elapsed = 0
        self._limit = self.episode_step_limit()
        if self.render_mode is not None:
            self._history = [(x0, y0)]
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), self._info()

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
        action = as_action(action)
        event = stepper.env_step(self._ac, self._ta, self._cp, self._ep, self._s, self._prev,
                                 action, self._low, self._high, self._obs, self._out)
        if event == stepper.INVALID_ACTION:
            raise ValueError(f"action must be finite, got {np.asarray(action).tolist()}")
        info = self._info()
        terminated = event != EVENT_NONE
        self._elapsed += 1
        truncated = self._limit is not None and self._elapsed >= self._limit
        if terminated:
            self._done = True
            info["event"] = EVENT_NAMES[event]
            info["terminal_penalty"] = float(self._out[stepper.O_PENALTY])
        if self.render_mode is not None:
            self._history.append((float(self._s[S_X]), float(self._s[S_Y])))
            if self.render_mode == "human":
                self.render()
        return self._obs.copy(), float(self._out[stepper.O_REWARD]), terminated, truncated, info

    def _info(self) -> dict[str, float]:
        """The per-step info (:data:`tfenv.stepper.INFO_KEYS`), by :func:`tfenv.stepper.write_info`."""
        table = np.empty((stepper.N_INFO, 1))
        stepper.write_info(self._ac, self.terrain.clearance_ft, self._cp, self._s, self._out,
                           table, 0)
        return dict(zip(stepper.INFO_KEYS, table.ravel().tolist()))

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
