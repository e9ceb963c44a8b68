"""``tfbench evaluate``: fly every policy on the benchmark's tracks; per-episode metrics as JSON and CSV.

Policies: ``optimal`` (the exact optimum of package ``optimal``, re-flown through the env),
``optimal-smooth`` (the optimum without the chattering speed brake, re-flown: the ceiling of a
policy whose alpha does not alternate between its g-limits from one 0.1 s step to the next),
``classical``, ``random``, ``mpc`` (the model-predictive controller,
:class:`baselines.policies.mpc.MPCPolicy`, whose records add its ``mpc_*`` solve statistics) and
every training run found under ``--runs`` (a run's identity is its directory). Tracks (one
protocol for all of them):

- ``test``: the first N terrains of the frozen test split (never seen in training), flown from
  the paper-1 start; scenario labels ``test-0007``;
- ``paper``: the three paper cases on the paper terrain; labels ``paper-1`` .. ``paper-3``;
- ``train``: the first 20 terrains of the train split, for the generalization gap
  (``train-0042``).

Every policy flies deterministically, the built-ins in the plain environment (phi 0.5, ell
30 ft), a learned run with the env arguments it was trained with (its decision interval), and is
scored with the env's own cost: :math:`J^*/(J + \\text{terminal penalty})` for an arrival, 0
otherwise, with :math:`J^*` the optimum's priced cost (J plus the terminal penalty of the
optimum over the environment's terminal set) on the same terrain, start, phi and ell. An
episode scoring above ``1 + optimal.SCORE_TOLERANCE`` is flagged ``yardstick_defect``.

Each record (one per policy, seed and scenario) holds ``policy``, ``run``, ``run_id``,
``track``, ``scenario``, ``seed``, ``decision_interval_s``, ``difficulty``, ``status`` (``ok``,
``missing`` or ``broken``, with ``error``) and, when ok, the metrics of :func:`episode_metrics`.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import json
import os
import re
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from baselines.common.errors import UserError
from baselines.common.progress import progress_bar
from baselines.evaluation import robust
from baselines.evaluation.records import (  # noqa: F401  (run_id, mpc_fields: re-exported)
    _classical,
    _difficulty,
    _failure,
    _fly_base,
    _interval_s,
    mpc_fields,
    print_table,
    run_id,
    save_trajectory,
    write_records,
)
from baselines.rollout.batch import fly_batch
from baselines.scoring.metrics import episode_metrics, score_tolerance
from baselines.scoring.optima import optimum_for, optimum_terminal, priced_cost
from baselines.scoring.solutions import optimal_solution, solution_key  # noqa: F401  (re-exported)
from baselines.scoring.tracks import (
    DEFAULT_LENGTH_SCALE_FT,
    DEFAULT_PHI,
    N_TRAIN,
    parse_tracks,
    track_cases,
)
from optimal.flights import SOURCE as FLIGHT_SOURCE
from optimal.flights import certified_cost

BUILTIN_POLICIES = ("optimal", "classical", "random")
#: The smooth optimum (``chattering=False``), a reference policy beside the built-ins.
SMOOTH = "optimal-smooth"
#: Every reference policy ``--policies`` knows (the built-ins and the smooth optimum).
REFERENCE_POLICIES = ("optimal", SMOOTH, "classical", "random")
#: The model-predictive controller (:class:`baselines.policies.mpc.MPCPolicy`): a reference
#: policy of ``--policies``, not of ``tfbench run`` unless it is asked for (``--mpc``: its
#: re-solves cost seconds of CPU per flight).
MPC = "mpc"
#: The nominal optimum's controls replayed open loop
#: (:class:`baselines.policies.open_loop.OpenLoopPolicy`), the reference without feedback of the
#: robustness tracks (docs/disturbances.md); on a nominal track it flies ``optimal``'s flight.
OPEN_LOOP = robust.OPEN_LOOP
#: Every policy ``--policies`` knows.
KNOWN_POLICIES = REFERENCE_POLICIES + (MPC, OPEN_LOOP)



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


def run_env_kwargs(run_dir) -> dict:
    """The env kwargs a trained run flies with (:func:`baselines.training.hyperparams.run_env_kwargs`),
    less the case's own and an unset decision interval (the env's default)."""
    from baselines.training import hyperparams

    kwargs = hyperparams.set_env_kwargs(hyperparams.run_env_kwargs(run_dir))
    for key in ("scenario", "terrain", "random_terrain", "split"):  # the cases set these
        kwargs.pop(key, None)
    return kwargs




def runs_root(runs) -> Path | None:
    """The folder that holds every run directory (their parents' common path); None if none."""
    parents = [str(Path(r).resolve().parent) for r in runs]
    if not parents:
        return None
    try:
        return Path(os.path.commonpath(parents))
    except ValueError:  # on different drives
        return None


def _family(run_dir) -> str:
    """The run directory's name without its seed: the runs of one policy share it."""
    return re.sub(r"[-_]?seed\d+", "", Path(run_dir).name) or Path(run_dir).name


@dataclasses.dataclass
class _Entry:
    """A policy to fly: a built-in name or a run directory, with its label, seed and env kwargs."""

    label: str
    seed: int
    source: str | Path
    env_kwargs: dict = dataclasses.field(default_factory=dict)
    error: str | None = None
    run_id: str | None = None
    """A run's :func:`run_id` among the runs evaluated with it; None for a built-in."""




def policy_entries(policies, runs) -> list[_Entry]:
    """The built-ins, then one entry per run directory (its identity is the directory).

    Runs of one label (``algo[+aid]``) whose directories differ by more than their seed (two
    runs of one algo, aid and seed, or runs flown at another decision interval) stay separate
    policies: their label gets the directory family, ``ppo [ppo-none-dt0.5]``.
    """
    entries = [_Entry(name, 0, name) for name in policies]
    runs = [Path(r) for r in runs]
    root = runs_root(runs)
    found = []
    for run_dir in runs:
        try:
            label, seed = run_label(run_dir)
            kwargs = run_env_kwargs(run_dir)
        except Exception as exc:
            entries.append(_Entry(run_dir.name, -1, run_dir, error=f"unreadable settings.json ({exc})",
                                  run_id=run_id(run_dir, root)))
            continue
        found.append((label, seed, run_dir, kwargs))
    families: dict[str, set] = {}
    for label, _, run_dir, kwargs in found:
        families.setdefault(label, set()).add((_family(run_dir), _interval_s(kwargs)))
    for label, seed, run_dir, kwargs in found:
        name = label if len(families[label]) == 1 else f"{label} [{_family(run_dir)}]"
        entries.append(_Entry(name, seed, run_dir, kwargs, run_id=run_id(run_dir, root)))
    return entries




def _row_policies(entry: _Entry, scenarios, optima: dict, cases, flight: dict | None = None) -> list:
    """One policy per row (the same object where rows can share one batched predict)."""
    from baselines.policies.random import RandomPolicy
    from baselines.training.loading import load_run_policy

    if isinstance(entry.source, Path):
        if entry.error:
            raise UserError(entry.error)
        policy = load_run_policy(entry.source)
        return [policy] * len(scenarios)
    if entry.source == "classical":
        cache: dict = {}
        return [_classical(s, cache) for s in scenarios]
    if entry.source == "random":
        space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        return [RandomPolicy(copy.deepcopy(space), entry.seed) for _ in scenarios]
    if entry.source in ("optimal", SMOOTH):  # optima: the smooth ones for SMOOTH
        from baselines.policies.optimal import OptimalPolicy

        return [OptimalPolicy(optima[c.scenario][0], scenario=s)
                for c, s in zip(cases, scenarios)]
    if entry.source == MPC:  # one controller per row: it keeps its plan and statistics
        from baselines.policies.mpc import MPCPolicy

        return [MPCPolicy(optima[c.scenario][0], scenario=s) for c, s in zip(cases, scenarios)]
    if entry.source == OPEN_LOOP:  # one replay per row: it counts its decisions
        return [robust.open_loop_of(optima[c.scenario][0], s, flight)
                for c, s in zip(cases, scenarios)]
    raise UserError(f"unknown policy {entry.source!r}; choose from {', '.join(KNOWN_POLICIES)} "
                    "or give training runs with --runs")


# ---------------------------------------------------------------- evaluation
def _optima(cases, envs, cache_dir) -> dict:
    """J* of every case: scenario -> (result, source, yardstick) or (None, error, yardstick).

    The yardstick is the lower of the optimum's priced J* and the J + P of the case's certified
    flight re-flown in its environment (:func:`optimal.flights.certified_cost`; source
    ``certified flight``), None where neither exists.
    """
    out = {}
    for case, env in progress_bar(list(zip(cases, envs)), "optima (J*)"):
        try:
            result, source = optimum_for(case, env, cache_dir)
            out[case.scenario] = (result, source, priced_cost(result))
        except UserError as exc:
            out[case.scenario] = (None, str(exc), None)
        except Exception as exc:  # reported through the records of that scenario
            out[case.scenario] = (None, f"{type(exc).__name__}: {exc}", None)
        flown = certified_cost(env, case.scenario)
        result, source, j_star = out[case.scenario]
        if flown is not None and (j_star is None or flown < j_star):
            out[case.scenario] = (result, FLIGHT_SOURCE if result is not None else source, flown)
    return out


def _mpc_plans(cases, envs, optima, cache_dir) -> dict:
    """mpc's first plans: ``optima``, with the refused plan, as stored (shipped or cached; nothing
    is solved here), in place of the missing result where the judge refused the optimum.

    A plan is only mpc's warm start: it re-solves from its own state every ``every`` decisions
    and falls back to the classical controller when a re-solve fails, so a plan whose open-loop
    re-simulation strays a few feet is still a start. ``optimal``, which flies the plan itself,
    does not fly those cases.
    """
    from optimal import store

    out = dict(optima)
    for case, env in zip(cases, envs):
        result, *rest = optima[case.scenario]
        if result is not None:
            continue
        base = env.unwrapped
        found = store.find(base.scenario, base.cost_model, "optimal", cache_dir)
        if found is not None and not getattr(found[0], "success", True):
            out[case.scenario] = (found[0], *rest)
    return out


def evaluate(policies=BUILTIN_POLICIES, runs=(), scenarios: str | None = None, n_test: int = 20,
             cache_dir=None, trajectories_dir=None, phi: float = DEFAULT_PHI,
             length_scale_ft: float = DEFAULT_LENGTH_SCALE_FT, tracks=None,
             n_train: int = N_TRAIN) -> list[dict]:
    """Fly every policy on every case of the tracks; one record each (see the module docs).

    ``tracks`` (names or ``"test,paper,train"``; default ``paper``) replaces ``scenarios``,
    its former name. A learned run's cases fly in one batch of tfenv's vector env. The
    robustness tracks among ``tracks`` (``gusts-moderate``, ``noise``, ...) fly after the others
    over the first ``n_test`` test terrains (:mod:`baselines.evaluation.robust`).
    """
    for name in policies:
        if name not in KNOWN_POLICIES:
            raise UserError(f"unknown policy {name!r}; choose from {', '.join(KNOWN_POLICIES)}")
    if not policies and not runs:
        raise UserError("nothing to evaluate: no policies and no runs")
    names, disturbed = robust.split_tracks(tracks if tracks is not None else (scenarios or "paper"))
    flight = {"phi": phi, "length_scale_ft": length_scale_ft}
    entries = policy_entries(policies, runs)
    records = _evaluate_nominal(entries, names, n_test, n_train, flight, cache_dir, trajectories_dir,
                                SMOOTH in policies) if names else []
    with _one_torch_thread():
        return records + robust.evaluate_robust([e for e in entries if e.source != SMOOTH], disturbed,
                                                 n_test, flight, cache_dir, trajectories_dir)


def _evaluate_nominal(entries, names, n_test, n_train, flight, cache_dir, trajectories_dir,
                      smooth: bool) -> list[dict]:
    """The records of the nominal tracks ``names`` (batched flights)."""
    cases = [c for t in parse_tracks(names) for c in track_cases(t, n_test, n_train)]
    envs = [c.env(**flight) for c in cases]
    scen = [e.scenario for e in envs]
    difficulty = {c.scenario: _difficulty(e) for c, e in zip(cases, envs)}
    optima = _optima(cases, envs, cache_dir)
    smooth = _smooth_optima(cases, envs, cache_dir) if smooth else {}
    mpc_plans = _mpc_plans(cases, envs, optima, cache_dir) if any(e.source == MPC for e in entries) \
        else optima
    records: list[dict] = []
    with _one_torch_thread():
        for entry in progress_bar(entries, "policies"):
            records += _fly_entry(entry, cases, scen, optima, difficulty, flight, trajectories_dir,
                                  smooth, mpc_plans)
    return records


def _smooth_optima(cases, envs, cache_dir) -> dict:
    """The smooth optimum of every case: scenario -> (result, None) or (None, error)."""
    out = {}
    for case, env in progress_bar(list(zip(cases, envs)), "smooth optima"):
        try:
            out[case.scenario] = (optimal_solution(env, cache_dir, chattering=False), None)
        except UserError as exc:
            out[case.scenario] = (None, str(exc))
        except Exception as exc:  # reported through the records of that scenario
            out[case.scenario] = (None, f"{type(exc).__name__}: {exc}")
    return out


@contextlib.contextmanager
def _one_torch_thread():
    """Batched predicts of small MLPs: one torch thread is ~10x faster than torch's default
    threads on a shared 2-core machine (measured, docs/evaluation.md); restored afterwards."""
    torch = sys.modules.get("torch")
    if torch is None:
        try:
            import torch
        except ImportError:
            yield
            return
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)




def _optimum_fields(optimum) -> dict:
    result, source, j_star = optimum
    if result is None:
        return {"optimum_source": FLIGHT_SOURCE if j_star is not None else None,
                "optimum_terminal": None}
    return {"optimum_source": source, "optimum_terminal": optimum_terminal(result)}




def _fly_entry(entry: _Entry, cases, scenarios, optima, difficulty, flight, trajectories_dir,
               smooth=None, mpc_plans=None):
    """The records of one policy on every case (one batched flight); mpc flies from
    ``mpc_plans`` (:func:`_mpc_plans`: the refused plan where the judge refused the optimum)."""
    base = _fly_base(entry)
    records = [dict(base, track=c.track, scenario=c.scenario, difficulty=difficulty[c.scenario],
                    **_optimum_fields(optima[c.scenario])) for c in cases]
    mpc_plans = optima if mpc_plans is None else mpc_plans
    needs = {"optimal": optima, SMOOTH: smooth or {}, MPC: mpc_plans, OPEN_LOOP: optima}.get(entry.source)
    fly = [i for i, c in enumerate(cases)
           if needs is None or needs.get(c.scenario, (None, "not solved"))[0] is not None]
    for i in set(range(len(cases))) - set(fly):
        what = "smooth optimum" if entry.source == SMOOTH else "optimum"
        error = needs.get(cases[i].scenario, (None, "not solved"))[1]
        records[i].update(status="broken", error=f"no {what}: {error}")
    try:
        policies = _row_policies(entry, [scenarios[i] for i in fly],
                                 smooth if entry.source == SMOOTH else
                                 mpc_plans if entry.source == MPC else optima,
                                 [cases[i] for i in fly], flight)
        trajectories, actions = fly_batch([scenarios[i] for i in fly], policies,
                                          flight | entry.env_kwargs, seed=entry.seed)
    except Exception as exc:
        for i in fly:
            records[i].update(_failure(exc))
        return records
    for i, trajectory, acts, policy in zip(fly, trajectories, actions, policies):
        case = cases[i]
        record = records[i]
        record["status"] = "ok"
        if entry.source == MPC:
            record.update(mpc_fields(policy))
            record["mpc_first_plan"] = "optimum" if optima[case.scenario][0] is not None \
                else "refused optimum"
        record.update(episode_metrics(trajectory, scenarios[i], acts, optima[case.scenario][2]))
        if optima[case.scenario][0] is None:
            record["optimum_error"] = optima[case.scenario][1]
        if trajectories_dir is not None:
            record["trajectory"] = save_trajectory(Path(trajectories_dir), record["run_id"],
                                                   case.scenario, trajectory)
    return records






# ---------------------------------------------------------------- CLI
def add_parser(subparsers):
    parser = subparsers.add_parser(
        "evaluate", help="fly every policy on the test, paper and train tracks; per-episode metrics",
        description="Fly the optimal, classical and random policies and every training run under "
                    "--runs deterministically on the tracks (test: unseen terrains of the test "
                    "split; paper: the three paper cases; train: 20 train-split terrains; extreme: "
                    "terrain beyond exact following; the robustness tracks), score "
                    "each episode against the optimum, write metrics.json and metrics.csv.")
    parser.add_argument("--policies", default="optimal,classical,random",
                        help="comma-separated reference policies (optimal, optimal-smooth, classical, "
                             "random, mpc, optimal-open-loop; '' for none)")
    parser.add_argument("--runs", default=None, help="directory of training runs to evaluate")
    parser.add_argument("--tracks", default=None,
                        help="comma-separated tracks: test, paper, train, extreme (the first "
                             "--n-test terrains of the extreme tier, docs/terrain.md; their optima "
                             "and certified flights are shipped), and the robustness "
                             "tracks gusts-light, gusts-moderate, gusts-severe, mismatch, noise, "
                             "delay over the first --n-test test terrains (docs/disturbances.md; "
                             "each gust or mismatch flight solves its hindsight optimum once, "
                             "10-30 s, cached) (default: test,paper)")
    parser.add_argument("--scenarios", default=None, help=argparse_suppress())
    parser.add_argument("--n-test", type=int, default=20,
                        help="terrains of the test track (smoke 3, quick 20, full 100)")
    parser.add_argument("--n-train", type=int, default=N_TRAIN, help="terrains of the train track")
    parser.add_argument("--out", default="evaluation", help="output directory")
    parser.add_argument("--cache", default=None,
                        help="cache of optimal solutions (default: OUT/cache)")
    parser.set_defaults(func=run)
    return parser


def argparse_suppress():
    import argparse

    return argparse.SUPPRESS  # --scenarios: the former name of --tracks


def run(args) -> int:
    """Run ``tfbench evaluate``; exit 0 when every episode flew, 1 otherwise (the reasons printed)."""
    from baselines.common.lock import DirectoryLock
    from baselines.evaluation.checks import check_inputs, report_failures

    policies = [p for p in args.policies.split(",") if p]
    out = Path(args.out)
    tracks = args.tracks or args.scenarios or "test,paper"
    t0 = time.perf_counter()
    runs = find_runs(args.runs)
    check_inputs(policies, runs, args.runs)
    with DirectoryLock(out, "evaluation directory"):
        records = evaluate(policies, runs, n_test=args.n_test, n_train=args.n_train,
                           tracks=tracks, cache_dir=Path(args.cache) if args.cache else out / "cache",
                           trajectories_dir=out / "trajectories")
        write_records(records, out / "metrics.json", out / "metrics.csv")
        robust_rows = robust.write_robust_table(records, out / "robust.json")
    print_table(records)
    if robust_rows:
        robust.print_robust_table(robust_rows)
    failed = report_failures(records)
    defects = [r for r in records if r.get("yardstick_defect")]
    if defects:
        print(f"YARDSTICK DEFECT: {len(defects)} episode(s) score above 1 + {score_tolerance():g}: "
              + ", ".join(f"{r['policy']} {r['scenario']} {r['normalized_score']:.5f}" for r in defects[:10]))
    print(f"wrote {out / 'metrics.json'} and {out / 'metrics.csv'} ({time.perf_counter() - t0:.1f} s)")
    return 1 if failed else 0


