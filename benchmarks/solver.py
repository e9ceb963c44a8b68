"""Solve-time benchmark of the reference optimizer: median wall time and iterations per case.

    python benchmarks/solver.py                 # every case, 5 runs each
    python benchmarks/solver.py --runs 3 --case paper-1/tf

Each case is solved once untimed first (so Numba's compilation and cache loading are not timed),
then ``--runs`` times. Target (issue 3): paper-1 TF in 1 s or less on a 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import optimal

#: name -> solve() keyword arguments
CASES = {
    "paper-1/tf": dict(scenario="paper-1", objective="tf", length_scale_ft=1.0),
    "paper-1/tf/ell=30": dict(scenario="paper-1", objective="tf", length_scale_ft=30.0),
    "paper-1/tf/bang-bang": dict(scenario="paper-1", objective="tf", length_scale_ft=1.0,
                                 throttle="bang-bang"),
    "paper-2/tf": dict(scenario="paper-2", objective="tf", length_scale_ft=1.0),
    "paper-2/tf/ell=30": dict(scenario="paper-2", objective="tf", length_scale_ft=30.0),
    "paper-3/tf": dict(scenario="paper-3", objective="tf", length_scale_ft=1.0),
    "paper-1/ptf": dict(scenario="paper-1", objective="ptf", length_scale_ft=1.0),
    "paper-1/min-time": dict(scenario="paper-1", objective="min-time"),
    "paper-3/min-time": dict(scenario="paper-3", objective="min-time"),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--case", action="append", choices=sorted(CASES),
                        help="case(s) to run (default: all)")
    args = parser.parse_args(argv)
    names = args.case or list(CASES)
    print(f"# optimal.solve benchmark: {args.runs} runs per case, median; "
          f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}; load average at start "
          f"{', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print("| case | median solve time (s) | min-max (s) | iterations | J (s) | t_f (s) | success |")
    print("|---|---|---|---|---|---|---|")
    for name in names:
        kwargs = CASES[name]
        optimal.solve(**kwargs)  # warm-up: compilation / cache load
        times, iterations = [], []
        result = None
        for _ in range(args.runs):
            started = time.perf_counter()
            result = optimal.solve(**kwargs)
            times.append(time.perf_counter() - started)
            iterations.append(result.nit)
        print(f"| {name} | {statistics.median(times):.3f} | {min(times):.3f}-{max(times):.3f} "
              f"| {statistics.median(iterations):.0f} | {result.cost:.4f} "
              f"| {result.time_of_flight_s:.3f} | {result.success} |", flush=True)
    print(f"# load average at end {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
