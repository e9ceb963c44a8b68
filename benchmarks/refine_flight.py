"""Certified flights: local descent on a flown policy's actions, added to a flights file.

Flies one policy (``mpc``, or ``optimal``: the tracker of J*'s plan) on each terrain at 0.1 s
decisions, then minimizes the flight's priced cost J + P (the sum of minus the rewards, so the
very number a score divides) over the sequence of actions itself
(:func:`optimal.flights.refine_actions`). The result is a flight of the environment, so its
J + P bounds the environment's optimum from above; where it is below J*, J* is a local optimum
(docs/optimal.md, "Certified flights"). Prints J*, the policy's J + P and the refined one; with
``--out`` adds each refined flight that improves on the file's to that flights file (written
atomically after every terrain: an interrupted run keeps what it finished).

    python benchmarks/refine_flight.py --terrains extreme-test-0030,extreme-test-0097 --policy mpc \\
        --cache DIR --out optimal/data/flights.json

Not a test: the tool that finds the yardstick's certified flights.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def collocation_plan(scenario):
    """The plan that the yardstick's collocation start reaches
    (:data:`optimal.multistart.COLLOCATION_START`: ``optimal.solve`` on the yardstick's options
    from the trapezoidal collocation's solution, 60 intervals started from F; the cross-check's
    polish, benchmarks/crosscheck.py)."""
    from optimal.multistart import COLLOCATION_START, _solve_start, cost_model_of

    return _solve_start(scenario, COLLOCATION_START, cost_model_of())


def table(path) -> str:
    """The flights of a flights file against the shipped J* (markdown)."""
    from optimal.bundle import check_shipped
    from optimal.flights import load_flights

    summaries = check_shipped()["summaries"]
    lines = ["| terrain | J* [s] | certified flight J + P [s] | J* / flight | flight's source |",
             "|---|---|---|---|---|"]
    for terrain, flight in sorted(load_flights(path).items()):
        s = summaries.get(terrain)
        if s is None:
            j = "not shipped"
        elif s["success"]:
            j = f"{s['priced_cost']:.3f}"
        else:
            j = f"refused ({s['priced_cost']:.3f}: {s['message']})"
        ratio = f"{s['priced_cost'] / flight.priced_cost_s:.3f}" if s and s["success"] else "-"
        lines.append(f"| {terrain} | {j} | {flight.priced_cost_s:.3f} | {ratio} | {flight.source} |")
    return "\n".join(lines)


def prune(path) -> list[str]:
    """Drop from a flights file each flight that no longer lies below its terrain's shipped J*
    (a re-ship found a lower optimum; the flight stays a true bound, but the yardstick is the
    lower of the two, so it no longer counts). Keeps the flights of refused or unshipped J*.
    Returns the dropped ids; the file is rewritten atomically."""
    from optimal.bundle import check_shipped
    from optimal.flights import load_flights, write_flights

    summaries = check_shipped()["summaries"]
    flights = load_flights(path)
    dropped = [t for t, f in sorted(flights.items()) if t in summaries and summaries[t]["success"]
               and f.priced_cost_s >= summaries[t]["priced_cost"]]
    if dropped:
        write_flights({t: f for t, f in flights.items() if t not in dropped}, path)
    return dropped


def main(argv=None) -> int:
    from baselines.policies.mpc import MPCPolicy
    from baselines.policies.optimal import OptimalPolicy
    from baselines.rollout.batch import fly_batch
    from optimal.flights import CertifiedFlight, fly_actions, load_flights, refine_actions, write_flights
    from optimal.multistart import cost_model_of
    from optimal.store import scenario_for, solution
    from tfenv.env import TerrainFollowEnv

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--terrains", "--terrain", default="extreme-test-0002",
                        help="comma-separated terrain ids")
    parser.add_argument("--policy", default="mpc", choices=("optimal", "mpc", "collocation"),
                        help="the flight to start from: mpc's, the re-flight of J*'s plan "
                             "(optimal), or the re-flight of the plan that optimal.solve reaches "
                             "from the collocation's solution (collocation: the cross-check's "
                             "polish, benchmarks/crosscheck.py, where it found a lower J*)")
    parser.add_argument("--iterations", type=int, default=150)
    parser.add_argument("--cache", default=None, help="cache of optima (default: none)")
    parser.add_argument("--out", default=None, help="flights file to add the refined flights to")
    parser.add_argument("--table", default=None, metavar="FLIGHTS",
                        help="print the table of a flights file against the shipped J* and stop")
    parser.add_argument("--prune", default=None, metavar="FLIGHTS",
                        help="drop the flights of a flights file that no longer lie below their "
                             "shipped J* (after a re-ship) and stop")
    args = parser.parse_args(argv)
    if args.prune or args.table:
        try:  # a bad flights file or stale shipped optima: ValueError (StaleOptimaError) naming it
            if args.prune:
                dropped = prune(args.prune)
                print(f"dropped {len(dropped)} flight(s) at or above their shipped J*: "
                      f"{', '.join(dropped) or 'none'}")
            else:
                print(table(args.table))
        except ValueError as exc:
            print(f"refine_flight: error: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.iterations < 1:
        parser.error(f"--iterations must be >= 1, got {args.iterations}")
    for terrain in [t.strip() for t in args.terrains.split(",") if t.strip()]:
        scenario = scenario_for(terrain)
        # the optimum the evaluation flies: the shipped one first (mpc warm-starts from its
        # arrays, so another copy of the same optimum would fly another flight)
        optimum, _ = solution(scenario, cost_model_of(), "optimal",
                              None if args.cache is None else Path(args.cache) / "solutions")
        if args.policy == "collocation":
            plan = collocation_plan(scenario)
            if not plan.success:  # its flight still counts: the descent certifies the flight
                print(f"{terrain}: the polish of the collocation was refused ({plan.message}); "
                      "flying its plan all the same")
            policy = OptimalPolicy(plan, scenario=scenario, dt_s=0.1)
        else:
            policy = (MPCPolicy(optimum, scenario=scenario) if args.policy == "mpc"
                      else OptimalPolicy(optimum, scenario=scenario, dt_s=0.1))
        _, actions = fly_batch([scenario], [policy], {})
        env = TerrainFollowEnv(terrain=scenario.terrain)
        start_actions = np.asarray(actions[0], dtype=float)
        start_cost = fly_actions(env, start_actions).cost
        if start_cost is None:
            print(f"{terrain}: the {args.policy} flight does not arrive; nothing to refine")
            continue
        t0 = time.perf_counter()
        refined, cost, nit = refine_actions(env, start_actions, args.iterations)
        j_star = optimum.priced_cost if optimum.success else float("nan")
        print(f"{terrain}: J* {j_star:.3f} s ({'accepted' if optimum.success else 'not accepted'}); "
              f"{args.policy} flown {start_cost:.3f} s; refined {cost:.3f} s after {nit} L-BFGS-B "
              f"iterations, {time.perf_counter() - t0:.0f} s", flush=True)
        if args.out:
            flights = load_flights(args.out)
            old = flights.get(terrain)
            if old is None or cost < old.priced_cost_s:
                flights[terrain] = CertifiedFlight(
                    terrain, refined, cost, f"{args.policy}'s flight refined by {nit} L-BFGS-B "
                                            "iterations (benchmarks/refine_flight.py)"
                    if args.policy != "collocation" else
                    f"the re-flight of the collocation's polished plan"
                    f"{'' if plan.success else ' (refused by its judge)'} refined by {nit} "
                    "L-BFGS-B iterations (benchmarks/refine_flight.py)")
                write_flights(flights, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
