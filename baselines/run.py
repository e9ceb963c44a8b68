"""``tfbench run``: the main job, solve -> train -> evaluate -> report, resumable.

``tfbench run --budget smoke|quick|full --out DIR`` trains PPO and SAC, plain and with
the residual-action aid, and PPO with behaviour cloning, starts along the reference and progress
shaping, for several seeds, evaluates them beside the optimum, the classical controller and a
random policy on the three paper cases, and writes ``DIR/report.md``, ``DIR/report.html`` and
``DIR/metrics.json``. A second call with the same ``DIR`` reuses the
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

from baselines.backends import add_backend_arguments, backend_from_args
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


BUDGETS = {
    # Under 3 minutes: the pipeline end to end, nothing learned.
    "smoke": Budget(seeds=(0, 1), runs=(("ppo", "none", 2048), ("sac", "none", 1000),
                                        ("ppo", "residual", 2048), ("sac", "residual", 1000),
                                        ("ppo", "curriculum", 2048), ("ppo", "shaping", 2048)),
                    eval_freq=1024, checkpoint_freq=1024),
    # The README's main command: under 20 minutes on 2 cores (11.8 min measured, --jobs 2).
    "quick": Budget(seeds=(0, 1), runs=(("ppo", "none", 3_000_000), ("sac", "none", 150_000),
                                        ("ppo", "residual", 500_000), ("sac", "residual", 30_000),
                                        ("ppo", "bc", 1_000_000), ("ppo", "curriculum", 1_000_000),
                                        ("ppo", "shaping", 1_000_000)),
                    eval_freq=100_000, checkpoint_freq=250_000),
    # The benchmark of the README's table: 79 min measured on 2 cores (with --jobs 2).
    "full": Budget(seeds=(0, 1, 2, 3, 4),
                   runs=(("ppo", "none", 6_000_000), ("sac", "none", 500_000),
                         ("ppo", "residual", 1_000_000), ("sac", "residual", 100_000),
                         ("ppo", "bc", 2_000_000), ("ppo", "curriculum", 4_000_000),
                         ("ppo", "shaping", 4_000_000)),
                   eval_freq=250_000, checkpoint_freq=500_000),
}


#: Test terrains each budget evaluates on (the tracks of baselines.evaluate).
N_TEST = {"smoke": 3, "quick": 20, "full": 100}
EVAL_TRACKS = ("test", "paper", "train")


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


def _train_all(settings_list, jobs: int, backend=None):
    """Yield ``(settings, outcome)`` of every run, in the order given, on ``backend``.

    The default backend is ``jobs`` local worker processes (:mod:`baselines.backends`). Every run
    is a pure function of its settings (seeded, one torch thread), so the results depend on
    neither ``jobs`` nor the backend.
    """
    from baselines.backends import LocalBackend

    yield from (backend or LocalBackend(jobs)).map(_train_one, settings_list)


def default_jobs() -> int:
    """Training runs at a time: one per CPU, at most 4 (each run uses one core)."""
    return max(1, min(4, os.cpu_count() or 1))


def _log(line: str) -> None:
    print(line, flush=True)  # a line per finished run, also when stdout is a file


def run_benchmark(budget_name: str, out, log=_log, jobs: int = 1, backend=None) -> Path:
    """Run (or resume) the whole benchmark into ``out``; return the report path.

    ``jobs`` training runs go at a time, each in its own process (results do not depend on it);
    a ``backend`` of :mod:`baselines.backends` (Ray) runs them instead.
    """

    if int(jobs) != jobs or jobs < 1:
        raise UserError(f"--jobs must be a positive integer, got {jobs!r}")

    if budget_name not in BUDGETS:
        raise UserError(f"unknown budget {budget_name!r}; choose one of {', '.join(BUDGETS)}")
    budget = BUDGETS[budget_name]
    n_test = getattr(budget, "n_test", N_TEST.get(budget_name, N_TEST["smoke"]))
    out = Path(out)
    from baselines.lock import DirectoryLock

    with DirectoryLock(out, "benchmark output directory"):  # one `tfbench run` per --out
        return _run_locked(budget_name, budget, out, log, jobs, backend, n_test)


def _run_locked(budget_name: str, budget: Budget, out: Path, log, jobs: int, backend,
                n_test: int) -> Path:
    from baselines.backends import LocalBackend
    from baselines.evaluate import BUILTIN_POLICIES, evaluate, print_table, write_records
    from baselines.report import build_report
    from baselines.train import TrainSettings

    manifest_path = out / "run.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    if manifest.get("budget", budget_name) != budget_name:
        raise UserError(f"{out} holds a --budget {manifest['budget']} run; use another --out")
    manifest.update({"budget": budget_name, "budget_settings": dataclasses.asdict(budget),
                     "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.system()}",
                     "steps": manifest.get("steps", {})})
    write_json(manifest_path, manifest)
    cache = out / "cache"

    # 1. the optimum (cached by content hash; evaluation reads the cache)
    t0 = time.perf_counter()
    evaluate(["optimal"], (), tracks=EVAL_TRACKS, n_test=n_test, cache_dir=cache)
    manifest["steps"]["solve_s"] = round(time.perf_counter() - t0, 1)

    # 2. training, resumable run by run, `jobs` runs at a time
    runs_dir = out / "runs"
    jobs_list = [TrainSettings(algo=algo, aid=aid, seed=seed, timesteps=steps, out=str(runs_dir),
                               eval_freq=budget.eval_freq, checkpoint_freq=budget.checkpoint_freq,
                               resume=True, vec_env=vec_env_for(aid))
                 for algo, aid, steps in budget.runs for seed in budget.seeds]
    run_dirs = [settings.run_dir for settings in jobs_list]
    todo = sum(not (d / "done.json").exists() for d in run_dirs)
    log(f"training: {len(run_dirs)} runs ({len(run_dirs) - todo} finished before), "
        f"{(backend or LocalBackend(jobs)).describe(todo)}; a line per run as it finishes")
    for settings, outcome in _train_all(jobs_list, jobs, backend):
        if isinstance(outcome, BaseException):
            log(f"FAILED  {settings.algo}+{settings.aid} seed {settings.seed}: {outcome}")
        else:
            done = json.loads((settings.run_dir / "done.json").read_text())
            log(f"{outcome:7s} {settings.algo}+{settings.aid} seed {settings.seed}: "
                f"{done['steps']} steps, {done['wall_time_s']:.0f} s")

    # 3. evaluation of everything, 4. the report
    t0 = time.perf_counter()
    records = evaluate(BUILTIN_POLICIES, run_dirs, tracks=EVAL_TRACKS, n_test=n_test, cache_dir=cache,
                       trajectories_dir=out / "trajectories")
    write_records(records, out / "metrics.json", out / "metrics.csv")
    manifest["steps"]["evaluate_s"] = round(time.perf_counter() - t0, 1)
    print_table(records)
    trained = [json.loads((d / "done.json").read_text()) for d in run_dirs if (d / "done.json").exists()]
    notes = (f"`tfbench run --budget {budget_name}` on {manifest['machine']}: "
             f"{len(budget.seeds)} seeds per learned policy; training steps "
             + ", ".join(f"{a}+{aid} {n:,}" for a, aid, n in budget.runs)
             + f"; total training wall time {sum(d['wall_time_s'] for d in trained) / 60:.1f} min.")
    path = build_report(out, out, run_dirs, title=f"tfenv benchmark ({budget_name})", notes=notes)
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
    add_backend_arguments(parser)
    parser.set_defaults(func=main)
    return parser


def main(args) -> int:
    run_benchmark(args.budget, args.out, jobs=args.jobs, backend=backend_from_args(args))
    return 0
