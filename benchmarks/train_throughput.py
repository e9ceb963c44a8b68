"""Training throughput of PPO and SAC: stable-baselines3 (PyTorch) against SBX (JAX), side by side.

Trains each learner with the shipped hyperparameters (``baselines/hyperparams/<algo>.yml`` for
``TerrainFollow-v0``: the same envs, wrappers and normalization as ``tfbench train``, without its
evaluations and checkpoints) for ``--steps`` environment steps, once per framework, and prints

- frames/s over the whole run (``fps``: steps / wall time of ``learn``, JIT compilation and the
  random warm-up of SAC's ``learning_starts`` included);
- the steady frames/s after the first gradient phase (SAC's warm-up and SBX's compilation
  behind: what a long run sees) and the predicted wall time of 100k steps (``s/100k``): the
  time to the end of the first gradient phase plus the rest at the steady rate; ``x SB3`` is
  SB3's median s/100k over the row's;
- where the time goes, measured inside the run: ``env`` (the training VecEnv's ``step``, i.e.
  the physics, the wrappers and the normalization, timed by a VecEnv wrapper around it),
  ``update`` (the algorithm's ``train``: the gradient steps; its first call, which holds the
  JIT compilation of SBX, is also given alone), and ``rest`` (policy forward to pick the
  actions, buffer writes, logging: the remainder).

Every measurement runs in a fresh child process pinned to ``--threads`` cores
(``os.sched_setaffinity``, ``torch.set_num_threads``, XLA's CPU thread pool), so that each
framework starts cold, as a user's run does. The runs are interleaved (SB3, SBX, SB3, SBX, ...)
over ``--repeats`` rounds, so that a change of the machine's load hits both alike; the table
gives the min and median over the rounds and the load average seen by the runs. Not a test::

    python benchmarks/train_throughput.py                         # 100k steps, 1 and 2 cores
    python benchmarks/train_throughput.py --steps 30000 --repeats 3 --json out.json
    python benchmarks/train_throughput.py --algos sac --threads 1  # one learner, one core
    python benchmarks/train_throughput.py --env TerrainFollowRandom-v0 --vec-env native  # as tfbench run

SBX is the ``jax`` extra (``pip install -e '.[jax]'``); without it only SB3 is measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

__all__ = ["measure", "summarize", "format_table", "main"]

ENV_ID = "TerrainFollow-v0"
FRAMEWORKS = ("sb3", "sbx")
ALGOS = ("ppo", "sac")


# ---------------------------------------------------------------- one run (in a child process)
def _pin(threads: int) -> None:
    """Restrict this process to ``threads`` cores, before torch or jax is imported."""
    cores = sorted(os.sched_getaffinity(0))
    if threads > len(cores):
        raise ValueError(f"--threads {threads} exceeds the {len(cores)} cores this process may use")
    os.sched_setaffinity(0, cores[:threads])
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = str(threads)
    if threads == 1:
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                                   " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")


def _model_class(framework: str, algo: str):
    if framework == "sbx":
        import sbx

        return getattr(sbx, algo.upper())
    from baselines.training.algos import algo_class

    return algo_class(algo)


class _Clock:
    """Wall time spent in the calls it wraps, and the (steps, time) at the end of each call."""

    def __init__(self):
        self.total = 0.0
        self.calls = []

    def wrap(self, func, steps=None):
        def timed(*args, **kwargs):
            start = time.perf_counter()
            result = func(*args, **kwargs)
            end = time.perf_counter()
            self.total += end - start
            self.calls.append((None if steps is None else steps(), end - start, end))
            return result
        return timed


def measure(framework: str, algo: str, steps: int, threads: int, seed: int = 0,
            env_id: str = ENV_ID, vec_env: str = "dummy") -> dict:
    """Train ``algo`` of ``framework`` for ``steps`` steps on ``env_id`` (its VecEnv ``vec_env``:
    ``dummy`` or ``native``, as ``tfbench train --vec-env``); its timings (see the module
    docstring)."""
    _pin(threads)
    import torch

    from baselines.training.envs import make_train_env
    from baselines.training.hyperparams import algo_kwargs, load_hyperparams

    torch.set_num_threads(threads)
    params = load_hyperparams(algo, env_id)
    venv = make_train_env(env_id, params, seed=seed, vec_env=vec_env)
    env_clock, update_clock = _Clock(), _Clock()
    venv.step = env_clock.wrap(venv.step)  # what the algorithms call: VecEnv.step
    started = time.perf_counter()
    model = _model_class(framework, algo)(params.get("policy", "MlpPolicy"), venv, seed=seed,
                                          device="cpu", verbose=0, **algo_kwargs(params))
    model.train = update_clock.wrap(model.train, steps=lambda: model.num_timesteps)
    setup_s = time.perf_counter() - started
    load0 = os.getloadavg()[0]
    started = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - started
    venv.close()
    first_steps, first_s, first_end = update_clock.calls[0]
    to_first = first_end - started
    steady_fps = (model.num_timesteps - first_steps) / max(wall - to_first, 1e-9)
    return {"framework": framework, "algo": algo, "threads": threads, "env_id": env_id,
            "vec_env": vec_env, "steps": int(model.num_timesteps),
            "setup_s": setup_s, "wall_s": wall, "fps": model.num_timesteps / wall,
            "steady_fps": steady_fps, "s_per_100k": to_first + (1e5 - first_steps) / steady_fps,
            "env_s": env_clock.total, "update_s": update_clock.total, "first_update_s": first_s,
            "updates": len(update_clock.calls),
            "rest_s": wall - env_clock.total - update_clock.total,
            "load_average": [load0, os.getloadavg()[0]]}


def _child(framework: str, algo: str, steps: int, threads: int, env_id: str = ENV_ID,
           vec_env: str = "dummy") -> dict:
    """:func:`measure` in a fresh interpreter (its own imports, JIT caches and core affinity)."""
    code = ("import json, sys; sys.path.insert(0, 'benchmarks'); import train_throughput as t; "
            f"print('RESULT', json.dumps(t.measure({framework!r}, {algo!r}, {steps}, {threads}, "
            f"env_id={env_id!r}, vec_env={vec_env!r})))")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True,
                          text=True, check=False)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    if proc.returncode or not lines:
        raise RuntimeError(f"{framework} {algo} ({threads} threads) failed:\n{proc.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT "):])


# ---------------------------------------------------------------- the table
def _setup(run: dict) -> str:
    """The env and VecEnv of a run (runs saved before these were recorded: the defaults)."""
    return f"{run.get('env_id', ENV_ID)} {run.get('vec_env', 'dummy')}"


def summarize(runs: list[dict]) -> list[dict]:
    """One row per (algo, threads, framework, env and VecEnv): min and median over the
    repetitions."""
    keys = sorted({(r["algo"], r["threads"], r["framework"], _setup(r)) for r in runs},
                  key=lambda k: (ALGOS.index(k[0]), k[1], k[3], FRAMEWORKS.index(k[2])))
    rows = []
    for algo, threads, framework, setup in keys:
        group = [r for r in runs
                 if (r["algo"], r["threads"], r["framework"], _setup(r)) == (algo, threads, framework, setup)]
        med = {k: statistics.median(r[k] for r in group)
               for k in ("fps", "steady_fps", "s_per_100k", "wall_s", "env_s", "update_s", "rest_s",
                         "first_update_s")}
        rows.append({"algo": algo, "threads": threads, "framework": framework, "setup": setup,
                     "repeats": len(group),
                     "steps": group[0]["steps"], "fps_min": min(r["fps"] for r in group),
                     "fps_median": med["fps"], "steady_fps_median": med["steady_fps"],
                     "s_per_100k_min": min(r["s_per_100k"] for r in group),
                     "s_per_100k_median": med["s_per_100k"],
                     **{f"{k}_median": med[k] for k in ("wall_s", "env_s", "update_s", "rest_s",
                                                        "first_update_s")},
                     "load_average": [min(min(r["load_average"]) for r in group),
                                      max(max(r["load_average"]) for r in group)]})
    for row in rows:
        base = next((r for r in rows if (r["algo"], r["threads"], r["framework"], r["setup"]) ==
                     (row["algo"], row["threads"], "sb3", row["setup"])), None)
        row["speedup_vs_sb3"] = None if base is None else \
            base["s_per_100k_median"] / row["s_per_100k_median"]
    return rows


def format_table(rows: list[dict]) -> str:
    head = ("| algo | cores | framework | steps | frames/s min / median | steady frames/s "
            "| s per 100k min / median | env / update / rest (median s) | first update s "
            "| x SB3 (s per 100k) | load |")
    lines = [head, "|" + "---|" * 11]
    several = len({r["setup"] for r in rows}) > 1
    for r in rows:
        wall = r["wall_s_median"]
        split = " / ".join(f"{r[k + '_median']:.1f} ({100 * r[k + '_median'] / wall:.0f} %)"
                           for k in ("env_s", "update_s", "rest_s"))
        speed = "" if r["speedup_vs_sb3"] is None else f"{r['speedup_vs_sb3']:.2f}"
        framework = f"{r['framework']} ({r['setup']})" if several else r["framework"]
        lines.append(f"| {r['algo']} | {r['threads']} | {framework} | {r['steps']:,} "
                     f"| {r['fps_min']:,.0f} / {r['fps_median']:,.0f} | {r['steady_fps_median']:,.0f} "
                     f"| {r['s_per_100k_min']:.0f} / {r['s_per_100k_median']:.0f} | {split} "
                     f"| {r['first_update_s_median']:.2f} | {speed} "
                     f"| {r['load_average'][0]:.1f}-{r['load_average'][1]:.1f} |")
    return "\n".join(lines)


def _versions(frameworks) -> dict:
    import stable_baselines3
    import torch

    out = {"python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__,
           "torch": torch.__version__}
    if "sbx" in frameworks:
        import jax
        import sbx

        out |= {"sbx": sbx.__version__, "jax": jax.__version__}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=100_000, help="environment steps per run")
    parser.add_argument("--repeats", type=int, default=3, help="rounds of the interleaved runs")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="cores per run")
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--frameworks", nargs="+", default=list(FRAMEWORKS), choices=FRAMEWORKS)
    parser.add_argument("--env", default=ENV_ID, choices=("TerrainFollow-v0", "TerrainFollowRandom-v0"),
                        help="the training env (TerrainFollowRandom-v0: the train split, as "
                             "tfbench train and run)")
    parser.add_argument("--vec-env", default="dummy", choices=("dummy", "native"),
                        help="SB3's DummyVecEnv of single envs, or tfenv's batched env (the "
                             "VecEnv of tfbench run)")
    parser.add_argument("--json", metavar="PATH", help="write the runs and the table there (atomically)")
    parser.add_argument("--table", metavar="PATH", nargs="+",
                        help="print the table of the runs of --json files (pooled); run none")
    args = parser.parse_args(argv)
    if args.table:
        runs = []
        for path in args.table:
            with open(path, encoding="utf-8") as handle:
                saved = json.load(handle)
            print(saved["command"])
            runs += saved["runs"]
        print(format_table(summarize(runs)))
        return 0
    for name in ("steps", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be a positive integer, got {getattr(args, name)}")
    if "sbx" in args.frameworks:
        try:
            import sbx  # noqa: F401
        except ImportError:
            print("sbx is not installed (pip install -e '.[jax]'): measuring SB3 only", file=sys.stderr)
            args.frameworks = [f for f in args.frameworks if f != "sbx"]
    runs = []
    for repeat in range(args.repeats):
        for threads in args.threads:
            for algo in args.algos:
                for framework in args.frameworks:  # interleaved: SB3, SBX, SB3, SBX, ...
                    run = _child(framework, algo, args.steps, threads, args.env, args.vec_env)
                    run["repeat"] = repeat
                    runs.append(run)
                    print(f"round {repeat}: {algo} {framework} {threads} core(s): {run['fps']:,.0f} "
                          f"frames/s, {run['s_per_100k']:.0f} s per 100k (load "
                          f"{run['load_average'][0]:.1f})", file=sys.stderr, flush=True)
                    if args.json:  # after every run: a stopped benchmark keeps what it measured
                        _write(args, runs, complete=False)
    print(f"{args.env} ({args.vec_env} VecEnv), shipped hyperparameters, {args.steps:,} steps per "
          f"run, {args.repeats} rounds; "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores")
    print(format_table(summarize(runs)))
    if args.json:
        _write(args, runs, complete=True)
    return 0


def _write(args, runs: list[dict], complete: bool) -> None:
    """The runs and their table as JSON at ``args.json``, atomically."""
    from baselines.common.io import write_json

    write_json(args.json, {"command": " ".join(sys.argv), "complete": complete,
                           "versions": _versions(args.frameworks), "cpu_count": os.cpu_count(),
                           "rows": summarize(runs), "runs": runs})


if __name__ == "__main__":
    sys.exit(main())
