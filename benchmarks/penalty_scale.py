"""The spread of the penalties a random policy meets: crash and arrival penalties on the paper cases.

Flies ``--episodes`` episodes of a uniform random policy (seeded) on each paper case, and of the
classical controller (arrivals), and prints per case the min / median / max of the penalty
(``info["terminal_penalty"]``) by event and of the return. Usage::

    python benchmarks/penalty_scale.py                 # 200 random episodes per case
    python benchmarks/penalty_scale.py --episodes 50 --decision-interval 0.5
"""

from __future__ import annotations

import argparse
import collections

import gymnasium as gym
import numpy as np

import tfenv  # noqa: F401  (registers the environments)
from tfenv.scenarios import PAPER_CASES

__all__ = ["penalties", "main"]


def penalties(case: str, episodes: int, seed: int, decision_interval_s: float | None = None):
    """{event: [penalty, ...]} and the returns of ``episodes`` random-policy episodes."""
    env = gym.make("TerrainFollow-v0", scenario=case, decision_interval_s=decision_interval_s)
    rng = np.random.default_rng(seed)
    by_event: dict[str, list[float]] = collections.defaultdict(list)
    returns = []
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            action = rng.uniform(-1, 1, 2).astype(np.float32)
            _, reward, terminated, truncated, info = env.step(action)
            total += reward
            done = terminated or truncated
        if terminated:
            by_event[info["event"]].append(info["terminal_penalty"])
        returns.append(total)
    return by_event, returns


def _row(name: str, values) -> str:
    v = np.asarray(values, float)
    return (f"  {name:<14} n={v.size:<4d} min {v.min():>12,.1f}  median {np.median(v):>12,.1f}  "
            f"max {v.max():>12,.1f}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--decision-interval", type=float, default=None)
    args = parser.parse_args(argv)
    for case in PAPER_CASES:
        by_event, returns = penalties(case, args.episodes, args.seed, args.decision_interval)
        print(f"{case}: random policy, {args.episodes} episodes")
        for event in sorted(by_event):
            print(_row(event, by_event[event]))
        print(_row("return", returns))


if __name__ == "__main__":
    main()
