"""Report: built from an evaluation with a missing run; IQM and its intervals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from baselines.cli import main
from baselines.evaluation.evaluate import evaluate
from baselines.evaluation.records import write_records
from baselines.reporting.statistics import iqm_intervals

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


def test_a_policys_interval_does_not_depend_on_the_other_policies():
    alone = iqm_intervals(_fake_records(), reps=200, task_bootstrap=True)[1]["ppo"]
    other = [{**r, "policy": "sac", "score": r["score"] / 2} for r in _fake_records()]
    for records in (other + _fake_records(), _fake_records() + other):
        together = iqm_intervals(records, reps=200, task_bootstrap=True)[1]["ppo"]
        assert np.array_equal(together, alone)


def test_report_with_a_missing_run(tmp_path):
    runs = tmp_path / "runs"
    missing = runs / "ppo-none-seed0"
    missing.mkdir(parents=True)
    (missing / "settings.json").write_text(json.dumps(
        {"settings": {"algo": "ppo", "aid": "none", "seed": 0}, "hyperparams": {}}))
    records = evaluate(["classical", "random"], [missing], tracks="test,paper", n_test=2,
                       cache_dir=tmp_path / "cache", trajectories_dir=tmp_path / "trajectories")
    write_records(records, tmp_path / "metrics.json")
    assert main(["report", "--eval", str(tmp_path), "--runs", str(runs)]) == 0
    md = (tmp_path / "report.md").read_text()
    assert md.index("## Leaderboard") < md.index("|") < md.index("## Protocol")  # the first table
    assert "Closing note" not in md
    # the missing run is a row of the failures table: policy ppo, seed 0, status "missing"
    # (the report always says "missing" elsewhere: "missing the terminal conditions")
    failures = md[md.index("## Left out, missing or broken"):md.index("## Every episode")]
    rows = [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in failures.splitlines() if line.startswith("|")]
    assert any(row[0] == "ppo" and row[1] == "0" and row[3] == "missing" for row in rows), rows
    assert "## Yardstick defects" in md and "## Every episode" in md
    html = (tmp_path / "report.html").read_text()
    assert '<table id="leaderboard">' in html
    assert html.count("data:image/png;base64,") >= 2
    hardest = next(line for line in md.splitlines() if line.startswith("The hardest test terrain"))
    assert "test-000" in hardest
    assert (tmp_path / "figures" / "flight_paper-1.png").exists()


def test_report_without_metrics_is_an_error(tmp_path, capsys):
    assert main(["report", "--eval", str(tmp_path)]) == 2
    assert "metrics.json" in capsys.readouterr().err


def test_scores_fall_back_to_classical_without_optimum():
    from baselines.reporting.statistics import scores

    records = [{"policy": "classical", "scenario": "paper-1", "seed": 0, "status": "ok",
                "arrived": True, "cost": 30.0, "normalized_score": None},
               {"policy": "ppo", "scenario": "paper-1", "seed": 0, "status": "ok",
                "arrived": True, "cost": 60.0, "normalized_score": None}]
    name, ok = scores(records)
    assert name == "J_classical/J"
    assert [r["score"] for r in ok] == [1.0, 0.5]
    assert np.isfinite([r["score"] for r in ok]).all()


def test_learning_curves_score_as_the_evaluation_with_the_terminal_penalty():
    from baselines.reporting.plots import curve_scores

    curve = [{"a_cost": 40.0, "a_return": -50.0, "a_event": "arrived",
              "b_cost": 10.0, "b_return": -900.0, "b_event": "ground_strike"},
             {"a_cost": 40.0, "a_event": "arrived",  # an old row without the return
              "b_cost": 30.0, "b_return": -30.0, "b_event": "arrived"}]
    scores = curve_scores(curve, {"a": 20.0, "b": 15.0}, ("a", "b"))
    np.testing.assert_allclose(scores, [(20.0 / 50.0 + 0.0) / 2, (20.0 / 40.0 + 15.0 / 30.0) / 2])
    arrived = curve_scores(curve, {}, ("a", "b"))
    np.testing.assert_allclose(arrived, [0.5, 1.0])


def _synthetic(policies, seeds=(0, 1, 2), n_test=8, defect=None):
    """Records of the tracks: score = base - 0.01 * terrain index - 0.005 * seed."""
    records = []
    for policy, base in policies.items():
        for seed in seeds:
            for track, names in (("test", [f"test-{i:04d}" for i in range(n_test)]),
                                 ("paper", ["paper-1", "paper-2", "paper-3"]),
                                 ("train", [f"train-{i:04d}" for i in range(4)])):
                for i, scenario in enumerate(names):
                    score = max(0.0, base - 0.01 * i - 0.005 * seed - (0.05 if track == "test" else 0))
                    records.append({
                        "policy": policy, "seed": seed, "track": track, "scenario": scenario,
                        "status": "ok", "arrived": score > 0, "success": score > 0,
                        "ground_strike": score == 0, "event": "arrived" if score else "ground_strike",
                        "cost": 30.0, "terminal_penalty": 0.0, "normalized_score": score,
                        "optimal_cost": 30.0 * score, "decision_interval_s": 0.1,
                        "difficulty": i / n_test if track == "test" else None,
                        "yardstick_defect": (policy, seed, scenario) == defect})
    return records


def test_leaderboard_is_best_first_with_intervals_over_seeds_and_terrains():
    from baselines.reporting.leaderboard import leaderboard, leaderboard_markdown
    from baselines.reporting.statistics import scores

    _, ok = scores(_synthetic({"sac": 0.7, "ppo": 0.9, "random": 0.0}))
    rows, estimates = leaderboard(ok, reps=300)
    assert [r["policy"] for r in rows] == ["ppo", "sac", "random"]
    ppo = rows[0]
    lo, hi = ppo["test_ci"]
    assert lo < ppo["test_iqm"] < hi  # terrains resampled: a real interval
    assert ppo["worst"][0] == "test-0007"
    assert ppo["success"] == 1.0 and rows[-1]["strikes"] == rows[-1]["episodes"] == 24
    assert ppo["paper_ci"] is not None and ppo["interval_s"] == [0.1]
    table = leaderboard_markdown(rows)
    assert table.splitlines()[0].startswith("| policy | decision interval | test-split IQM [95% CI]")
    assert table.index("ppo") < table.index("sac")


def test_the_extreme_track_gets_a_leaderboard_column_and_an_episode_table_where_flown():
    from baselines.reporting.leaderboard import leaderboard, leaderboard_markdown
    from baselines.reporting.statistics import scores

    records = _synthetic({"classical": 0.96, "mpc": 0.99})
    _, ok = scores(records)
    rows, _ = leaderboard(ok, reps=100)
    assert "extreme" not in leaderboard_markdown(rows)  # no extreme flight: no column
    extreme = [dict(r, track="extreme", scenario=r["scenario"].replace("test-", "extreme-test-"),
                    normalized_score=r["normalized_score"] * (0.4 if r["policy"] == "classical" else 0.8))
               for r in records if r["track"] == "test"]
    _, ok = scores(records + extreme)
    rows, _ = leaderboard(ok, reps=100)
    by = {r["policy"]: r for r in rows}
    assert by["classical"]["extreme_iqm"] < by["mpc"]["extreme_iqm"] < by["mpc"]["test_iqm"]
    table = leaderboard_markdown(rows).splitlines()
    assert table[0].endswith("| extreme-track IQM [95% CI] |")
    assert all(line.count("|") == table[0].count("|") for line in table)


def test_single_seed_ci_needs_the_task_bootstrap():
    records = [r for r in _fake_records() if r["seed"] == 0]
    for i, r in enumerate(records):
        r["score"] = 0.5 + 0.1 * i
    assert iqm_intervals(records, reps=200) is None
    iqm, intervals, *_ = iqm_intervals(records, reps=200, task_bootstrap=True)
    lo, hi = intervals["ppo"][:, 0]
    assert lo < iqm["ppo"][0] < hi and hi - lo > 0.01


def test_gap_terciles_defects_and_reading(tmp_path):
    from baselines.reporting.report import build_report

    records = _synthetic({"ppo": 0.9, "classical": 0.95}, defect=("ppo", 1, "test-0003"))
    write_records(records, tmp_path / "metrics.json")
    md = build_report(tmp_path).read_text()
    gap = md[md.index("## Generalization gap"):md.index("## Scores by terrain difficulty")]
    assert "| ppo |" in gap and "+0.0" in gap  # train scores 0.05 above test
    terciles = md[md.index("## Scores by terrain difficulty"):]
    assert "easiest third" in terciles and "hardest third" in terciles
    defects = md[md.index("## Yardstick defects"):md.index("## Generalization gap")]
    assert "1 episode(s) scored above" in defects and "test-0003" in defects
    reading = md.split("\n\n")[3]
    assert reading.startswith("Scored against the exact optimum on 8 unseen test terrains")
    assert "ppo" in reading and "classical" in reading and "defect" in reading
    assert "(yardstick defect)" in md.split("## Protocol")[0]


@pytest.mark.parametrize("content, message", [
    (b"null", "must hold a list of episode records, got NoneType"),
    (b"{}", "must hold a list of episode records, got dict"),
    (b"[1, 2]", "record 0 must be an object, got int"),
    (b"[{}]", "record 0 lacks 'policy'"),
    (b"[]", "holds no records"),
    (b"\x89PNG\r\n\x1a\n\xff\xfe", "not UTF-8 text"),
    (b"[{", "is not valid JSON"),
    (json.dumps([{"policy": "ppo", "scenario": "paper-1", "seed": 0, "status": "ok"}]).encode(),
     "written by an older tfbench"),
])
def test_malformed_or_old_metrics_give_a_clear_error(tmp_path, capsys, content, message):
    (tmp_path / "metrics.json").write_bytes(content)
    assert main(["report", "--eval", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "metrics.json" in err and "Traceback" not in err


def test_a_malformed_learning_curve_drops_only_that_run(tmp_path):
    from baselines.reporting.plots import learning_curves

    good_row = {"steps": 100, "wall_time_s": 1.0, "episodes": 1}
    for case in ("paper-1", "paper-2", "paper-3"):
        good_row |= {f"{case}_event": "arrived", f"{case}_cost": 40.0, f"{case}_return": -40.0}
    runs = []
    for name, curve in (("ppo-none-seed0", [good_row]), ("ppo-none-seed1", "[{\"steps\": 1}"),
                        ("ppo-none-seed2", [{"steps": 5}])):
        run = tmp_path / name
        run.mkdir()
        (run / "settings.json").write_text(json.dumps(
            {"settings": {"algo": "ppo", "aid": "none", "seed": int(name[-1])}, "hyperparams": {}}))
        (run / "learning_curve.json").write_text(curve if isinstance(curve, str) else json.dumps(curve))
        runs.append(run)
    notes = []
    path = learning_curves(runs, [], "J*/J", tmp_path / "curves.png", notes)
    assert path is not None and path.exists()
    assert len(notes) == 2 and "ppo-none-seed1" in notes[0] and "ppo-none-seed2" in notes[1]


def test_results_table_prints_the_two_track_leaderboard(tmp_path):
    import subprocess
    import sys

    write_records(_synthetic({"ppo": 0.9, "classical": 0.95}), tmp_path / "metrics.json")
    (tmp_path / "run.json").write_text(json.dumps({"budget": "quick", "machine": "x86_64, 2 CPUs",
                                                   "steps": {"evaluate_s": 1.0}}))
    text = subprocess.run([sys.executable, "benchmarks/results_table.py", str(tmp_path)],
                          capture_output=True, text=True, check=True).stdout
    lines = [line for line in text.splitlines() if line.startswith("| ")]
    assert lines[0].startswith("| policy | decision interval | test-split IQM")
    assert lines[1].startswith("| classical") and lines[2].startswith("| ppo")
    assert "budget quick" in text


def test_results_table_names_a_directorys_policies_as_a_row_of_their_own(tmp_path):
    import subprocess
    import sys

    for name, base in (("a", 0.9), ("b", 0.6)):
        (tmp_path / name).mkdir()
        write_records(_synthetic({"ppo": base}), tmp_path / name / "metrics.json")
    command = [sys.executable, "benchmarks/results_table.py", str(tmp_path / "a")]
    # without a name the later directory's ppo replaces the earlier one's
    text = subprocess.run(command + [str(tmp_path / "b")], capture_output=True, text=True,
                          check=True).stdout
    assert [line.split("|")[1].strip() for line in text.splitlines()
            if line.startswith("| ") and "policy" not in line] == ["ppo"]
    text = subprocess.run(command + [f"{tmp_path / 'b'}=ppo (mixed)"], capture_output=True,
                          text=True, check=True).stdout
    rows = [line.split("|")[1].strip() for line in text.splitlines()
            if line.startswith("| ") and "policy" not in line]
    assert sorted(rows) == ["ppo", "ppo (mixed)"]
    bad = subprocess.run(command + [f"{tmp_path / 'b'}="], capture_output=True, text=True)
    assert bad.returncode == 2 and "DIR=NAME" in bad.stderr


def test_results_table_flights_summarize_the_test_flights(tmp_path):
    import subprocess
    import sys

    records = _synthetic({"ppo": 0.9}, n_test=12)
    for r in records:  # seed s arrives 0.01 * s Mach fast, flies 60 + s seconds
        r.update(time_of_flight_s=60.0 + r["seed"], final_mach_error=0.01 * r["seed"],
                 final_flight_path_error_deg=0.0, final_altitude_error_ft=0.0)
    write_records(records, tmp_path / "metrics.json")
    text = subprocess.run([sys.executable, "benchmarks/results_table.py", str(tmp_path), "--flights",
                           "--first", "4"], capture_output=True, text=True, check=True).stdout
    row = next(line for line in text.splitlines() if line.startswith("| ppo | 3 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    # test scores 0.85 - 0.01 i - 0.005 s: seed means over 12 terrains 0.795 / 0.790 / 0.785,
    # over the first 4 0.835 / 0.830 / 0.825; Mach errors 0, 0.01, 0.02: only seed 2 outside
    assert cells[2:] == ["0.785-0.795", "0.825-0.835", "61.0", "33.3% / 0.0% / 0.0%"]
    bad = subprocess.run([sys.executable, "benchmarks/results_table.py", str(tmp_path), "--first", "0"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--first must be an integer >= 1, got 0" in bad.stderr


def test_results_table_robust_reads_several_directories_with_intervals_for_seeded_rows(tmp_path):
    import subprocess
    import sys

    from baselines.scoring.robust import ROBUST_TRACKS

    learned = [dict(r, track=track) for r in _synthetic({"ppo": 0.9}) if r["track"] == "test"
               for track in ("test", "gusts-severe", "delay")]
    for r in learned:  # the delay costs ppo 0.2 of every score and its arrivals
        if r["track"] == "delay":
            r.update(normalized_score=r["normalized_score"] - 0.2, success=False)
    reference = [dict(r, track=track) for r in _synthetic({"classical": 0.95}, seeds=(0,))
                 if r["track"] == "test" for track in ("test", "gusts-severe", "delay")]
    (tmp_path / "runs").mkdir()
    (tmp_path / "ref").mkdir()
    write_records(learned, tmp_path / "runs" / "metrics.json")
    write_records(reference, tmp_path / "ref" / "metrics.json")
    text = subprocess.run([sys.executable, "benchmarks/results_table.py", str(tmp_path / "ref"),
                           str(tmp_path / "runs"), "--robust"],
                          capture_output=True, text=True, check=True).stdout
    header = next(line for line in text.splitlines() if line.startswith("| policy"))
    assert header == "| policy | seeds | decision interval | test | gusts-severe | delay |"
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")]
            for line in text.splitlines() if line.startswith("| ") and "policy" not in line}
    assert list(rows) == ["classical", "ppo"]  # the references first
    classical, ppo = rows["classical"], rows["ppo"]
    assert classical[1] == "1" and "[" not in classical[3]  # one seed: no interval
    # classical's test scores: 0.90 - 0.01 i over 8 terrains; IQM of the middle half 0.865
    assert classical[3] == "0.865 (100%)"
    # ppo's: 0.85 - 0.01 i - 0.005 s, symmetric about their IQM 0.810; seeded: an interval
    assert ppo[1] == "3" and ppo[3].startswith("0.810 [") and ppo[3].endswith("(100%)")
    lo, hi = (float(v) for v in ppo[3].split("[")[1].split("]")[0].split(","))
    assert lo < 0.81 < hi
    assert ppo[5].startswith("0.610 [") and ppo[5].endswith("(0%)")  # the delay's 0.2 and misses
    assert set(ROBUST_TRACKS) >= {"gusts-severe", "delay"}
    bad = subprocess.run([sys.executable, "benchmarks/results_table.py", str(tmp_path / "ref"),
                          "--robust"], capture_output=True, text=True)
    assert bad.returncode == 0  # the reference alone is a table too
    (tmp_path / "none").mkdir()
    write_records([r for r in reference if r["track"] == "test"], tmp_path / "none" / "metrics.json")
    empty = subprocess.run([sys.executable, "benchmarks/results_table.py", str(tmp_path / "none"),
                            "--robust"], capture_output=True, text=True)
    assert empty.returncode == 2 and "no record of a robustness track" in empty.stderr


def _learned(records, run="runs/x"):
    """The records as those of training runs (a learned policy's carry its run directory)."""
    return [dict(r, run=f"{run}/{r['policy']}-seed{r['seed']}") for r in records]


def test_learner_targets_are_judged_on_the_leaderboard_with_the_controller_rows_left_out():
    from baselines.reporting.leaderboard import leaderboard
    from baselines.reporting.statistics import scores
    from baselines.reporting.targets import controller_rows, learner_targets, targets_markdown

    seeds = (0, 1, 2, 3, 4)
    reference = _synthetic({"classical": 0.90}, seeds=(0,))
    # ppo+residual flies the controller inside: above classical, but it does not count
    learned = _learned(_synthetic({"ppo+residual": 0.99, "ppo+dagger": 0.90, "ppo": 0.97,
                                   "sac": 0.1}, seeds=seeds))
    _, ok = scores(reference + learned)
    rows, _ = leaderboard(ok, reps=300)
    beat, ppo, sac = learner_targets(rows, ok)
    assert beat["policy"] == "ppo" and beat["met"] and beat["why"] == ""
    assert controller_rows(ok) == ["ppo+residual"]
    # plain PPO's test IQM: 0.92 - 0.01 i - 0.005 s over 8 terrains, 5 seeds: 0.875 < 0.93
    assert not ppo["met"] and ppo["why"].startswith("IQM 0.875 < 0.93")
    assert not sac["met"] and "success" in sac["why"]  # sac's low terrains strike the ground
    assert "ground strikes" in sac["why"]
    # with too few seeds nothing is met, whatever the numbers
    few = _learned(_synthetic({"ppo": 0.99}, seeds=(0, 1)))
    _, ok = scores(reference + few)
    rows, _ = leaderboard(ok, reps=300)
    beat = learner_targets(rows, ok)[0]
    assert beat["policy"] == "ppo" and not beat["met"] and "2 seeds, 5 needed" in beat["why"]
    # a learned row below classical: the interval comparison says why
    below = _learned(_synthetic({"ppo+dagger": 0.89}, seeds=seeds))
    _, ok = scores(reference + below)
    rows, _ = leaderboard(ok, reps=300)
    beat = learner_targets(rows, ok)[0]
    assert not beat["met"] and "is not above classical's upper end" in beat["why"]
    table = targets_markdown(learner_targets(rows, ok))
    assert table.splitlines()[0] == "| target | row | test IQM [95% CI], success, seeds | met | why not |"
    assert len(table.splitlines()) == 5


def test_results_table_takes_a_policy_from_the_last_directory_that_holds_it(tmp_path):
    import subprocess
    import sys

    (tmp_path / "full").mkdir()
    (tmp_path / "again").mkdir()
    write_records(_synthetic({"ppo": 0.9, "classical": 0.95}), tmp_path / "full" / "metrics.json")
    write_records(_learned(_synthetic({"ppo": 0.6})), tmp_path / "again" / "metrics.json")
    text = subprocess.run([sys.executable, "benchmarks/results_table.py", str(tmp_path / "full"),
                           str(tmp_path / "again"), "--targets"],
                          capture_output=True, text=True, check=True).stdout
    ppo = next(line for line in text.splitlines() if line.startswith("| ppo | "))
    # the re-measured row only (0.55 - 0.01 i - 0.005 s), not a mix with the full run's 0.85s
    assert ppo.split("|")[3].strip().startswith("0.510 [")
    assert "| ppo >= 0.93, success >= 95% | ppo | 0.510" in text


def test_results_table_gap_splits_the_cost_above_the_optimum(tmp_path):
    import subprocess
    import sys

    records = _synthetic({"ppo": 0.9}, n_test=4)
    for r in records:  # J* 20 s; 44 s of flight (phi t = 22 s), J 25 s, a penalty of 1 s
        r.update(optimal_cost=20.0, cost=25.0, terminal_penalty=1.0, time_of_flight_s=44.0)
    write_records(records, tmp_path / "metrics.json")
    text = subprocess.run([sys.executable, "benchmarks/results_table.py", str(tmp_path), "--gap"],
                          capture_output=True, text=True, check=True).stdout
    row = next(line for line in text.splitlines() if line.startswith("| ppo | 3 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    # 6 s above J*: 2 s of flight time (22 - 20), 3 s of deviation (25 - 22), 1 s of penalty
    assert cells[2:] == ["6.000", "2.000", "3.000", "1.000", "0.800"]


def test_the_report_judges_the_learner_targets_and_names_the_rows_with_the_controller_inside(tmp_path):
    from baselines.reporting.report import build_report

    records = _synthetic({"classical": 0.95}, seeds=(0,)) + _learned(
        _synthetic({"ppo": 0.9, "ppo+residual": 0.96}, seeds=(0, 1, 2, 3, 4)))
    write_records(records, tmp_path / "metrics.json")
    md = build_report(tmp_path).read_text()
    section = md[md.index("## Learner targets"):md.index("## Protocol")]
    assert "| ppo >= 0.93, success >= 95% | ppo | " in section and "| no |" in section
    assert "controller inside" in section and "ppo+residual" in section.split("controller inside")[1]
    # a report of reference policies alone has no targets to judge
    write_records(_synthetic({"classical": 0.95}, seeds=(0,)), tmp_path / "metrics.json")
    assert "## Learner targets" not in build_report(tmp_path).read_text()


def test_the_mpc_section_covers_every_track_it_flew_the_extreme_one_included():
    from baselines.reporting.planning import mpc_section
    from baselines.reporting.render import md_table

    stats = {"mpc_every": 20, "mpc_resolves": 30, "mpc_cold_resolves": 1, "mpc_failures": 2,
             "mpc_fallback_decisions": 40, "mpc_solve_s_median": 0.1, "mpc_solve_s_p95": 0.5,
             "mpc_solve_s_max": 0.9, "mpc_solve_cpu_s_median": 0.1, "mpc_solve_cpu_s_p95": 0.4,
             "mpc_real_time_factor": 0.2, "mpc_real_time_factor_cpu": 0.2}
    ok = [{"policy": "mpc", "track": track, "score": 0.9, **stats} for track in ("test", "extreme")]
    rows = [line for block in mpc_section(ok, md_table) for line in block.splitlines()
            if line.startswith("| ")]
    assert [r.split("|")[1].strip() for r in rows[1:]] == ["test", "extreme"]
    assert rows[-1].split("|")[5].strip() == "30" and rows[-1].split("|")[8].strip() == "40"


def test_results_table_track_table_ranks_one_track_with_its_yardstick_sources(tmp_path):
    import subprocess
    import sys

    records = _synthetic({"ppo": 0.6, "mpc": 0.95}, seeds=(0, 1), n_test=6)
    extreme = []
    for r in records:
        if r["track"] == "test":
            e = dict(r, track="extreme", scenario="extreme-" + r["scenario"],
                     optimum_source="certified flight" if r["scenario"] == "test-0001" else "shipped")
            if r["policy"] == "mpc" and r["scenario"] == "test-0005":
                continue  # mpc not flown on one terrain: its own interval still comes out
            extreme.append(e)
    write_records(records + extreme, tmp_path / "metrics.json")
    text = subprocess.run([sys.executable, "benchmarks/results_table.py", str(tmp_path), "--track",
                           "extreme", "--track-table"], capture_output=True, text=True,
                          check=True).stdout
    table = text[text.index("The extreme track"):]
    rows = [line for line in table.splitlines() if line.startswith("| ")]
    assert rows[0].startswith("| policy | decision interval | seeds | extreme-track IQM [95% CI]")
    assert rows[1].startswith("| mpc | 0.1 s | 2 | 0.") and "[" in rows[1] and "0/10" in rows[1]
    assert rows[2].startswith("| ppo | 0.1 s | 2 | 0.") and "0/12" in rows[2]
    assert "extreme-test-0005 (0.497)" in rows[2]  # ppo's lowest mean score
    assert "6 terrains scored; J* from: certified flight (1), shipped (5)." in table
    write_records(records, tmp_path / "plain" / "metrics.json")  # no extreme record
    bad = subprocess.run([sys.executable, "benchmarks/results_table.py", str(tmp_path / "plain"),
                          "--track", "extreme", "--track-table"], capture_output=True, text=True)
    assert bad.returncode == 2 and "no scored record of the extreme track" in bad.stderr


def test_yardstick_change_lists_the_moved_optima_per_tier(tmp_path):
    import subprocess
    import sys

    old = {"summaries": {"test-0000": {"priced_cost": 30.0, "success": True},
                         "extreme-test-0008": {"priced_cost": 39.53, "success": False},
                         "extreme-test-0010": {"priced_cost": 28.0, "success": True}}}
    new = json.loads(json.dumps(old))
    new["summaries"]["test-0000"]["priced_cost"] = 30.0 * (1 + 1e-9)  # rounding: not a move
    new["summaries"]["extreme-test-0008"] = {"priced_cost": 35.37, "success": True}
    (tmp_path / "old.json").write_text(json.dumps(old))
    (tmp_path / "new.json").write_text(json.dumps(new))
    out = subprocess.run([sys.executable, "benchmarks/yardstick_change.py", str(tmp_path / "old.json"),
                          str(tmp_path / "new.json")], capture_output=True, text=True, check=True).stdout
    assert "| extreme-test-0008 | 39.5300 (refused) | 35.3700 | -10.52% |" in out
    assert "test-0000 |" not in out and "extreme-test-0010 |" not in out
    assert "- extreme: 1 of 2 moved" in out and "refused 1 before, 0 after" in out
    assert "- default: 0 of 1 moved" in out
    del new["summaries"]["extreme-test-0010"]
    (tmp_path / "new.json").write_text(json.dumps(new))
    bad = subprocess.run([sys.executable, "benchmarks/yardstick_change.py", str(tmp_path / "old.json"),
                          str(tmp_path / "new.json")], capture_output=True, text=True)
    assert bad.returncode == 2 and "different ids: extreme-test-0010" in bad.stderr
