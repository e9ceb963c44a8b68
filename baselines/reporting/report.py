"""``tfbench report``: report.md and a self-contained report.html from an evaluation.

Reads ``metrics.json`` and ``trajectories/`` of ``tfbench evaluate`` and the learning curves of
the training runs. The report opens with one leaderboard (best first): per policy its decision
interval, the IQM of the score on the test track with rliable's 95% stratified-bootstrap CI over
seeds x terrains, the success rate (arrived inside the terminal tolerances), the ground strikes,
the worst test terrain and the IQM on the paper cases; then a paragraph reading it, the yardstick
defects, and the details: generalization gap (train vs test track), scores by difficulty tercile,
IQM and performance profile, flights of the hardest test terrain and of the paper cases,
the robustness tracks where they were flown (:mod:`baselines.reporting.robustness`),
learning curves and every episode. Missing or broken runs are listed as such; a figure that
fails is named and the rest of the report still builds.
"""

from __future__ import annotations

import json
import traceback
from pathlib import Path

from baselines.common.errors import UserError
from baselines.common.io import write_text
from baselines.reporting.leaderboard import ci_text, leaderboard, leaderboard_markdown, reading
from baselines.reporting.plots import flight_figures, learning_curves, rliable_figure
from baselines.reporting.render import fmt, md_table, to_html
from baselines.reporting.robustness import robust_section, split_robust
from baselines.reporting.statistics import (
    REPS,
    difficulty_terciles,
    generalization_gap,
    hardest_test_terrain,
    on_track,
    policy_order,
    scores,
)
from baselines.reporting.targets import MIN_SEEDS, controller_rows, learner_targets, targets_markdown

__all__ = ["build_report", "load_records", "EPISODE_COLUMNS"]

_REQUIRED = ("policy", "scenario", "seed", "status", "track")
_REQUIRED_OK = ("arrived", "normalized_score", "cost", "event")


# ---------------------------------------------------------------- input
def load_records(path) -> list[dict]:
    """The records of a ``metrics.json``, checked; a clear UserError for anything else.

    Raises
    ------
    UserError
        The file is missing, not UTF-8 JSON, not a list of record objects, or was written by
        an older tfbench (records without ``track``).
    """
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path} not found; run tfbench evaluate first")
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise UserError(f"{path} is not a metrics file (not UTF-8 text)") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"{path} is not valid JSON ({exc})") from None
    if not isinstance(data, list):
        raise UserError(f"{path} must hold a list of episode records, got {type(data).__name__}")
    if not data:
        raise UserError(f"{path} holds no records; run tfbench evaluate again")
    for i, record in enumerate(data):
        if not isinstance(record, dict):
            raise UserError(f"{path}: record {i} must be an object, got {type(record).__name__}")
        if "track" not in record and "policy" in record:
            raise UserError(f"{path} was written by an older tfbench (its records have no 'track'); "
                            "evaluate again: tfbench evaluate --tracks test,paper,train")
        missing = [k for k in _REQUIRED if k not in record]
        if record.get("status") == "ok":
            missing += [k for k in _REQUIRED_OK if k not in record]
        if missing:
            raise UserError(f"{path}: record {i} lacks {', '.join(repr(k) for k in missing)}")
    return data


EPISODE_COLUMNS = ("policy", "seed", "scenario", "event", "cost", "terminal_penalty", "score",
                   "time_of_flight_s", "rms_deviation_ft", "min_height_above_ground_ft",
                   "final_mach_error", "throttle_switches", "difficulty")


# ---------------------------------------------------------------- the report
def build_report(eval_dir, out_dir=None, runs=(), title: str = "tfenv benchmark report",
                 notes: str = "", regret_stride_s: float | None = None) -> Path:
    """Write ``report.md``, ``report.html`` and ``figures/`` into ``out_dir``; return the md path.

    ``regret_stride_s``: compute the regret along the hardest test terrain's flights first
    (:mod:`baselines.evaluation.regret`, re-solves every that many seconds of flight); without
    it a regret file the evaluation directory already holds is shown."""
    eval_dir = Path(eval_dir)
    out_dir = Path(out_dir or eval_dir)
    records, robust = split_robust(load_records(eval_dir / "metrics.json"))
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    score_name, ok = scores(records)
    problems: list[str] = []

    def attempt(what, fn, *args):
        try:
            return fn(*args)
        except Exception as exc:  # a figure must never sink the report
            problems.append(f"{what}: {type(exc).__name__}: {exc} "
                            f"({traceback.format_exc(limit=1).strip().splitlines()[-1]})")
            return None

    rows, estimates = leaderboard(ok)
    gap = generalization_gap(ok, estimates)
    md = [f"# {title}", "", "## Leaderboard", "", "<!-- leaderboard -->", leaderboard_markdown(rows), "",
          reading(rows, ok, gap), ""]
    if any(r.get("run") for r in ok):
        md += ["## Learner targets", "", targets_markdown(learner_targets(rows, ok)), "",
               f"Met: IQM and success on the test track with at least {MIN_SEEDS} seeds and no "
               "ground strike (baselines.reporting.targets); docs/leaderboard.md says what was "
               "tried for each target not met.", ""]
        inside = controller_rows(ok)
        if inside:
            md += [f"Flown with the classical controller inside (its action plus a learned "
                   f"correction; not counted as a learned policy above it): {', '.join(inside)}.", ""]
    md += _protocol(records, ok, score_name, notes)
    md += _defects_section(records)
    md += _details(ok, gap, estimates, score_name, fig_dir, attempt)
    figures: list[Path] = []
    profile = attempt("IQM and profile figure", rliable_figure, estimates["test"], score_name,
                      fig_dir / "iqm_profile.png", "test terrains x seeds") if estimates["test"] else None
    if profile:
        figures.append(profile)
        md += ["## IQM and performance profile over the test terrains", "",
               f"![IQM and performance profile](figures/{profile.name})", ""]
    hardest = hardest_test_terrain(ok)
    flights = [hardest[0]] if hardest else []
    flights += sorted({r["scenario"] for r in on_track(ok, "paper")})
    overlays = attempt("flight figures", flight_figures, eval_dir, ok, flights, fig_dir) or []
    if overlays:
        beside = " beside the paper cases" if len(flights) > 1 else ""
        md += ["## Flights", "", (f"The hardest test terrain, {hardest[0]} ({hardest[1]}){beside}; "
                                 "the first seed of each policy (random left out)."
                                 if hardest else "The paper cases; the first seed of each policy."),
               "", "<!-- grid -->"]
        md += [f"![Flight: {s}](figures/{p.name})" for s, p in overlays] + ["<!-- /grid -->", ""]
        figures += [p for _, p in overlays]
    md += _planning(eval_dir, ok, hardest, fig_dir, regret_stride_s, figures, attempt)
    robust_md, robust_figures = robust_section(eval_dir, [r for r in robust if r["status"] == "ok"],
                                               ok, fig_dir, md_table, attempt)
    md, figures = md + robust_md, figures + robust_figures
    curve_notes: list[str] = []
    curves = attempt("learning curves", learning_curves, runs, records, score_name,
                     fig_dir / "learning_curves.png", curve_notes)
    if curves or curve_notes:
        md += ["## Learning curves", ""] + [f"- {n}" for n in curve_notes] + [""]
        if curves:
            md += ["![Learning curves](figures/learning_curves.png)", ""]
            figures.append(curves)
    md += _failures_section(records, ok)
    if problems:
        md += ["Report problems (the rest was built):", ""] + [f"- {p}" for p in problems] + [""]
    md += _episode_tables(ok)
    md_path = out_dir / "report.md"
    write_text(md_path, "\n".join(md))
    write_text(out_dir / "report.html", to_html(md, figures, title))
    return md_path


def _protocol(records, ok, score_name, notes) -> list[str]:
    from baselines.scoring.metrics import score_tolerance

    sources = sorted({r.get("optimum_source") for r in ok if r.get("optimum_source")})
    terminals = sorted({r.get("optimum_terminal") for r in ok if r.get("optimum_terminal")})
    terminal_text = {"env": "the environment's terminal set (its tolerance box, free of penalty)",
                     "exact": "the exact terminal conditions"}
    tracks = {t: len({r["scenario"] for r in on_track(records, t)}) for t in ("test", "paper", "train")}
    md = ["## Protocol", ""]
    if notes:
        md += [notes, ""]
    md += [f"Score: **{score_name}** per episode, J* / (J + terminal penalty) for an arrival "
           "(penalty zero within Mach 0.01, 1 deg, 10 ft), 0 for any other end"
           + ("" if score_name == "J*/J" else " (no optimum was available, so the classical "
              "controller's J is the reference)") + ". J* is the optimum's priced cost over "
           + (" and ".join(terminal_text.get(t, t) for t in terminals) or "-")
           + f" ({', '.join(sources) or 'no'} optima). Tracks: test {tracks['test']} terrains of the "
           f"frozen test split (never trained on), paper {tracks['paper']} cases, train "
           f"{tracks['train']} train-split terrains; every policy flies deterministically, a learned "
           "run at its own decision interval. IQM with rliable's 95% stratified-bootstrap CI "
           f"({REPS} resamples) over seeds x terrains on the test track (terrains resampled too), "
           "over seeds on the paper cases (point estimate for one seed). Success: arrived inside "
           f"the terminal tolerances. A score above 1 + {score_tolerance():g} is a yardstick defect.",
           ""]
    return md


def _defects_section(records) -> list[str]:
    from baselines.scoring.metrics import score_tolerance

    defects = [r for r in records if r.get("yardstick_defect")]
    md = ["## Yardstick defects", ""]
    if not defects:
        return md + [f"None: no episode scored above 1 + {score_tolerance():g}.", ""]
    md += [f"**{len(defects)} episode(s) scored above 1 + {score_tolerance():g}**: the policy beat "
           "the optimum it is measured against, so that J* is not the optimum of the problem the "
           "environment poses (a local optimum, or a terminal set that differs). These scores "
           "are kept in the tables as measured.", ""]
    md.append(md_table(["policy", "seed", "scenario", "score", "J [s]", "J* [s]", "J* source"], [
        [r["policy"], r["seed"], r["scenario"], f"{r['normalized_score']:.5f}", fmt(r.get("cost")),
         fmt(r.get("optimal_cost")), r.get("optimum_source") or "-"] for r in defects]))
    return md + [""]


def _details(ok, gap, estimates, score_name, fig_dir, attempt) -> list[str]:
    md = []
    if gap:
        md += ["## Generalization gap (train-split vs test-split terrains)", "",
               "IQM on the train track (terrains of the training split) and on the test track; "
               "gap = train - test (positive: better on terrain of the training split).", ""]
        md.append(md_table(["policy", "train IQM [95% CI]", "test IQM [95% CI]", "gap"], [
            [g["policy"], ci_text(g["train"], g["train_ci"]), ci_text(g["test"], g["test_ci"]),
             "-" if g["gap"] is None else f"{g['gap']:+.3f}"] for g in gap]))
        md.append("")
    if on_track(ok, "test"):
        terciles = difficulty_terciles(ok)
        md += ["## Scores by terrain difficulty", ""]
        if terciles is None:
            md += ["No difficulty measure: this tfenv has no `tfenv.generator.terrain_difficulty`.", ""]
        else:
            md += ["IQM of the test-track scores in each third of the terrains ordered by "
                   "`tfenv.generator.terrain_difficulty(...).score`.", "", md_table(*terciles), ""]
    return md


def _failures_section(records, ok) -> list[str]:
    failures = [r for r in records if r.get("status") != "ok"]
    left_out = sorted({(r["scenario"], r.get("optimum_error") or "") for r in ok
                       if r.get("score") is None})
    md = ["## Left out, missing or broken", ""]
    if left_out:
        md += ["Scenarios left out of every score (no optimum to measure against):", ""]
        md += [f"- {s}: {why or 'no optimum'}" for s, why in left_out] + [""]
    if failures:
        md.append(md_table(["policy", "seed", "scenario", "status", "error"], [
            [f["policy"], f.get("seed"), f["scenario"], f["status"], str(f.get("error", ""))[:200]]
            for f in failures]))
    elif not left_out:
        md.append("None.")
    return md + [""]


def _episode_tables(ok) -> list[str]:
    md = ["## Every episode", ""]
    for track in ("test", "paper", "train", "extreme"):
        rows = on_track(ok, track)
        if rows:
            md += [f"### {track} track", "",
                   md_table(EPISODE_COLUMNS, [[fmt(r.get(c), digits=3) for c in EPISODE_COLUMNS]
                                              for r in rows]), ""]
    return md



def _planning(eval_dir, ok, hardest, fig_dir, stride_s, figures, attempt) -> list[str]:
    """The mpc statistics and the regret along a flight (:mod:`baselines.reporting.planning`)."""
    from baselines.reporting.planning import mpc_section, regret_section

    md = attempt("mpc statistics", mpc_section, ok, md_table) or []
    regret = attempt("regret along a flight", regret_section, eval_dir, hardest, fig_dir,
                     md_table, policy_order, stride_s)
    if regret:
        md += regret[0]
        figures += regret[1]
    return md


# ---------------------------------------------------------------- CLI
def add_parser(subparsers):
    parser = subparsers.add_parser(
        "report", help="build report.md and report.html from an evaluation",
        description="Build report.md and a self-contained report.html (PNG figures inlined) from "
                    "the metrics.json of tfbench evaluate and the learning curves of the runs.")
    parser.add_argument("--eval", dest="eval_dir", default="evaluation",
                        help="directory written by tfbench evaluate")
    parser.add_argument("--runs", default=None, help="directory of training runs (learning curves)")
    parser.add_argument("--out", default=None, help="output directory (default: --eval)")
    parser.add_argument("--regret-stride", type=float, default=None, metavar="SECONDS",
                        help="first compute the regret along the hardest test terrain's flights, "
                             "re-solving every SECONDS of flight (cached; default: show a regret "
                             "file the evaluation already holds)")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    from baselines.evaluation.evaluate import find_runs

    path = build_report(args.eval_dir, args.out, find_runs(args.runs),
                        regret_stride_s=getattr(args, "regret_stride", None))
    print(f"wrote {path} and {path.with_suffix('.html')}")
    return 0
