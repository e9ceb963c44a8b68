"""``MPCPolicy``: model-predictive control on the benchmark's own model, by re-solving the optimum.

A closed-loop planner (issue 21 part 2; the seed's follow-up, its Ref. 13, is nonlinear predictive
control along these optimal trajectories). It starts from the case's optimum (the shipped one,
so its first plan is free) and flies its plan with :class:`baselines.policies.optimal.OptimalPolicy`'s
tracking law; every ``every`` decisions it re-solves the rest of the flight from the state it is
in, by :func:`optimal.solve_from` warm-started from its previous plan, and flies the new plan.
Where the warm start finds no usable plan (infeasible, or disagreeing with its re-simulation:
:data:`ACCEPTED_STATUS`; measured on test-0001 in the first 3,000 ft, where the warm re-solve
stopped after 13 iterations at Mach 1.2 and a cold one converged) it solves the rest cold
(``cold_resolves``); when that raises or fails too it flies
:class:`baselines.policies.classical.ClassicalController` until the next re-solve succeeds
(counted: ``failures``, ``fallback_decisions``). Within ``final_ft`` of Xf it re-solves no more
and flies its last plan to the arrival.

Two things keep the flown arrival inside the environment's tolerance box, where the plan, an
optimum over that box, would arrive on its faces: the plans are solved over a box tightened by
``terminal_margin`` (robust MPC's constraint tightening), and for a final speed lowered by the
brake shortfall of the 0.1 s alpha modulation still ahead on the current plan
(:func:`brake_shortfall_fps`). Without them test-0000 arrived at Mach error 0.0135 (a 1.2 s
terminal penalty, score 0.960) after a 17,000 ft braking arc at full brake.

The state of a re-solve (the keys of :data:`optimal.resolve.STATE_KEYS`):

- x, y, v and gamma come from the observation, decoded by :func:`tfenv.observation.decode`
  (x = progress Xf, y = F(x) + (y - F), v = Mach a0), as OptimalPolicy decodes them;
- t and the cost so far are not observed: the policy counts them itself, t as decisions times
  the decision interval ``dt_s`` and the cost as phi t plus the trapezoid sum of
  (1 - phi) ((y - F) / ell)^2 over the observed deviations (Eq. (16) of Lu & Pierson 1995). Both
  only offset the plan's t and J: J is additive over time, so the optimum of the rest of the
  flight does not depend on them. No ``info`` of the environment is read.

Statistics (:meth:`MPCPolicy.statistics`, of the episode flown last): re-solves, failures, plans
that did not converge (kept: their constraints hold), fallback decisions, the wall and CPU time
of each re-solve (median, 95th percentile, maximum; a re-solve's time includes building its
tracker) and the real-time factor, the solve time per decision over the decision interval (below
1: the planner keeps up with the flight on this machine). docs/baselines.md, "Model-predictive
control", has the measured score and solve times.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from baselines.policies.classical import ClassicalController
from baselines.policies.optimal import BRAKE_SHORTFALL, NEW_EPISODE_BACK_FT, OptimalPolicy
from optimal import resolve
from optimal.result import STATUS_NOT_CONVERGED, STATUS_OPTIMAL
from tfenv.cost import CostModel
from tfenv.observation import decode
from tfenv.scenarios import Scenario, get_scenario

__all__ = ["MPCPolicy", "DEFAULT_EVERY", "SOLVE_OPTIONS", "DEFAULT_FINAL_FT", "ACCEPTED_STATUS",
           "STATISTICS", "tightened_cost_model"]

#: Decisions between two re-solves (default ``every``; 2 s at the 0.1 s decision interval)
#: [-]: docs/baselines.md, "Model-predictive control", measures the choice.
DEFAULT_EVERY = 20
#: :func:`optimal.solve_from` options of a re-solve: no re-simulation check, no departure-zone
#: nodes, a 400 ft NLP step and 100 ft output grid, SLSQP's ftol 1e-6 (the plan is flown for
#: ``every`` decisions only and re-solved after; docs/baselines.md has the measured costs).
SOLVE_OPTIONS = {"verify": False, "departure_nodes": 0, "step_ft": 400.0, "output_step_ft": 100.0,
                 "ftol": 1e-6}
#: Distance before Xf after which the policy re-solves no more [ft]: the last plan flies the
#: arrival (the remaining problem must be at least :data:`optimal.resolve.MIN_REMAINING_FT`).
DEFAULT_FINAL_FT = 3000.0
#: Plans flown: ``status`` optimal or not converged (its constraints hold); an infeasible plan or
#: one its re-simulation disagrees with is a failure.
ACCEPTED_STATUS = (STATUS_OPTIMAL, STATUS_NOT_CONVERGED)
#: The keys of :meth:`MPCPolicy.statistics`.
STATISTICS = ("every", "decisions", "resolves", "cold_resolves", "failures", "not_converged",
              "fallback_decisions", "solve_s_median", "solve_s_p95", "solve_s_max", "solve_cpu_s_median",
              "solve_cpu_s_p95", "solve_cpu_s_max", "real_time_factor", "real_time_factor_cpu",
              "last_error")
#: Share of each terminal tolerance the plans keep inside the environment's box (default
#: ``terminal_margin``): the re-solves price the arrival with the tolerances times
#: ``1 - terminal_margin``, so that the plan arrives that far inside and a tracking error of the
#: last seconds (no re-solve within ``final_ft``) stays free of penalty [-].
DEFAULT_TERMINAL_MARGIN = 0.5
_TOLERANCES = ("terminal_tolerance_mach", "terminal_tolerance_gamma_deg",
               "terminal_tolerance_altitude_ft")


class _PlanTracker(OptimalPolicy):
    """OptimalPolicy's tracking law on a plan, with the plan's own speed as v_ref.

    OptimalPolicy biases a relaxed solution's v_ref towards the box's centre and by the brake
    shortfall of the 0.1 s modulation, ramped in before the first braking arc; a plan that starts
    on a braking arc would get the whole bias at once (a step in v_ref that the saturated brake
    cannot follow: test-0000 arrived at Mach error 0.0135, outside the box). The re-solves
    correct the speed instead, and the plans arrive inside the box by themselves
    (:data:`DEFAULT_TERMINAL_MARGIN`).
    """

    def _reference_speed(self, cost, margin):
        """v_ref(x) = the plan's v(x): no bias."""


def brake_shortfall_fps(plan, x_ft: float) -> float:
    """The speed [ft/s] the 0.1 s alpha modulation will not brake on ``plan`` after ``x_ft``:
    :data:`baselines.policies.optimal.BRAKE_SHORTFALL` of the plan's speed drop on its braking
    arcs (brake share > 0) after ``x_ft``."""
    arrays = plan.arrays
    x = np.asarray(arrays["x_ft"], dtype=float)
    v = np.asarray(arrays["speed_fps"], dtype=float)
    brake = arrays.get("brake")
    if brake is None:
        return 0.0
    braking = (np.asarray(brake, dtype=float)[1:] > 0.0) & (x[1:] > x_ft)
    return BRAKE_SHORTFALL * float(np.sum(np.maximum(-np.diff(v), 0.0)[braking]))


def tightened_cost_model(cost_model: CostModel, margin: float) -> CostModel:
    """The cost model whose terminal tolerances are ``1 - margin`` of ``cost_model``'s: the
    plans of MPC and the DAgger expert of ``expert_terminal_margin`` aim that far inside the box."""
    return dataclasses.replace(cost_model, **{name: (1.0 - margin) * getattr(cost_model, name)
                                              for name in _TOLERANCES})


def _check_setting(name: str, value, low: float, integer: bool = False):
    """``value`` as a number >= ``low`` (an int where ``integer``), or a ValueError naming it."""
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be {kind} >= {low:g}, got {value!r}")
    if integer and int(value) != value:
        raise ValueError(f"{name} must be {kind} >= {low:g}, got {value!r}")
    if not (math.isfinite(value) and value >= low):
        raise ValueError(f"{name} must be {kind} >= {low:g}, got {value!r}")
    return int(value) if integer else float(value)


class MPCPolicy:
    """Re-solve the optimum from the current state every ``every`` decisions and track the plan.

    Parameters
    ----------
    solution : OptimalResult
        The case's optimum: the first plan (the shipped optimum where there is one).
    scenario : Scenario, optional
        The scenario flown (terrain, start, terminal conditions, aircraft); default
        ``get_scenario(solution.scenario)``.
    every : int
        Decisions between re-solves, >= 1 (default :data:`DEFAULT_EVERY`).
    dt_s : float
        The environment's decision interval [s], > 0 (default 0.1, TerrainFollow-v0's).
    cost_model : tfenv.cost.CostModel, optional
        The environment's cost model; default ``CostModel(phi=solution.phi,
        length_scale_ft=solution.length_scale_ft)``.
    solve_options : dict, optional
        :func:`optimal.solve_from` options of the re-solves; default :data:`SOLVE_OPTIONS`.
    final_ft : float
        No re-solve within this distance of Xf [ft], >= :data:`optimal.resolve.MIN_REMAINING_FT`
        (default :data:`DEFAULT_FINAL_FT`).
    terminal_margin : float
        Share of each terminal tolerance the re-solved plans keep inside the box, in [0, 1)
        (default :data:`DEFAULT_TERMINAL_MARGIN`).
    tracker_options : dict, optional
        Keyword arguments of :class:`OptimalPolicy` for every plan (``bandwidth_rad_s`` ...).

    Raises
    ------
    ValueError
        A setting outside its range (the message names it and the range).
    """

    def __init__(self, solution, scenario: Scenario | None = None, every: int = DEFAULT_EVERY,
                 dt_s: float = 0.1, cost_model: CostModel | None = None,
                 solve_options: dict | None = None, final_ft: float = DEFAULT_FINAL_FT,
                 terminal_margin: float = DEFAULT_TERMINAL_MARGIN,
                 tracker_options: dict | None = None):
        self.every = _check_setting("every", every, 1, integer=True)
        self.dt = _check_setting("dt_s", dt_s, 0.0)
        if self.dt <= 0.0:
            raise ValueError(f"dt_s must be a number > 0 s, got {dt_s!r}")
        self.final_ft = _check_setting("final_ft", final_ft, resolve.MIN_REMAINING_FT)
        self.terminal_margin = _check_setting("terminal_margin", terminal_margin, 0.0)
        if self.terminal_margin >= 1.0:
            raise ValueError(f"terminal_margin must be in [0, 1), got {terminal_margin!r}")
        if cost_model is None:
            cost_model = CostModel(phi=solution.phi, length_scale_ft=solution.length_scale_ft)
        if not isinstance(cost_model, CostModel):
            raise ValueError(f"cost_model must be a tfenv.cost.CostModel, got {type(cost_model).__name__}")
        for name, value in (("solve_options", solve_options), ("tracker_options", tracker_options)):
            if value is not None and not isinstance(value, dict):
                raise ValueError(f"{name} must be a dict of keyword arguments, got {value!r}")
        self.cost_model = cost_model
        self.plan_cost_model = tightened_cost_model(cost_model, self.terminal_margin)
        self.solve_options = dict(SOLVE_OPTIONS if solve_options is None else solve_options)
        self.tracker_options = dict(tracker_options or {})
        self.solution = solution
        self.scenario = scenario if scenario is not None else get_scenario(solution.scenario)
        self.xf = self.scenario.final_downrange_ft
        self.fallback = ClassicalController(aircraft=self.scenario.aircraft,
                                            final_speed_fps=self.scenario.final_speed_fps)
        # the first plan, the optimum, is flown as OptimalPolicy flies it (raises on a bad option)
        self._first = OptimalPolicy(solution, scenario=self.scenario, dt_s=self.dt,
                                    cost_model=cost_model, **self.tracker_options)
        self.reset()

    # ------------------------------------------------------------------ episode state
    def reset(self):
        """Back to the first plan, statistics cleared (called by itself on a new episode)."""
        self._first.reset()
        self._first._alpha = 0.0
        self.plan, self.tracker = self.solution, self._first
        self._fallback = False
        self._last_x = -math.inf
        self._decisions = 0
        self._time_s = self._cost = 0.0
        self._last_deviation: float | None = None
        self._resolves = self._failures = self._not_converged = self._fallback_decisions = 0
        self._cold = 0
        self._solve_s: list[float] = []
        self._solve_cpu_s: list[float] = []
        self._last_error: str | None = None

    def _tracker(self, plan) -> OptimalPolicy:
        return _PlanTracker(plan, scenario=self.scenario, dt_s=self.dt, cost_model=self.cost_model,
                             **self.tracker_options)

    def _count(self, deviation_ft: float) -> None:
        """t and J so far at this decision: the previous decision's plus one interval."""
        if self._last_deviation is not None:
            cm = self.cost_model
            square = 0.5 * ((self._last_deviation / cm.length_scale_ft) ** 2
                            + (deviation_ft / cm.length_scale_ft) ** 2)
            self._cost += self.dt * (cm.phi + (1.0 - cm.phi) * square)
            self._time_s += self.dt
        self._last_deviation = deviation_ft

    # ------------------------------------------------------------------ re-solve
    def _resolve(self, state: dict) -> None:
        """Re-solve from ``state``, warm from the plan; a new plan and tracker, or the fallback."""
        wall, cpu = time.perf_counter(), time.process_time()
        self._resolves += 1
        scenario = self._plan_scenario(state["x_ft"])
        try:
            try:
                plan = self._solve(state, scenario, self.plan)
            except Exception:  # the warm start found no plan: a cold solve of the rest
                self._cold += 1
                plan = self._solve(state, scenario, None)
            tracker = self._tracker(plan)
        except Exception as exc:  # a failed solve never ends the flight: the fallback flies it
            self._failures += 1
            self._last_error = f"x = {state['x_ft']:,.0f} ft: {type(exc).__name__}: {exc}"[:300]
            self._fallback = True
        else:
            self._not_converged += int(plan.status) == STATUS_NOT_CONVERGED
            old = self.tracker
            tracker._alpha = old._alpha  # the Newton start and the modulators carry on
            tracker._acc_brake, tracker._acc_high, tracker._last_x = \
                old._acc_brake, old._acc_high, old._last_x
            self.plan, self.tracker, self._fallback = plan, tracker, False
        self._solve_s.append(time.perf_counter() - wall)
        self._solve_cpu_s.append(time.process_time() - cpu)

    def _solve(self, state: dict, scenario: Scenario, initial):
        """One :func:`optimal.solve_from` (``initial`` None: cold); a plan not flown raises."""
        plan = resolve.solve_from(state, scenario, self.plan_cost_model, initial=initial,
                                  **self.solve_options)
        if int(plan.status) not in ACCEPTED_STATUS:
            raise RuntimeError(f"status {plan.status}: {plan.message}")
        return plan

    def _plan_scenario(self, x_ft: float) -> Scenario:
        """The scenario a re-solve from ``x_ft`` plans for: its final speed lowered by the
        brake shortfall of the rest of the current plan (:func:`brake_shortfall_fps`)."""
        shortfall = brake_shortfall_fps(self.plan, x_ft)
        if shortfall <= 0.0:
            return self.scenario
        return dataclasses.replace(self.scenario,
                                   final_speed_fps=self.scenario.final_speed_fps - shortfall)

    def _decide(self, row: np.ndarray) -> np.ndarray:
        """The action of one observation (the episode's bookkeeping, a re-solve when due)."""
        x, y, v, gamma = self.tracker.state_from_observation(row)
        if x < self._last_x - NEW_EPISODE_BACK_FT:
            self.reset()
        self._last_x = x
        self._count(decode(row).deviation_ft)
        due = self._decisions > 0 and self._decisions % self.every == 0
        if due and x <= self.xf - self.final_ft:
            self._resolve({"x_ft": x, "altitude_ft": y, "speed_fps": v,
                           "flight_path_deg": math.degrees(gamma), "time_s": self._time_s,
                           "cost": self._cost})
        self._decisions += 1
        if self._fallback:
            self._fallback_decisions += 1
            return self.fallback.act(row)
        return self.tracker.predict(row)[0]

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's signature: (action, state). One observation, or a batch of one row (an
        MPCPolicy flies one episode at a time: one policy per row of a batched flight)."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim == 2 and obs.shape[0] != 1:
            raise ValueError(f"an MPCPolicy flies one episode at a time: give one observation "
                             f"(or a batch of one), got a batch of {obs.shape[0]}")
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        action = self._decide(obs.reshape(-1))
        return (action if obs.ndim == 1 else action[None]), state

    # ------------------------------------------------------------------ statistics
    def statistics(self) -> dict:
        """The episode's statistics (:data:`STATISTICS`; times [s], None without a re-solve)."""
        def pick(values, q):
            return float(np.percentile(values, q)) if values else None

        flown_s = self._decisions * self.dt
        return {
            "every": self.every, "decisions": self._decisions, "resolves": self._resolves,
            "cold_resolves": self._cold, "failures": self._failures,
            "not_converged": self._not_converged,
            "fallback_decisions": self._fallback_decisions,
            "solve_s_median": pick(self._solve_s, 50), "solve_s_p95": pick(self._solve_s, 95),
            "solve_s_max": pick(self._solve_s, 100),
            "solve_cpu_s_median": pick(self._solve_cpu_s, 50),
            "solve_cpu_s_p95": pick(self._solve_cpu_s, 95),
            "solve_cpu_s_max": pick(self._solve_cpu_s, 100),
            "real_time_factor": sum(self._solve_s) / flown_s if flown_s else None,
            "real_time_factor_cpu": sum(self._solve_cpu_s) / flown_s if flown_s else None,
            "last_error": self._last_error,
        }
