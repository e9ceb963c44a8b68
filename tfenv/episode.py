"""The configuration of a terrain-following episode, shared by the single and the vector env.

:class:`EnvConfig` is the keyword arguments of :class:`tfenv.env.TerrainFollowEnv` (and of
:class:`tfenv.vector.TerrainFollowVectorEnv`), checked once: the terrain-independent step
settings (:class:`EpisodeSettings`), the cost model, the scenario and the terrain source.
:meth:`EnvConfig.setup` packs a scenario for the compiled step (:class:`EpisodeSetup`);
:meth:`EpisodeSettings.check_start` checks a reset's start. Neither environment validates or
packs anything itself.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from tfenv import stepper
from tfenv.aircraft import Aircraft, AircraftArrays
from tfenv.cost import CostModel
from tfenv.disturbances import Disturbances, Realization
from tfenv.generator import TerrainGenerator
from tfenv.mixture import TerrainMixture, generator_of
from tfenv.observation import observation_bounds
from tfenv.scenarios import PAPER_CASES, Scenario, get_scenario, paper_aircraft
from tfenv.terrain import Terrain, TerrainArrays

__all__ = ["EnvConfig", "EpisodeSettings", "EpisodeSetup", "RESET_OPTIONS", "default_max_episode_steps",
           "decision_repeat", "check_setting_types", "reset_options", "DT_RANGE_S",
           "SUBSTEPS_MAX", "DECISION_INTERVAL_MAX_S", "PREVIEW_POINTS_MAX", "STEP_LIMIT_MAX",
           "STEP_LIMIT_MARGIN", "DEFAULT_CEILING_MARGIN_FT"]

#: Height of the default ceiling above the terrain's highest ground [ft].
DEFAULT_CEILING_MARGIN_FT = 5000.0
#: Allowed physics step dt [s]: RK4 on these equations stays accurate up to ~0.5 s with one
#: sub-step (docs/performance.md); beyond 1 s a step spans too much terrain to be meaningful.
DT_RANGE_S = (1e-3, 1.0)
#: Most RK4 sub-steps per physics step (more only costs time: 1 s in 1,000 sub-steps is 1 ms).
SUBSTEPS_MAX = 1000
#: Longest agent decision interval [s].
DECISION_INTERVAL_MAX_S = 10.0
#: Most preview samples of F (docs/reliability.md, "Settings and their limits"): the
#: observation is allocated per environment and evaluated every step (a spline evaluation and an
#: asinh a sample); at the default 500 ft spacing 1,024 samples see 512,000 ft ahead, beyond the
#: end of any terrain the generator makes.
PREVIEW_POINTS_MAX = 1024
#: Largest explicit ``step_limit`` [agent steps]: 31 years of steps at 1 M steps/s, far inside
#: the int64 counters of the vector environment.
STEP_LIMIT_MAX = 10**15
#: Factor on the time to fly Xf at the stall speed in the default step limit.
STEP_LIMIT_MARGIN = 1.5
_MULTIPLE_TOLERANCE = 1e-9


def is_number(value) -> bool:
    """Whether ``value`` is a real number: an int, a float or a numpy scalar of one (not a bool,
    not a string)."""
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def is_whole_number(value) -> bool:
    """Whether ``value`` is a whole number: an int, a numpy integer or an integral float (8.0)."""
    return is_number(value) and math.isfinite(value) and int(value) == value


def _is_step_limit(value) -> bool:
    return (isinstance(value, str) and value == "auto") or (
        isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)))


#: What each keyword argument of :class:`EnvConfig` must be (a kind of :data:`_KIND_TESTS`) and
#: whether it may be None; :func:`check_setting_types` checks them (their ranges are checked
#: where they are used).
SETTING_KINDS: dict[str, tuple[str, bool]] = {
    "scenario": ("a string", False),
    "terrain": ("a Terrain or a CSV path", True),
    "random_terrain": ("True or False", False),
    "split": ("a string", True),
    "clearance_ft": ("a number [ft]", True),
    "phi": ("a number", False),
    "length_scale_ft": ("a number [ft]", False),
    "dt": ("a number [s]", False),
    "substeps": ("a whole number", False),
    "decision_interval_s": ("a number [s]", True),
    "step_limit": ("an integer or 'auto'", True),
    "preview_points": ("a whole number", False),
    "preview_spacing_ft": ("a number [ft]", False),
    "max_deviation_ft": ("a number [ft]", True),
    "ceiling_ft": ("a number [ft]", True),
    "stall_mach": ("a number", False),
    "max_flight_path_deg": ("a number [deg]", False),
    "terminal_weight": ("a number", False),
    "crash_penalty": ("a number [s]", False),
    "crash_penalty_per_distance": ("a number [s]", False),
    "aircraft": ("an Aircraft", True),
    "terrain_generator": ("a TerrainGenerator, a TerrainMixture or a difficulty name", True),
    "gusts": ("a string", True),
    "model_mismatch": ("a number or a dict", True),
    "observation_noise": ("a dict", True),
    "action_delay_steps": ("a whole number", False),
    "disturbance_seed": ("an integer", True),
}

_KIND_TESTS = {
    "a string": lambda v: isinstance(v, str),
    "a Terrain or a CSV path": lambda v: isinstance(v, (Terrain, str, os.PathLike)),
    "True or False": lambda v: isinstance(v, (bool, np.bool_)),
    "a number": is_number,
    "a whole number": is_number,  # whole and in range: check_count, with the range
    "an integer or 'auto'": _is_step_limit,
    "an Aircraft": lambda v: isinstance(v, Aircraft),
    "a TerrainGenerator, a TerrainMixture or a difficulty name":
        lambda v: isinstance(v, (TerrainGenerator, TerrainMixture, str)),
    "a number or a dict": lambda v: is_number(v) or isinstance(v, Mapping),
    "a dict": lambda v: isinstance(v, Mapping),
    "an integer": lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)),
}


def check_setting_types(values) -> None:
    """Check the type of every keyword argument of :class:`EnvConfig` in the mapping ``values``.

    Parameters
    ----------
    values : Mapping
        Setting names to values; names not in :data:`SETTING_KINDS` are left alone.

    Raises
    ------
    ValueError
        A value of the wrong type (a string for a number, a bool for a count, ...), naming
        the setting, the kind it must be and the value given.
    """
    for name, value in values.items():
        if name not in SETTING_KINDS or value is None and SETTING_KINDS[name][1]:
            continue
        kind, optional = SETTING_KINDS[name]
        if not _KIND_TESTS[kind.split(" [")[0]](value):
            raise ValueError(f"{name} must be {kind}{' or None' if optional else ''}, "
                             f"got {type(value).__name__} {value!r}")


def check_count(name: str, value, lowest: int, highest: int) -> int:
    """``value`` as an int, or a ValueError naming ``name`` unless it is a whole number in
    [lowest, highest]."""
    if not (is_whole_number(value) and lowest <= value <= highest):
        raise ValueError(f"{name} must be a whole number in [{lowest}, {highest:,}], "
                         f"got {type(value).__name__} {value!r}")
    return int(value)


def decision_repeat(decision_interval_s, dt: float) -> int:
    """k = decision_interval_s / dt, the physics steps per agent decision, checked.

    ``decision_interval_s`` None means dt (k = 1). Otherwise it must be a number in
    [dt, DECISION_INTERVAL_MAX_S] s and an integer multiple of dt to within 1e-9 relative, or
    to within the rounding of its own type if that is coarser (a float32 0.3 is 3 dt).
    """
    if decision_interval_s is None:
        return 1
    if not is_number(decision_interval_s):
        raise ValueError(f"decision_interval_s must be a number of seconds or None, "
                         f"got {type(decision_interval_s).__name__} {decision_interval_s!r}")
    value = float(decision_interval_s)
    tolerance = _MULTIPLE_TOLERANCE
    if isinstance(decision_interval_s, np.floating):
        tolerance = max(tolerance, float(np.finfo(decision_interval_s.dtype).eps))
    if not (math.isfinite(value) and dt * (1 - tolerance) <= value <= DECISION_INTERVAL_MAX_S):
        raise ValueError(f"decision_interval_s must be in [dt = {dt:g}, {DECISION_INTERVAL_MAX_S:g}] s, "
                         f"got {decision_interval_s!r}")
    k = round(value / dt)
    if abs(k * dt - value) > tolerance * value:
        digits = round(-math.log10(tolerance))  # the ratio to the precision of the check
        raise ValueError(f"decision_interval_s must be an integer multiple of dt = {dt:g} s, "
                         f"got {decision_interval_s!r} ({value / dt:.{digits}g} dt)")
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
    setup.high, obs, out)`` flies the episode exactly as :meth:`tfenv.env.TerrainFollowEnv.step`
    does (:class:`tfenv.vector.TerrainFollowVectorEnv` does so for every row of its batch).
    Returned by :meth:`EnvConfig.setup` and :meth:`tfenv.env.TerrainFollowEnv.episode_setup`; the
    arrays are the caller's own copies.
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

    The keyword arguments of :class:`tfenv.env.TerrainFollowEnv` of the same names (see its table), the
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
        check_setting_types({f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init})
        dt, step_limit = self.dt, self.step_limit
        if not DT_RANGE_S[0] <= dt <= DT_RANGE_S[1]:
            raise ValueError(f"dt must be in [{DT_RANGE_S[0]:g}, {DT_RANGE_S[1]:g}] s, got {dt!r}")
        substeps = check_count("substeps", self.substeps, 1, SUBSTEPS_MAX)
        repeat = decision_repeat(self.decision_interval_s, float(dt))
        if not (isinstance(step_limit, str) or step_limit is None):
            check_count("step_limit", step_limit, 1, STEP_LIMIT_MAX)
        preview_points = check_count("preview_points", self.preview_points, 0, PREVIEW_POINTS_MAX)
        preview_spacing_ft = self.preview_spacing_ft
        if not (math.isfinite(preview_spacing_ft) and preview_spacing_ft > 0):
            raise ValueError(f"preview_spacing_ft must be > 0, got {preview_spacing_ft!r}")
        max_deviation_ft = self.max_deviation_ft
        if max_deviation_ft is not None and not (max_deviation_ft > 0 and math.isfinite(max_deviation_ft)):
            raise ValueError(f"max_deviation_ft must be > 0 or None, got {max_deviation_ft!r}")
        if not (0 < self.stall_mach < 1):
            raise ValueError(f"stall_mach must be in (0, 1), got {self.stall_mach!r}")
        if not (0 < self.max_flight_path_deg < 90):
            raise ValueError(f"max_flight_path_deg must be in (0, 90), got {self.max_flight_path_deg!r}")
        for name, value in (("dt", float(dt)), ("substeps", substeps),
                            ("decision_repeat", repeat), ("preview_points", preview_points),
                            ("preview_spacing_ft", float(preview_spacing_ft)),
                            ("stall_mach", float(self.stall_mach)),
                            ("max_flight_path_deg", float(self.max_flight_path_deg))):
            object.__setattr__(self, name, value)

    def check_clearance_and_ceiling(self) -> None:
        """Reject a clearance or a ceiling that leaves no room to fly between F and the ceiling."""
        clearance_ft, ceiling_ft = self.clearance_ft, self.ceiling_ft
        if clearance_ft is None:
            pass
        elif not (math.isfinite(clearance_ft) and clearance_ft >= 0):
            raise ValueError(f"clearance_ft must be a finite number >= 0 [ft] or None, got {clearance_ft!r}")
        elif ceiling_ft is None and clearance_ft >= DEFAULT_CEILING_MARGIN_FT:
            raise ValueError(
                f"clearance_ft must be in [0, {DEFAULT_CEILING_MARGIN_FT:g}) ft (the default ceiling "
                f"lies {DEFAULT_CEILING_MARGIN_FT:g} ft above the highest ground; set ceiling_ft for "
                f"more), got {clearance_ft!r}")
        if ceiling_ft is not None and not math.isfinite(ceiling_ft):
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
        unknown = sorted(set(options) - set(RESET_OPTIONS), key=str)
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; known: "
                             + ", ".join(RESET_OPTIONS))
        for name, value in options.items():
            if not is_number(value):
                raise ValueError(f"reset option {name} must be a number, "
                                 f"got {type(value).__name__} {value!r}")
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


#: The options of :meth:`tfenv.env.TerrainFollowEnv.reset` (the vector env's also takes ``reset_mask``).
RESET_OPTIONS = ("initial_x_ft", "initial_altitude_ft", "initial_mach", "initial_flight_path_deg")


def reset_options(options) -> dict:
    """A copy of the ``options`` of a reset (None: none), or a ValueError unless it is a
    mapping; its entries are checked by :meth:`EpisodeSettings.check_start`."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict (or None), "
                         f"got {type(options).__name__} {options!r}")
    return dict(options)



#: The keyword arguments of :class:`EnvConfig` that :class:`EpisodeSettings` takes.
_SETTINGS_FIELDS = tuple(f.name for f in dataclasses.fields(EpisodeSettings) if f.init)


@dataclasses.dataclass(frozen=True, eq=False)
class EnvConfig:
    """The keyword arguments of :class:`tfenv.env.TerrainFollowEnv`, checked (its table).

    The one place their defaults and checks live: the single environment is built from one,
    and :class:`tfenv.vector.TerrainFollowVectorEnv` from one for all its rows. A CSV path given
    as ``terrain`` is read on construction. Derived on construction: ``settings`` (the
    :class:`EpisodeSettings`), ``cost_model`` and ``base_scenario`` (the scenario flown before
    any random draw, the ``aircraft`` override applied).

    Raises
    ------
    ValueError
        Any argument out of its documented range (the message names it).
    """

    scenario: str = "paper-1"
    terrain: Terrain | str | os.PathLike | None = None
    random_terrain: bool = False
    split: str | None = None
    clearance_ft: float | None = None
    phi: float = 0.5
    length_scale_ft: float = 30.0
    dt: float = 0.1
    substeps: int = 1
    decision_interval_s: float | None = None
    step_limit: int | None | str = "auto"
    preview_points: int = 8
    preview_spacing_ft: float = 500.0
    max_deviation_ft: float | None = None
    ceiling_ft: float | None = None
    stall_mach: float = 0.2
    max_flight_path_deg: float = 60.0
    terminal_weight: float = 10.0
    crash_penalty: float = 100.0
    crash_penalty_per_distance: float = 0.0
    aircraft: Aircraft | None = None
    terrain_generator: TerrainGenerator | TerrainMixture | str | None = None
    gusts: str | None = None
    model_mismatch: float | Mapping | None = None
    observation_noise: Mapping | None = None
    action_delay_steps: int = 0
    disturbance_seed: int | None = None
    settings: EpisodeSettings = dataclasses.field(init=False)
    cost_model: CostModel = dataclasses.field(init=False)
    base_scenario: Scenario = dataclasses.field(init=False)
    disturbances: Disturbances = dataclasses.field(init=False)

    def __post_init__(self):
        check_setting_types({name: getattr(self, name) for name in self.argument_names()})
        if self.scenario not in PAPER_CASES:
            raise ValueError(f"unknown scenario {self.scenario!r}; choose one of {', '.join(PAPER_CASES)}")
        terrain = self.terrain
        if isinstance(terrain, (str, os.PathLike)):
            terrain = Terrain.from_csv(terrain)
        if self.random_terrain and terrain is not None:
            raise ValueError("give either terrain or random_terrain=True, not both")
        if self.split is not None and not self.random_terrain:
            raise ValueError(f"split={self.split!r} applies only to random_terrain=True; a fixed "
                             "terrain has no split")
        settings = EpisodeSettings(**{name: getattr(self, name) for name in _SETTINGS_FIELDS})
        speed_of_sound = (self.aircraft or paper_aircraft()).speed_of_sound_fps
        cost_model = CostModel(
            phi=self.phi, length_scale_ft=self.length_scale_ft, terminal_weight=self.terminal_weight,
            crash_penalty=self.crash_penalty, crash_penalty_per_distance=self.crash_penalty_per_distance,
            crash_reference_speed_fps=settings.stall_mach * speed_of_sound,  # the slowest flight
        )
        # a difficulty name (or names joined by "+": a mixture), e.g. from a YAML file's
        # env_kwargs; an unknown name: its ValueError
        generator = generator_of(self.terrain_generator or TerrainGenerator())
        split = "train" if self.split is None else self.split
        if self.random_terrain:
            generator.split_size(split)  # validates the split name
        settings.check_clearance_and_ceiling()
        disturbances = Disturbances(self.gusts, self.model_mismatch, self.observation_noise,
                                    self.action_delay_steps, self.disturbance_seed,
                                    settings.decision_step_s)
        for name, value in (("terrain", terrain), ("random_terrain", bool(self.random_terrain)),
                            ("split", split), ("terrain_generator", generator),
                            ("settings", settings), ("cost_model", cost_model),
                            ("disturbances", disturbances)):
            object.__setattr__(self, name, value)
        base = self.scenario_of(terrain)
        if not self.random_terrain:
            settings.check_reference_below_ceiling(base)
        object.__setattr__(self, "base_scenario", self.flown(base))

    @classmethod
    def argument_names(cls) -> tuple[str, ...]:
        """The keyword arguments, in order: the fields given on construction."""
        return tuple(f.name for f in dataclasses.fields(cls) if f.init)

    def scenario_of(self, terrain: Terrain | None) -> Scenario:
        """The scenario on ``terrain`` (None: the paper terrain) with the ``clearance_ft``
        setting, as drawn (:meth:`flown` applies the ``aircraft`` override)."""
        return get_scenario(self.scenario, terrain=terrain, clearance_ft=self.clearance_ft)

    def flown(self, scenario: Scenario) -> Scenario:
        """``scenario`` with the ``aircraft`` override, if any."""
        return scenario if self.aircraft is None else scenario.replace(aircraft=self.aircraft)

    @property
    def flown_aircraft(self) -> Aircraft:
        """The aircraft every episode flies: the ``aircraft`` override or the scenario's."""
        return self.base_scenario.aircraft

    def setup(self, scenario: Scenario | None = None,
              realization: Realization | None = None) -> EpisodeSetup:
        """The packed set-up of ``scenario`` (None: :attr:`base_scenario`), flown with these
        settings (dt, sub-steps, limits, cost, observation, ``aircraft`` override, ceiling
        rule) and, if given, in the disturbances' ``realization`` (its gust field and
        mismatched aircraft, :meth:`tfenv.disturbances.Realization.apply`): fresh copies of
        every array."""
        scenario = self.base_scenario if scenario is None else self.flown(scenario)
        if realization is not None:
            scenario = realization.apply(scenario)
        low, high = observation_bounds(self.settings.preview_points)
        return EpisodeSetup(scenario, scenario.model_arrays(), scenario.terrain.arrays(),
                            self.cost_model.arrays(), self.settings.episode_arrays(scenario),
                            low, high)

    def step_limit_of(self, final_downrange_ft: float) -> int | None:
        """The truncation limit [agent steps] of an episode over ``final_downrange_ft``
        (:meth:`EpisodeSettings.episode_step_limit`); None: no limit."""
        return self.settings.episode_step_limit(final_downrange_ft,
                                                self.flown_aircraft.speed_of_sound_fps)
