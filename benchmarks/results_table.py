"""The README's two-track leaderboard from a `tfbench run` (or `tfbench evaluate`) output directory.

    python benchmarks/results_table.py benchmark-full

Reads ``DIR/metrics.json`` (and ``DIR/run.json`` where there is one) and prints the report's
leaderboard as markdown, best first: per policy its decision interval, the IQM of J*/(J + terminal
penalty) on the test track with rliable's 95% stratified-bootstrap CI over seeds x terrains, the
success rate, the ground strikes, the worst test terrain and the IQM on the paper cases (the same
estimators as the report). Not a test.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from baselines.errors import UserError
from baselines.report import leaderboard, leaderboard_markdown, load_records, scores


def table(out: Path) -> str:
    """The leaderboard of ``out/metrics.json`` with a line naming the score and the tracks."""
    records = load_records(out / "metrics.json")
    score_name, ok = scores(records)
    rows, _ = leaderboard(ok)
    tracks = {t: len({r["scenario"] for r in ok if r.get("track") == t}) for t in ("test", "paper")}
    seeds = max((r["seeds"] for r in rows), default=0)
    return (f"Score {score_name} (J with the terminal penalty; 0 without arrival); test track "
            f"{tracks['test']} unseen terrains, paper track {tracks['paper']} cases; up to {seeds} "
            "seeds per policy.\n\n" + leaderboard_markdown(rows))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the --out directory of tfbench run or evaluate")
    args = parser.parse_args()
    try:
        manifest_path = args.out / "run.json"
        if manifest_path.exists():
            manifest = json.loads(manifest_path.read_text())
            steps = manifest.get("steps", {})
            print(f"budget {manifest.get('budget')} on {manifest.get('machine')}; "
                  f"wall time per step [s] {steps}\n")
        print(table(args.out))
    except (UserError, ValueError) as exc:
        print(f"results_table: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
