"""Learning speed of the learned baselines: J*/J on the paper cases against steps and wall time.

    python benchmarks/learning.py --algo ppo --aid residual --timesteps 100000 --seeds 0 1
    python benchmarks/learning.py --algo ppo --vec-env native --timesteps 2000000 --seeds 0 \
        --eval-freq 1000000 --name ppo-noise061 \
        --set "policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)"

Trains with ``tfbench train``'s settings into ``--out`` (resuming finished runs) and prints, per
seed, the learning curve of the deterministic policy flown in the plain environment: steps,
wall time and J*/(J + terminal penalty) on each paper case (0 when it does not arrive).
``--set KEY=VALUE`` overrides one hyperparameter of the shipped file (VALUE read as YAML; the
variant's file is written into the run directory's parent); the sweep behind the shipped
defaults is in docs/baselines.md.
Not a test.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import yaml

from baselines.evaluate import make_env, optimal_solution
from baselines.train import HYPERPARAMS_DIR, TrainSettings, train

CASES = ("paper-1", "paper-2", "paper-3")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--aid", default="none")
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--eval-freq", type=int, default=25_000)
    parser.add_argument("--out", default="runs/learning")
    parser.add_argument("--vec-env", default="dummy", choices=("dummy", "native"))
    parser.add_argument("--name", default=None, help="run directory prefix (default algo-aid)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a hyperparameter of every key of the shipped file")
    args = parser.parse_args()
    hyperparams = None
    if args.set:
        table = yaml.safe_load((HYPERPARAMS_DIR / f"{args.algo}.yml").read_text())
        for item in args.set:
            key, sep, value = item.partition("=")
            if not sep:
                parser.error(f"--set takes KEY=VALUE, got {item!r}")
            parsed = yaml.safe_load(value)
            if isinstance(parsed, str):  # YAML 1.1 reads 6e-4 (no dot) as a string
                try:
                    parsed = float(parsed)
                except ValueError:
                    pass
            for params in table.values():
                params[key] = parsed
        hyperparams = Path(args.out) / f"{args.name or args.algo}.yml"
        hyperparams.parent.mkdir(parents=True, exist_ok=True)
        hyperparams.write_text(yaml.safe_dump(table))
    optimum = {case: float(optimal_solution(make_env({"scenario": case}), "runs/cache").priced_cost)
               for case in CASES}
    print(f"{args.algo}+{args.aid}: J* = " + ", ".join(f"{c} {j:.3f}" for c, j in optimum.items()))
    for seed in args.seeds:
        name = f"{args.name}-seed{seed}" if args.name else None
        run_dir = train(TrainSettings(algo=args.algo, aid=args.aid, seed=seed,
                                      timesteps=args.timesteps, out=args.out, name=name,
                                      hyperparams=None if hyperparams is None else str(hyperparams),
                                      eval_freq=args.eval_freq, checkpoint_freq=args.eval_freq,
                                      resume=True, vec_env=args.vec_env))
        curve = json.loads((run_dir / "learning_curve.json").read_text())
        print(f"seed {seed}: {'steps':>9s} {'wall [s]':>9s} " + " ".join(f"{c:>8s}" for c in CASES))
        for row in curve:
            # J + terminal penalty = minus the return (the score of tfbench evaluate)
            scores = [optimum[c] / -row[f"{c}_return"] if row[f"{c}_event"] == "arrived" else 0.0
                      for c in CASES]
            print(f"        {row['steps']:9d} {row['wall_time_s']:9.1f} "
                  + " ".join(f"{s:8.3f}" for s in scores))


if __name__ == "__main__":
    main()
