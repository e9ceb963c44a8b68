"""The README's two-track leaderboard from a `tfbench run` (or `tfbench evaluate`) output directory.

    python benchmarks/results_table.py benchmark-full
    python benchmarks/results_table.py benchmark-full --flights     # and how the policies fly
    python benchmarks/results_table.py docs/results/full docs/results/sac docs/results/dagger \
        docs/results/mpc --targets                                   # the README's, and the targets
    python benchmarks/results_table.py eval-ref eval-runs --robust   # the robustness tracks
    python benchmarks/results_table.py ref ppo-a ppo-b="ppo (mixed)" # ppo-b's runs as a row of their own

Reads ``DIR/metrics.json`` (and ``DIR/run.json`` where there is one) and prints the report's
leaderboard as markdown, best first: per policy its decision interval, the IQM of J*/(J + terminal
penalty) on the test track with rliable's 95% stratified-bootstrap CI over seeds x terrains, the
success rate, the ground strikes, the worst test terrain and the IQM on the paper cases (the same
estimators as the report). ``--flights`` adds a table of the test-track flights per policy:
the range of the per-seed mean scores (all test terrains, and the first ``--first`` of them, the
issue-10 check's), the median flight time, and the share of arrivals outside each terminal
tolerance of :class:`tfenv.cost.CostModel`. ``--gap`` splits each policy's mean cost above J*
into flight time, deviation and terminal penalty. ``--targets`` judges the learners' targets on
the leaderboard (:mod:`baselines.reporting.targets`). ``--robust`` prints the robustness tracks instead
(docs/disturbances.md): per policy and track the IQM with the same interval where a policy has
two or more seeds (one seed: the IQM over the terrains alone), and the success rate. Several
directories are read as one set of records (the reference policies of one evaluation beside the
training runs of another). Not a test.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from baselines.common.errors import UserError
from baselines.reporting.leaderboard import _worst, ci_text, leaderboard, leaderboard_markdown
from baselines.reporting.report import load_records
from baselines.reporting.statistics import iqm_intervals, on_track, policy_estimate, policy_order, scores
from baselines.reporting.targets import learner_targets, targets_markdown
from baselines.scoring.metrics import interquartile_mean
from baselines.scoring.robust import ROBUST_TRACKS
from tfenv.cost import CostModel

#: The columns of ``--robust``: still air (the test track), then every robustness track.
ROBUST_COLUMNS = ("test",) + tuple(ROBUST_TRACKS)


def _records(outs) -> list[dict]:
    """The records of ``metrics.json`` of every directory of ``outs`` (one Path or several); a
    policy that a later directory also holds is taken from the last one that holds it (a
    re-measured row replaces the full run's). An entry ``(Path, name)`` renames every policy of
    that directory to ``name`` (a row of its own: ``DIR=NAME`` on the command line)."""
    outs = [outs] if isinstance(outs, (Path, tuple)) else list(outs)
    by_dir = []
    for out in outs:
        directory, name = out if isinstance(out, tuple) else (out, None)
        records = load_records(directory / "metrics.json")
        by_dir.append(records if name is None else [dict(r, policy=name) for r in records])
    kept = []
    for i, records in enumerate(by_dir):
        later = {r["policy"] for newer in by_dir[i + 1:] for r in newer}
        kept += [r for r in records if r["policy"] not in later]
    return kept


def targets(out) -> str:
    """The learners' targets judged on the leaderboard of ``out`` (markdown:
    :mod:`baselines.reporting.targets`)."""
    _, ok = scores(_records(out))
    rows, _ = leaderboard(ok)
    return targets_markdown(learner_targets(rows, ok))


def table(out) -> str:
    """The leaderboard of ``out/metrics.json`` with a line naming the score and the tracks."""
    records = _records(out)
    score_name, ok = scores(records)
    rows, _ = leaderboard(ok)
    tracks = {t: len({r["scenario"] for r in ok if r.get("track") == t}) for t in ("test", "paper")}
    seeds = max((r["seeds"] for r in rows), default=0)
    return (f"Score {score_name} (J with the terminal penalty; 0 without arrival); test track "
            f"{tracks['test']} unseen terrains, paper track {tracks['paper']} cases; up to {seeds} "
            "seeds per policy.\n\n" + leaderboard_markdown(rows))


def _span(values) -> str:
    return f"{min(values):.3f}-{max(values):.3f}" if values else "-"


def _seed_means(rows, seeds) -> list[float]:
    return [float(np.mean([r["normalized_score"] for r in rows if r["seed"] == s])) for s in seeds]


def robust(out) -> str:
    """The robustness tracks per policy (markdown): IQM [95% CI] and success rate per column of
    :data:`ROBUST_COLUMNS`, the still-air test track restricted to the robustness tracks' terrains.

    Raises
    ------
    UserError
        No record of a robustness track.
    """
    _, ok = scores(_records(out))
    robust_ok = [r for r in ok if r.get("track") in ROBUST_TRACKS]
    if not robust_ok:
        raise UserError("no record of a robustness track; run tfbench evaluate --tracks "
                        + ",".join(ROBUST_TRACKS))
    terrains = {r["scenario"] for r in robust_ok}
    columns = [t for t in ROBUST_COLUMNS if any(r.get("track") == t for r in ok)]
    policies = policy_order({r["policy"] for r in robust_ok})
    cells: dict[tuple[str, str], str] = {}
    for track in columns:
        mine = [r for r in on_track(ok, track) if r["scenario"] in terrains]
        estimates = iqm_intervals(mine)
        for policy in policies:
            flights = [r for r in mine if r["policy"] == policy and r.get("score") is not None]
            if not flights:
                continue
            iqm, ci = policy_estimate(estimates, policy)
            success = np.mean([bool(r.get("success")) for r in flights])
            if iqm is None:  # one seed: the IQM over the terrains
                iqm = interquartile_mean(np.array([r["score"] for r in flights], dtype=float))
                cells[policy, track] = f"{iqm:.3f} ({success:.0%})"
            else:
                cells[policy, track] = f"{iqm:.3f} [{ci[0]:.3f}, {ci[1]:.3f}] ({success:.0%})"
    seeds = {p: len({r["seed"] for r in robust_ok if r["policy"] == p}) for p in policies}
    interval = {p: next(r.get("decision_interval_s") for r in robust_ok if r["policy"] == p)
                for p in policies}
    lines = [f"IQM of J*/(J + terminal penalty) [95% stratified-bootstrap CI over seeds x terrains "
             f"where a policy has 2 or more seeds] (success rate); {len(terrains)} test terrains, "
             "J* the hindsight optimum of each realization on gusts and mismatch, the nominal one "
             "elsewhere; the delay is 2 of the policy's own decisions.", "",
             "| policy | seeds | decision interval | " + " | ".join(columns) + " |",
             "|---|---|---|" + "---|" * len(columns)]
    for p in policies:
        dt = f"{interval[p]:g} s" if interval[p] is not None else "-"
        lines.append(f"| {p} | {seeds[p]} | {dt} | "
                     + " | ".join(cells.get((p, t), "-") for t in columns) + " |")
    return "\n".join(lines)


def flights(out, first: int = 10, track: str = "test") -> str:
    """Per policy, how its flights of ``track`` went (markdown; the records of ``out/metrics.json``)."""
    records = [r for r in _records(out)
               if r.get("track") == track and r.get("status") == "ok"
               and r.get("normalized_score") is not None]
    tol = CostModel()
    limits = {"final_mach_error": tol.terminal_tolerance_mach,
              "final_flight_path_error_deg": tol.terminal_tolerance_gamma_deg,
              "final_altitude_error_ft": tol.terminal_tolerance_altitude_ft}
    lines = [f"| policy | seeds | per-seed mean | per-seed mean, first {first} terrains | median flight "
             "time [s] | arrivals outside Mach / gamma / altitude tolerance |", "|---|---|---|---|---|---|"]
    for policy in sorted({r["policy"] for r in records}):
        mine = [r for r in records if r["policy"] == policy]
        seeds = sorted({r["seed"] for r in mine})
        heads = set(sorted({r["scenario"] for r in mine})[:first])
        means = _seed_means(mine, seeds)
        firsts = _seed_means([r for r in mine if r["scenario"] in heads], seeds)
        arrived = [r for r in mine if r.get("arrived")]
        times = [r["time_of_flight_s"] for r in arrived if r.get("time_of_flight_s") is not None]
        outside = " / ".join(
            f"{np.mean([abs(r[k]) > lim for r in arrived if r.get(k) is not None]):.1%}"
            if any(r.get(k) is not None for r in arrived) else "-" for k, lim in limits.items())
        median = f"{np.median(times):.1f}" if times else "-"
        lines.append(f"| {policy} | {len(seeds)} | {_span(means)} | {_span(firsts)} | {median} | {outside} |")
    return "\n".join(lines)


def gap(out, track: str = "test") -> str:
    """Where each policy's cost above J* goes on the test track (markdown): the mean of
    J + P_f - J* [s] split into flight time (phi t - J*), deviation (J - phi t: the squared
    deviation's share of J) and the terminal penalty P_f, with the IQM of J*/J, the score the
    policy would have with no terminal penalty."""
    records = [r for r in _records(out) if r.get("track") == track and r.get("status") == "ok"
               and r.get("arrived") and r.get("optimal_cost") is not None]
    phi = CostModel().phi
    lines = ["| policy | seeds | J + P_f - J* [s] | flight time: phi t - J* [s] | deviation: J - phi t [s] "
             "| terminal penalty [s] | IQM without the penalty |", "|---|---|---|---|---|---|---|"]
    for policy in policy_order({r["policy"] for r in records}):
        mine = [r for r in records if r["policy"] == policy and r.get("time_of_flight_s") is not None]
        if not mine:
            continue
        cost = np.array([r["cost"] for r in mine], dtype=float)
        penalty = np.array([r.get("terminal_penalty") or 0.0 for r in mine], dtype=float)
        best = np.array([r["optimal_cost"] for r in mine], dtype=float)
        time_cost = phi * np.array([r["time_of_flight_s"] for r in mine], dtype=float)
        seeds = len({r["seed"] for r in mine})
        lines.append(f"| {policy} | {seeds} | {np.mean(cost + penalty - best):.3f} | "
                     f"{np.mean(time_cost - best):.3f} | {np.mean(cost - time_cost):.3f} | "
                     f"{np.mean(penalty):.3f} | {interquartile_mean(best / cost):.3f} |")
    return "\n".join(lines)


def track_table(out, track: str = "extreme") -> str:
    """One track's leaderboard (markdown): per policy its decision interval, seeds, IQM [95% CI]
    over seeds x terrains, success, ground strikes, worst terrain and yardstick defects on
    ``track``, beside its IQM on the test track; the yardstick's sources on that track below.

    Raises
    ------
    UserError
        No scored record of ``track``.
    """
    _, ok = scores(_records(out))
    mine = [r for r in on_track(ok, track) if r.get("score") is not None]
    if not mine:
        raise UserError(f"no scored record of the {track} track; run tfbench evaluate --tracks {track}")
    test = iqm_intervals(on_track(ok, "test"), task_bootstrap=True)
    lines = [f"| policy | decision interval | seeds | {track}-track IQM [95% CI] | success | "
             "ground strikes | worst terrain | yardstick defects | test-track IQM |",
             "|---|---|---|---|---|---|---|---|---|"]
    rows = []
    for policy in policy_order({r["policy"] for r in mine}):
        flown = [r for r in mine if r["policy"] == policy]
        # each policy's own interval: the policies need not share the scored terrains
        iqm, ci = policy_estimate(iqm_intervals(flown, task_bootstrap=True), policy)
        if iqm is None:  # one seed: the IQM over the terrains
            iqm = interquartile_mean(np.array([r["score"] for r in flown], dtype=float))
        t_iqm, t_ci = policy_estimate(test, policy)
        worst, worst_score = _worst(flown)
        interval = sorted({r.get("decision_interval_s") for r in flown} - {None})
        rows.append((iqm, f"| {policy} | {', '.join(f'{v:g} s' for v in interval) or '-'} | "
                          f"{len({r['seed'] for r in flown})} | {ci_text(iqm, ci)} | "
                          f"{np.mean([bool(r.get('success')) for r in flown]):.0%} | "
                          f"{sum(bool(r.get('ground_strike')) for r in flown)}/{len(flown)} | "
                          f"{worst} ({worst_score:.3f}) | "
                          f"{sum(bool(r.get('yardstick_defect')) for r in flown)} | "
                          f"{ci_text(t_iqm, t_ci) if t_iqm is not None else '-'} |"))
    lines += [line for _, line in sorted(rows, key=lambda r: -r[0])]
    sources = {}
    for r in mine:
        sources.setdefault(r.get("optimum_source") or "none", set()).add(r["scenario"])
    lines += ["", f"{len({r['scenario'] for r in mine})} terrains scored; J* from: "
              + ", ".join(f"{k} ({len(v)})" for k, v in sorted(sources.items())) + "."]
    return "\n".join(lines)


def _out_spec(text: str):
    """``DIR`` -> Path, ``DIR=NAME`` -> (Path, NAME)."""
    directory, sep, name = text.partition("=")
    if not sep:
        return Path(text)
    if not name.strip() or not directory:
        raise argparse.ArgumentTypeError(f"expected DIR or DIR=NAME, got {text!r}")
    return Path(directory), name.strip()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=_out_spec, nargs="+",
                        help="the --out directory of tfbench run or evaluate (several: their "
                             "records together); DIR=NAME names every policy of DIR NAME (a row "
                             "of its own, e.g. PPO trained on other terrains)")
    parser.add_argument("--flights", action="store_true", help="also the table of the test flights")
    parser.add_argument("--robust", action="store_true",
                        help="the robustness tracks instead of the leaderboard")
    parser.add_argument("--gap", action="store_true",
                        help="also where the cost above J* goes (flight time, deviation, penalty)")
    parser.add_argument("--targets", action="store_true",
                        help="also the learners' targets judged on the leaderboard")
    parser.add_argument("--track", default="test", choices=("test", "paper", "train", "extreme"),
                        help="the track of --flights and --gap (default test)")
    parser.add_argument("--track-table", action="store_true",
                        help="also the leaderboard of --track alone (its IQM, success, strikes, "
                             "worst terrain, yardstick defects, J*'s sources)")
    parser.add_argument("--first", type=int, default=10, help="terrains of the first-terrains column")
    args = parser.parse_args()
    if args.first < 1:
        parser.error(f"--first must be an integer >= 1, got {args.first}")
    try:
        if args.robust:
            print(robust(args.out))
            return 0
        first = args.out[0][0] if isinstance(args.out[0], tuple) else args.out[0]
        manifest_path = first / "run.json"
        if manifest_path.exists():
            manifest = json.loads(manifest_path.read_text())
            steps = manifest.get("steps", {})
            print(f"budget {manifest.get('budget')} on {manifest.get('machine')}; "
                  f"wall time per step [s] {steps}\n")
        print(table(args.out))
        if args.flights:
            print(f"\n{args.track.capitalize()}-track flights:\n\n"
                  + flights(args.out, args.first, args.track))
        if args.gap:
            print(f"\nCost above J* on the {args.track} track (arrivals, means over seeds x "
                  f"terrains):\n\n" + gap(args.out, args.track))
        if args.targets:
            print("\nLearner targets:\n\n" + targets(args.out))
        if args.track_table:
            print(f"\nThe {args.track} track:\n\n" + track_table(args.out, args.track))
    except (UserError, ValueError) as exc:
        print(f"results_table: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
