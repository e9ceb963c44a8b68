"""``tfbench run``: the main job, solve -> train -> evaluate -> report, resumable.

``tfbench run --budget smoke|quick|full --out DIR`` trains PPO and SAC, plain and with
the learning aids (``quick``: the tuned PPO and SAC and the best aid, PPO with the residual
action; ``full``: every aid, 5 seeds), every run on ``TerrainFollowRandom-v0``'s train split,
evaluates them beside the optimum, the classical controller and a random policy, and writes
``DIR/report.md``, ``DIR/report.html`` and ``DIR/metrics.json``. One live progress display
(:mod:`baselines.progress`) follows the whole job. A second call with the same ``DIR`` reuses the
cached optimal solutions and finished training runs, and resumes unfinished ones from their
last checkpoint.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import time
from pathlib import Path

from baselines.cli import UserError
from baselines.io import write_json

__all__ = ["BUDGETS", "Budget", "run_benchmark"]


@dataclasses.dataclass(frozen=True)
class Budget:
    """What one budget trains."""

    seeds: tuple[int, ...]
    """Training seeds of every learned policy."""
    runs: tuple[tuple[str, str, int], ...]
    """(algo, aid, environment steps) of each learned policy."""
    eval_freq: int
    """Steps between evaluations on the paper cases (learning curves)."""
    checkpoint_freq: int
    """Steps between checkpoints."""
    eval_terrains: int = 5
    """Test terrains of the learning curves (beside the paper cases)."""


BUDGETS = {
    # Under 3 minutes: the pipeline end to end, nothing learned.
    "smoke": Budget(seeds=(0, 1), runs=(("ppo", "none", 2048), ("sac", "none", 1000),
                                        ("ppo", "residual", 2048), ("sac", "residual", 1000),
                                        ("ppo", "curriculum", 2048), ("ppo", "shaping", 2048)),
                    eval_freq=1024, checkpoint_freq=1024, eval_terrains=2),
    # The README's main command: at most 15 minutes on 2 cores (--jobs 2), evaluation included.
    # Sized from measured throughput on one core (docs/baselines.md): PPO ~10k steps/s on the
    # batched env (2M in 156 s), SAC ~1.3k steps/s, ppo+residual ~9k steps/s (508k in 57 s):
    # ~8 min of training on two cores, the rest for the optima and the evaluation.
    "quick": Budget(seeds=(0, 1), runs=(("ppo", "none", 3_000_000), ("sac", "none", 150_000),
                                        ("ppo", "residual", 500_000)),
                    eval_freq=250_000, checkpoint_freq=500_000),
    # The benchmark of the README's table: 79 min measured on 2 cores (with --jobs 2).
    "full": Budget(seeds=(0, 1, 2, 3, 4),
                   runs=(("ppo", "none", 6_000_000), ("sac", "none", 500_000),
                         ("ppo", "residual", 1_000_000), ("sac", "residual", 100_000),
                         ("ppo", "bc", 2_000_000), ("ppo", "curriculum", 4_000_000),
                         ("ppo", "shaping", 4_000_000)),
                   eval_freq=250_000, checkpoint_freq=500_000),
}


def _closing_note(records) -> str:
    from baselines.report import scores

    score_name, ok = scores(records)
    lines = [f"**Closing note: measured {score_name} of the learned policies on each paper case** "
             "(mean over seeds; min-max in brackets; arrivals out of seeds)", ""]
    learned = sorted({r["policy"] for r in ok if r["policy"] not in ("optimal", "classical", "random")})
    for policy in ["classical", *learned]:
        parts = []
        for case in ("paper-1", "paper-2", "paper-3"):
            group = [r for r in ok if r["policy"] == policy and r["scenario"] == case]
            vals = [r["score"] for r in group if r.get("score") is not None]
            if not vals:
                parts.append(f"{case} -")
                continue
            arrived = sum(bool(r["arrived"]) for r in group)
            parts.append(f"{case} {sum(vals) / len(vals):.3f} [{min(vals):.3f}-{max(vals):.3f}], "
                         f"{arrived}/{len(group)} arrived")
        lines.append(f"- {policy}: " + "; ".join(parts))
    return "\n".join(lines)


def vec_env_for(aid: str) -> str:
    """The training environments of an aid: tfenv's batched env, but single envs for the residual.

    The residual action wraps single environments (the classical controller acts on one
    observation at a time); the other runs (their random starts and shaping included) fly the
    batched environment, several times faster.
    """
    return "dummy" if aid == "residual" else "native"


def _train_one(settings):
    """Train (or reuse) one run: ``"reused"`` or ``"trained"``; a UserError is returned."""
    from baselines.train import train

    state = "reused" if (settings.run_dir / "done.json").exists() else "trained"
    try:
        train(settings)
    except UserError as exc:
        return exc
    return state


def _train_all(settings_list, jobs: int, poll=None, poll_s: float = 0.5):
    """Yield ``(settings, outcome)`` of every run as it ends, ``jobs`` at a time.

    ``jobs`` > 1: worker processes; 1: one worker thread (the same process, so that the caller
    can show progress meanwhile). ``poll()`` is called every ``poll_s`` seconds while runs go
    on (the progress display reads the runs' progress files). Every run is a pure function of
    its settings (seeded, one torch thread), so the results do not depend on ``jobs``.
    """
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, ThreadPoolExecutor, wait

    pool = ThreadPoolExecutor(max_workers=1) if jobs <= 1 else \
        ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"))
    with pool:
        futures = {pool.submit(_train_one, settings): settings for settings in settings_list}
        pending = set(futures)
        try:
            while pending:
                finished, pending = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
                if poll is not None:
                    poll()
                for future in sorted(finished, key=lambda f: settings_list.index(futures[f])):
                    yield futures[future], future.result()
        except BaseException:
            for future in futures:
                future.cancel()
            raise


def default_jobs() -> int:
    """Training runs at a time: one per CPU, at most 4 (each run uses one core)."""
    return max(1, min(4, os.cpu_count() or 1))


def _log(line: str) -> None:
    print(line, flush=True)  # a line per finished run, also when stdout is a file


def _compile_kernels() -> None:
    """Compile (or load from Numba's cache) the env kernels once, before the workers need them."""
    import gymnasium as gym
    import numpy as np

    import tfenv  # noqa: F401

    env = gym.make("TerrainFollowRandom-v0")
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    venv = gym.make_vec("TerrainFollowRandom-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    venv.step(np.zeros((2, 2)))
    venv.close()


def run_benchmark(budget_name: str, out, log=_log, jobs: int = 1, live: bool | None = None) -> Path:
    """Run (or resume) the whole benchmark into ``out``; return the report path.

    ``jobs`` training runs go at a time, each in its own process (results do not depend on it).
    ``live``: the live progress display (None: when ``log`` is the default and stdout a
    terminal); otherwise one line per stage and per run goes to ``log``.
    """
    from baselines.progress import JobProgress

    if live is None:
        live = None if log is _log else False
    progress = JobProgress(log=log, live=live)
    try:
        return _run_benchmark(budget_name, out, progress, jobs)
    finally:
        progress.close()


def _run_benchmark(budget_name: str, out, progress, jobs: int) -> Path:
    from baselines.evaluate import BUILTIN_POLICIES, evaluate, print_table, write_records
    from baselines.report import build_report
    from baselines.train import TrainSettings

    if int(jobs) != jobs or jobs < 1:
        raise UserError(f"--jobs must be a positive integer, got {jobs!r}")

    if budget_name not in BUDGETS:
        raise UserError(f"unknown budget {budget_name!r}; choose one of {', '.join(BUDGETS)}")
    budget = BUDGETS[budget_name]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / "run.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    if manifest.get("budget", budget_name) != budget_name:
        raise UserError(f"{out} holds a --budget {manifest['budget']} run; use another --out")
    manifest.update({"budget": budget_name, "budget_settings": dataclasses.asdict(budget),
                     "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.system()}",
                     "steps": manifest.get("steps", {})})
    write_json(manifest_path, manifest)
    cache = out / "cache"

    log = progress.log
    # 1. the optimum (cached by content hash; evaluation reads the cache) and the kernels
    t0 = time.perf_counter()
    with progress.stage("solving the optima of the paper cases and the learning curves' terrains"):
        from baselines.train import case_optima, curve_cases

        evaluate(["optimal"], (), "paper", cache_dir=cache)
        case_optima(curve_cases("test", budget.eval_terrains), cache)
    manifest["steps"]["solve_s"] = round(time.perf_counter() - t0, 1)
    with progress.stage("compiling the environment kernels (cached after the first run)"):
        _compile_kernels()

    # 2. training, resumable run by run, `jobs` runs at a time, on the train split
    t0 = time.perf_counter()
    runs_dir = out / "runs"
    jobs_list = [TrainSettings(algo=algo, aid=aid, seed=seed, timesteps=steps, out=str(runs_dir),
                               eval_freq=budget.eval_freq, checkpoint_freq=budget.checkpoint_freq,
                               resume=True, vec_env=vec_env_for(aid), eval_split="test",
                               eval_terrains=budget.eval_terrains, optima_cache=str(cache))
                 for algo, aid, steps in budget.runs for seed in budget.seeds]
    run_dirs = [settings.run_dir for settings in jobs_list]
    todo = sum(not (d / "done.json").exists() for d in run_dirs)
    log(f"training: {len(run_dirs)} runs on TerrainFollowRandom-v0's train split "
        f"({len(run_dirs) - todo} finished before), {min(jobs, max(todo, 1))} at a time")
    progress.add_runs([(str(s.run_dir), f"{s.algo}+{s.aid} seed {s.seed}", s.run_dir, s.timesteps)
                       for s in jobs_list])
    for settings, outcome in _train_all(jobs_list, jobs, poll=progress.poll_runs):
        key = str(settings.run_dir)
        if isinstance(outcome, BaseException):
            progress.finish_run(key, f"FAILED  {settings.algo}+{settings.aid} seed "
                                f"{settings.seed}: {outcome}")
        else:
            done = json.loads((settings.run_dir / "done.json").read_text())
            progress.finish_run(key, f"{outcome:7s} {settings.algo}+{settings.aid} seed "
                                f"{settings.seed}: {done['steps']} steps, {done['wall_time_s']:.0f} s")
    manifest["steps"]["train_s"] = round(time.perf_counter() - t0, 1)

    # 3. evaluation of everything, 4. the report
    evaluating = progress.stage("evaluating every policy")
    evaluating.__enter__()
    t0 = time.perf_counter()
    records = evaluate(BUILTIN_POLICIES, run_dirs, "paper", cache_dir=cache,
                       trajectories_dir=out / "trajectories")
    write_records(records, out / "metrics.json", out / "metrics.csv")
    manifest["steps"]["evaluate_s"] = round(time.perf_counter() - t0, 1)
    evaluating.__exit__(None, None, None)
    print_table(records)
    trained = [json.loads((d / "done.json").read_text()) for d in run_dirs if (d / "done.json").exists()]
    notes = (f"`tfbench run --budget {budget_name}` on {manifest['machine']}: "
             f"{len(budget.seeds)} seeds per learned policy; training steps "
             + ", ".join(f"{a}+{aid} {n:,}" for a, aid, n in budget.runs)
             + f"; total training wall time {sum(d['wall_time_s'] for d in trained) / 60:.1f} min."
             + "\n\n" + _closing_note(records))
    with progress.stage("writing the report"):
        path = build_report(out, out, run_dirs, title=f"tfenv benchmark ({budget_name})", notes=notes)
    manifest["steps"]["total_s"] = round(time.perf_counter() - progress.t0, 1)
    write_json(manifest_path, manifest)
    log(f"wrote {path}, {path.with_suffix('.html')} and {out / 'metrics.json'}")
    return path


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "run", help="the main job: solve, train, evaluate, report",
        description="Solve the optimum, train PPO and SAC (several seeds, plain and with the "
                    "learning aids), "
                    "evaluate every policy on the paper cases and build the report. Resumable.")
    parser.add_argument("--budget", default="quick", help=f"one of {', '.join(BUDGETS)}")
    parser.add_argument("--out", default="benchmark", help="output directory")
    parser.add_argument("--jobs", type=int, default=default_jobs(),
                        help="training runs at a time, one process each (default: one per CPU, "
                             "at most 4; the results do not depend on it)")
    parser.set_defaults(func=main)
    return parser


def main(args) -> int:
    run_benchmark(args.budget, args.out, jobs=args.jobs)
    return 0
