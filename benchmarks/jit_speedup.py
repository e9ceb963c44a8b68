"""What Numba buys: single-env steps/s with the kernels compiled and as plain Python.

Runs a fixed-action loop of ``gym.make("TerrainFollow-v0")`` twice, in subprocesses, with and
without ``NUMBA_DISABLE_JIT=1``. Run: ``python benchmarks/jit_speedup.py [--steps N]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

LOOP = """
import time, numpy as np, gymnasium as gym, tfenv
env = gym.make("TerrainFollow-v0"); env.reset(seed=0); a = np.array([-0.05, 1.0], np.float32)
for _ in range(100): env.step(a)
env.reset(seed=0); t = time.perf_counter(); n = 0
while n < {steps}:
    _, _, te, tr, _ = env.step(a); n += 1
    if te or tr: env.reset()
print(n / (time.perf_counter() - t))
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args(argv)
    rates = {}
    for label, disable in (("compiled", "0"), ("plain Python", "1")):
        env = dict(os.environ, NUMBA_DISABLE_JIT=disable)
        out = subprocess.run([sys.executable, "-c", LOOP.format(steps=args.steps)], env=env,
                             capture_output=True, text=True, check=True)
        rates[label] = float(out.stdout.strip().splitlines()[-1])
    for label, rate in rates.items():
        print(f"{label:14s} {rate:12,.0f} steps/s")
    print(f"speed-up       {rates['compiled'] / rates['plain Python']:12.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
