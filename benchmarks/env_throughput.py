"""Environment and training throughput, side by side with Gymnasium's Pendulum-v1.

Prints one table: env, mode, N, steps/s (median over ``--repeats`` timed windows, with the
spread min-max), and the ratio to Pendulum-v1's single-env steps/s *of the same run*. Modes:

- ``single``: ``gym.make(env_id)`` with its default wrappers (TimeLimit, OrderEnforcing,
  PassiveEnvChecker), reset when an episode ends;
- ``sync``: ``gym.make_vec(..., vectorization_mode="sync")`` (Gymnasium's ``SyncVectorEnv``);
- ``vector``: ``gym.make_vec(..., vectorization_mode="vector_entry_point")``, tfenv's batched
  :class:`tfenv.vector.TerrainFollowVectorEnv` (``vector-threads``: its ``parallel=True``);
- ``ppo``: SB3 PPO frames/s for ``--ppo-steps`` steps with the same settings for every env
  (``ppo-dummy``: SB3 ``DummyVecEnv`` of single envs; ``ppo-vector``: tfenv's adapter
  :func:`baselines.vec_env.make_sb3_vec_env`). Its ratio column is to PPO on Pendulum-v1.

Actions are uniform random in [-1, 1], drawn beforehand from a seeded generator, so the episodes
end (mostly by crashing) and the timing includes the resets. Usage::

    python benchmarks/env_throughput.py            # full table
    python benchmarks/env_throughput.py --quick    # a smaller, faster run
    python benchmarks/env_throughput.py --json     # machine-readable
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

PENDULUM = "Pendulum-v1"
TF = "TerrainFollow-v0"
TF_RANDOM = "TerrainFollowRandom-v0"


def _windows(run_window, repeats: int) -> list[float]:
    """steps/s of ``repeats`` timed windows; ``run_window()`` returns the steps it took."""
    run_window()  # warm-up: JIT caches, first resets
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        steps = run_window()
        rates.append(steps / (time.perf_counter() - start))
    return rates


def single_rates(env_id: str, steps: int, repeats: int, seed: int) -> list[float]:
    env = gym.make(env_id)
    env.action_space.seed(seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, *env.action_space.shape))
    actions = actions.astype(env.action_space.dtype)
    env.reset(seed=seed)

    def window():
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return steps

    rates = _windows(window, repeats)
    env.close()
    return rates


def vector_rates(env_id: str, mode: str, n: int, steps: int, repeats: int, seed: int,
                 **kwargs) -> list[float]:
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, **kwargs)
    shape = env.action_space.shape
    batches = max(4, steps // n)
    actions = np.random.default_rng(seed).uniform(-1, 1, (min(batches, 64), *shape))
    actions = actions.astype(env.action_space.dtype)
    env.reset(seed=seed)

    def window():
        for k in range(batches):
            env.step(actions[k % actions.shape[0]])
        return batches * n

    rates = _windows(window, repeats)
    env.close()
    return rates


def ppo_rate(env_id: str, backend: str, n_envs: int, timesteps: int, seed: int) -> float:
    """PPO frames/s: SB3's default PPO settings with n_steps=256 and batch_size=256."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    if backend == "vector":
        from baselines.vec_env import make_sb3_vec_env

        env = make_sb3_vec_env(env_id, n_envs=n_envs, seed=seed)
    else:
        env = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=256, n_epochs=4, seed=seed,
                device="cpu", verbose=0)
    model.learn(n_envs * 256)  # warm-up: one rollout and update
    start = time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - start
    env.close()
    return timesteps / elapsed


def run(quick: bool = False, repeats: int = 3, seed: int = 0, ppo_steps: int | None = None,
        sizes: tuple[int, ...] | None = None) -> dict:
    """All measurements, as a dict with ``rows`` (one per table line) and ``machine``."""
    steps = 20_000 if quick else 60_000
    sizes = sizes or ((16, 1024) if quick else (1, 16, 256, 1024))
    sync_sizes = (16, 1024) if quick else (16, 256, 1024)
    rows: list[dict] = []

    def add(env_id, mode, n, rates):
        rows.append({"env": env_id, "mode": mode, "n": n,
                     "steps_per_s": statistics.median(rates),
                     "min": min(rates), "max": max(rates), "repeats": len(rates)})

    for env_id in (PENDULUM, TF, TF_RANDOM):
        add(env_id, "single", 1, single_rates(env_id, steps, repeats, seed))
    for n in sync_sizes:
        for env_id in (PENDULUM, TF):
            add(env_id, "sync", n, vector_rates(env_id, "sync", n, steps, repeats, seed))
    for n in sizes:
        for env_id in (TF, TF_RANDOM):
            add(env_id, "vector", n,
                vector_rates(env_id, "vector_entry_point", n, 8 * steps, repeats, seed))
    add(TF, "vector-threads", sizes[-1],
        vector_rates(TF, "vector_entry_point", sizes[-1], 8 * steps, repeats, seed,
                     parallel=True))

    base = next(r["steps_per_s"] for r in rows if r["env"] == PENDULUM and r["mode"] == "single")
    for r in rows:
        r["ratio_to_pendulum"] = r["steps_per_s"] / base

    ppo_steps = ppo_steps or (8_192 if quick else 32_768)
    ppo_rows = []
    for env_id, backend in ((PENDULUM, "dummy"), (TF, "dummy"), (TF, "vector")):
        rates = [ppo_rate(env_id, backend, 8, ppo_steps, seed + k) for k in range(repeats)]
        ppo_rows.append({"env": env_id, "mode": f"ppo-{backend}", "n": 8,
                         "steps_per_s": statistics.median(rates), "min": min(rates),
                         "max": max(rates), "repeats": repeats})
    ppo_base = ppo_rows[0]["steps_per_s"]
    for r in ppo_rows:
        r["ratio_to_pendulum"] = r["steps_per_s"] / ppo_base
    rows += ppo_rows

    import numba

    machine = {"python": platform.python_version(), "numpy": np.__version__,
               "gymnasium": gym.__version__, "numba": numba.__version__,
               "cpus": os.cpu_count(), "numba_threads": numba.get_num_threads(),
               "processor": platform.processor() or platform.machine()}
    return {"rows": rows, "machine": machine, "quick": quick, "seed": seed}


def format_table(result: dict) -> str:
    lines = [
        f"{'env':<24} {'mode':<15} {'N':>5} {'steps/s':>12} {'(min - max)':>23} {'x Pendulum':>10}",
        "-" * 94,
    ]
    for r in result["rows"]:
        spread = f"({r['min']:,.0f} - {r['max']:,.0f})"
        lines.append(f"{r['env']:<24} {r['mode']:<15} {r['n']:>5} {r['steps_per_s']:>12,.0f} "
                     f"{spread:>23} {r['ratio_to_pendulum']:>10.2f}")
    m = result["machine"]
    lines.append(f"median of {result['rows'][0]['repeats']} timed windows each; x Pendulum: to "
                 "Pendulum-v1 single (env rows) or PPO on Pendulum-v1 (ppo rows), same run")
    lines.append(f"python {m['python']}, numpy {m['numpy']}, gymnasium {m['gymnasium']}, "
                 f"numba {m['numba']} ({m['numba_threads']} threads), {m['cpus']} CPUs")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sizes and steps")
    parser.add_argument("--json", action="store_true", help="print JSON instead of the table")
    parser.add_argument("--repeats", type=int, default=3, help="timed windows per row")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ppo-steps", type=int, default=None, help="PPO timesteps per run")
    args = parser.parse_args(argv)
    result = run(quick=args.quick, repeats=args.repeats, seed=args.seed,
                 ppo_steps=args.ppo_steps)
    print(json.dumps(result, indent=2) if args.json else format_table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
