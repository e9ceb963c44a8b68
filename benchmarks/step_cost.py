"""Cost of the compiled per-aircraft step and of its parts [ns per aircraft-step].

A batch of N aircraft (default 1024) of ``TerrainFollow-v0`` is flown with seeded random actions
for a few steps, then frozen: every part below is timed on those N mid-flight states, restored
before each timed window, so every window does the same work. Each figure is the best and the
median of ``--repeats`` windows, timed round-robin (a load change hits every part alike):

- ``env.step``: :meth:`TerrainFollowVectorEnv.step` (kernel plus the Python info assembly);
- ``batch_step``: the kernel alone, every row stepped (:func:`tfenv.vector.batch_step`);
- ``advance``: :func:`tfenv.dynamics.advance` alone (the RK4 step and the event check);
- ``observe``: :func:`tfenv.observation.observe` alone;
- ``derivatives x4``: four evaluations of :func:`tfenv.dynamics.derivatives` (one RK4 step's);
- ``terrain_eval``: one terrain evaluation.

``--parallel`` instead times ``env.step`` of the batched env with ``parallel=False`` and
``parallel=True`` in alternating windows (steps/s, median, best and worst).

Usage::

    python benchmarks/step_cost.py [--n 1024] [--repeats 15] [--parallel]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import gymnasium as gym
import numba
import numpy as np

import tfenv  # noqa: F401  (registers the environments)
from tfenv import stepper
from tfenv.dynamics import S_GAMMA, S_V, S_X, S_Y, advance, derivatives
from tfenv.observation import observe
from tfenv.terrain import terrain_eval
from tfenv.vector import batch_step


@numba.njit(cache=False)
def _advance_all(ac, ta, cp, ep, s, alpha, eta):
    total = 0
    for i in range(s.shape[0]):
        total += advance(ac, ta, cp[0], cp[1], s[i], alpha[i], eta[i], ep[stepper.E_DT],
                         int(ep[stepper.E_SUBSTEPS]), ep[stepper.E_XF], ep[stepper.E_STALL_MACH],
                         ep[stepper.E_GAMMA_MAX], ep[stepper.E_CEILING],
                         ep[stepper.E_MAX_DEVIATION])
    return total


@numba.njit(cache=False)
def _observe_all(ac, ta, ep, s, prev, low, high, obs):
    for i in range(s.shape[0]):
        observe(ac, ta, s[i], prev[i], ep[stepper.E_XF], ep[stepper.E_VF], ep[stepper.E_YF],
                ep[stepper.E_PREVIEW_SPACING], low, high, obs[i])


@numba.njit(cache=False)
def _derivatives_all(ac, s, alpha, eta):
    total = 0.0
    for i in range(s.shape[0]):
        y = s[i, S_Y]
        v = s[i, S_V]
        gamma = s[i, S_GAMMA]
        for k in range(4):  # four stages, slightly apart as in RK4
            d = derivatives(ac, y + k, v + 0.01 * k, gamma, alpha[i], eta[i])
            total += d[0] + d[1] + d[2] + d[3]
    return total


@numba.njit(cache=False)
def _terrain_all(ta, s):
    total = 0.0
    for i in range(s.shape[0]):
        total += terrain_eval(ta, s[i, S_X])[0]
    return total


def _parts(n: int, seed: int, warm_steps: int):
    """The timed callables, each returning the number of aircraft-steps it did."""
    env = gym.make_vec("TerrainFollow-v0", num_envs=n, vectorization_mode="vector_entry_point")
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (warm_steps + 1, n, 2)).astype(np.float32)
    env.reset(seed=seed)
    for k in range(warm_steps):
        env.step(actions[k])
    s0, prev0 = env._s.copy(), env._prev.copy()  # the frozen mid-flight states
    started0 = (env._elapsed.copy(), env._autoreset.copy(), env._terminations.copy(),
                env._truncations.copy())
    action = np.ascontiguousarray(actions[warm_steps], dtype=np.float64)
    alpha = env._out[:, stepper.O_ALPHA].copy()
    eta = env._out[:, stepper.O_ETA].copy()
    ac, cp = env._ac, env._cp
    ep = env._ep[0].copy()
    ta = env._episodes[0].terrain.arrays()
    low, high = env._low, env._high
    obs = np.zeros_like(env._obs)
    mode = np.zeros(n, np.int8)
    table = np.empty((stepper.N_INFO, n))

    def restore():
        env._s[:] = s0
        env._prev[:] = prev0
        (env._elapsed[:], env._autoreset[:], env._terminations[:],
         env._truncations[:]) = started0

    def env_step():
        restore()
        env.step(actions[warm_steps])
        return n

    def kernel():
        restore()
        batch_step(env._ac, env._cp, env._knots, env._coeffs, env._n_knots, env._clearance,
                   env._ep, env._s, env._prev, action, env._low, env._high, env._obs, env._out,
                   mode, env._x0, env._y0, env._v0, env._gamma0, env._ground0, env._events, table,
                   env._elapsed, env._limits, env._terminations, env._truncations)
        return n

    s = s0.copy()

    def advance_part():
        s[:] = s0
        _advance_all(ac, ta, cp, ep, s, alpha, eta)
        return n

    def observe_part():
        _observe_all(ac, ta, ep, s0, prev0, low, high, obs)
        return n

    def derivatives_part():
        _derivatives_all(ac, s0, alpha, eta)
        return n

    def terrain_part():
        _terrain_all(ta, s0)
        return n

    return {"env.step": env_step, "batch_step": kernel, "advance": advance_part,
            "observe": observe_part, "derivatives x4": derivatives_part,
            "terrain_eval": terrain_part}


def run(n: int = 1024, repeats: int = 15, seed: int = 0, warm_steps: int = 20,
        inner: int = 20) -> dict[str, dict[str, float]]:
    """{part: {"best_ns", "median_ns"}} per aircraft-step; ``inner`` calls per window."""
    parts = _parts(n, seed, warm_steps)
    for part in parts.values():  # compile and warm up
        part()
    times: dict[str, list[float]] = {name: [] for name in parts}
    for _ in range(repeats):
        for name, part in parts.items():
            start = time.perf_counter()
            done = sum(part() for _ in range(inner))
            times[name].append((time.perf_counter() - start) / done * 1e9)
    return {name: {"best_ns": min(t), "median_ns": statistics.median(t)}
            for name, t in times.items()}


def compare_parallel(n: int = 1024, repeats: int = 15, seed: int = 0) -> dict[bool, list[float]]:
    """Steps/s of ``env.step`` windows for parallel=False and True, alternating."""
    envs = {p: gym.make_vec("TerrainFollow-v0", num_envs=n, vectorization_mode="vector_entry_point",
                            parallel=p) for p in (False, True)}
    actions = np.random.default_rng(seed).uniform(-1, 1, (64, n, 2)).astype(np.float32)
    for env in envs.values():
        env.reset(seed=seed)
        for k in range(64):
            env.step(actions[k])
    steps = max(20, 40_000 // n)
    rates: dict[bool, list[float]] = {p: [] for p in envs}
    for _ in range(repeats):
        for p, env in envs.items():
            start = time.perf_counter()
            for k in range(steps):
                env.step(actions[k % 64])
            rates[p].append(steps * n / (time.perf_counter() - start))
    return rates


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1024)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--parallel", action="store_true",
                        help="compare parallel=False and parallel=True instead")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    if args.parallel:
        for p, r in compare_parallel(args.n, args.repeats, args.seed).items():
            print(f"parallel={p!s:<5}  median {statistics.median(r):>11,.0f}  best {max(r):>11,.0f}"
                  f"  worst {min(r):>11,.0f} steps/s (N = {args.n})")
        print(f"load average {load:.1f} before, {os.getloadavg()[0]:.1f} after")
        return 0
    result = run(n=args.n, repeats=args.repeats, seed=args.seed)
    print(f"{'part':<16} {'best ns':>9} {'median ns':>10}   (per aircraft-step, N = {args.n})")
    for name, r in result.items():
        print(f"{name:<16} {r['best_ns']:>9.0f} {r['median_ns']:>10.0f}")
    print(f"load average {load:.1f} before, {os.getloadavg()[0]:.1f} after; "
          f"{args.repeats} windows each, round-robin")
    return 0


if __name__ == "__main__":
    sys.exit(main())
