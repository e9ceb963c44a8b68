"""Which alternative starts of ``optimal.solve`` find a lower J* than the default one?

    nice -n 15 python benchmarks/multistart_survey.py --n 100 --jobs 2 --out runs/multistart_survey.json

For each of the first ``--n`` test terrains (the shipped problem: paper-1 start, env phi, ell and
terminal set), solves the default start and the alternatives of :data:`STARTS`, and records each
one's priced J*, success and solve time. The JSON is rewritten atomically after every terrain.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

STARTS = ("default", "bang-bang", "nodes-24", "nodes-8", "smooth-homotopy")


def _solve(sc, start):
    from optimal import solve

    kw = dict(phi=0.5, length_scale_ft=30.0, terminal="env")
    if start == "default":
        return solve(sc, "tf", **kw)
    if start == "bang-bang":
        return solve(sc, "tf", throttle="bang-bang", **kw)
    if start == "nodes-24":
        return solve(sc, "tf", throttle_nodes=24, **kw)
    if start == "nodes-8":
        return solve(sc, "tf", throttle_nodes=8, **kw)
    if start == "smooth-homotopy":  # the smooth-alpha optimum, then the chattering one from it
        smooth = solve(sc, "tf", chattering=False, verify=False, **kw)
        r = solve(sc, "tf", initial=smooth, **kw)
        r.solve_time_s += smooth.solve_time_s
        return r
    raise ValueError(start)


def work(i: int) -> dict:
    from optimal.optima import scenario_for, terrain_id

    tid = terrain_id("test", i)
    sc = scenario_for(tid)
    out = {"terrain": tid}
    for start in STARTS:
        t = time.perf_counter()
        try:
            r = _solve(sc, start)
            out[start] = {"priced_cost": float(r.priced_cost), "success": bool(r.success),
                          "switch_points_ft": [float(v) for v in r.switch_points_ft],
                          "switch_levels": [float(v) for v in r.switch_levels],
                          "nit": int(r.nit), "solve_time_s": float(r.solve_time_s),
                          "wall_s": time.perf_counter() - t, "message": r.message}
        except Exception as exc:  # record, never drop
            out[start] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="runs/multistart_survey.json")
    args = ap.parse_args()
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = {}
    if path.exists():
        rows = {r["terrain"]: r for r in json.loads(path.read_text())["records"]}
    todo = [i for i in range(args.start, args.start + args.n) if f"test-{i:04d}" not in rows]
    with ProcessPoolExecutor(args.jobs) as pool:
        for fut in as_completed([pool.submit(work, i) for i in todo]):
            r = fut.result()
            rows[r["terrain"]] = r
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps({"starts": STARTS, "load": os.getloadavg(),
                                       "records": [rows[k] for k in sorted(rows)]}, indent=1))
            os.replace(tmp, path)
            print(r["terrain"], {k: round(v.get("priced_cost", float("nan")), 5)
                                 for k, v in r.items() if isinstance(v, dict)}, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
