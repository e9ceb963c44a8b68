"""Run every benchmark of the project, one after the other, and print their figures.

- ``benchmarks/env_throughput.py``: environment and PPO throughput next to Pendulum-v1;
- ``benchmarks/solver.py``: the reference optimizer's benchmark (skipped, with a note, if the file
  is not there);
- ``benchmarks/learning.py`` (training runs, long) only with ``--learning``.

Each runs in its own process (so that one's JIT warm-up or threads do not bias another) with this
Python. Usage::

    python benchmarks/run_all.py [--quick] [--json] [--learning]

With ``--json`` each benchmark's JSON output is collected into one object keyed by benchmark.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHMARKS = ("env_throughput.py", "solver.py")


def _supports(script: Path, flag: str) -> bool:
    """Whether ``script --help`` lists ``flag``."""
    result = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                            text=True, check=False)
    return result.returncode == 0 and flag in result.stdout


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="pass --quick where supported")
    parser.add_argument("--json", action="store_true", help="pass --json and print one object")
    parser.add_argument("--learning", action="store_true", help="also run learning.py (long)")
    args = parser.parse_args(argv)
    collected: dict[str, object] = {}
    failures = 0
    for name in BENCHMARKS + (("learning.py",) if args.learning else ()):
        script = HERE / name
        if not script.exists():
            message = f"{name}: not present, skipped"
            collected[name] = {"skipped": message}
            if not args.json:
                print(f"== {message}\n")
            continue
        command = [sys.executable, str(script)]
        for flag, wanted in (("--quick", args.quick), ("--json", args.json)):
            if wanted and _supports(script, flag):
                command.append(flag)
        start = time.perf_counter()
        result = subprocess.run(command, capture_output=True, text=True, check=False)
        elapsed = time.perf_counter() - start
        if result.returncode != 0:
            failures += 1
        if args.json:
            try:
                collected[name] = json.loads(result.stdout)
            except json.JSONDecodeError:
                collected[name] = {"stdout": result.stdout, "stderr": result.stderr[-2000:],
                                   "returncode": result.returncode}
        else:
            print(f"== {' '.join(Path(c).name if i < 2 else c for i, c in enumerate(command))}"
                  f"  ({elapsed:.0f} s, exit {result.returncode})")
            print(result.stdout.rstrip())
            if result.returncode != 0:
                print(result.stderr.rstrip()[-2000:])
            print()
    if args.json:
        print(json.dumps(collected, indent=2))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
