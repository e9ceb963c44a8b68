"""Tune PPO or SAC with Optuna on the held-out validation terrains of the train split.

    nice -n 5 python benchmarks/tune.py --algo ppo --trials 12 --timesteps 600000 \
        --storage sqlite:///runs/tune/ppo.db --out runs/tune/ppo

    nice -n 5 python benchmarks/tune.py --algo ppo --aid residual --trials 16 --timesteps 300000 \
        --storage sqlite:///runs/tune/residual.db --out runs/tune/residual
    python benchmarks/tune.py --algo ppo --aid dagger --trials 16 --timesteps 1 --evals 1 \
        --storage sqlite:///runs/tune/dagger.db --out runs/tune/dagger
    python benchmarks/tune.py --algo ppo --aid dagger --space arrival --trials 10 --timesteps 1 \
        --evals 1 --validation 10 --storage sqlite:///runs/tune/dagger-arrival.db \
        --out runs/tune/dagger-arrival

Each trial trains one seed on ``TerrainFollowRandom-v0``'s train split (``tfbench train``'s
settings: the batched env, random starts per terrain, the validation end of the split held
out) with the sampled hyperparameters, and is scored by the mean J*/(J + terminal penalty)
(0 without arrival) of the deterministic policy on ``--validation`` held-out train terrains
(``baselines.scoring.splits.validation_cases``): never the test split, which stays for the report.
The learning curve's intermediate evaluations feed Optuna's MedianPruner; the sampler is TPE.
The study lives in ``--storage`` (SQLite: an interrupted search resumes where it stopped);
``<out>/trials.json`` and ``<out>/trials.md`` are rewritten after every trial. The first
trials of a new study are the shipped defaults and the issue's probe (0.5 s decisions,
gamma 0.999), so that the search starts from measured points.

``--show`` prints the table of a study without running anything. ``--confirm N --seeds 1 2``
trains trial N's hyperparameters with other seeds (same steps; the learning curve on ``--test``
test terrains, for the time to quality of ``benchmarks/learning.py --from-runs``) and writes
``<out>/confirm-<N>.json``: per seed the validation score of the final policy (the objective)
and, for the record only (nothing is selected on it), its test-split and paper scores.
``--write-yml N`` prints trial N's hyperparameters as a zoo-format entry. Not a test.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from baselines.common.io import write_json, write_text  # noqa: E402
from baselines.pipeline.run import vec_env_for  # noqa: E402
from baselines.training.hyperparams import DEFAULT_ENV_ID, load_hyperparams  # noqa: E402
from baselines.training.train import TrainSettings, train  # noqa: E402

DECISION_INTERVALS_S = (0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
NETS = {"small": [64, 64], "medium": [128, 128], "large": [256, 256]}


# ---------------------------------------------------------------- search spaces
def _common(trial) -> dict:
    return {
        "decision_interval_s": trial.suggest_categorical("decision_interval_s", DECISION_INTERVALS_S),
        # 1 - gamma log-uniform in [5e-4, 1e-2]: horizons of 100 to 2000 decisions
        "gamma": 1.0 - trial.suggest_float("one_minus_gamma", 5e-4, 1e-2, log=True),
        "net": trial.suggest_categorical("net", tuple(NETS)),
        "norm_reward": trial.suggest_categorical("norm_reward", (True, False)),
        "log_std_init": trial.suggest_float("log_std_init", -2.5, 0.0),
        "learning_rate": trial.suggest_float("learning_rate", 5e-5, 1e-3, log=True),
    }


def sample_ppo(trial) -> dict:
    """PPO's hyperparameters of a trial (see docs/baselines.md for the space)."""
    values = _common(trial)
    values.update(
        gae_lambda=trial.suggest_categorical("gae_lambda", (0.9, 0.95, 0.98, 0.99)),
        n_envs=trial.suggest_categorical("n_envs", (8, 16, 32, 64, 128, 256)),
        n_steps=trial.suggest_categorical("n_steps", (32, 64, 128, 256, 512)),
        batch_size=trial.suggest_categorical("batch_size", (256, 512, 1024, 2048, 4096)),
        n_epochs=trial.suggest_categorical("n_epochs", (5, 10, 20)),
        ent_coef=trial.suggest_float("ent_coef", 1e-6, 1e-2, log=True),
    )
    return values


def sample_sac(trial) -> dict:
    """SAC's hyperparameters of a trial; the replay ratio is gradient steps per transition."""
    values = _common(trial)
    values.update(
        n_envs=trial.suggest_categorical("n_envs", (4, 8, 16, 32)),
        # gradient steps per transition: SAC's usual 1 down to what a core affords cheaply
        replay_ratio=trial.suggest_categorical("replay_ratio", (0.125, 0.25, 0.5, 1.0)),
        batch_size=trial.suggest_categorical("batch_size", (256, 512)),
        tau=trial.suggest_categorical("tau", (0.005, 0.01, 0.02, 0.05)),
        target_entropy=trial.suggest_float("target_entropy", -6.0, -0.5),
        # the entropy coefficient's start ("auto_<x>"): SB3's 1.0 outweighs a normalized
        # reward of ~0.06 per decision ~20x until it has decayed (docs/baselines.md)
        initial_ent_coef=trial.suggest_float("initial_ent_coef", 1e-3, 1.0, log=True),
        learning_starts=trial.suggest_categorical("learning_starts", (2000, 5000)),
    )
    return values


RESIDUAL_SCALES = (0.1, 0.2, 0.3, 0.5)


def sample_residual(trial) -> dict:
    """PPO's hyperparameters on the residual of the classical controller (``--aid residual``).

    The residual acts at every 0.1 s physics step (the classical controller does), so the
    decision interval is not searched; the correction's authority (``scale``), the noise and
    the step size are: the shipped residual starts as the classical controller (0.965 IQM on the
    test split) and PPO's first updates pull it down (docs/baselines.md).
    """
    return {
        "decision_interval_s": 0.1,
        "gamma": 1.0 - trial.suggest_float("one_minus_gamma", 1e-3, 1e-2, log=True),
        "net": trial.suggest_categorical("net", ("small", "medium")),
        "norm_reward": trial.suggest_categorical("norm_reward", (True, False)),
        "log_std_init": trial.suggest_float("log_std_init", -4.0, -1.5),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-4, log=True),
        "scale": trial.suggest_categorical("scale", RESIDUAL_SCALES),
        "clip_range": trial.suggest_categorical("clip_range", (0.05, 0.1, 0.2)),
        "gae_lambda": trial.suggest_categorical("gae_lambda", (0.9, 0.95, 0.98)),
        "n_envs": trial.suggest_categorical("n_envs", (8, 16, 32)),
        "n_steps": trial.suggest_categorical("n_steps", (128, 256, 512)),
        "batch_size": trial.suggest_categorical("batch_size", (256, 512, 1024)),
        "n_epochs": trial.suggest_categorical("n_epochs", (5, 10)),
        "ent_coef": 0.0,
    }


def sample_dagger(trial) -> dict:
    """DAgger's settings (``--aid dagger``): no RL steps, the policy is the imitation's.

    The decision interval, the data (demonstration terrains, iterations, flights per
    iteration), the fitting (BC and refit epochs) and the network; PPO's own keys do not act.
    """
    return {
        "decision_interval_s": trial.suggest_categorical("decision_interval_s", (0.3, 0.5, 0.7, 1.0)),
        "net": trial.suggest_categorical("net", ("small", "medium", "large")),
        "demo_terrains": trial.suggest_categorical("demo_terrains", (16, 32)),
        "bc_optimal_epochs": trial.suggest_categorical("bc_optimal_epochs", (20, 50, 100)),
        "dagger_iterations": trial.suggest_categorical("dagger_iterations", (4, 6, 10, 16)),
        "dagger_episodes": trial.suggest_categorical("dagger_episodes", (8, 16, 32)),
        "dagger_epochs": trial.suggest_categorical("dagger_epochs", (10, 30, 50)),
    }


def sample_dagger_arrival(trial) -> dict:
    """DAgger's arrival (``--aid dagger --space arrival``): the share of each terminal tolerance
    that the expert's optimum aims inside the box (``expert_terminal_margin``), on top of the
    shipped DAgger entry."""
    return {"expert_terminal_margin": trial.suggest_float("expert_terminal_margin", 0.0, 0.95)}


def _dagger_arrival_params(values: dict) -> dict:
    params = load_hyperparams("ppo", DEFAULT_ENV_ID, "dagger")
    params.pop("n_timesteps", None)
    params["expert_terminal_margin"] = float(values["expert_terminal_margin"])
    return params


def _dagger_params(values: dict) -> dict:
    params = load_hyperparams("ppo", DEFAULT_ENV_ID, "dagger")
    params.pop("n_timesteps", None)
    params["env_kwargs"] = {**(params.get("env_kwargs") or {}),
                            "decision_interval_s": float(values["decision_interval_s"])}
    net = NETS[values["net"]]
    params["policy_kwargs"] = f"dict(net_arch=dict(pi={net}, vf={net}), log_std_init=-1.0)"
    for key in ("demo_terrains", "bc_optimal_epochs", "dagger_iterations", "dagger_episodes",
                "dagger_epochs"):
        params[key] = int(values[key])
    return params


def to_params(algo: str, values: dict, max_rollout: int = 10**9, aid: str = "none",
              space: str | None = None) -> dict:
    """The zoo-format hyperparameters of sampled values (the shipped file's as the base).

    PPO's ``n_steps`` is halved until a rollout (``n_envs * n_steps``) is at most
    ``max_rollout`` transitions (the tuner: a tenth of a trial).
    """
    if space == "dagger-arrival":
        return _dagger_arrival_params(values)
    if aid == "dagger":
        return _dagger_params(values)
    params = load_hyperparams(algo, DEFAULT_ENV_ID, aid)
    params.pop("n_timesteps", None)
    v = dict(values)
    if aid == "residual":  # the correction's authority: the aid's wrapper entry, rescaled
        params["env_wrapper"] = [
            {"baselines.training.aids.ResidualClassical": {"scale": float(v["scale"])}}
            if isinstance(e, dict) and "baselines.training.aids.ResidualClassical" in e else e
            for e in params["env_wrapper"]]
        params["clip_range"] = float(v["clip_range"])
    env_kwargs = dict(params.get("env_kwargs") or {})
    env_kwargs["decision_interval_s"] = float(v["decision_interval_s"])
    params["env_kwargs"] = env_kwargs
    params["gamma"] = float(v["gamma"])
    params["learning_rate"] = float(v["learning_rate"])
    params["n_envs"] = int(v["n_envs"])
    params["normalize"] = (f"{{'norm_obs': True, 'norm_reward': {bool(v['norm_reward'])}, "
                           f"'gamma': {v['gamma']!r}}}")
    net = NETS[v["net"]]
    if algo == "ppo":
        params.update(gae_lambda=float(v["gae_lambda"]), n_steps=int(v["n_steps"]),
                      n_epochs=int(v["n_epochs"]), ent_coef=float(v["ent_coef"]))
        # at least ~10 updates per trial: a rollout of at most a tenth of the trial's steps
        while params["n_steps"] > 16 and params["n_envs"] * params["n_steps"] > max_rollout:
            params["n_steps"] //= 2
        rollout = params["n_envs"] * params["n_steps"]
        params["batch_size"] = int(min(v["batch_size"], rollout))
        params["policy_kwargs"] = (f"dict(net_arch=dict(pi={net}, vf={net}), "
                                   f"log_std_init={v['log_std_init']!r})")
    else:
        params["train_freq"] = 1
        params["gradient_steps"] = max(1, round(v["replay_ratio"] * params["n_envs"]))
        params.update(batch_size=int(v["batch_size"]), tau=float(v["tau"]),
                      target_entropy=float(v["target_entropy"]),
                      ent_coef=f"auto_{float(v.get('initial_ent_coef', 1.0)):g}",
                      learning_starts=int(v["learning_starts"]))
        params["policy_kwargs"] = f"dict(net_arch={net}, log_std_init={v['log_std_init']!r})"
    return params


#: The first trials of a new study: the shipped defaults' values and the issue's probe.
SEEDS = {
    "ppo": [
        {"decision_interval_s": 0.5, "one_minus_gamma": 1e-3, "net": "small", "norm_reward": True,
         "log_std_init": -1.0, "learning_rate": 3e-4, "gae_lambda": 0.95, "n_envs": 32,
         "n_steps": 256, "batch_size": 1024, "n_epochs": 10, "ent_coef": 1e-6},
        {"decision_interval_s": 0.1, "one_minus_gamma": 1e-2, "net": "small", "norm_reward": True,
         "log_std_init": -1.0, "learning_rate": 3e-4, "gae_lambda": 0.95, "n_envs": 32,
         "n_steps": 256, "batch_size": 1024, "n_epochs": 10, "ent_coef": 1e-6},
    ],
    "residual": [  # the shipped residual (ppo.yml's TerrainFollowRandom-v0/residual)
        {"one_minus_gamma": 1e-2, "net": "small", "norm_reward": True, "log_std_init": -2.0,
         "learning_rate": 3e-4, "scale": 0.3, "clip_range": 0.2, "gae_lambda": 0.95,
         "n_envs": 32, "n_steps": 256, "batch_size": 1024, "n_epochs": 10},
    ],
    "dagger": [  # the shipped DAgger (ppo.yml's TerrainFollowRandom-v0/dagger)
        {"decision_interval_s": 0.5, "net": "large", "demo_terrains": 16, "bc_optimal_epochs": 50,
         "dagger_iterations": 6, "dagger_episodes": 8, "dagger_epochs": 30},
    ],
    "dagger-arrival": [  # the shipped DAgger (the expert arrives on the box's faces), then 0.8
        {"expert_terminal_margin": 0.0}, {"expert_terminal_margin": 0.8},
    ],
    "sac": [  # the shipped defaults, then the same with the entropy coefficient starting at 0.01
        {"decision_interval_s": 0.5, "one_minus_gamma": 2e-3, "net": "small", "norm_reward": True,
         "log_std_init": -1.0, "learning_rate": 7.3e-4, "n_envs": 16, "replay_ratio": 0.125,
         "batch_size": 256, "tau": 0.02, "target_entropy": -2.0, "learning_starts": 5000,
         "initial_ent_coef": 1.0},
        {"decision_interval_s": 0.5, "one_minus_gamma": 2e-3, "net": "small", "norm_reward": True,
         "log_std_init": -1.0, "learning_rate": 7.3e-4, "n_envs": 16, "replay_ratio": 0.125,
         "batch_size": 256, "tau": 0.02, "target_entropy": -2.0, "learning_starts": 5000,
         "initial_ent_coef": 0.01},
    ],
}


SAMPLERS = {"ppo": sample_ppo, "sac": sample_sac, "residual": sample_residual,
            "dagger": sample_dagger, "dagger-arrival": sample_dagger_arrival}


def _space(args) -> str:
    """The search space (and the default study and folder) of the arguments."""
    if args.aid == "dagger" and getattr(args, "space", "full") == "arrival":
        return "dagger-arrival"
    return args.aid if args.aid in ("residual", "dagger") else args.algo


def _label(args) -> str:
    return args.algo if args.aid == "none" else f"{args.algo}+{args.aid}"


# ---------------------------------------------------------------- objective
def training_returns(run_dir: Path) -> dict:
    """Spread of the training episodes' returns (the monitor files): the penalty scale."""
    import numpy as np

    returns = []
    for path in Path(run_dir, "monitor").rglob("*.csv"):
        lines = path.read_text().splitlines()[2:]
        returns += [float(line.split(",")[0]) for line in lines if line]
    if not returns:
        return {}
    r = np.asarray(returns)
    last = r[-max(1, len(r) // 5):]
    return {"episodes": int(r.size), "return_min": float(r.min()),
            "return_median_last20pct": float(np.median(last)), "return_max": float(r.max())}


def make_objective(args):
    import optuna

    sample = SAMPLERS[_space(args)]

    def objective(trial):
        values = sample(trial)
        params = to_params(args.algo, values, max_rollout=max(512, args.timesteps // 10),
                           aid=args.aid, space=_space(args))
        trial.set_user_attr("params", params)
        name = f"trial-{trial.number:03d}"
        run_dir = Path(args.out) / "runs" / name
        if run_dir.exists():  # a trial interrupted by a crash of the search: start it again
            shutil.rmtree(run_dir)
        evals = []

        def on_eval(row):
            value = row["score_train"]
            evals.append((row["steps"], value, row.get("score_paper"), row["wall_time_s"]))
            trial.report(value, row["steps"])
            if row["steps"] < args.timesteps and trial.should_prune():
                raise optuna.TrialPruned(f"pruned at {row['steps']} steps: {value:.3f}")

        settings = TrainSettings(algo=args.algo, aid=args.aid, seed=args.seed,
                                 timesteps=args.timesteps, out=str(run_dir.parent), name=name,
                                 vec_env=vec_env_for(args.aid),
                                 eval_freq=max(1, args.timesteps // args.evals), checkpoint_freq=0,
                                 eval_split="validation", eval_terrains=args.validation,
                                 optima_cache=str(Path(args.out) / "optima-cache"))
        t0 = time.perf_counter()
        try:
            train(settings, params=params, on_eval=on_eval)
        finally:
            trial.set_user_attr("curve", evals)
            trial.set_user_attr("wall_s", round(time.perf_counter() - t0, 1))
            trial.set_user_attr("training_returns", training_returns(run_dir))
        return evals[-1][1]

    return objective


# ---------------------------------------------------------------- results
def trial_rows(study) -> list[dict]:
    rows = []
    for t in study.trials:
        curve = t.user_attrs.get("curve", [])
        rows.append({"number": t.number, "state": t.state.name, "value": t.value,
                     "params": t.params, "wall_s": t.user_attrs.get("wall_s"),
                     "curve": curve, "paper_score": curve[-1][2] if curve else None,
                     "training_returns": t.user_attrs.get("training_returns"),
                     "hyperparams": t.user_attrs.get("params")})
    return rows


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def write_results(study, out: Path, algo: str, command: str) -> None:
    rows = trial_rows(study)
    write_json(out / "trials.json", {"algo": algo, "command": command, "trials": rows})
    keys = sorted({k for r in rows for k in r["params"]})
    lines = [f"# Optuna search: {algo}", "", f"`{command}`", "",
             "| # | state | validation J*/(J+pen) | paper | wall s | " + " | ".join(keys) + " |",
             "|" + "---|" * (5 + len(keys))]
    done = [r for r in rows if r["value"] is not None or r["curve"]]
    for r in sorted(done, key=lambda r: -(r["value"] if r["value"] is not None else
                                          (r["curve"][-1][1] if r["curve"] else -1))):
        value = r["value"] if r["value"] is not None else (r["curve"][-1][1] if r["curve"] else None)
        lines.append(f"| {r['number']} | {r['state']} | {_fmt(value)} | {_fmt(r['paper_score'])} | "
                     f"{_fmt(r['wall_s'])} | " + " | ".join(_fmt(r["params"].get(k)) for k in keys)
                     + " |")
    write_text(out / "trials.md", "\n".join(lines) + "\n")


def confirm(study, args, out: Path) -> dict:
    """Train trial ``args.confirm``'s hyperparameters with ``args.seeds``; scores per seed."""
    from baselines.scoring.splits import validation_cases
    from baselines.training.curve import case_optima, evaluate_cases
    from baselines.training.hyperparams import run_env_kwargs
    from baselines.training.loading import load_run_policy

    trial = next(t for t in study.trials if t.number == args.confirm)
    params = trial.user_attrs["params"]
    cases = validation_cases(args.validation)
    optima = case_optima(cases, Path(args.out) / "optima-cache")
    path = out / f"confirm-{args.confirm:03d}.json"
    results = json.loads(path.read_text()) if path.exists() else {"trial": args.confirm,
                                                                   "params": params, "seeds": {}}
    for seed in args.seeds:
        if str(seed) in results["seeds"]:
            continue
        name = f"confirm-{args.confirm:03d}-seed{seed}"
        settings = TrainSettings(algo=args.algo, aid=args.aid, seed=seed,
                                 timesteps=args.timesteps, out=str(out / "runs"), name=name,
                                 vec_env=vec_env_for(args.aid),
                                 eval_freq=max(1, args.timesteps // args.evals), checkpoint_freq=0,
                                 eval_split="test", eval_terrains=args.test,
                                 optima_cache=str(Path(args.out) / "optima-cache"), resume=True)
        run_dir = train(settings, params=params)
        curve = json.loads((run_dir / "learning_curve.json").read_text())
        policy = load_run_policy(run_dir)
        validation = evaluate_cases(policy, cases, optima, run_env_kwargs(run_dir))
        done = json.loads((run_dir / "done.json").read_text())
        results["seeds"][str(seed)] = {"validation": validation["score_train"],
                                       "paper": curve[-1]["score_paper"],
                                       "test": curve[-1]["score_test"], "wall_s": done["wall_time_s"]}
        write_json(path, results)
    return results


def yml_entry(params: dict) -> str:
    import yaml

    return yaml.safe_dump({DEFAULT_ENV_ID: params}, sort_keys=False)


def main(argv=None) -> None:
    import optuna

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", required=True, choices=("ppo", "sac"))
    parser.add_argument("--aid", default="none", choices=("none", "residual", "dagger"),
                        help="residual: PPO on the residual of the classical controller; "
                             "dagger: DAgger on the optimum (no RL steps)")
    parser.add_argument("--space", default="full", choices=("full", "arrival"),
                        help="--aid dagger only: full (DAgger's own settings) or arrival (the "
                             "expert's terminal margin on the shipped entry)")
    parser.add_argument("--trials", type=int, default=10, help="trials to run in this call")
    parser.add_argument("--timesteps", type=int, default=600_000, help="agent steps per trial")
    parser.add_argument("--evals", type=int, default=4, help="intermediate evaluations per trial")
    parser.add_argument("--validation", type=int, default=6, help="validation terrains (<= 10)")
    parser.add_argument("--storage", default=None, help="Optuna storage, e.g. sqlite:///tune.db")
    parser.add_argument("--study", default=None, help="study name (default tfenv-<algo>)")
    parser.add_argument("--out", default=None, help="directory of the runs and the tables")
    parser.add_argument("--seed", type=int, default=0, help="training seed of every trial")
    parser.add_argument("--show", action="store_true", help="only write/print the tables")
    parser.add_argument("--confirm", type=int, default=None, help="trial to re-train with --seeds")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--test", type=int, default=10, help="test terrains of --confirm")
    parser.add_argument("--write-yml", type=int, default=None, help="print a trial's entry")
    args = parser.parse_args(argv)
    if args.aid != "none" and args.algo != "ppo":
        parser.error(f"--aid {args.aid} is searched for ppo only")
    if args.space != "full" and args.aid != "dagger":
        parser.error(f"--space {args.space} is a space of --aid dagger, got --aid {args.aid}")
    for name, low in (("trials", 0), ("timesteps", 1), ("evals", 1)):
        if getattr(args, name) < low:
            parser.error(f"--{name} must be >= {low}, got {getattr(args, name)}")
    if not 1 <= args.validation <= 10:
        parser.error(f"--validation must be in [1, 10], got {args.validation}")
    args.out = args.out or f"runs/tune/{_space(args)}"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/tune.py " + " ".join(sys.argv[1:] if argv is None else argv)
    sampler = optuna.samplers.TPESampler(seed=args.seed, n_startup_trials=4, multivariate=True)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=0)
    study = optuna.create_study(study_name=args.study or f"tfenv-{_space(args)}", storage=args.storage,
                                load_if_exists=True, direction="maximize", sampler=sampler,
                                pruner=pruner)
    if args.write_yml is not None:
        print(yml_entry(next(t for t in study.trials if t.number == args.write_yml).user_attrs["params"]))
        return
    if args.confirm is not None:
        print(json.dumps(confirm(study, args, out), indent=1))
        return
    if not args.show and not study.trials:
        for values in SEEDS[_space(args)]:
            study.enqueue_trial(values)
    if not args.show and args.trials:
        study.optimize(make_objective(args), n_trials=args.trials, gc_after_trial=True,
                       catch=(ValueError, RuntimeError),
                       callbacks=[lambda s, t: write_results(s, out, _label(args), command)])
    write_results(study, out, _label(args), command)
    print((out / "trials.md").read_text())
    complete = [t for t in study.trials if t.value is not None and not math.isnan(t.value)]
    if complete:
        best = max(complete, key=lambda t: t.value)
        print(f"best: trial {best.number}, {best.value:.4f}: {json.dumps(best.params)}")


if __name__ == "__main__":
    main()
