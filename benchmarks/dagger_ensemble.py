"""Does averaging learned policies close their gap? The mean action of several runs, flown.

Loads finished training runs (``tfbench train`` directories, e.g. the seeds of one ``--aid
dagger`` entry), flies their mean deterministic action on the first ``--n-test`` test terrains
in the batched env (with the env kwargs the evaluation flies the runs with,
``baselines.training.hyperparams.run_env_kwargs``: the same for every run, or refused), and prints the
IQM of J*/(J + P_f) over the terrains (0 without arrival, J* the shipped optimum), the mean and
the success rate; with ``--each`` also every run alone, the same way.

    python benchmarks/dagger_ensemble.py RUN0 RUN1 RUN2 RUN3 RUN4 --n-test 100 --each

Not a test, and not a policy of the leaderboard: a probe of what the seeds' spread costs
(docs/learning_from_the_optimum.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from baselines.common.errors import UserError
from baselines.rollout.batch import fly_batch
from baselines.scoring.metrics import interquartile_mean
from baselines.scoring.optima import optimum_for, priced_cost
from baselines.scoring.tracks import track_cases
from baselines.training.hyperparams import run_env_kwargs
from baselines.training.loading import load_run_policy


class MeanPolicy:
    """SB3's ``predict`` of the mean deterministic action of ``members``."""

    def __init__(self, members):
        self.members = list(members)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        actions = [m.predict(observation, deterministic=True)[0] for m in self.members]
        return np.mean(actions, axis=0), state


def score(policy, n_test: int, env_kwargs: dict) -> tuple[float, float, float]:
    """(IQM, mean, success rate) of ``policy`` on the first ``n_test`` test terrains."""
    cases = track_cases("test", n_test)
    envs = [c.env() for c in cases]
    best = [priced_cost(optimum_for(c, e)[0]) for c, e in zip(cases, envs)]
    trajectories, _ = fly_batch([e.unwrapped.scenario for e in envs], [policy] * len(envs),
                                env_kwargs)
    scores = np.array([b / (t.cost + t.terminal_penalty) if t.event == "arrived" else 0.0
                       for t, b in zip(trajectories, best)])
    success = np.mean([t.event == "arrived" and t.terminal_penalty == 0 for t in trajectories])
    return interquartile_mean(scores), float(scores.mean()), float(success)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="finished training run directories")
    parser.add_argument("--n-test", type=int, default=100, help="test terrains (default 100)")
    parser.add_argument("--each", action="store_true", help="also every run alone")
    args = parser.parse_args(argv)
    if not 1 <= args.n_test <= 100:
        parser.error(f"--n-test must be in [1, 100], got {args.n_test}")
    try:
        kwargs = [run_env_kwargs(run) for run in args.runs]
        if any(k != kwargs[0] for k in kwargs):
            raise UserError("the runs are flown with different env kwargs: "
                            + "; ".join(f"{run}: {k}" for run, k in zip(args.runs, kwargs)))
        members = []
        for run in args.runs:
            policy = load_run_policy(run)
            members.append(policy[0] if isinstance(policy, tuple) else policy)
    except UserError as exc:
        print(f"dagger_ensemble: error: {exc}", file=sys.stderr)
        return 2
    env_kwargs = kwargs[0]
    rows = [(f"mean of {len(members)}", MeanPolicy(members))]
    if args.each:
        rows += [(run.name, member) for run, member in zip(args.runs, members)]
    print(f"| policy | IQM over {args.n_test} test terrains | mean | success |\n|---|---|---|---|")
    for name, policy in rows:
        iqm, mean, success = score(policy, args.n_test, env_kwargs)
        print(f"| {name} | {iqm:.4f} | {mean:.4f} | {success:.0%} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
