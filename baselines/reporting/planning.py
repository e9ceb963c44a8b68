"""The report's planning sections: the model-predictive controller's solve statistics and the
regret along the flights of the hardest test terrain (issue 21 parts 2-3).

:func:`mpc_section` reads the ``mpc_*`` fields of the mpc records (docs/evaluation.md);
:func:`regret_section` the regret file of :func:`baselines.evaluation.regret.regret_of_evaluation`
(``regret/<scenario>.json``), computing it first when ``stride_s`` is given.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["mpc_section", "regret_section", "plot_regret"]

_MPC = "mpc"


def _cell(values, fmt: str, how=np.median) -> str:
    values = [v for v in values if v is not None]
    return format(float(how(values)), fmt) if values else "-"


def mpc_section(ok, md_table) -> list[str]:
    """Markdown lines: per track, the mpc episodes' score and solve statistics (none: []);
    ``md_table(header, rows)`` renders a table (the report's)."""
    mine = [r for r in ok if r["policy"] == _MPC and "mpc_resolves" in r]
    if not mine:
        return []
    body = []
    for track in ("test", "paper", "train", "extreme"):
        rows = [r for r in mine if r.get("track") == track]
        if not rows:
            continue
        scores = [r.get("score") for r in rows]
        body.append([
            track, len(rows), _cell(scores, ".4f", np.mean),
            _cell([r["mpc_every"] for r in rows], "g"),
            _cell([r["mpc_resolves"] for r in rows], ".0f", np.sum),
            _cell([r.get("mpc_cold_resolves") for r in rows], ".0f", np.sum),
            _cell([r["mpc_failures"] for r in rows], ".0f", np.sum),
            _cell([r["mpc_fallback_decisions"] for r in rows], ".0f", np.sum),
            f"{_cell([r['mpc_solve_s_median'] for r in rows], '.3f')} / "
            f"{_cell([r['mpc_solve_s_p95'] for r in rows], '.3f', np.max)} / "
            f"{_cell([r['mpc_solve_s_max'] for r in rows], '.3f', np.max)}",
            f"{_cell([r['mpc_solve_cpu_s_median'] for r in rows], '.3f')} / "
            f"{_cell([r['mpc_solve_cpu_s_p95'] for r in rows], '.3f', np.max)}",
            f"{_cell([r['mpc_real_time_factor'] for r in rows], '.2f')} "
            f"(max {_cell([r['mpc_real_time_factor'] for r in rows], '.2f', np.max)})",
            _cell([r['mpc_real_time_factor_cpu'] for r in rows], ".2f"),
        ])
    header = ["track", "episodes", "mean score", "every [decisions]", "re-solves", "cold",
              "failures", "fallback decisions", "solve wall s: median / p95 / max",
              "solve CPU s: median / p95", "real-time factor (wall)", "real-time factor (CPU)"]
    return ["## Model-predictive control", "",
            "The mpc policy re-solves the optimum from its state every `every` decisions, warm "
            "from its previous plan (cold where that finds none), and flies the plan with the "
            "optimal policy's tracking law; a failed re-solve hands the flight to the classical "
            "controller until the next one succeeds (docs/baselines.md). Real-time factor: solve "
            "time per decision over the decision interval (below 1: it keeps up with the flight "
            "on the machine that ran the evaluation); medians over the episodes, p95 and max the "
            "largest episode's.", "", md_table(header, body), ""]


def plot_regret(regret: dict, path: Path, order=sorted) -> Path:
    """Cumulative loss L(x) [s] against downrange, one line per policy (in ``order``);
    written atomically."""
    from baselines.common.io import atomic_path
    from baselines.reporting.plots import _figure

    figure = _figure(1, height_per_row=3.4)
    ax = figure.subplots()
    for policy in order(regret["policies"]):
        r = regret["policies"][policy]
        points = [(x, loss) for x, loss in zip(r["x_ft"], r["loss"]) if loss is not None]
        if points:
            x, loss = np.array(points).T
            ax.plot(x / 1000, loss, marker="o", ms=3, lw=1.4, label=policy)
    ax.set_xlabel("downrange x [kft]")
    ax.set_ylabel("loss so far: J(0..x) + V*(x) - J* [s]")
    ax.set_yscale("symlog", linthresh=1e-2)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{regret['scenario']}: regret along the flight (re-solves every "
                 f"{regret['stride_s']:g} s)")
    figure.tight_layout()
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png")
    return path


def regret_section(eval_dir, hardest, fig_dir: Path, md_table, order=sorted,
                   stride_s: float | None = None):
    """(markdown lines, figures) of the regret along the flights of ``hardest`` (scenario, why):
    read from ``regret/<scenario>.json``, or computed first when ``stride_s`` is given;
    ``md_table`` and ``order`` are the report's table and policy order."""
    from baselines.evaluation.regret import largest_losses, regret_of_evaluation, regret_path

    if hardest is None:
        return [], []
    scenario = hardest[0]
    path = regret_path(eval_dir, scenario)
    if stride_s is not None:
        regret = regret_of_evaluation(eval_dir, scenario, stride_s)
    elif path.exists():
        regret = json.loads(path.read_text())
    else:
        return [], []
    figure = plot_regret(regret, fig_dir / f"regret_{scenario}.png", order)
    rows = []
    for policy in order(regret["policies"]):
        r = regret["policies"][policy]
        final = next((v for v in reversed(r["loss"]) if v is not None), None)
        for step in largest_losses(r, 3):
            rows.append([policy, f"{step['x_from_ft'] / 1000:.1f}-{step['x_to_ft'] / 1000:.1f}",
                         f"{step['loss_s']:.4f}", "-" if final is None else f"{final:.4f}"])
    failed = {p: r["failures"] for p, r in regret["policies"].items() if r.get("failures")}
    md = ["## Regret along a flight", "",
          f"{scenario} ({hardest[1]}): the loss of each policy up to x, L(x) = J(0..x) + V*(s(x)) "
          f"- J*, V* the optimum's priced cost to go from the flight's state at x (re-solved every "
          f"{regret['stride_s']:g} s of flight; J* = {regret['optimal_cost']:.4f} s). L starts at 0, "
          "never decreases, and ends at J + P_f - J*: it shows where along the terrain a policy "
          "lost what its score lacks.", "", f"![Regret: {scenario}](figures/{figure.name})", "",
          "Largest losses (the three stretches between re-solved states where L grew most):", "",
          md_table(["policy", "x [kft]", "loss over the stretch [s]", "loss at the end [s]"], rows),
          ""]
    if failed:
        md += ["Re-solves that failed (left out of the curve): "
               + ", ".join(f"{p} {n}" for p, n in failed.items()) + ".", ""]
    return md, [figure]
