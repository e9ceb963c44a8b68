"""Cost of the action check (issue 12 item 1) in ``TerrainFollowEnv.step``.

Times the raw env's step with :func:`tfenv.env.as_action` and with it replaced by the identity,
in alternating windows of one process, so that a change of load on the machine hits both alike.
Actions are float32 arrays of shape (2,) (what SB3 and ``action_space.sample()`` give: the
fast path). Usage::

    python benchmarks/action_check_cost.py [--windows 12] [--steps 20000]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import tfenv.env as env_module
from tfenv.env import TerrainFollowEnv


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--windows", type=int, default=12)
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, 2)).astype(np.float32)
    checked = env_module.as_action
    variants = {"checked": checked, "unchecked": lambda action: action}
    env = TerrainFollowEnv()
    env.reset(seed=0)
    for action in actions[:200]:  # compile and warm up
        if env.step(action)[2]:
            env.reset()
    rates: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(args.windows):
        for name, fn in variants.items():
            env_module.as_action = fn
            t0 = time.perf_counter()
            for action in actions:
                _, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    env.reset()
            rates[name].append(args.steps / (time.perf_counter() - t0))
    env_module.as_action = checked
    for name, r in rates.items():
        print(f"{name:9s} steps/s: median {np.median(r):,.0f} (min {min(r):,.0f}, max {max(r):,.0f})")
    ratio = np.median(rates["checked"]) / np.median(rates["unchecked"])
    print(f"checked / unchecked (medians): {ratio:.3f}; {args.windows} windows of {args.steps:,} "
          f"steps each; load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
