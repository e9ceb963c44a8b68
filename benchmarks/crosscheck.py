"""Cross-check of the shipped optima against the independent collocation (issue 9 item 2, issue 14).

    nice -n 15 python benchmarks/crosscheck.py --n 100 --out runs/crosscheck.json

``--tier extreme`` checks the extreme tier's shipped test optima (``extreme-test-0007``) against
their yardstick, the lower of J* and the certified flight (optimal/flights.py).

For each test terrain (the shipped problem: paper-1 start, phi 0.5, ell 30 ft, the env's terminal
set), :func:`optimal.collocation.solve_collocation` solves the same problem by trapezoidal
collocation from its own start (z = F, a speed ramp, full throttle over 60 % of Xf: never the
SQP's answer) on ``--coarse`` intervals, then refines the mesh to ``--fine`` intervals started
from the coarse solution. The trapezoidal J is not mesh-converged at these sizes (test-0002:
1.8 % above the SQP at 60 intervals, 0.57 % at 120), so the collocation's basin is then
polished on the SQP's own discretization: ``optimal.solve(initial=collocation)`` (the altitude
profile and throttle of the collocation as the start; nothing of the shipped optimum). A
polished J below the shipped J* by more than the goal (0.05 %) means the shipped optimum is a
local one. Records ``(J_shipped - J_x) / J_x`` for x = coarse, fine, Richardson extrapolation
(order 2) and polish; the JSON is rewritten atomically after every terrain (resumable).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

GOAL = 5e-4


def shipped_priced_cost(tid: str) -> float:
    """J* of the shipped bundle (optimal/data/optima.json), read without the staleness check:
    the cross-check compares the bundle as shipped, whatever the checkout's solver sources."""
    from optimal.optima import DATA_DIR, MANIFEST_NAME

    return float(json.loads((DATA_DIR / MANIFEST_NAME).read_text())["summaries"][tid]["priced_cost"])


def yardstick(tid: str) -> float:
    """The score's J* of a shipped id: the lower of its shipped priced J* (where its judge
    accepted it) and its certified flight's J + P (:mod:`optimal.flights`)."""
    from optimal.flights import shipped_flights
    from optimal.optima import DATA_DIR, MANIFEST_NAME

    summary = json.loads((DATA_DIR / MANIFEST_NAME).read_text())["summaries"][tid]
    j_star = float(summary["priced_cost"]) if summary["success"] else math.inf
    flight = shipped_flights().get(tid)
    return min(j_star, flight.priced_cost_s if flight is not None else math.inf)


def _polish(sc, start) -> dict:
    """``optimal.solve`` from the collocation ``start`` on the yardstick's discretization
    (:func:`optimal.multistart.solve_options`: the finer node grid beyond the bounds)."""
    import optimal
    from optimal.multistart import solve_options

    t = time.perf_counter()
    options = {**solve_options(sc), "terminal": "env"}
    pol = optimal.solve(sc, "tf", phi=0.5, length_scale_ft=30.0, initial=start, **options)
    return {"cost": float(pol.priced_cost), "success": bool(pol.success),
            "switch_points_ft": [float(v) for v in pol.switch_points_ft],
            "switch_levels": [float(v) for v in pol.switch_levels],
            "time_s": time.perf_counter() - t, "message": pol.message}


def _mesh(c, intervals: int, t0: float) -> dict:
    on = c["throttle"] > 0.5
    return {"intervals": intervals, "cost": c["cost"], "success": c["success"], "nit": c["nit"],
            "time_s": time.perf_counter() - t0,
            "switches_ft": c["x_ft"][1:][np.diff(on.astype(int)) != 0].tolist()}


def check(tid: str, coarse: int, fine: int, maxiter: int, retry_fine: int = 120,
          reference: float | None = None) -> dict:
    """The cross-check of one terrain against its shipped J* (or ``reference``, a J* [s])."""
    from optimal.collocation import solve_collocation
    from optimal.optima import scenario_for

    sc = scenario_for(tid)
    j_ship = shipped_priced_cost(tid) if reference is None else float(reference)
    out = {"terrain": tid, "shipped_priced_cost": j_ship, "load_start": os.getloadavg()[0]}
    kw = dict(objective="tf", phi=0.5, length_scale_ft=30.0, terminal="env")
    t = time.perf_counter()
    c1 = solve_collocation(sc, coarse, maxiter, initial="reference", **kw)
    out["coarse"] = _mesh(c1, coarse, t)
    c2 = c1
    out["fine"], out["richardson_cost"] = None, None
    if fine:  # --fine 0: polish the coarse solution (the basin is what the polish needs)
        t = time.perf_counter()
        c2 = solve_collocation(sc, fine, maxiter, initial=c1, **kw)
        out["fine"] = _mesh(c2, fine, t)
        out["richardson_cost"] = (4.0 * c2["cost"] - c1["cost"]) / 3.0
    out["polish"] = _polish(sc, c2)
    if not out["polish"]["success"] and retry_fine and not fine:
        # the coarse basin led SLSQP astray (test-0089: an arrival at Mach 1.17): refine the
        # collocation's mesh and polish from there (still nothing of the shipped optimum)
        t = time.perf_counter()
        c2 = solve_collocation(sc, retry_fine, maxiter, initial=c1, **kw)
        out["fine"] = _mesh(c2, retry_fine, t)
        out["richardson_cost"] = (4.0 * c2["cost"] - c1["cost"]) / 3.0
        out["polish_coarse"] = out["polish"]
        out["polish"] = _polish(sc, c2)
    pol = out["polish"]
    for k, j in (("coarse", c1["cost"]), ("fine", out["fine"] and c2["cost"]),
                 ("richardson", out["richardson_cost"]),
                 ("polish", pol["cost"] if pol["success"] else None)):
        out[f"rel_{k}"] = None if j is None else (j_ship - j) / j
    out["local_optimum"] = out["rel_polish"] is not None and out["rel_polish"] > GOAL
    return out


import numpy as np  # noqa: E402


def summary(path: Path) -> str:
    """The terrains of a cross-check file whose collocation (polished where the judge accepted
    the polish) lies below today's yardstick by more than :data:`GOAL` (markdown)."""
    records = json.loads(path.read_text())["records"]
    lines = ["| terrain | yardstick today [s] | polished collocation [s] | coarse collocation [s] | "
             "yardstick above the polish |", "|---|---|---|---|---|"]
    checked = below = 0
    for r in records:
        if "error" in r:
            lines.append(f"| {r['terrain']} | error: {r['error']} | | | |")
            continue
        checked += 1
        today = yardstick(r["terrain"]) if r["terrain"].startswith("extreme-") \
            else shipped_priced_cost(r["terrain"])
        pol = r["polish"]["cost"] if r["polish"]["success"] else None
        if pol is not None and (today - pol) / pol > GOAL:
            below += 1
            lines.append(f"| {r['terrain']} | {today:.3f} | {pol:.3f} | {r['coarse']['cost']:.3f} | "
                         f"{(today - pol) / pol:+.2%} |")
        elif pol is None:
            lines.append(f"| {r['terrain']} | {today:.3f} | refused | {r['coarse']['cost']:.3f} | - |")
    return (f"{checked} terrains checked; on {below} an accepted polish is below today's yardstick "
            f"by more than {GOAL:.2%}; the polish was refused on "
            f"{sum(1 for r in records if 'error' not in r and not r['polish']['success'])}.\n\n"
            + "\n".join(lines))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--tier", choices=("default", "extreme"), default="default",
                    help="the test terrains of the default tier (test-0007) or of the extreme "
                         "one (extreme-test-0007; checked against the yardstick: the lower of "
                         "the shipped J* and the certified flight, optimal/flights.py)")
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--coarse", type=int, default=60)
    ap.add_argument("--fine", type=int, default=120, help="0: no refinement, polish the coarse mesh")
    ap.add_argument("--maxiter", type=int, default=1000)
    ap.add_argument("--retry-fine", type=int, default=120,
                    help="with --fine 0: intervals of the refined mesh polished when the coarse "
                         "basin's polish fails (0: none)")
    ap.add_argument("--redo", nargs="*", default=[],
                    help="terrains to check again (their records are replaced)")
    ap.add_argument("--out", default="runs/crosscheck.json")
    ap.add_argument("--summary", action="store_true",
                    help="print the records of --out against today's yardstick (the extreme tier's: "
                         "the lower of J* and the certified flight) and stop")
    args = ap.parse_args()
    if args.summary:
        print(summary(Path(args.out)))
        return 0
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = {}
    if path.exists():
        rows = {r["terrain"]: r for r in json.loads(path.read_text())["records"]
                if r["terrain"] not in args.redo}
    command = (f"nice -n 15 python benchmarks/crosscheck.py --n {args.n} --start {args.start} "
               f"--coarse {args.coarse} --fine {args.fine} --tier {args.tier} --out {args.out}")
    prefix = "" if args.tier == "default" else f"{args.tier}-"
    for i in range(args.start, args.start + args.n):
        tid = f"{prefix}test-{i:04d}"
        if tid in rows:
            continue
        try:
            rows[tid] = check(tid, args.coarse, args.fine, args.maxiter, args.retry_fine,
                              reference=None if not prefix else yardstick(tid))
        except Exception as exc:  # recorded, never dropped
            rows[tid] = {"terrain": tid, "error": f"{type(exc).__name__}: {exc}"}
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"command": command, "goal": GOAL,
                                   "records": [rows[k] for k in sorted(rows)]}, indent=1))
        os.replace(tmp, path)
        r = rows[tid]
        print(tid, {k: (None if r.get(k) is None else f"{r[k]:+.2e}")
                    for k in ("rel_coarse", "rel_fine", "rel_richardson", "rel_polish")},
              r.get("error", ""), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
