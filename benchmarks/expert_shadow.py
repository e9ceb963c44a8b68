"""What would DAgger's experts label along a learner's own flight? The learner flies, both label.

Flies the policy of a finished ``--aid dagger`` run on one train terrain (paper-1 start, the
run's decision interval, the expert's margin from its settings) and, at every decision, asks
the two DAgger experts of ``baselines.training.demos.expert`` for their action at the learner's
state: the terrain's optimum tracked from there (``fixed``: ``expert_resolve_every`` 0) and the
optimum re-solved from there every ``--resolve-every`` decisions (``resolve``). Prints per
decision the progress x, Mach, and the throttle and alpha actions of the learner and of both
experts (from ``--from`` on), then the arrival's Mach error and the re-solving expert's failures.

    python benchmarks/expert_shadow.py --run runs/ppo-dagger-seed0 --terrain 3 --from 55

Not a test: a probe of the DAgger labels (docs/learning_from_the_optimum.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from baselines.training.demos import decision_env_kwargs, expert, make_demo_env, terrain_solution
from baselines.training.imitation import imitation_params
from baselines.training.loading import load_run_policy
from tfenv.observation import decode


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="a finished --aid dagger run")
    parser.add_argument("--terrain", type=int, default=3, help="train terrain index")
    parser.add_argument("--resolve-every", type=int, default=2,
                        help="decisions between the re-solving expert's re-solves (>= 1)")
    parser.add_argument("--from", dest="first", type=int, default=0, help="first decision printed")
    parser.add_argument("--cache", type=Path, default=None,
                        help="optima cache (default: the run's parent's optima-cache)")
    args = parser.parse_args(argv)
    if args.resolve_every < 1:
        parser.error(f"--resolve-every must be an integer >= 1, got {args.resolve_every}")
    settings_path = args.run / "settings.json"
    if not settings_path.exists():
        parser.error(f"{args.run} is not a run directory (no settings.json)")
    hyper = json.loads(settings_path.read_text()).get("hyperparams") or {}
    margin = imitation_params(hyper)["expert_terminal_margin"]
    env_kwargs = dict(hyper.get("env_kwargs") or {})
    interval = env_kwargs.pop("decision_interval_s", None) or 0.1
    env_kwargs.update(decision_env_kwargs(interval))
    policy = load_run_policy(args.run)
    policy = policy[0] if isinstance(policy, tuple) else policy
    cache = args.cache or args.run.parent / "optima-cache"
    solution = terrain_solution("train", args.terrain, cache, margin)
    env = make_demo_env("train", args.terrain, env_kwargs)
    resolving = expert(solution, env, interval, resolve_every=args.resolve_every,
                       terminal_margin=margin)
    fixed = expert(solution, env, interval)
    obs, _ = env.reset(seed=0)
    print(f"{args.run} on train-{args.terrain:04d}: decisions every {interval:g} s, expert margin "
          f"{margin:g}, re-solves every {args.resolve_every} decisions")
    print(f"{'k':>4s} {'x':>7s} {'Mach':>7s}  throttle: learner  fixed  resolve   "
          "alpha: learner  fixed  resolve")
    k = 0
    while True:
        action = policy.predict(obs, deterministic=True)[0]
        by_resolve = resolving.predict(obs)[0]
        by_fixed = fixed.predict(obs)[0]
        if k >= args.first:
            mach = decode(obs).mach
            print(f"{k:4d} {float(obs[0]):+7.3f} {mach:7.4f}  {action[1]:+16.2f} {by_fixed[1]:+6.2f} "
                  f"{by_resolve[1]:+8.2f}   {action[0]:+14.2f} {by_fixed[0]:+6.2f} {by_resolve[0]:+8.2f}")
        obs, _, terminated, truncated, info = env.step(action)
        k += 1
        if terminated or truncated:
            break
    stats = resolving.statistics()
    scenario = env.unwrapped.scenario
    final_mach = scenario.final_speed_fps / scenario.aircraft.speed_of_sound_fps
    print(f"{info.get('event', 'truncated')} after {k} decisions; final Mach error "
          f"{info.get('mach', float('nan')) - final_mach:+.4f}; re-solves {stats['resolves']}, "
          f"failed {stats['failures']}")
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
