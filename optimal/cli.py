"""``tfbench solve`` and ``tfbench paper``: the reference optimum from the command line.

``tfbench solve --scenario paper-1 --objective min-time --json out.json --plot out.png`` solves
one case and writes the result's scalar fields as JSON (exit code 1 and a one-line reason if the
solve fails, 2 for bad input). ``tfbench paper`` solves every paper case and objective and
writes a Markdown table and the figures that mirror the paper's.
"""

from __future__ import annotations

import json
import os
import sys

from optimal.result import _atomic_write
from optimal.solver import OBJECTIVES, THROTTLE_MODES, solve
from tfenv.scenarios import PAPER_CASES

__all__ = ["add_parser", "run_solve", "run_paper", "PAPER_RUNS"]

#: (case, objective, length scale [ft]) of ``tfbench paper``: the paper's ell = 1 ft
#: (SPEC section 5) for TF and PTF.
PAPER_RUNS = tuple((case, objective) for case in PAPER_CASES for objective in OBJECTIVES)
PAPER_LENGTH_SCALE_FT = 1.0


def add_parser(subparsers):
    p = subparsers.add_parser("solve", help="solve one scenario for the exact optimum",
                              description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-1", choices=PAPER_CASES)
    p.add_argument("--objective", default="tf", choices=OBJECTIVES)
    p.add_argument("--phi", type=float, default=0.5, help="time weight (tf only; default 0.5)")
    p.add_argument("--length-scale-ft", type=float, default=30.0,
                   help="deviation length scale ell [ft] (default 30, the environment's; 1 = paper)")
    p.add_argument("--throttle", default="auto", choices=THROTTLE_MODES)
    p.add_argument("--terrain", default=None, help="CSV of x_ft,ground_ft (default: the paper's)")
    p.add_argument("--json", default=None, help="write the scalar fields here")
    p.add_argument("--save", default=None, help="save the full result (<stem>.npz + <stem>.json)")
    p.add_argument("--plot", default=None, help="write a figure of the solution here")
    p.set_defaults(func=run_solve)
    q = subparsers.add_parser("paper", help="solve every paper case; Markdown table and figures")
    q.add_argument("--out", default="docs", help="directory for paper_results.md and figures/")
    q.add_argument("--quiet", action="store_true")
    q.set_defaults(func=run_paper)
    return p


def run_solve(args) -> int:
    from tfenv.scenarios import get_scenario
    from tfenv.terrain import Terrain

    terrain = Terrain.from_csv(args.terrain) if args.terrain else None
    scenario = get_scenario(args.scenario, terrain=terrain)
    result = solve(scenario, args.objective, phi=args.phi, length_scale_ft=args.length_scale_ft,
                   throttle=args.throttle)
    summary = result.summary()
    if args.json:
        text = json.dumps(summary, indent=1, sort_keys=True) + "\n"
        _atomic_write(args.json, lambda handle: handle.write(text), binary=False)
    if args.save:
        result.save(args.save)
    if args.plot:
        from optimal.plots import plot_solution

        plot_solution(result, args.plot)
    print(result)
    if not result.success:
        print(f"tfbench solve: {result.message}", file=sys.stderr)
        return 1
    return 0


def paper_table(results) -> str:
    """Markdown table of (case, objective, flight time, cost, switches, solve time, iterations)."""
    lines = [
        "| case | objective | throttle | flight time (s) | J (s) | switches (ft) | solve time (s) "
        "| iterations | success |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        switches = ", ".join(f"{s:,.0f}" for s in r.switch_points_ft) or "none"
        lines.append(
            f"| {r.scenario} | {r.objective} | {r.throttle_mode} | {r.time_of_flight_s:.2f} "
            f"| {r.cost:.4g} | {switches} | {r.solve_time_s:.2f} | {r.nit} | "
            f"{'yes' if r.success else 'no: ' + r.message.split(':')[0]} |")
    return "\n".join(lines) + "\n"


def run_paper(args) -> int:
    from optimal.plots import paper_figures

    results = {}
    for case, objective in PAPER_RUNS:
        r = solve(case, objective, length_scale_ft=PAPER_LENGTH_SCALE_FT)
        results[(case, objective)] = r
        if not args.quiet:
            print(r, flush=True)
    ordered = [results[key] for key in PAPER_RUNS]
    rows = []
    for r in ordered:
        if r.piecewise_linear is not None:
            rows.append(r.piecewise_linear)
        rows.append(r)
    table = paper_table(rows)
    os.makedirs(args.out, exist_ok=True)
    figures = paper_figures(results, os.path.join(args.out, "figures"))
    header = ("Reference optima of the paper cases, `tfbench paper` (phi = 0.5 and ell = 1 ft for "
              "TF, SPEC section 5). Each case is solved piecewise-linear first, then bang-bang "
              "with the detected structure (`throttle=auto`); both rows are shown, and the bang-bang row's solve time and iterations include the piecewise-linear stage.\n\n")
    _atomic_write(os.path.join(args.out, "paper_results.md"),
                  lambda handle: handle.write(header + table), binary=False)
    print(table)
    for path in figures:
        print(path)
    return 0 if all(r.success for r in ordered) else 1
