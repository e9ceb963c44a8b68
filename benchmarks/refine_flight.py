"""How far below a flown policy does the environment's own problem go? Local descent on its actions.

Flies one policy (``optimal``: the tracker of J*'s plan, or ``mpc``) on one terrain at 0.1 s
decisions, then minimizes the flight's priced cost J + P (the sum of minus the rewards, so the
very number a score divides) over the sequence of actions itself, by L-BFGS-B on [-1, 1]^(2K):
each evaluation re-flies the actions through :func:`tfenv.stepper.env_step` (the environment's
compiled step, the last action held until the flight ends), the gradient by forward differences
re-flying only the steps after the action moved (the states before it are kept). The result is
a flight of the environment, so its J bounds the environment's optimum from above: where it is
below J*, J* is not the optimum of that terrain (docs/optimal.md, "Beyond the flyability
bounds"). Prints J* , the policy's J + P and the refined one, and the iterations and wall time.

    python benchmarks/refine_flight.py --terrain extreme-test-0002 --policy mpc --iterations 150

Not a test: a probe of the yardstick.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from scipy.optimize import minimize

from tfenv import stepper
from tfenv._jit import njit
from tfenv.dynamics import N_STATE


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


class Flight:
    """The priced cost of an action sequence in one environment, and its gradient."""

    def __init__(self, env, steps: int):
        setup = env.unwrapped.episode_setup()
        self.args = (tuple(setup.ac), tuple(setup.ta), setup.cp, setup.ep, setup.low, setup.high)
        env.reset(seed=0)
        self.s0 = env.unwrapped._s.copy()
        self.obs = np.zeros_like(env.unwrapped._obs)
        self.out = np.zeros(stepper.N_OUT)
        self.limit = steps + 2000
        self.states = np.zeros((self.limit, N_STATE))
        self.prevs = np.zeros((self.limit, 2))
        self.costs = np.zeros(self.limit)
        self.n = steps

    def cost(self, actions, keep=False):
        return _fly_from(*self.args, self.obs, self.out, actions, 0, self.s0.copy(), np.zeros(2),
                         0.0, self.limit, self.states, self.prevs, self.costs, keep)

    def value_and_gradient(self, u, h=1e-6):
        actions = u.reshape(self.n, 2).copy()
        base, flown = self.cost(actions, keep=True)
        grad = np.zeros_like(actions)
        for k in range(min(self.n, flown)):
            for j in range(2):
                old = actions[k, j]
                step = h if old + h <= 1.0 else -h
                actions[k, j] = old + step
                value, _ = _fly_from(*self.args, self.obs, self.out, actions, k,
                                     self.states[k].copy(), self.prevs[k].copy(), self.costs[k],
                                     self.limit, self.states, self.prevs, self.costs, False)
                grad[k, j] = (value - base) / step
                actions[k, j] = old
        return base, grad.ravel()


def main(argv=None) -> int:
    from baselines.policies.mpc import MPCPolicy
    from baselines.policies.optimal import OptimalPolicy
    from baselines.rollout.batch import fly_batch
    from optimal.store import scenario_for, solve_terrain
    from tfenv.env import TerrainFollowEnv

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--terrain", default="extreme-test-0002")
    parser.add_argument("--policy", default="mpc", choices=("optimal", "mpc"))
    parser.add_argument("--iterations", type=int, default=150)
    parser.add_argument("--cache", default=None, help="cache of optima (default: none)")
    args = parser.parse_args(argv)
    if args.iterations < 1:
        parser.error(f"--iterations must be >= 1, got {args.iterations}")
    solution, _ = solve_terrain(args.terrain, args.cache)
    scenario = scenario_for(args.terrain)
    policy = (MPCPolicy(solution, scenario=scenario) if args.policy == "mpc"
              else OptimalPolicy(solution, scenario=scenario, dt_s=0.1))
    _, actions = fly_batch([scenario], [policy], {})
    flight = Flight(TerrainFollowEnv(terrain=scenario.terrain), len(actions[0]))
    u0 = np.asarray(actions[0], dtype=float).ravel()
    start_cost, _ = flight.cost(u0.reshape(-1, 2))
    start = time.perf_counter()
    result = minimize(flight.value_and_gradient, u0, jac=True, method="L-BFGS-B",
                      bounds=[(-1.0, 1.0)] * u0.size,
                      options={"maxiter": args.iterations, "maxfun": 3 * args.iterations})
    print(f"{args.terrain}: J* {solution.priced_cost:.3f} s; {args.policy} flown {start_cost:.3f} s "
          f"(score {solution.priced_cost / start_cost:.4f}); refined {result.fun:.3f} s "
          f"(J*/refined {solution.priced_cost / result.fun:.4f}) after {result.nit} L-BFGS-B "
          f"iterations, {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
