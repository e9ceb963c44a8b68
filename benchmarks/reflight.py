"""Re-flight of the env optimum by ``OptimalPolicy``: score J*/(J + P_f), arrivals in the box.

    python benchmarks/reflight.py [--n-test 20] [--out runs/optima] [--margin 0.5]

Flies the three paper cases and test terrains 0..n-1 (paper-1 start) in ``TerrainFollow-v0``
with the optimum over the env's terminal set (cached solves under ``--out``, as ``tfbench
optima`` writes them) and prints per terrain the score, the terminal penalty and the arrival
errors, then the min/median score, the arrivals inside the box and the classical controller's
largest score.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import optimal
import tfenv  # noqa: F401  (registers the env)
from baselines.classical import ClassicalController
from baselines.rollout import rollout
from optimal.optima import load_solution, scenario_for, solve_terrain


def _fly(label, optimum, policy_kwargs):
    sc = scenario_for(label)
    env = gym.make("TerrainFollow-v0", scenario=sc.name, terrain=sc.terrain) if label.startswith("test") \
        else gym.make("TerrainFollow-v0", scenario=label)
    base = env.unwrapped
    out = {}
    for name, policy in (("optimal", optimal.OptimalPolicy(optimum, scenario=base.scenario, dt_s=base.dt,
                                                           **policy_kwargs)),
                         ("classical", ClassicalController())):
        traj = rollout(env, policy, seed=0)
        priced = traj.cost + traj.terminal_penalty
        a = traj.arrays
        miss = (a["mach"][-1] - base.scenario.final_mach,
                a["flight_path_deg"][-1] - base.scenario.final_flight_path_deg,
                a["altitude_ft"][-1] - base.scenario.final_altitude_ft)
        out[name] = (optimum.priced_cost / priced if traj.event == "arrived" else 0.0,
                     traj.terminal_penalty, miss)
    env.close()
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-test", type=int, default=20)
    p.add_argument("--out", default="runs/optima")
    p.add_argument("--margin", type=float, default=0.5)
    args = p.parse_args(argv)
    labels = ["paper-1", "paper-2", "paper-3"] + [f"test-{i:04d}" for i in range(args.n_test)]
    scores, inside, classical, times = [], 0, [], []
    for label in labels:
        optimum = load_solution(args.out, label)
        if optimum is None:
            solve_terrain(label, args.out)
            optimum = load_solution(args.out, label)
        times.append(optimum.solve_time_s)
        r = _fly(label, optimum, dict(arrival_margin=args.margin))
        s, pen, miss = r["optimal"]
        scores.append(s)
        inside += pen <= 0.0
        classical.append(r["classical"][0])
        print(f"{label}: J* {optimum.priced_cost:.3f}  score {s:.4f}  penalty {pen:.3f}  "
              f"(miss Mach {miss[0]:+.4f} gamma {miss[1]:+.2f} deg alt {miss[2]:+.1f} ft)  "
              f"classical {r['classical'][0]:.4f}")
    print(f"optimal: min {min(scores):.4f} median {np.median(scores):.4f}; inside the box "
          f"{inside}/{len(labels)}; classical max {max(classical):.4f} "
          f"(limit {1 + optimal.SCORE_TOLERANCE:.4f}); median solve {np.median(times):.2f} s")


if __name__ == "__main__":
    main()
