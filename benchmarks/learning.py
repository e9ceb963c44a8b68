"""Learning speed of the learned baselines: J*/J on the paper cases against steps and wall time.

    python benchmarks/learning.py --algo ppo --aid residual --timesteps 100000 --seeds 0 1

Trains with ``tfbench train``'s settings into ``--out`` (resuming finished runs) and prints, per
seed, the learning curve of the deterministic policy flown in the plain environment: steps,
wall time and J*/J on each paper case (0 when it does not arrive). Not a test.
"""

from __future__ import annotations

import argparse
import json

from baselines.evaluate import make_env, optimal_solution
from baselines.train import TrainSettings, train

CASES = ("paper-1", "paper-2", "paper-3")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--aid", default="none")
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--eval-freq", type=int, default=25_000)
    parser.add_argument("--out", default="runs/learning")
    args = parser.parse_args()
    optimum = {case: float(optimal_solution(make_env({"scenario": case}), "runs/cache").cost)
               for case in CASES}
    print(f"{args.algo}+{args.aid}: J* = " + ", ".join(f"{c} {j:.3f}" for c, j in optimum.items()))
    for seed in args.seeds:
        run_dir = train(TrainSettings(algo=args.algo, aid=args.aid, seed=seed,
                                      timesteps=args.timesteps, out=args.out,
                                      eval_freq=args.eval_freq, checkpoint_freq=args.eval_freq,
                                      resume=True))
        curve = json.loads((run_dir / "learning_curve.json").read_text())
        print(f"seed {seed}: {'steps':>9s} {'wall [s]':>9s} " + " ".join(f"{c:>8s}" for c in CASES))
        for row in curve:
            scores = [optimum[c] / row[f"{c}_cost"] if row[f"{c}_event"] == "arrived" else 0.0
                      for c in CASES]
            print(f"        {row['steps']:9d} {row['wall_time_s']:9.1f} "
                  + " ".join(f"{s:8.3f}" for s in scores))


if __name__ == "__main__":
    main()
