"""Report: built from an evaluation with a missing run; IQM and its intervals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from baselines.cli import main
from baselines.evaluate import evaluate, write_records
from baselines.report import iqm_intervals

pytestmark = [pytest.mark.filterwarnings("ignore::DeprecationWarning")]


def _fake_records():
    records = []
    for seed, score in enumerate([0.9, 0.8, 0.7, 0.95]):
        for case in ("paper-1", "paper-2", "paper-3"):
            records.append({"policy": "ppo", "seed": seed, "scenario": case, "score": score,
                            "arrived": True})
    return records


def test_iqm_and_intervals():
    result = iqm_intervals(_fake_records(), reps=200)
    iqm, intervals, profiles, taus, _ = result
    # the middle half of {0.7, 0.8, 0.9, 0.95} x 3 tasks is {0.8, 0.9}
    assert iqm["ppo"][0] == pytest.approx(0.85)
    lo, hi = intervals["ppo"][:, 0]
    assert 0.7 <= lo <= 0.85 <= hi <= 0.95
    assert profiles["ppo"][0] == 1.0 and profiles["ppo"][-1] == 0.0
    assert iqm_intervals(_fake_records()[:3]) is None  # one seed: no aggregate


def test_report_with_a_missing_run(tmp_path):
    runs = tmp_path / "runs"
    missing = runs / "ppo-none-seed0"
    missing.mkdir(parents=True)
    (missing / "settings.json").write_text(json.dumps(
        {"settings": {"algo": "ppo", "aid": "none", "seed": 0}, "hyperparams": {}}))
    records = evaluate(["classical", "random"], [missing], scenarios="paper",
                       trajectories_dir=tmp_path / "trajectories")
    # a second classical "seed" gives the aggregate section something to work on
    records += [dict(r, seed=1) for r in records if r["policy"] == "classical"]
    write_records(records, tmp_path / "metrics.json")
    assert main(["report", "--eval", str(tmp_path), "--runs", str(runs)]) == 0
    md = (tmp_path / "report.md").read_text()
    assert "missing" in md and "ppo" in md
    assert "episodes" in md and "seeds" in md
    assert "IQM" in md
    html = (tmp_path / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 2
    assert (tmp_path / "figures" / "flight_paper-1.png").exists()


def test_report_without_metrics_is_an_error(tmp_path, capsys):
    assert main(["report", "--eval", str(tmp_path)]) == 2
    assert "metrics.json" in capsys.readouterr().err


def test_scores_fall_back_to_classical_without_optimum():
    from baselines.report import scores

    records = [{"policy": "classical", "scenario": "paper-1", "seed": 0, "status": "ok",
                "arrived": True, "cost": 30.0, "normalized_score": None},
               {"policy": "ppo", "scenario": "paper-1", "seed": 0, "status": "ok",
                "arrived": True, "cost": 60.0, "normalized_score": None}]
    name, ok = scores(records)
    assert name == "J_classical/J"
    assert [r["score"] for r in ok] == [1.0, 0.5]
    assert np.isfinite([r["score"] for r in ok]).all()


def test_learning_curves_score_as_the_evaluation_with_the_terminal_penalty():
    from baselines.report import curve_scores

    curve = [{"a_cost": 40.0, "a_return": -50.0, "a_event": "arrived",
              "b_cost": 10.0, "b_return": -900.0, "b_event": "ground_strike"},
             {"a_cost": 40.0, "a_event": "arrived",  # an old row without the return
              "b_cost": 30.0, "b_return": -30.0, "b_event": "arrived"}]
    scores = curve_scores(curve, {"a": 20.0, "b": 15.0}, ("a", "b"))
    np.testing.assert_allclose(scores, [(20.0 / 50.0 + 0.0) / 2, (20.0 / 40.0 + 15.0 / 30.0) / 2])
    arrived = curve_scores(curve, {}, ("a", "b"))
    np.testing.assert_allclose(arrived, [0.5, 1.0])
