"""``tfbench evaluate``: fly policies on a scenario set; per-episode metrics as JSON and CSV.

Policies: ``optimal`` (the exact optimum of package ``optimal``, re-flown through the env),
``classical``, ``random`` and every finished training run found under ``--runs``. Scenario
sets: ``paper`` (the three paper cases) and ``test`` (the first N terrains of the frozen test
split of ``TerrainFollowRandom-v0``, flown as paper-1). Every policy flies the plain environment
(default arguments) and is scored with the env's own cost.

Each record (one per policy, seed and scenario) holds ``policy``, ``scenario``, ``seed``,
``status`` (``ok``, ``missing`` or ``broken``, with ``error``) and, when ok, the metrics of
:func:`episode_metrics`. The normalized score is :math:`J^*/J` for an arrival and 0 otherwise,
with :math:`J^*` the optimizer's cost for the same scenario, phi and ell.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import traceback
from pathlib import Path

import gymnasium as gym
import numpy as np

import tfenv
from baselines.cli import UserError
from baselines.io import atomic_path, write_json, write_text
from baselines.rollout import rollout

__all__ = ["episode_metrics", "scenario_set", "optimal_solution", "evaluate", "METRICS",
           "find_runs"]

SCENARIO_SETS = ("paper", "test")
BUILTIN_POLICIES = ("optimal", "classical", "random")
# Per-episode metrics, in the order of the CSV.
METRICS = (
    "event", "arrived", "ground_strike", "cost", "normalized_score", "optimal_cost", "return",
    "terminal_penalty", "time_of_flight_s", "rms_deviation_ft", "max_abs_deviation_ft",
    "min_height_above_ground_ft", "time_below_reference_s", "final_mach_error",
    "final_flight_path_error_deg", "final_altitude_error_ft", "throttle_switches",
    "alpha_saturation_fraction", "throttle_saturation_fraction", "steps",
)


# ---------------------------------------------------------------- scenarios
def scenario_set(name: str, n_test: int = 5) -> list[tuple[str, dict]]:
    """``(scenario label, gym.make kwargs of TerrainFollow-v0)`` for a scenario set."""
    if name == "paper":
        return [(case, {"scenario": case}) for case in tfenv.PAPER_CASES]
    if name == "test":
        generator = tfenv.TerrainGenerator()
        size = generator.split_size("test")
        if not 1 <= n_test <= size:
            raise UserError(f"--n-test must be in [1, {size}], got {n_test}")
        return [(f"test-{i:03d}", {"scenario": "paper-1", "terrain": generator.sample("test", i)})
                for i in range(n_test)]
    raise UserError(f"unknown scenario set {name!r}; choose one of {', '.join(SCENARIO_SETS)}")


def make_env(kwargs: dict, phi: float = 0.5, length_scale_ft: float = 30.0):
    return gym.make("TerrainFollow-v0", phi=phi, length_scale_ft=length_scale_ft, **kwargs)


# ---------------------------------------------------------------- metrics
class _Recorder:
    """Wraps a policy and keeps the actions it returns (clipped as the env clips them)."""

    def __init__(self, policy):
        self.policy = policy
        self.actions: list[np.ndarray] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        action, state = self.policy.predict(observation, state, episode_start, deterministic)
        self.actions.append(np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1, 1))
        return action, state


def episode_metrics(trajectory, env, actions=None, optimal_cost: float | None = None) -> dict:
    """The per-episode metrics of a trajectory flown in ``env`` (plain TerrainFollow)."""
    base = env.unwrapped
    scenario = base.scenario
    a = trajectory.arrays
    summary = trajectory.summary()
    deviation = a["deviation_ft"]
    dt = np.diff(a["time_s"])
    arrived = trajectory.event == "arrived"
    cost = trajectory.cost
    # The environment's own price of an arrival: J plus the terminal penalty for missing the
    # terminal conditions (zero within tolerance), so that an arrival at the wrong speed is not
    # scored as if it had solved the problem.
    priced = cost + trajectory.terminal_penalty
    score = (optimal_cost / priced if arrived and optimal_cost is not None and priced > 0
             else (0.0 if optimal_cost is not None else None))
    acts = np.asarray(actions) if actions is not None and len(actions) else np.zeros((0, 2))
    return {
        "event": trajectory.event,
        "arrived": arrived,
        "ground_strike": trajectory.event == "ground_strike",
        "cost": cost,
        "normalized_score": score,
        "optimal_cost": optimal_cost,
        "return": trajectory.episode_return,
        "terminal_penalty": trajectory.terminal_penalty,
        "time_of_flight_s": trajectory.time_of_flight_s,
        "rms_deviation_ft": summary["rms_deviation_ft"],
        "max_abs_deviation_ft": summary["max_abs_deviation_ft"],
        "min_height_above_ground_ft": summary["min_height_above_ground_ft"],
        "time_below_reference_s": float(np.sum(dt[deviation[1:] < 0])),
        "final_mach_error": float(a["mach"][-1] - scenario.final_mach),
        "final_flight_path_error_deg": float(a["flight_path_deg"][-1] - scenario.final_flight_path_deg),
        "final_altitude_error_ft": float(deviation[-1]),
        "throttle_switches": summary["throttle_switches"],
        "alpha_saturation_fraction": float(np.mean(np.abs(acts[:, 0]) >= 0.999)) if len(acts) else 0.0,
        "throttle_saturation_fraction": float(np.mean(np.abs(acts[:, 1]) >= 0.999)) if len(acts) else 0.0,
        "steps": trajectory.steps,
    }


# ---------------------------------------------------------------- the optimum
def _optimal_module():
    try:
        import optimal
    except Exception as exc:  # not there yet, or broken
        raise UserError(f"package 'optimal' cannot be imported ({type(exc).__name__}: {exc})") from None
    if not hasattr(optimal, "solve") or not hasattr(optimal, "load_result"):
        raise UserError("package 'optimal' has no solve() or load_result() yet")
    return optimal


def solution_key(env) -> str:
    base = env.unwrapped
    cm = base.cost_model
    text = json.dumps([base.terrain.fingerprint(), base.scenario.name,
                       base.scenario.initial_altitude_ft, base.scenario.initial_speed_fps,
                       float(cm.phi), float(cm.length_scale_ft),
                       _optimal_module().solver_fingerprint()])
    return hashlib.sha256(text.encode()).hexdigest()[:20]


_SOLUTIONS: dict[str, object] = {}


def optimal_solution(env, cache_dir=None):
    """The optimizer's solution for ``env``'s scenario, phi and ell; cached by content hash.

    The key hashes the terrain's fingerprint, the scenario (name and initial state), phi, ell
    and :func:`optimal.solver_fingerprint` (so a changed solver or model solves again);
    solutions live in ``cache_dir/optimal-<key>.npz/.json`` and in memory.

    Raises
    ------
    UserError
        ``optimal`` is unavailable or the solve failed.
    """
    optimal = _optimal_module()
    base = env.unwrapped
    cm = base.cost_model
    key = solution_key(env)
    stem = None
    result = _SOLUTIONS.get(key)
    if result is not None:
        if cache_dir is not None and not (Path(cache_dir) / f"optimal-{key}.npz").exists():
            Path(cache_dir).mkdir(parents=True, exist_ok=True)
            result.save(str(Path(cache_dir) / f"optimal-{key}"))
        return result
    if cache_dir is not None:
        stem = Path(cache_dir) / f"optimal-{key}"
        if stem.with_suffix(".npz").exists():
            try:
                result = optimal.load_result(str(stem))
            except Exception:  # a stale or broken cache entry: solve again
                result = None
    if result is None:
        result = optimal.solve(base.scenario, objective="tf", phi=float(cm.phi),
                               length_scale_ft=float(cm.length_scale_ft), terminal="env",
                               cost_model=cm)
        if stem is not None and getattr(result, "success", False):
            stem.parent.mkdir(parents=True, exist_ok=True)
            result.save(str(stem))
    if not getattr(result, "success", True):
        raise UserError(f"the optimizer failed on {base.scenario.name}: "
                        f"{getattr(result, 'message', 'no message')}")
    _SOLUTIONS[key] = result
    return result


# ---------------------------------------------------------------- policies
def find_runs(runs_dir) -> list[Path]:
    """Run directories (with a ``settings.json``) under ``runs_dir``, finished or not."""
    if runs_dir is None:
        return []
    root = Path(runs_dir)
    if not root.exists():
        raise UserError(f"no such runs directory: {root}")
    return sorted(p.parent for p in root.glob("*/settings.json"))


def run_label(run_dir) -> tuple[str, int]:
    """(policy label, seed) of a run directory: ``ppo``, ``sac+residual``, ..."""
    meta = json.loads((Path(run_dir) / "settings.json").read_text())
    s = meta["settings"]
    label = s["algo"] if s.get("aid", "none") == "none" else f"{s['algo']}+{s['aid']}"
    return label, int(s["seed"])


def _builtin_policy(name: str, env, seed: int, cache_dir):
    from baselines.aids import classical_for
    from baselines.fly import RandomPolicy

    if name == "classical":
        return classical_for(env)
    if name == "random":
        return RandomPolicy(env.action_space, seed)
    if name == "optimal":
        solution = optimal_solution(env, cache_dir)
        import optimal

        return optimal.OptimalPolicy(solution, scenario=env.unwrapped.scenario)
    raise UserError(f"unknown policy {name!r}; choose from {', '.join(BUILTIN_POLICIES)} "
                    "or give training runs with --runs")


# ---------------------------------------------------------------- evaluation
def evaluate(policies=BUILTIN_POLICIES, runs=(), scenarios: str = "paper", n_test: int = 5,
             cache_dir=None, trajectories_dir=None, phi: float = 0.5,
             length_scale_ft: float = 30.0) -> list[dict]:
    """Fly every policy on every scenario of the set; one record each (see module docs)."""
    from baselines.train import load_run_policy

    for name in policies:
        if name not in BUILTIN_POLICIES:
            raise UserError(f"unknown policy {name!r}; choose from {', '.join(BUILTIN_POLICIES)}")
    cases = scenario_set(scenarios, n_test)
    records: list[dict] = []
    optimum: dict[str, float | None] = {}
    for label, kwargs in cases:  # J* first: every score needs it
        env = make_env(kwargs, phi, length_scale_ft)
        try:
            # J* = min J + P_f over the env's terminal set (optimal.solve, terminal="env")
            optimum[label] = float(optimal_solution(env, cache_dir).priced_cost)
        except Exception:
            optimum[label] = None  # reported through the optimal policy's records
        env.close()

    entries: list[tuple[str, int, object]] = [(name, 0, name) for name in policies]
    for run_dir in runs:
        try:
            label, seed = run_label(run_dir)
        except Exception as exc:
            records.append({"policy": Path(run_dir).name, "scenario": "*", "seed": None,
                            "status": "broken", "error": f"unreadable settings.json ({exc})"})
            continue
        entries.append((label, seed, Path(run_dir)))

    for label, seed, source in entries:
        run_policy, run_error = None, None
        if isinstance(source, Path):
            try:
                run_policy = load_run_policy(source)
            except Exception as exc:
                run_error = exc
        for scenario, kwargs in cases:
            env = make_env(kwargs, phi, length_scale_ft)
            record = {"policy": label, "scenario": scenario, "seed": seed,
                      "run": str(source) if isinstance(source, Path) else None}
            try:
                if run_error is not None:
                    raise run_error
                policy = run_policy if isinstance(source, Path) else \
                    _builtin_policy(source, env, seed, cache_dir)
                recorder = _Recorder(policy)
                trajectory = rollout(env, recorder, seed=seed)
                record["status"] = "ok"
                record.update(episode_metrics(trajectory, env, recorder.actions, optimum[scenario]))
                if trajectories_dir is not None:
                    save_trajectory(Path(trajectories_dir), label, seed, scenario, trajectory)
            except Exception as exc:
                record.update(_failure(exc))
            records.append(record)
            env.close()
    return records


def _failure(exc: Exception) -> dict:
    text = str(exc)
    missing = any(m in text for m in ("not a finished", "cannot be imported", "no solve()"))
    detail = text if isinstance(exc, UserError) else \
        f"{type(exc).__name__}: {text} | {traceback.format_exc(limit=2).strip().splitlines()[-1]}"
    return {"status": "missing" if missing else "broken", "error": detail}


def save_trajectory(directory: Path, policy: str, seed: int, scenario: str, trajectory) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **trajectory.arrays)
    path = directory / f"{policy}__seed{seed}__{scenario}.npz"
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        handle.write(buffer.getvalue())


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def write_records(records: list[dict], json_path, csv_path=None) -> None:
    clean = [{k: _json_safe(v) for k, v in r.items()} for r in records]
    write_json(json_path, clean)
    if csv_path is not None:
        fields = ["policy", "scenario", "seed", "status", *METRICS, "run", "error"]
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        for row in clean:
            writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in fields})
        write_text(csv_path, text.getvalue())


# ---------------------------------------------------------------- CLI
def add_parser(subparsers):
    parser = subparsers.add_parser(
        "evaluate", help="fly policies on a scenario set and write per-episode metrics",
        description="Roll out the optimal, classical and random policies and every training run "
                    "under --runs on a scenario set; write metrics.json and metrics.csv.")
    parser.add_argument("--policies", default="optimal,classical,random",
                        help="comma-separated built-in policies (optimal, classical, random; '' for none)")
    parser.add_argument("--runs", default=None, help="directory of training runs to evaluate")
    parser.add_argument("--scenarios", default="paper", help="scenario set: paper or test")
    parser.add_argument("--n-test", type=int, default=5, help="terrains of the test split")
    parser.add_argument("--out", default="evaluation", help="output directory")
    parser.add_argument("--cache", default=None,
                        help="cache of optimal solutions (default: OUT/cache)")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    policies = [p for p in args.policies.split(",") if p]
    out = Path(args.out)
    records = evaluate(policies, find_runs(args.runs), args.scenarios, args.n_test,
                       cache_dir=Path(args.cache) if args.cache else out / "cache",
                       trajectories_dir=out / "trajectories")
    write_records(records, out / "metrics.json", out / "metrics.csv")
    print_table(records)
    print(f"wrote {out / 'metrics.json'} and {out / 'metrics.csv'}")
    return 0


def print_table(records: list[dict]) -> None:
    print(f"{'policy':18s} {'seed':>4s} {'scenario':10s} {'event':14s} {'J [s]':>9s} {'J*/J':>7s}")
    for r in records:
        if r["status"] != "ok":
            print(f"{r['policy']:18s} {str(r['seed']):>4s} {r['scenario']:10s} {r['status']:14s}")
            continue
        score = "-" if r["normalized_score"] is None else f"{r['normalized_score']:.4f}"
        print(f"{r['policy']:18s} {r['seed']:>4d} {r['scenario']:10s} {r['event']:14s} "
              f"{r['cost']:9.3f} {score:>7s}")
