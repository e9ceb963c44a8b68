"""The README's results table from a `tfbench run` output directory.

    python benchmarks/results_table.py benchmark-full

Reads ``DIR/metrics.json`` and ``DIR/run.json`` and prints one markdown row per policy: the
score J*/J (J with the terminal penalty; 0 without arrival) on each paper case as the mean over
seeds with the min-max and the arrivals, and the IQM over seeds x cases with rliable's 95%
stratified-bootstrap CI (the same estimators as the report). Not a test.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from baselines.report import _order, iqm_intervals, scores

CASES = ("paper-1", "paper-2", "paper-3")


def table(out: Path) -> str:
    records = json.loads((out / "metrics.json").read_text())
    score_name, ok = scores(records)
    estimates = iqm_intervals(ok)
    iqm, intervals = (estimates[0], estimates[1]) if estimates else ({}, {})
    lines = [f"| policy | {' | '.join(CASES)} | IQM [95% CI] |", "|---|---|---|---|---|"]
    for policy in _order({r["policy"] for r in ok}):
        cells = []
        for case in CASES:
            group = [r for r in ok if r["policy"] == policy and r["scenario"] == case]
            values = [r["score"] for r in group if r.get("score") is not None]
            if not values:
                cells.append("-")
            elif len(values) == 1:
                cells.append(f"{values[0]:.3f}" + ("" if group[0]["arrived"] else " (no arrival)"))
            else:
                arrived = sum(bool(r["arrived"]) for r in group)
                cells.append(f"{sum(values) / len(values):.3f} [{min(values):.3f}-{max(values):.3f}], "
                             f"{arrived}/{len(group)}")
        ci = ""
        if policy in iqm:
            lo, hi = intervals[policy][:, 0]
            ci = f"{float(iqm[policy][0]):.3f} [{lo:.3f}, {hi:.3f}]"
        lines.append(f"| {policy} | {' | '.join(cells)} | {ci} |")
    return f"Score {score_name}.\n\n" + "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the --out directory of tfbench run")
    args = parser.parse_args()
    manifest = json.loads((args.out / "run.json").read_text())
    print(f"budget {manifest['budget']} on {manifest['machine']}; steps {manifest['steps']}\n")
    print(table(args.out))


if __name__ == "__main__":
    main()
