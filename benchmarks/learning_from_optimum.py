"""Learning from the optimum: BC, DAgger and their PPO fine-tuning, scored on test terrains.

Trains ``tfbench train --algo ppo --aid <aid>`` for every aid and seed on the train split
(``TerrainFollowRandom-v0``; the demonstrations are the optima of train terrains 0..N-1), then
flies every run and the classical controller on the first ``--n-test`` test terrains and prints
the mean J*/(J + penalty) per policy (0 for a non-arrival). The imitation-only runs (bc-optimal,
dagger) are the starting points of the fine-tuning runs of the same seed, so "does fine-tuning
keep it" is the difference of their rows.

    nice -n 10 python benchmarks/learning_from_optimum.py --out runs/lfo --seeds 0 \\
        --n-test 10 --ft-timesteps 300000
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
AIDS = ("bc-optimal", "dagger", "bc-optimal+ft", "dagger+ft")
ENV_ID = "TerrainFollowRandom-v0"


def hyperparams(out: Path, overrides: dict) -> Path:
    """ppo.yml with its TerrainFollow-v0 keys also under the train split's env id."""
    table = yaml.safe_load((ROOT / "baselines/hyperparams/ppo.yml").read_text())
    for key in list(table):
        if key.startswith("TerrainFollow-v0"):
            table.setdefault(key.replace("TerrainFollow-v0", ENV_ID), dict(table[key]))
    for key in table:
        table[key].update(overrides)
    path = out / "ppo-lfo.yml"
    path.write_text(yaml.safe_dump(table))
    return path


def tfbench(*args: str, accept=(0,)) -> int:
    """Run ``tfbench ARGS``; a return code outside ``accept`` raises CalledProcessError."""
    command = [sys.executable, "-m", "baselines.cli", *args]
    code = subprocess.run(command, cwd=ROOT).returncode
    if code not in accept:
        raise subprocess.CalledProcessError(code, command)
    return code


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--aids", default=",".join(AIDS))
    parser.add_argument("--n-test", type=int, default=10)
    parser.add_argument("--ft-timesteps", type=int, default=300_000)
    parser.add_argument("--vec-env", default="native")
    parser.add_argument("--set", action="append", default=[],
                        help="KEY=YAML overrides of every key of ppo.yml (e.g. demo_terrains=16)")
    args = parser.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    overrides = {k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in args.set)}
    params = hyperparams(out, overrides)
    runs = out / "runs"
    for seed in args.seeds.split(","):
        for aid in args.aids.split(","):
            if (runs / f"ppo-{aid}-seed{seed}" / "done.json").exists():
                continue
            tfbench("train", "--algo", "ppo", "--aid", aid, "--env", ENV_ID, "--seed", seed,
                    "--out", str(runs), "--hyperparams", str(params), "--vec-env", args.vec_env,
                    "--timesteps", str(args.ft_timesteps), "--eval-freq", "0",
                    "--checkpoint-freq", "0")
    # exit 1: some episodes did not fly or scored above the yardstick (evaluate names them); the
    # metrics of the others are written, so the table is printed all the same
    if tfbench("evaluate", "--policies", "classical", "--runs", str(runs), "--tracks", "test",
               "--n-test", str(args.n_test), "--out", str(out / "evaluation"),
               "--cache", str(out / "test-optima"), accept=(0, 1)) == 1:
        print("learning_from_optimum: tfbench evaluate exited 1 (see its messages above); the "
              "table below holds the episodes that flew", file=sys.stderr)
    records = json.loads((out / "evaluation" / "metrics.json").read_text())
    print(f"\n{'policy':24s} {'seed':>4s} {'mean J*/(J+pen)':>16s} {'arrived':>8s}")
    for label in dict.fromkeys(r["policy"] for r in records):
        for seed in sorted({r["seed"] for r in records if r["policy"] == label}):
            rows = [r for r in records if r["policy"] == label and r["seed"] == seed]
            scores = [r.get("normalized_score") or 0.0 for r in rows]
            arrived = sum(bool(r.get("arrived")) for r in rows)
            print(f"{label:24s} {seed:>4d} {np.mean(scores):16.3f} {arrived:>5d}/{len(rows)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
