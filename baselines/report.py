"""``tfbench report``: report.md and a self-contained report.html from an evaluation.

Reads ``metrics.json`` and ``trajectories/`` of ``tfbench evaluate`` and the learning curves of
the training runs; writes PNG figures (embedded as base64 in the HTML), tables of every metric
with the number of seeds and episodes, and, where a policy has several seeds, rliable's IQM of
the normalized score with 95% stratified-bootstrap confidence intervals and a performance
profile. Missing or broken runs are listed as such; the rest of the report still builds.
"""

from __future__ import annotations

import base64
import html
import json
import math
import traceback
from pathlib import Path

import numpy as np

from baselines.cli import UserError
from baselines.evaluate import METRICS
from baselines.io import atomic_path, write_text
from baselines.plots import _figure

__all__ = ["build_report", "aggregate", "iqm_intervals"]

_REFERENCE_ORDER = ("optimal", "classical", "random")


def _order(policies) -> list[str]:
    first = [p for p in _REFERENCE_ORDER if p in policies]
    return first + sorted(p for p in policies if p not in _REFERENCE_ORDER)


def _save(figure, path: Path) -> Path:
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png")
    return path


def _score_name(records) -> str:
    have_optimum = any(r.get("status") == "ok" and r.get("normalized_score") is not None
                       for r in records)
    return "J*/J" if have_optimum else "J_classical/J"


def scores(records) -> tuple[str, list[dict]]:
    """The normalized score of every ok record: J*/J, or J_classical/J if no optimum exists."""
    ok = [dict(r) for r in records if r.get("status") == "ok"]
    name = _score_name(records)
    if name == "J_classical/J":
        reference = {r["scenario"]: r["cost"] for r in ok
                     if r["policy"] == "classical" and r["arrived"]}
        for r in ok:
            ref = reference.get(r["scenario"])
            r["score"] = (ref / r["cost"] if r["arrived"] and ref is not None else
                          (0.0 if ref is not None else None))
    else:
        for r in ok:
            r["score"] = r.get("normalized_score")
    return name, ok


def aggregate(records) -> list[dict]:
    """Per policy and scenario: seeds, episodes, arrivals, mean and std of every numeric metric."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        groups.setdefault((r["policy"], r["scenario"]), []).append(r)
    rows = []
    for (policy, scenario), group in groups.items():
        row = {"policy": policy, "scenario": scenario,
               "seeds": len({r["seed"] for r in group}), "episodes": len(group),
               "arrived": sum(bool(r["arrived"]) for r in group)}
        for key in (*METRICS, "score"):
            values = [r.get(key) for r in group]
            if key in ("event", "arrived", "ground_strike") or any(v is None for v in values):
                continue
            arr = np.asarray(values, dtype=float)
            row[key] = float(arr.mean())
            row[f"{key}_std"] = float(arr.std(ddof=1)) if len(arr) > 1 else 0.0
        rows.append(row)
    order = _order({r["policy"] for r in rows})
    rows.sort(key=lambda r: (order.index(r["policy"]), r["scenario"]))
    return rows


def _iqm(x: np.ndarray) -> float:
    """Interquartile mean of all scores (rliable's ``aggregate_iqm``: 25% trimmed mean)."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(x).reshape(-1), proportiontocut=0.25))


def iqm_intervals(ok_records, reps: int = 2000, seed: int = 0):
    """IQM and 95% stratified-bootstrap CIs per policy with >= 2 seeds, and performance profiles.

    Tasks are the scenarios, runs the seeds. Uses rliable when it imports; otherwise the same
    estimators (Agarwal et al. 2021): the 25% trimmed mean, seeds resampled with replacement
    within each scenario, percentile intervals, and the fraction of runs scoring above tau.
    Returns ``(iqm, intervals, profiles, taus, backend)`` or None when no policy has two seeds.
    """
    by_policy: dict[str, dict[int, dict[str, float]]] = {}
    scenarios = sorted({r["scenario"] for r in ok_records})
    for r in ok_records:
        if r.get("score") is None:
            continue
        by_policy.setdefault(r["policy"], {}).setdefault(r["seed"], {})[r["scenario"]] = r["score"]
    matrices = {}
    for policy, seeds in by_policy.items():
        complete = [s for s in seeds.values() if all(k in s for k in scenarios)]
        if len(complete) >= 2:
            matrices[policy] = np.array([[s[k] for k in scenarios] for s in complete])
    if not matrices:
        return None
    taus = np.linspace(0.0, 1.05, 106)
    try:
        from rliable import library as rly
        from rliable import metrics as rmetrics
    except Exception:  # absent, or broken by its dependencies (arch with pandas 3)
        rng = np.random.default_rng(seed)
        iqm, intervals, profiles = {}, {}, {}
        for policy, m in matrices.items():
            runs, tasks = m.shape
            boot = np.empty(reps)
            for b in range(reps):
                idx = rng.integers(runs, size=(runs, tasks))
                boot[b] = _iqm(np.take_along_axis(m, idx, axis=0))
            iqm[policy] = np.array([_iqm(m)])
            intervals[policy] = np.percentile(boot, [2.5, 97.5]).reshape(2, 1)
            profiles[policy] = np.array([np.mean(m > tau) for tau in taus])
        return iqm, intervals, profiles, taus, "tfbench's own implementation of rliable's estimators"
    np.random.seed(seed)  # noqa: NPY002  (rliable draws its bootstrap from the global RNG)
    iqm, intervals = rly.get_interval_estimates(
        matrices, lambda x: np.array([rmetrics.aggregate_iqm(x)]), reps=reps)
    profiles, _ = rly.create_performance_profile(matrices, taus)
    return iqm, intervals, profiles, taus, "rliable"


# ---------------------------------------------------------------- figures
def _overlay_figures(eval_dir: Path, records, fig_dir: Path) -> list[tuple[str, Path]]:
    import gymnasium as gym

    from baselines.evaluate import scenario_set
    from baselines.plots import plot_flights

    out = []
    by_scenario: dict[str, dict[str, dict]] = {}
    for r in records:
        if r.get("status") != "ok":
            continue
        path = eval_dir / "trajectories" / f"{r['policy']}__seed{r['seed']}__{r['scenario']}.npz"
        label = r["policy"]
        if label in by_scenario.get(r["scenario"], {}) or not path.exists():
            continue  # the first seed of each policy
        if label == "random":
            continue  # crashes at once; it would only squash the axes
        with np.load(path) as data:
            by_scenario.setdefault(r["scenario"], {})[label] = {k: data[k] for k in data.files}
    for scenario, flights in sorted(by_scenario.items()):
        set_name = "paper" if scenario.startswith("paper") else "test"
        n_test = int(scenario.split("-")[1]) + 1 if set_name == "test" else 5
        kwargs = dict(scenario_set(set_name, n_test)).get(scenario)
        if kwargs is None:
            continue
        env = gym.make("TerrainFollow-v0", **kwargs)
        ordered = {k: flights[k] for k in _order(flights)}
        path = fig_dir / f"flight_{scenario}.png"
        plot_flights(env.unwrapped.terrain, ordered, path, title=f"{scenario}: altitude, Mach "
                     "(solid) and throttle (dotted), alpha")
        env.close()
        out.append((scenario, path))
    return out


def _gap_figure(rows, score_name: str, path: Path) -> Path | None:
    rows = [r for r in rows if r.get("score") is not None and r["policy"] != "random"]
    if not rows:
        return None
    policies = _order({r["policy"] for r in rows})
    scenarios = sorted({r["scenario"] for r in rows})
    figure = _figure(1, height_per_row=3.4)
    ax = figure.subplots()
    width = 0.8 / max(1, len(policies))
    for i, policy in enumerate(policies):
        xs, gaps, errs = [], [], []
        for j, scenario in enumerate(scenarios):
            row = next((r for r in rows if r["policy"] == policy and r["scenario"] == scenario), None)
            if row is None:
                continue
            xs.append(j + (i - (len(policies) - 1) / 2) * width)
            gaps.append(100 * (1 - row["score"]))
            errs.append(100 * row.get("score_std", 0.0))
        ax.bar(xs, gaps, width, yerr=errs, label=policy, capsize=2)
    ax.set_xticks(range(len(scenarios)), scenarios)
    ax.set_ylabel(f"optimality gap 100 (1 - {score_name}) [%]")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.axhline(0, color="k", lw=0.6)
    ax.legend(fontsize=8)
    ax.set_title("gap to the reference (100%: did not arrive); bars: mean over seeds, whiskers: std")
    figure.tight_layout()
    return _save(figure, path)


def curve_scores(curve: list[dict], optimum: dict, cases) -> np.ndarray:
    """Mean score over ``cases`` of every row of a learning curve, as the evaluation scores.

    J*/J with J including the terminal penalty (minus the episode's return; rows written before
    the return was logged fall back to J alone), 0 without arrival; without an optimum, the
    fraction of cases arrived.
    """
    per_case = []
    for case in cases:
        ref = optimum.get(case)
        values = []
        for row in curve:
            arrived = row[f"{case}_event"] == "arrived"
            if not ref:
                values.append(float(arrived))
                continue
            total = -row[f"{case}_return"] if f"{case}_return" in row else row[f"{case}_cost"]
            values.append(ref / total if arrived else 0.0)
        per_case.append(values)
    return np.mean(np.array(per_case, dtype=float), axis=0)


def _learning_curves(runs, records, score_name, path: Path) -> Path | None:
    import tfenv

    optimum = {}
    for r in records:
        if r.get("status") == "ok" and r.get("optimal_cost") is not None:
            optimum[r["scenario"]] = r["optimal_cost"]
        if score_name != "J*/J" and r.get("status") == "ok" and r["policy"] == "classical":
            optimum[r["scenario"]] = r["cost"]
    curves = []
    for run_dir in runs:
        curve_path = Path(run_dir) / "learning_curve.json"
        state_path = Path(run_dir) / "checkpoint" / "state.json"
        try:
            if curve_path.exists():
                curve = json.loads(curve_path.read_text())
            elif state_path.exists():
                curve = json.loads(state_path.read_text())["curve"]
            else:
                continue
            meta = json.loads((Path(run_dir) / "settings.json").read_text())["settings"]
        except Exception:
            continue
        label = meta["algo"] if meta.get("aid", "none") == "none" else f"{meta['algo']}+{meta['aid']}"
        curves.append((label, meta["seed"], curve))
    if not curves:
        return None
    figure = _figure(1, height_per_row=3.4)
    ax_steps, ax_wall = figure.subplots(1, 2, sharey=True)
    colors = {}
    for label, seed, curve in curves:
        steps = np.array([row["steps"] for row in curve])
        wall = np.array([row["wall_time_s"] for row in curve])
        mean = curve_scores(curve, optimum, tfenv.PAPER_CASES)
        color = colors.setdefault(label, f"C{len(colors)}")
        kw = dict(color=color, lw=1.2, marker=".", label=label if seed == min(
            s for l, s, _ in curves if l == label) else None)
        ax_steps.plot(steps, mean, **kw)
        ax_wall.plot(wall / 60, mean, **kw)
    what = score_name if optimum else "fraction of paper cases arrived"
    ax_steps.set_ylabel(f"mean {what} over the paper cases")
    ax_steps.set_xlabel("environment steps")
    ax_wall.set_xlabel("wall time [min]")
    ax_steps.legend(fontsize=8)
    ax_steps.set_ylim(-0.02, 1.05)
    figure.suptitle("learning curves (deterministic policy in the plain env; 0: did not arrive)")
    figure.tight_layout()
    return _save(figure, path)


def _rliable_figure(result, score_name: str, path: Path) -> Path:
    iqm, intervals, profiles, taus, _ = result
    policies = _order(iqm)
    figure = _figure(1, height_per_row=3.2)
    ax_iqm, ax_prof = figure.subplots(1, 2)
    for i, policy in enumerate(policies):
        lo, hi = intervals[policy][:, 0]
        ax_iqm.errorbar(iqm[policy][0], i, xerr=[[iqm[policy][0] - lo], [hi - iqm[policy][0]]],
                        fmt="o", capsize=3, color=f"C{i}")
        ax_prof.plot(taus, profiles[policy], color=f"C{i}", label=policy)
    ax_iqm.set_yticks(range(len(policies)), policies)
    ax_iqm.set_xlabel(f"IQM of {score_name} (95% stratified bootstrap CI)")
    ax_prof.set_xlabel(f"score threshold tau ({score_name})")
    ax_prof.set_ylabel("fraction of runs with score > tau")
    ax_prof.legend(fontsize=8)
    figure.tight_layout()
    return _save(figure, path)


# ---------------------------------------------------------------- tables
def _fmt(value, std=None, digits=3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(value)
    text = f"{value:.{digits}f}" if isinstance(value, float) else str(value)
    return f"{text} ± {std:.{digits}f}" if std else text


def _md_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


SUMMARY_COLUMNS = (("cost", "J [s]"), ("score", None), ("time_of_flight_s", "t_f [s]"),
                   ("rms_deviation_ft", "RMS dev [ft]"), ("max_abs_deviation_ft", "max dev [ft]"),
                   ("min_height_above_ground_ft", "min AGL [ft]"),
                   ("final_mach_error", "Mach err"), ("throttle_switches", "thr. switches"))


# ---------------------------------------------------------------- the report
#: What every record of metrics.json carries (tfbench evaluate writes them).
RECORD_KEYS = ("policy", "scenario", "seed", "status")


def read_records(metrics_path: Path) -> list[dict]:
    """The records of a ``metrics.json``; anything else is a UserError naming the file."""
    try:
        records = json.loads(metrics_path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise UserError(f"{metrics_path} is not a metrics.json (binary, not UTF-8 text)") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"{metrics_path} is not valid JSON ({exc})") from None
    if not isinstance(records, list):
        raise UserError(f"{metrics_path} must hold a JSON list of evaluation records, got "
                        f"{type(records).__name__}; write it with tfbench evaluate")
    if not records:
        raise UserError(f"{metrics_path} holds no evaluation records; run tfbench evaluate")
    for i, record in enumerate(records):
        if not isinstance(record, dict):
            raise UserError(f"{metrics_path}: record {i} must be a JSON object, got "
                            f"{type(record).__name__} {record!r:.60}")
        missing = [key for key in RECORD_KEYS if key not in record]
        if missing:
            raise UserError(f"{metrics_path}: record {i} lacks {', '.join(missing)}")
        if record["status"] == "ok":
            absent = [key for key in ("cost", "arrived") if key not in record]
            if absent:
                raise UserError(f"{metrics_path}: record {i} (status ok) lacks {', '.join(absent)}")
    return records


def build_report(eval_dir, out_dir=None, runs=(), title: str = "tfenv benchmark report",
                 notes: str = "") -> Path:
    """Write ``report.md``, ``report.html`` and ``figures/`` into ``out_dir``; return the md path."""
    eval_dir = Path(eval_dir)
    out_dir = Path(out_dir or eval_dir)
    metrics_path = eval_dir / "metrics.json"
    if not metrics_path.exists():
        raise UserError(f"{metrics_path} not found; run tfbench evaluate first")
    records = read_records(metrics_path)
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    score_name, ok = scores(records)
    rows = aggregate(ok)
    failures = [r for r in records if r.get("status") != "ok"]
    problems: list[str] = []

    def attempt(what, fn, *args):
        try:
            return fn(*args)
        except Exception as exc:  # a figure must never sink the report
            problems.append(f"{what}: {type(exc).__name__}: {exc} "
                            f"({traceback.format_exc(limit=1).strip().splitlines()[-1]})")
            return None

    figures: list[tuple[str, Path]] = []
    gap = attempt("gap figure", _gap_figure, rows, score_name, fig_dir / "optimality_gap.png")
    curves = attempt("learning curves", _learning_curves, runs, records, score_name,
                     fig_dir / "learning_curves.png")
    rl = attempt("rliable", iqm_intervals, ok)
    rl_fig = attempt("rliable figure", _rliable_figure, rl, score_name,
                     fig_dir / "iqm_profile.png") if rl else None
    overlays = attempt("flight figures", _overlay_figures, eval_dir, records, fig_dir) or []

    md = [f"# {title}", ""]
    if notes:
        md += [notes, ""]
    n_seeds = {r["policy"]: len({x["seed"] for x in ok if x["policy"] == r["policy"]}) for r in rows}
    md += [f"Score: **{score_name}** for an arrival, with J including the terminal penalty for "
           "missing the terminal conditions (zero within Mach 0.01, 1 deg, 10 ft), 0 for any "
           "other end"
           + ("" if score_name == "J*/J" else " (the optimum is unavailable, so the classical "
              "controller's J is the reference)") + ". Every policy flies the plain environment "
           "(phi 0.5, ell 30 ft) deterministically: one episode per seed and scenario. "
           "Seeds per policy: " + ", ".join(f"{p} {n}" for p, n in n_seeds.items()) + ".", ""]
    md += ["## Summary (mean ± std over seeds)", ""]
    header = ["policy", "scenario", "seeds", "episodes", "arrived"] + \
        [label or score_name for _, label in SUMMARY_COLUMNS]
    md.append(_md_table(header, [
        [r["policy"], r["scenario"], r["seeds"], r["episodes"], f"{r['arrived']}/{r['episodes']}"]
        + [_fmt(r.get(k), r.get(f"{k}_std"), 4 if k == "score" else 2) for k, _ in SUMMARY_COLUMNS]
        for r in rows]))
    md.append("")
    if rl:
        iqm, intervals = rl[0], rl[1]
        md += ["## Aggregate across seeds (IQM, rliable's estimators)", "",
               f"IQM of {score_name} over seeds x scenarios, 95% stratified-bootstrap CI "
               f"(2000 resamples; computed with {rl[4]}); only policies with at least two "
               "seeds.", ""]
        md.append(_md_table(["policy", "IQM", "95% CI"], [
            [p, f"{iqm[p][0]:.4f}", f"[{intervals[p][0, 0]:.4f}, {intervals[p][1, 0]:.4f}]"]
            for p in _order(iqm)]))
        md.append("")
    md += ["## Missing or broken", ""]
    if failures:
        md.append(_md_table(["policy", "seed", "scenario", "status", "error"], [
            [f["policy"], f.get("seed"), f["scenario"], f["status"],
             str(f.get("error", "")).replace("|", "/").replace("\n", " ")[:200]] for f in failures]))
    else:
        md.append("None.")
    md.append("")
    if problems:
        md += ["Report problems (the rest was built):", ""] + [f"- {p}" for p in problems] + [""]
    md += ["## Figures", ""]
    for name, path in [("Optimality gap", gap), ("Learning curves", curves),
                       ("IQM and performance profile", rl_fig)] + \
            [(f"Flight: {s}", p) for s, p in overlays]:
        if path is not None:
            figures.append((name, path))
            md += [f"### {name}", "", f"![{name}](figures/{path.name})", ""]
    md += ["## Every episode", ""]
    cols = ["policy", "seed", "scenario", *[m for m in METRICS if m not in ("arrived", "ground_strike")]]
    md.append(_md_table(cols, [[_fmt(r.get(c), digits=3) for c in cols] for r in ok]))
    md.append("")
    md_path = out_dir / "report.md"
    write_text(md_path, "\n".join(md))
    write_text(out_dir / "report.html", _html(md, figures, title))
    return md_path


def _html(md_lines: list[str], figures, title: str) -> str:
    """A minimal Markdown-to-HTML rendering of our own report, images inlined as base64."""
    embedded = {p.name: base64.b64encode(p.read_bytes()).decode() for _, p in figures}
    body: list[str] = []
    table: list[str] = []

    def flush_table():
        if not table:
            return
        rows = [[html.escape(c.strip()) for c in line.strip("|").split(" | ")] for line in table
                if not line.startswith("|---")]
        body.append("<table><thead><tr>" + "".join(f"<th>{c}</th>" for c in rows[0])
                    + "</tr></thead><tbody>" + "".join(
                        "<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows[1:])
                    + "</tbody></table>")
        table.clear()

    for line in "\n".join(md_lines).splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush_table()
        if line.startswith("!["):
            name = line[line.index("(figures/") + 9:-1]
            if name in embedded:
                body.append(f'<img alt="{html.escape(name)}" '
                            f'src="data:image/png;base64,{embedded[name]}">')
        elif line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{html.escape(line[level:].strip())}</h{level}>")
        elif line.startswith("- "):
            body.append(f"<li>{html.escape(line[2:])}</li>")
        elif line.strip():
            text = html.escape(line)
            while "**" in text:
                text = text.replace("**", "<b>", 1).replace("**", "</b>", 1)
            body.append(f"<p>{text}</p>")
    flush_table()
    style = ("body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em}"
             "table{border-collapse:collapse;font-size:12px;margin:1em 0}"
             "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}img{max-width:100%}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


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
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    from baselines.evaluate import find_runs

    path = build_report(args.eval_dir, args.out, find_runs(args.runs))
    print(f"wrote {path} and {path.with_suffix('.html')}")
    return 0
