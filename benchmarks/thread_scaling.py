"""How the batched step scales over the machine's cores: where a second thread's time goes.

The batch kernel of N frozen mid-flight aircraft of ``TerrainFollow-v0`` (as
``benchmarks/step_cost.py`` freezes them) is stepped in five ways, in round-robin windows of
``--calls`` kernel calls each (the same states restored before every window), and each way's
aircraft-steps/s is divided by the serial loop's *of the same round* (the ratio column: the
median over the rounds of these pairwise ratios, so that a change of the machine's speed between
rounds cancels):

- ``serial``: :data:`tfenv.batch.batch_step`, one loop over the rows;
- ``numba-parallel``: :data:`tfenv.batch.batch_step_parallel` on Numba's threads (its threading
  layer and thread count as configured: ``NUMBA_THREADING_LAYER``, ``NUMBA_NUM_THREADS``);
- ``two-threads``: the serial kernel on each half of the rows, one half in a second Python
  thread (the kernels release the GIL), one hand-off per call as a step would do it;
- ``two-threads-own-copies``: each of two threads steps a whole batch of its own, ``--calls``
  calls per hand-off: the ceiling of two cores on this kernel (no sharing, no hand-off per
  call), counted per aircraft-step of both batches;
- ``handoff``: the time of one hand-off to the second thread and back with no work [us].

Usage::

    python benchmarks/thread_scaling.py [--n 1024] [--rounds 25] [--calls 20]
    NUMBA_THREADING_LAYER=omp python benchmarks/thread_scaling.py

Not a test: what it prints depends on the machine and its load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import gymnasium as gym
import numba
import numpy as np

import tfenv  # noqa: F401  (registers the environments)
from tfenv import batch as batch_module
from tfenv.batch import MODE_SKIP, batch_step, batch_step_parallel

#: Position of the ``mode`` array among the batch kernel's arguments.
_MODE = 14


def frozen_batch(n: int, seed: int = 0) -> list:
    """The batch kernel's arguments for ``n`` aircraft a few random steps into their flights."""
    envs = gym.make_vec("TerrainFollow-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        parallel=False).unwrapped
    envs.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        envs.step(rng.uniform(-0.2, 0.2, (n, 2)).astype(np.float32))
    captured = {}
    original = batch_module.run_batch

    def capture(parallel, *args):
        captured["args"] = list(args)
        batch_step(*args)

    import tfenv.vector as vector

    vector.run_batch = capture
    try:
        envs.step(np.zeros((n, 2), np.float32))
    finally:
        vector.run_batch = original
    return captured["args"]


def _copy(value):
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, tuple):
        return tuple(_copy(v) for v in value)
    return value


def run(n: int = 1024, rounds: int = 25, calls: int = 20) -> dict:
    """Per way: steps/s of every round and the pairwise ratios to ``serial``."""
    args = frozen_batch(n)
    saved = [_copy(a) for a in args]
    own = [_copy(a) for a in args]
    own_saved = [_copy(a) for a in args]

    def restore():
        for target, source in ((args, saved), (own, own_saved)):
            for a, s in zip(target, source):
                if isinstance(a, np.ndarray):
                    a[...] = s

    halves = []
    for lo, hi in ((0, n // 2), (n // 2, n)):
        mode = args[_MODE].copy()
        mode[:lo] = MODE_SKIP
        mode[hi:] = MODE_SKIP
        halves.append(args[:_MODE] + [mode] + args[_MODE + 1:])
    pool = ThreadPoolExecutor(1)

    def serial():
        for _ in range(calls):
            batch_step(*args)
        return n * calls

    def parallel():
        for _ in range(calls):
            batch_step_parallel(*args)
        return n * calls

    def two_threads():
        for _ in range(calls):
            other = pool.submit(batch_step, *halves[1])
            batch_step(*halves[0])
            other.result()
        return n * calls

    def own_copies():
        def loop(a):
            for _ in range(calls):
                batch_step(*a)
        other = pool.submit(loop, own)
        loop(args)
        other.result()
        return 2 * n * calls

    ways = {"serial": serial, "numba-parallel": parallel, "two-threads": two_threads,
            "two-threads-own-copies": own_copies}
    for way in ways.values():  # compile and warm up
        restore()
        way()
    rates = {name: [] for name in ways}
    for _ in range(rounds):
        for name, way in ways.items():
            restore()
            start = time.perf_counter()
            steps = way()
            rates[name].append(steps / (time.perf_counter() - start))
    handoffs = []
    for _ in range(200):
        start = time.perf_counter()
        pool.submit(int).result()
        handoffs.append(time.perf_counter() - start)
    pool.shutdown()
    serial_rates = np.array(rates["serial"])
    return {"rates": rates,
            "ratios": {k: float(np.median(np.array(v) / serial_rates)) for k, v in rates.items()},
            "handoff_us": 1e6 * float(np.median(handoffs))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1024, help="aircraft of the batch")
    parser.add_argument("--rounds", type=int, default=25, help="round-robin rounds")
    parser.add_argument("--calls", type=int, default=20, help="kernel calls per window")
    args = parser.parse_args(argv)
    for name in ("n", "rounds", "calls"):
        if getattr(args, name) < 2:
            parser.error(f"--{name} must be an integer >= 2, got {getattr(args, name)}")
    load = os.getloadavg()[0]
    result = run(args.n, args.rounds, args.calls)
    print(f"{'way':<24} {'median steps/s':>15} {'x serial (pairwise)':>20}   (N = {args.n})")
    for name, rates in result["rates"].items():
        print(f"{name:<24} {statistics.median(rates):>15,.0f} {result['ratios'][name]:>20.2f}")
    print(f"hand-off to the second thread and back: {result['handoff_us']:.0f} us")
    print(f"threading layer {numba.threading_layer()}, {numba.get_num_threads()} Numba threads, "
          f"{os.cpu_count()} CPUs; load average {load:.1f} before, {os.getloadavg()[0]:.1f} after")
    return 0


if __name__ == "__main__":
    sys.exit(main())
