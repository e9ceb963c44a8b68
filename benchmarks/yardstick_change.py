"""How a re-ship moved the shipped optima: two bundle manifests (optimal/data/optima.json) compared.

    git show REV:optimal/data/optima.json > /tmp/old.json
    python benchmarks/yardstick_change.py /tmp/old.json optimal/data/optima.json [--rtol 1e-6]

Prints, as markdown, every id whose priced J* (J + P_f) moved by more than ``--rtol`` (relative)
or whose success flag changed, and a one-line summary per tier (the default test split, the paper
cases, the extreme tier): how many moved, the largest move, refused before and after.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def _tier(tid: str) -> str:
    return "paper" if tid.startswith("paper-") else tid.split("-test-")[0] if "-test-" in tid else "default"


def compare(old: dict, new: dict, rtol: float = 1e-6) -> str:
    """The markdown comparison of two manifests' summaries (``{"summaries": {id: {...}}}``)."""
    a, b = old["summaries"], new["summaries"]
    missing = sorted(set(a) ^ set(b))
    if missing:
        raise ValueError(f"the manifests ship different ids: {', '.join(missing[:5])}"
                         f"{' ...' if len(missing) > 5 else ''}")
    rows, tiers = [], {}
    for tid in sorted(a):
        ja, jb = float(a[tid]["priced_cost"]), float(b[tid]["priced_cost"])
        sa, sb = bool(a[tid]["success"]), bool(b[tid]["success"])
        rel = (jb - ja) / ja if math.isfinite(ja) and ja else math.inf
        t = tiers.setdefault(_tier(tid), {"n": 0, "moved": 0, "largest": 0.0, "refused": [0, 0]})
        t["n"] += 1
        t["refused"][0] += not sa
        t["refused"][1] += not sb
        if abs(rel) > abs(t["largest"]):
            t["largest"] = rel
        if abs(rel) > rtol or sa != sb:
            t["moved"] += 1
            rows.append(f"| {tid} | {ja:.4f}{'' if sa else ' (refused)'} | "
                        f"{jb:.4f}{'' if sb else ' (refused)'} | {rel:+.2%} |")
    lines = [f"- {name}: {t['moved']} of {t['n']} moved by more than {rtol:g} (relative) or changed "
             f"their verdict; largest move {t['largest']:+.3g}; refused {t['refused'][0]} before, "
             f"{t['refused'][1]} after" for name, t in tiers.items()]
    table = ["| id | J* before [s] | J* after [s] | change |", "|---|---|---|---|", *rows]
    return "\n".join(lines) + "\n\n" + "\n".join(table)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--rtol", type=float, default=1e-6)
    args = ap.parse_args(argv)
    try:
        print(compare(json.loads(args.old.read_text()), json.loads(args.new.read_text()), args.rtol))
    except (OSError, ValueError, KeyError) as exc:
        print(f"yardstick_change: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
