"""Environment and training throughput, side by side with Gymnasium's Pendulum-v1.

Prints one table: env, mode, N, steps/s (median over ``--repeats`` timed windows, with the
spread min-max), and the ratio to Pendulum-v1's single-env steps/s *of the same run*; then the
batched env's speed-up over ``SyncVectorEnv`` at the same N. The windows of all rows are timed
round-robin, so that a change of load on the machine hits them alike. Modes:

- ``single``: ``gym.make(env_id)`` with its default wrappers (TimeLimit, OrderEnforcing,
  PassiveEnvChecker), reset when an episode ends;
- ``sync``: ``gym.make_vec(..., vectorization_mode="sync")`` (Gymnasium's ``SyncVectorEnv``);
- ``vector``: ``gym.make_vec(..., vectorization_mode="vector_entry_point")``, tfenv's batched
  :class:`tfenv.vector.TerrainFollowVectorEnv` with its defaults (threaded from 256 rows on);
  at the largest N also ``vector-1-thread`` and ``vector-2-thread`` (``parallel=True`` on that
  many of Numba's threads) and ``vector-serial`` (``parallel=False``); the threads are those of
  Numba's threading layer (workqueue by default; ``NUMBA_THREADING_LAYER=tbb python
  benchmarks/env_throughput.py`` for TBB, under which ``vector`` threads from 256 rows on);
- ``ppo``: SB3 PPO frames/s for ``--ppo-steps`` steps with the same settings for every env
  (``ppo-dummy``: SB3 ``DummyVecEnv`` of single envs; ``ppo-vector``: tfenv's adapter
  :func:`baselines.training.vec_env.make_sb3_vec_env`). Its ratio column is to PPO on Pendulum-v1.

Actions are uniform random in [-1, 1], drawn beforehand from a seeded generator, so the episodes
end (mostly by crashing) and the timing includes the resets. ``TerrainFollowRandom-v0``'s batched
env draws its terrains from the train split's :class:`tfenv.terrain_bank.TerrainBank`, which is filled
first (or read from its disk cache), as it is after the first ~0.5 M steps of any training run;
``--cold-bank`` times it empty instead (each new terrain generated on first use). Usage::

    python benchmarks/env_throughput.py            # full table
    python benchmarks/env_throughput.py --quick    # a smaller, faster run
    python benchmarks/env_throughput.py --json     # machine-readable
    python benchmarks/env_throughput.py --quick --ppo-steps 0   # the env rows only
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import gymnasium as gym
import numpy as np

import tfenv  # noqa: F401  (registers the environments)

__all__ = ["run", "format_table", "main"]

PENDULUM = "Pendulum-v1"
TF = "TerrainFollow-v0"
TF_RANDOM = "TerrainFollowRandom-v0"


def _threading_layer() -> str:
    """Numba's threading layer, once a parallel kernel started it ("none": none ran)."""
    import numba

    try:
        return numba.threading_layer()
    except ValueError:
        return "none"


def single_window(env_id: str, steps: int, seed: int):
    """A function that steps ``gym.make(env_id)`` ``steps`` times (resetting) and returns steps."""
    env = gym.make(env_id)
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, *env.action_space.shape))
    actions = actions.astype(env.action_space.dtype)
    env.reset(seed=seed)

    def window():
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return steps

    return window


def vector_window(env_id: str, mode: str, n: int, steps: int, seed: int, threads: int | None = None,
                  **kwargs):
    """A function that steps a vector env of n sub-environments about ``steps`` env-steps
    (``threads``: on that many of Numba's threads, set for the window and restored after)."""
    import numba

    env = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, **kwargs)
    batches = max(4, steps // n)
    actions = np.random.default_rng(seed).uniform(-1, 1, (min(batches, 64), *env.action_space.shape))
    actions = actions.astype(env.action_space.dtype)
    env.reset(seed=seed)

    def window():
        before = numba.get_num_threads()
        numba.set_num_threads(threads or before)
        try:
            for k in range(batches):
                env.step(actions[k % actions.shape[0]])
        finally:
            numba.set_num_threads(before)
        return batches * n

    return window


def ppo_window(env_id: str, backend: str, n_envs: int, timesteps: int, seed: int):
    """A function that trains PPO ``timesteps`` more steps (SB3 defaults, n_steps = 256 and
    batch_size = 256, 4 epochs) on ``backend`` "dummy" (SB3 ``DummyVecEnv``) or "vector"."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    if backend == "vector":
        from baselines.training.vec_env import make_sb3_vec_env

        env = make_sb3_vec_env(env_id, n_envs=n_envs, seed=seed)
    else:
        env = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=256, n_epochs=4, seed=seed,
                device="cpu", verbose=0)
    timesteps = max(timesteps, n_envs * 256)

    def window():
        model.learn(timesteps, reset_num_timesteps=False)
        return timesteps

    return window


def _measure(windows: dict[tuple[str, str, int], object], repeats: int) -> list[dict]:
    """Warm every window up once, then time them round-robin ``repeats`` times, so that a load
    change on the machine hits every row alike and the ratios of one run stay comparable."""
    for window in windows.values():
        window()
    rates: dict[tuple[str, str, int], list[float]] = {key: [] for key in windows}
    for _ in range(repeats):
        for key, window in windows.items():
            start = time.perf_counter()
            steps = window()
            rates[key].append(steps / (time.perf_counter() - start))
    return [{"env": env_id, "mode": mode, "n": n, "steps_per_s": statistics.median(r),
             "min": min(r), "max": max(r), "repeats": len(r)}
            for (env_id, mode, n), r in rates.items()]


def run(quick: bool = False, repeats: int = 3, seed: int = 0, ppo_steps: int | None = None,
        sizes: tuple[int, ...] | None = None, cold_bank: bool = False) -> dict:
    """All measurements, as a dict with ``rows`` (one per table line) and ``machine``."""
    from tfenv.generator import TerrainGenerator
    from tfenv.terrain_bank import TerrainBank

    load_at_start = os.getloadavg()
    start = time.perf_counter()
    if not cold_bank:
        TerrainBank.of(TerrainGenerator(), "train").fill()
    bank_s = time.perf_counter() - start
    steps = 10_000 if quick else 30_000
    # a batched env's window: at least this many calls (N = 1024: ~0.2-0.5 s), so that a window
    # of the two-thread rows is not a few dozen milliseconds of whatever the scheduler did then
    calls = 100 if quick else 1_000
    sizes = sizes or ((16, 1024) if quick else (1, 16, 256, 1024))
    sync_sizes = (16, 1024) if quick else (16, 256, 1024)
    windows = {}
    for env_id in (PENDULUM, TF, TF_RANDOM):
        windows[(env_id, "single", 1)] = single_window(env_id, steps, seed)
    for n in sync_sizes:
        for env_id in (PENDULUM, TF):
            windows[(env_id, "sync", n)] = vector_window(env_id, "sync", n, steps, seed)
    for n in sizes:
        for env_id in (TF, TF_RANDOM):
            windows[(env_id, "vector", n)] = vector_window(env_id, "vector_entry_point", n,
                                                           max(min(n, 8) * steps, calls * n), seed)
    import numba

    for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        windows[(TF, f"vector-{threads}-thread", sizes[-1])] = vector_window(
            TF, "vector_entry_point", sizes[-1], max(8 * steps, calls * sizes[-1]), seed,
            threads=threads, parallel=True)
    windows[(TF, "vector-serial", sizes[-1])] = vector_window(
        TF, "vector_entry_point", sizes[-1], max(8 * steps, calls * sizes[-1]), seed,
        parallel=False)
    rows = _measure(windows, repeats)
    base = next(r["steps_per_s"] for r in rows if r["env"] == PENDULUM and r["mode"] == "single")
    for r in rows:
        r["ratio_to_pendulum"] = r["steps_per_s"] / base

    if ppo_steps != 0:
        ppo_steps = ppo_steps or (4_096 if quick else 16_384)
        ppo = {(env_id, f"ppo-{backend}", 8): ppo_window(env_id, backend, 8, ppo_steps, seed)
               for env_id, backend in ((PENDULUM, "dummy"), (TF, "dummy"), (TF, "vector"))}
        ppo_rows = _measure(ppo, repeats)
        for r in ppo_rows:
            r["ratio_to_pendulum"] = r["steps_per_s"] / ppo_rows[0]["steps_per_s"]
        rows += ppo_rows

    def rate(env_id, mode, n):
        return next((r["steps_per_s"] for r in rows
                     if (r["env"], r["mode"], r["n"]) == (env_id, mode, n)), None)

    n = sizes[-1]
    pendulum = rate(PENDULUM, "single", 1)
    summary = {f"single {TF} / single {PENDULUM}": rate(TF, "single", 1) / pendulum,
               f"vector {TF}, N={n} / single {PENDULUM}": rate(TF, "vector", n) / pendulum}
    for mode in sorted(m for (_, m, k) in windows if k == n and m.startswith("vector-")):
        summary[f"{mode} {TF}, N={n} / single {PENDULUM}"] = rate(TF, mode, n) / pendulum
    summary.update({f"vector / sync, {TF}, N={k}": rate(TF, "vector", k) / rate(TF, "sync", k)
                    for k in sizes if rate(TF, "sync", k)})

    machine = {"python": platform.python_version(), "numpy": np.__version__,
               "gymnasium": gym.__version__, "numba": numba.__version__,
               "cpus": os.cpu_count(), "numba_threads": numba.get_num_threads(),
               "threading_layer": _threading_layer(),
               "processor": platform.processor() or platform.machine(),
               "load_average": os.getloadavg(), "load_average_at_start": load_at_start}
    return {"rows": rows, "summary": summary, "machine": machine, "quick": quick, "seed": seed,
            "terrain_bank": "cold" if cold_bank else f"filled in {bank_s:.1f} s before timing"}


def format_table(result: dict) -> str:
    lines = [
        f"{'env':<24} {'mode':<15} {'N':>5} {'steps/s':>12} {'(min - max)':>23} {'x Pendulum':>10}",
        "-" * 94,
    ]
    for r in result["rows"]:
        spread = f"({r['min']:,.0f} - {r['max']:,.0f})"
        lines.append(f"{r['env']:<24} {r['mode']:<15} {r['n']:>5} {r['steps_per_s']:>12,.0f} "
                     f"{spread:>23} {r['ratio_to_pendulum']:>10.2f}")
    for label, value in result["summary"].items():
        lines.append(f"{label}: {value:.1f}x")
    m = result["machine"]
    lines.append(f"median of {result['rows'][0]['repeats']} timed windows each, round-robin; "
                 "x Pendulum: to Pendulum-v1 single (env rows) or PPO on Pendulum-v1 (ppo rows), "
                 "same run")
    lines.append(f"TerrainFollowRandom-v0 vector rows: terrain bank {result['terrain_bank']}")
    lines.append(f"python {m['python']}, numpy {m['numpy']}, gymnasium {m['gymnasium']}, "
                 f"numba {m['numba']} ({m['numba_threads']} threads, "
                 f"{m.get('threading_layer', '?')}), {m['cpus']} CPUs, "
                 f"load average {m['load_average_at_start'][0]:.1f} at the start, "
                 f"{m['load_average'][0]:.1f} at the end")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sizes and steps")
    parser.add_argument("--json", action="store_true", help="print JSON instead of the table")
    parser.add_argument("--repeats", type=int, default=3, help="timed windows per row")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ppo-steps", type=int, default=None,
                        help="PPO timesteps per run (0: no PPO rows)")
    parser.add_argument("--cold-bank", action="store_true",
                        help="time the random-terrain batch with an empty terrain bank")
    args = parser.parse_args(argv)
    result = run(quick=args.quick, repeats=args.repeats, seed=args.seed,
                 ppo_steps=args.ppo_steps, cold_bank=args.cold_bank)
    print(json.dumps(result, indent=2) if args.json else format_table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
