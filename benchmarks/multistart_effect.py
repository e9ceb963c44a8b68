"""The multi-start's effect on J*: a fresh ``tfbench optima`` directory against the shipped bundle.

    nice -n 15 tfbench optima --split test --n 100 --out runs/optima_ms --jobs 2
    python benchmarks/multistart_effect.py runs/optima_ms

Reads ``DIR/optima.json`` (whatever terrains it holds so far: the run writes it after every
terrain) and ``optimal/data/optima.json`` (the shipped J*, read without the staleness check) and
prints, per terrain and in summary, (J_new - J_shipped) / J_shipped, how many terrains' J* drop
by more than 1e-5, the largest drop, failures, and the summed and median solve times.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from optimal.optima import DATA_DIR, MANIFEST_NAME


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print(__doc__)
        return 2
    fresh = json.loads((Path(argv[0]) / "optima.json").read_text())
    shipped = json.loads((DATA_DIR / MANIFEST_NAME).read_text())["summaries"]
    rows = []
    for r in fresh["records"]:
        old = shipped.get(r["terrain"])
        if old is None:
            continue
        rel = (r["priced_cost"] - old["priced_cost"]) / old["priced_cost"] if r["success"] else None
        rows.append((r["terrain"], r["success"], rel, r["solve_time_s"], old["solve_time_s"]))
        print(f"{r['terrain']}  success {r['success']!s:5}  J* {r['priced_cost']:.5f}  shipped "
              f"{old['priced_cost']:.5f}  rel {rel if rel is None else f'{rel:+.2e}'}  "
              f"solve {r['solve_time_s']:.1f} s (shipped {old['solve_time_s']:.1f} s)")
    rel = np.array([x[2] for x in rows if x[2] is not None])
    times = np.array([x[3] for x in rows if x[3] is not None])
    old_times = np.array([x[4] for x in rows])
    print(f"\n{len(rows)} terrains, {sum(not x[1] for x in rows)} failed; J* dropped by > 1e-5 on "
          f"{int(np.sum(rel < -1e-5))}, rose by > 1e-5 on {int(np.sum(rel > 1e-5))}; "
          f"largest drop {rel.min():+.2e}, largest rise {rel.max():+.2e}; solve time sum "
          f"{times.sum():.0f} s, median {np.median(times):.1f} s (shipped: sum "
          f"{old_times.sum():.0f} s, median {np.median(old_times):.1f} s, other load)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
