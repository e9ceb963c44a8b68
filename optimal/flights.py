"""Certified flights: upper bounds on the environment's optimum that anyone can re-fly.

A flight of the environment itself (a sequence of actions at the physics step, flown through
``TerrainFollowEnv.step``, the last action held until the episode ends) costs exactly what the
environment charges: its J + P (the sum of minus the rewards, the number a score divides) is an
upper bound on the optimum of that environment's problem, with no discretization or judge in
between. The yardstick of a terrain is the lower of J* (the inverse-dynamics optimum, accepted
by its re-simulation) and the cost of the terrain's certified flight, where one is shipped, re-flown
in the environment being scored (:func:`certified_cost`): beyond the flyability bounds the
inverse-dynamics optimum on its node grid can be a local one that a closed-loop planner flies
below (docs/optimal.md, "Certified flights"), and a score above 1 is a defect of the yardstick,
never a result.

The shipped flights (``optimal/data/flights.json``: per terrain id the actions, the priced cost
when shipped and where the flight came from) were found by :func:`refine_actions` (local descent
on the actions, L-BFGS-B on [-1, 1]^(2K) with forward-difference gradients that re-fly only the
steps after the moved action) from the best flight flown on that terrain. Because a bound is
re-flown where it is used, a changed model, cost or terrain can only weaken it (the lower of the
two is taken), never make it wrong; ``tests/test_flights.py`` re-flies every shipped flight and
checks the recorded cost.
``python benchmarks/refine_flight.py --terrains ... --out optimal/data/flights.json`` finds
and adds them.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
from pathlib import Path

import numpy as np

from optimal.result import _atomic_write
from tfenv import stepper
from tfenv._jit import njit

__all__ = ["FLIGHTS_PATH", "SOURCE", "CertifiedFlight", "Flown", "fly_actions", "refine_actions",
           "load_flights", "shipped_flights", "write_flights", "certified_cost"]

#: The shipped certified flights (read-only package data).
FLIGHTS_PATH = Path(__file__).resolve().parent / "data" / "flights.json"
#: Version of the file's layout.
FLIGHTS_FORMAT = 1
#: The ``optimum_source`` of a score whose yardstick is a certified flight.
SOURCE = "certified flight"
#: Step of the actions [s]: the environment's physics step (a decision per step).
ACTION_STEP_S = 0.1


@dataclasses.dataclass(frozen=True)
class Flown:
    """A flight of the actions: ``cost`` J + P [s] (None if it did not arrive), ``event``, ``steps``."""

    cost: float | None
    event: str
    steps: int


@dataclasses.dataclass(frozen=True)
class CertifiedFlight:
    """One terrain's certified flight: ``actions`` (K x 2 in [-1, 1], one per ``ACTION_STEP_S``),
    ``priced_cost_s`` (J + P when recorded), ``source`` (how it was found, in words)."""

    terrain: str
    actions: np.ndarray
    priced_cost_s: float
    source: str

    def to_json(self) -> dict:
        return {"actions": [[float(a), float(b)] for a, b in self.actions],
                "priced_cost_s": float(self.priced_cost_s), "source": self.source}


def _check_actions(actions) -> np.ndarray:
    a = np.asarray(actions, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 1:
        raise ValueError(f"actions must be a K x 2 array (alpha, throttle in [-1, 1]), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("actions must be finite; got NaN or infinity at rows "
                         f"{np.flatnonzero(~np.isfinite(a).all(axis=1))[:5].tolist()}")
    if np.any(np.abs(a) > 1.0):
        raise ValueError(f"actions must lie in [-1, 1], got values up to {np.abs(a).max():g}")
    return a


def _step_env(env):
    """``env`` unwrapped, refused unless it decides at every physics step of ACTION_STEP_S."""
    inner = getattr(env, "unwrapped", env)
    dt = float(inner.config.settings.dt)
    step = float(inner.config.settings.decision_step_s)
    if not (math.isclose(dt, ACTION_STEP_S) and math.isclose(step, dt)):
        raise ValueError(f"a certified flight is flown at {ACTION_STEP_S} s physics steps with a "
                         f"decision at each; this environment has dt {dt:g} s, decisions every "
                         f"{step:g} s")
    return inner


def fly_actions(env, actions, max_steps: int | None = None) -> Flown:
    """Fly ``actions`` in ``env`` from ``reset(seed=0)``, the last action held to the end.

    Returns the flight's J + P (None unless it arrived), its ending event and its steps.
    """
    a = _check_actions(actions)
    inner = _step_env(env)
    inner.reset(seed=0)
    limit = max_steps if max_steps is not None else 10 * a.shape[0] + 10_000
    total = 0.0
    for k in range(limit):
        _, reward, terminated, truncated, info = inner.step(a[min(k, a.shape[0] - 1)])
        total -= float(reward)
        if terminated or truncated:
            event = str(info.get("event", "truncated" if truncated else "terminated"))
            return Flown(total if event == "arrived" else None, event, k + 1)
    return Flown(None, "step limit", limit)


@njit
def _fly_from(ac, ta, cp, ep, low, high, obs, out, actions, k0, s, prev, cost, limit, states,
              prevs, costs, keep):
    """Fly ``actions`` from step k0 (state ``s``, previous action ``prev``, cost so far ``cost``)
    until an event or ``limit`` steps, the last action held; with ``keep`` the state before each
    step goes to ``states``/``prevs``/``costs``. Returns (J + P, steps flown)."""
    n = actions.shape[0]
    k = k0
    while k < limit:
        if keep:
            states[k] = s
            prevs[k] = prev
            costs[k] = cost
        event = stepper.env_step(ac, ta, cp, ep, s, prev, actions[min(k, n - 1)], low, high, obs,
                                 out)
        cost -= out[stepper.O_REWARD]
        k += 1
        if event != 0:
            break
    return cost, k


class _Descent:
    """J + P of an action sequence in one environment and its forward-difference gradient,
    through the compiled step (the states before a moved action are kept)."""

    def __init__(self, env, steps: int):
        from tfenv.dynamics import N_STATE

        inner = _step_env(env)
        setup = inner.episode_setup()
        self.args = (tuple(setup.ac), tuple(setup.ta), setup.cp, setup.ep, setup.low, setup.high)
        inner.reset(seed=0)
        self.s0 = inner._s.copy()
        self.obs = np.zeros_like(inner._obs)
        self.out = np.zeros(stepper.N_OUT)
        self.limit = steps + 2000
        self.states = np.zeros((self.limit, N_STATE))
        self.prevs = np.zeros((self.limit, 2))
        self.costs = np.zeros(self.limit)
        self.n = steps

    def _fly(self, actions, k0, s, prev, cost, keep):
        return _fly_from(*self.args, self.obs, self.out, actions, k0, s, prev, cost, self.limit,
                        self.states, self.prevs, self.costs, keep)

    def cost(self, actions, keep=False):
        return self._fly(actions, 0, self.s0.copy(), np.zeros(2), 0.0, keep)

    def value_and_gradient(self, u, h=1e-6):
        actions = u.reshape(self.n, 2).copy()
        base, flown = self.cost(actions, keep=True)
        grad = np.zeros_like(actions)
        for k in range(min(self.n, flown)):
            for j in range(2):
                old = actions[k, j]
                step = h if old + h <= 1.0 else -h
                actions[k, j] = old + step
                value, _ = self._fly(actions, k, self.states[k].copy(), self.prevs[k].copy(),
                                     self.costs[k], False)
                grad[k, j] = (value - base) / step
                actions[k, j] = old
        return base, grad.ravel()


def refine_actions(env, actions, iterations: int = 150) -> tuple[np.ndarray, float, int]:
    """Local descent on the actions' J + P in ``env`` (L-BFGS-B on [-1, 1]^(2K)).

    Returns (the refined actions, their J + P re-flown through ``env.step``, iterations). The
    result never costs more than the start (the start is returned where descent did not help).
    """
    from scipy.optimize import minimize

    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    a0 = _check_actions(actions)
    start = fly_actions(env, a0)
    if start.cost is None:
        raise ValueError(f"the starting actions do not arrive ({start.event} after {start.steps} "
                         "steps): refine a flight that arrives")
    descent = _Descent(env, a0.shape[0])
    result = minimize(descent.value_and_gradient, a0.ravel(), jac=True, method="L-BFGS-B",
                      bounds=[(-1.0, 1.0)] * a0.size,
                      options={"maxiter": iterations, "maxfun": 3 * iterations})
    refined = np.clip(result.x.reshape(-1, 2), -1.0, 1.0)
    flown = fly_actions(env, refined)
    if flown.cost is None or flown.cost >= start.cost:
        return a0, float(start.cost), int(result.nit)
    return refined, float(flown.cost), int(result.nit)


def load_flights(path=FLIGHTS_PATH) -> dict[str, CertifiedFlight]:
    """The certified flights of a flights file (``{}`` where the file does not exist)."""
    path = Path(path)
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("format") != FLIGHTS_FORMAT:
            raise ValueError(f"format {data.get('format')!r}, expected {FLIGHTS_FORMAT}")
        return {tid: CertifiedFlight(tid, _check_actions(rec["actions"]), float(rec["priced_cost_s"]),
                                     str(rec["source"]))
                for tid, rec in data["flights"].items()}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"cannot read the certified flights of {path}: {exc}") from None


@functools.lru_cache(maxsize=1)
def shipped_flights() -> dict[str, CertifiedFlight]:
    """The shipped certified flights (``optimal/data/flights.json``)."""
    return load_flights(FLIGHTS_PATH)


def write_flights(flights: dict[str, CertifiedFlight], path=FLIGHTS_PATH) -> Path:
    """Write a flights file atomically (ids sorted)."""
    data = {"format": FLIGHTS_FORMAT, "action_step_s": ACTION_STEP_S,
            "about": "certified flights: actions flown through TerrainFollowEnv.step from "
                     "reset(seed=0), the last one held; optimal/flights.py",
            "flights": {tid: flights[tid].to_json() for tid in sorted(flights)}}
    path = Path(path)
    text = json.dumps(data, indent=1)
    _atomic_write(path, lambda handle: handle.write(text), binary=False)
    if path.resolve() == FLIGHTS_PATH:
        shipped_flights.cache_clear()
    return path


def certified_cost(env, terrain: str, flights: dict[str, CertifiedFlight] | None = None) -> float | None:
    """J + P of ``terrain``'s certified flight re-flown in a copy of ``env`` (left untouched).

    None where no flight is shipped for the id, where ``env`` does not decide at every
    0.1 s physics step, or where the flight does not arrive in ``env``.
    """
    flight = (shipped_flights() if flights is None else flights).get(terrain)
    if flight is None:
        return None
    inner = getattr(env, "unwrapped", env)
    try:
        return fly_actions(copy.deepcopy(inner), flight.actions).cost
    except ValueError:
        return None
