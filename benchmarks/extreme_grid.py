"""Does the yardstick's node grid converge beyond the flyability bounds? A ladder of grids.

For each extreme test terrain, one ``optimal.solve`` (TF, the environment's terminal set and
cost, paper-1 start) per number of node subdivisions in ``--subdivisions``, each warm-started
from the last successful level; per level it prints the verdict, J + P_f [s], the
re-simulation's largest altitude gap [ft] and J of the re-simulated flight [s] (the controls
flown open loop through tfenv's integrator: ``verification["resim_cost"]``), and the solve's
wall time. ``--resim-gap-ft`` loosens the judge's re-simulation tolerance (default 3 ft, that of
:class:`optimal.checks.Tolerances`): at fine grids the plans ride the g-limits, and an open-loop
re-flight of such a plan drifts by a few feet while its J agrees. One JSON object per line goes
to ``--out`` (appended; a terrain whose whole ladder is there is skipped, one left halfway is
solved again from its first level).

    python benchmarks/extreme_grid.py --terrains 0-9 --subdivisions 6,8,12,16 --out grid.jsonl
    python benchmarks/extreme_grid.py --terrains 2 --subdivisions 6,8,12 --step-ft 50 --out grid.jsonl
    python benchmarks/extreme_grid.py --summarize grid.jsonl --optima DIR/optima.json \
        --metrics EVAL/metrics.json                       # the table, J* and the best flights beside

``--step-ft`` is the NLP's RK4 step along x, where alpha's g-limits are held (the judge checks
them on the 25 ft output grid). ``--reflight`` flies every plan closed loop as the ``optimal``
policy flies J*'s plan and records that flight's J + P_f and its largest gap to the plan.

Not a test: a measurement of the yardstick (docs/optimal.md, "Beyond the flyability bounds").
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from baselines.scoring.tracks import EXTREME
from optimal.checks import Tolerances
from optimal.multistart import SOLVE_OPTIONS, cost_model_of, priced_cost
from optimal.solver import solve
from optimal.store import scenario_for
from tfenv.generator import terrain_id


def parse_range(text: str) -> list[int]:
    """``"0-9"`` or ``"0,2,5"`` (or both, comma-separated) -> the indices."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def reflight(terrain: str, result) -> dict:
    """The plan flown closed loop by the ``optimal`` policy's tracking law in the environment
    (:class:`baselines.policies.optimal.OptimalPolicy`, 0.1 s decisions): its J + P_f [s], its
    event and its largest altitude gap to the plan [ft]."""
    import numpy as np

    from baselines.policies.optimal import OptimalPolicy
    from baselines.rollout.episode import rollout
    from baselines.scoring.tracks import case_of

    env = case_of(terrain).env()
    try:
        flight = rollout(env, OptimalPolicy(result, scenario=env.unwrapped.scenario), seed=0)
    finally:
        env.close()
    plan = result.arrays
    gap = np.abs(flight["altitude_ft"] - np.interp(flight["x_ft"], plan["x_ft"], plan["altitude_ft"]))
    return {"reflight_cost_s": float(flight.cost + flight.terminal_penalty), "reflight_event": flight.event,
            "reflight_gap_ft": float(gap.max())}


def ladder(terrain: str, subdivisions, tolerances: Tolerances, step_ft: float = 200.0,
           flown: bool = False):
    """Yield one record per level of ``subdivisions`` on ``terrain`` (``step_ft``: the NLP's
    RK4 step, where alpha's g-limits are held; ``flown``: each plan also re-flown closed loop,
    :func:`reflight`)."""
    scenario = scenario_for(terrain)
    pricing = cost_model_of()
    previous = None
    for n in subdivisions:
        start = time.perf_counter()
        result = solve(scenario, "tf", initial=previous, node_subdivisions=n, phi=pricing.phi,
                       length_scale_ft=pricing.length_scale_ft, cost_model=pricing,
                       tolerances=tolerances, step_ft=step_ft, **SOLVE_OPTIONS)
        verification = getattr(result, "verification", None) or {}
        yield {"terrain": terrain, "subdivisions": n, "step_ft": step_ft, "warm": previous is not None,
               "success": bool(result.success), "priced_cost_s": priced_cost(result),
               "resim_gap_ft": verification.get("max_altitude_gap_ft"),
               "resim_cost_s": verification.get("resim_cost"),
               "wall_s": round(time.perf_counter() - start, 1), "message": result.message,
               **(reflight(terrain, result) if flown and getattr(result, "arrays", None) else {})}
        if result.success:
            previous = result


def summarize(paths, optima_json: Path | None, metrics: list[Path], level: int) -> str:
    """Markdown: per terrain of the ladder files ``paths``, J* of ``optima_json`` (the yardstick's
    multi-start), the ladder's J + P_f at 6 and at ``level`` subdivisions with its verdict and
    re-simulation, and the best flight of ``metrics`` (``metrics.json`` files of ``tfbench
    evaluate``), then counts."""
    records = {}
    for path in paths:
        for line in Path(path).read_text().splitlines():
            r = json.loads(line)
            records[r["terrain"], r["subdivisions"]] = r
    stars = {}
    if optima_json is not None:
        stars = {r["terrain"]: r.get("priced_cost") for r in json.loads(optima_json.read_text())["records"]
                 if r.get("success")}
    from baselines.reporting.report import load_records

    best = {}
    for path in metrics:
        for r in load_records(path):
            if r.get("status") == "ok" and r.get("arrived"):
                j = r["cost"] + (r.get("terminal_penalty") or 0.0)
                if j < best.get(r["scenario"], (float("inf"),))[0]:
                    best[r["scenario"]] = (j, r["policy"])
    lines = [f"| terrain | J* [s] | 6 subdivisions [s] | {level} subdivisions [s] | verdict | "
             "re-simulation gap [ft] | re-simulated J [s] | best flight [s] |",
             "|---|---|---|---|---|---|---|---|"]
    default_gap = Tolerances().resim_altitude_gap_ft
    below_star = below_flight = accepted3 = accepted10 = n = 0
    bounded = bounded_any = flown = 0
    for terrain in sorted({t for t, _ in records}):
        fine = records.get((terrain, level))
        if fine is None:
            continue
        n += 1
        coarse = records.get((terrain, 6), {})
        star = stars.get(terrain)
        flight = best.get(terrain)
        gap = fine.get("resim_gap_ft")
        verdict = "ok" if fine["success"] else fine["message"].split(":")[0][:40]
        below_star += star is not None and fine["priced_cost_s"] < star * (1 - 1e-3)
        below_flight += flight is not None and fine["priced_cost_s"] <= flight[0]
        accepted3 += bool(fine["success"]) and gap is not None and gap <= default_gap
        accepted10 += bool(fine["success"])
        if flight is not None and star is not None:  # does the smaller J bound the best flight?
            flown += 1
            bounded += min(star, fine["priced_cost_s"] if fine["success"] else star) \
                <= flight[0] * (1 + 1e-4)
            bounded_any += min(star, fine["priced_cost_s"]) <= flight[0] * (1 + 1e-4)
        lines.append(f"| {terrain} | {'-' if star is None else f'{star:.3f}'} | "
                     f"{coarse.get('priced_cost_s', float('nan')):.3f} | {fine['priced_cost_s']:.3f} | "
                     f"{verdict} | {'-' if gap is None else f'{gap:.2f}'} | "
                     f"{'-' if fine.get('resim_cost_s') is None else format(fine['resim_cost_s'], '.3f')} | "
                     f"{'-' if flight is None else f'{flight[0]:.3f} ({flight[1]})'} |")
    lines += ["", f"{n} terrains at {level} subdivisions: {below_star} below J* by more than 0.1 %, "
              f"{below_flight} at or below the best flight, {accepted10} accepted by the judge as "
              f"run, {accepted3} of them within its default {default_gap:g} ft re-simulation gap. "
              "The smaller of "
              f"J* and the accepted fine plan bounds the best flight (within 1e-4) on {bounded} of "
              f"{flown} terrains with both; the smaller of J* and the fine plan accepted or not on "
              f"{bounded_any}."]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--terrains", default="0-9", help="extreme test terrain indices")
    parser.add_argument("--subdivisions", default="6,8,12,16")
    parser.add_argument("--resim-gap-ft", type=float, default=Tolerances().resim_altitude_gap_ft)
    parser.add_argument("--step-ft", type=float, default=200.0,
                        help="the NLP's RK4 step along x [ft], where the g-limits are held "
                             "(optimal.solve's step_ft; default 200)")
    parser.add_argument("--reflight", action="store_true",
                        help="also fly every plan closed loop (the optimal policy's tracking law) "
                             "and record its J + P_f and its largest altitude gap to the plan")
    parser.add_argument("--out", type=Path, help="JSON lines, appended")
    parser.add_argument("--summarize", type=Path, nargs="+", metavar="JSONL",
                        help="instead of solving: the table of these ladder files")
    parser.add_argument("--optima", type=Path, help="--summarize: optima.json of the yardstick")
    parser.add_argument("--metrics", type=Path, nargs="*", default=[],
                        help="--summarize: metrics.json files whose best flight is shown")
    parser.add_argument("--level", type=int, default=12, help="--summarize: the fine level")
    args = parser.parse_args(argv)
    if args.summarize:
        from baselines.common.errors import UserError

        try:
            print(summarize(args.summarize, args.optima, args.metrics, args.level))
        except (UserError, OSError, ValueError, KeyError) as exc:
            print(f"extreme_grid: error: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.out is None:
        parser.error("--out is required (or --summarize)")
    levels = [int(v) for v in args.subdivisions.split(",")]
    if any(v < 1 for v in levels):
        parser.error(f"--subdivisions must be integers >= 1, got {args.subdivisions}")
    if not args.step_ft > 0:
        parser.error(f"--step-ft must be > 0, got {args.step_ft}")
    if not args.resim_gap_ft > 0:
        parser.error(f"--resim-gap-ft must be > 0, got {args.resim_gap_ft}")
    done = set()
    if args.out.exists():
        for line in args.out.read_text().splitlines():
            record = json.loads(line)
            if record.get("step_ft", 200.0) == args.step_ft:
                done.add((record["terrain"], record["subdivisions"]))
    tolerances = Tolerances(resim_altitude_gap_ft=args.resim_gap_ft)
    for index in parse_range(args.terrains):
        terrain = f"{EXTREME}-{terrain_id('test', index)}"
        if all((terrain, n) in done for n in levels):
            continue
        for record in ladder(terrain, levels, tolerances, args.step_ft, args.reflight):
            with args.out.open("a") as f:
                f.write(json.dumps(record) + "\n")
            gap = record["resim_gap_ft"]
            print(f"{terrain} n={record['subdivisions']:>2d} {'ok ' if record['success'] else 'no '}"
                  f"J+P_f {record['priced_cost_s']:8.3f} s  resim gap "
                  f"{'-' if gap is None else f'{gap:.2f}'} ft  resim J "
                  f"{record['resim_cost_s'] if record['resim_cost_s'] is not None else '-'}  "
                  f"{record['wall_s']:.0f} s  {record['message'][:70]}"
                  + (f"  re-flown {record['reflight_cost_s']:.3f} s ({record['reflight_event']}, "
                     f"{record['reflight_gap_ft']:.1f} ft)" if "reflight_cost_s" in record else ""),
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
