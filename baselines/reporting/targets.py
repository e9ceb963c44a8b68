"""The learners' targets, judged from the leaderboard's own numbers.

Three targets on the test track (unseen terrains), each with at least :data:`MIN_SEEDS` seeds and
no ground strike, the interval rliable's 95% stratified-bootstrap CI of the IQM over seeds x
terrains (:func:`baselines.reporting.leaderboard.leaderboard`):

- **a learned policy above the classical controller**: the best learned row whose flown policy
  has no hand-written controller in it (:attr:`baselines.training.aids.Aid.controller_in_loop`),
  with the lower end of its interval above the upper end of classical's;
- **plain PPO** (the ``ppo`` row) at IQM >= 0.93 with success >= 95 %;
- **plain SAC** (the ``sac`` row) at IQM >= 0.90 with success >= 95 %.

:func:`learner_targets` gives one row per target (what it asks, the row that answers it, its
numbers, met or not and why not); :func:`targets_markdown` the table the report and
``benchmarks/results_table.py --targets`` print. docs/leaderboard.md says what was tried for
each target not met.
"""

from __future__ import annotations

from baselines.training.aids import label_aid

__all__ = ["MIN_SEEDS", "PLAIN_TARGETS", "controller_rows", "learner_targets", "targets_markdown"]

#: Seeds a row needs before a target counts as met [-].
MIN_SEEDS = 5
#: The plain learners' targets: policy label -> (IQM at least, success at least) [-].
PLAIN_TARGETS = {"ppo": (0.93, 0.95), "sac": (0.90, 0.95)}


def _learned_aids(ok) -> dict:
    """The learned policies (records of a training run) by label, each with its aid."""
    labels = {r["policy"] for r in ok if r.get("run")}
    return {p: aid for p in labels if (aid := label_aid(p)) is not None}


def _learned(rows_by_policy: dict, ok) -> list[str]:
    """Labels of the learned policies on the leaderboard without the controller inside."""
    return [p for p, aid in _learned_aids(ok).items()
            if not aid.controller_in_loop and p in rows_by_policy]


def controller_rows(ok) -> list[str]:
    """Labels of the learned policies whose flown policy has the classical controller inside."""
    return sorted(p for p, aid in _learned_aids(ok).items() if aid.controller_in_loop)


def _numbers(row) -> str:
    if row is None or row.get("test_iqm") is None:
        return "-"
    lo, hi = row["test_ci"] if row.get("test_ci") else (None, None)
    ci = f" [{lo:.3f}, {hi:.3f}]" if lo is not None else ""
    success = f", {row['success']:.0%} success" if row.get("success") is not None else ""
    seeds = f"{row['seeds']} seed" + ("s" if row["seeds"] != 1 else "")
    return f"{row['test_iqm']:.3f}{ci}{success}, {seeds}"


def _shortfalls(row) -> list[str]:
    """What keeps any row from counting: too few seeds, ground strikes."""
    why = []
    if row["seeds"] < MIN_SEEDS:
        why.append(f"{row['seeds']} seeds, {MIN_SEEDS} needed")
    if row.get("strikes"):
        why.append(f"{row['strikes']} ground strikes")
    return why


def _beats_classical(rows_by_policy: dict, ok) -> dict:
    target = {"target": "a learned policy above classical (no controller in its loop)"}
    classical = rows_by_policy.get("classical")
    candidates = [rows_by_policy[p] for p in _learned(rows_by_policy, ok)
                  if rows_by_policy[p].get("test_iqm") is not None]
    if classical is None or classical.get("test_iqm") is None or not candidates:
        return {**target, "policy": None, "numbers": "-", "met": False,
                "why": "no classical row on the test track" if not classical or
                classical.get("test_iqm") is None else "no learned row on the test track"}
    best = max(candidates, key=lambda r: r["test_iqm"])
    why = _shortfalls(best)
    lo = best["test_ci"][0] if best.get("test_ci") else best["test_iqm"]
    hi = classical["test_ci"][1] if classical.get("test_ci") else classical["test_iqm"]
    if not lo > hi:
        why.insert(0, f"its interval's lower end {lo:.3f} is not above classical's upper end "
                      f"{hi:.3f} (classical {_numbers(classical)})")
    return {**target, "policy": best["policy"], "numbers": _numbers(best), "met": not why,
            "why": "; ".join(why)}


def _plain(rows_by_policy: dict, policy: str) -> dict:
    iqm_min, success_min = PLAIN_TARGETS[policy]
    target = {"target": f"{policy} >= {iqm_min:.2f}, success >= {success_min:.0%}"}
    row = rows_by_policy.get(policy)
    if row is None or row.get("test_iqm") is None:
        return {**target, "policy": None, "numbers": "-", "met": False,
                "why": f"no {policy} row on the test track"}
    why = []
    if row["test_iqm"] < iqm_min:
        why.append(f"IQM {row['test_iqm']:.3f} < {iqm_min:.2f}")
    if row.get("success") is None or row["success"] < success_min:
        why.append(f"success {row.get('success') or 0:.0%} < {success_min:.0%}")
    why += _shortfalls(row)
    return {**target, "policy": policy, "numbers": _numbers(row), "met": not why,
            "why": "; ".join(why)}


def learner_targets(rows, ok) -> list[dict]:
    """One dict per target (``target``, ``policy``, ``numbers``, ``met``, ``why``) from the
    leaderboard's ``rows`` and the scored records ``ok`` it was built from."""
    by_policy = {r["policy"]: r for r in rows}
    return [_beats_classical(by_policy, ok)] + [_plain(by_policy, p) for p in PLAIN_TARGETS]


def targets_markdown(targets) -> str:
    """The targets as a markdown table."""
    lines = ["| target | row | test IQM [95% CI], success, seeds | met | why not |",
             "|---|---|---|---|---|"]
    for t in targets:
        lines.append(f"| {t['target']} | {t['policy'] or '-'} | {t['numbers']} | "
                     f"{'yes' if t['met'] else 'no'} | {t['why'] or '-'} |")
    return "\n".join(lines)
