"""Evaluation: metrics of the built-in policies, the optimum's score, missing runs, bad input."""

from __future__ import annotations

import dataclasses
import json

import pytest

from baselines.cli import main
from baselines.evaluation.evaluate import evaluate
from baselines.evaluation.records import write_records
from baselines.scoring.metrics import METRICS
from baselines.scoring.tracks import scenario_set

pytestmark = [pytest.mark.filterwarnings("ignore::DeprecationWarning")]


def test_classical_and_random_metrics(tmp_path):
    records = evaluate(["classical", "random"], scenarios="paper", cache_dir=tmp_path / "cache",
                       trajectories_dir=tmp_path / "traj")
    ok = {(r["policy"], r["scenario"]): r for r in records}
    classical = ok[("classical", "paper-1")]
    assert classical["status"] == "ok" and classical["event"] == "arrived"
    assert classical["cost"] == pytest.approx(31.70, abs=0.01)  # baselines/classical.py docstring
    assert set(METRICS) <= set(classical)
    assert classical["throttle_switches"] >= 1
    assert 0 <= classical["throttle_saturation_fraction"] <= 1
    random = ok[("random", "paper-1")]
    assert not random["arrived"] and random["normalized_score"] in (0.0, None)
    write_records(records, tmp_path / "m.json", tmp_path / "m.csv")
    assert len(json.loads((tmp_path / "m.json").read_text())) == len(records)
    assert (tmp_path / "m.csv").read_text().count("\n") == len(records) + 1
    assert len(list((tmp_path / "traj").glob("*.npz"))) == len(records)


def test_optimal_policy_scores_one_on_paper_1(tmp_path):
    pytest.importorskip("optimal")
    records = evaluate(["optimal"], scenarios="paper", cache_dir=tmp_path / "cache")
    paper1 = next(r for r in records if r["scenario"] == "paper-1")
    assert paper1["status"] == "ok", paper1.get("error")
    assert paper1["normalized_score"] == pytest.approx(1.0, abs=0.005)
    # the package ships the paper optima at the env's settings: scoring needs no solver run
    assert paper1["optimum_source"] == "shipped"
    assert not list((tmp_path / "cache").glob("*.optimal.*.npz"))


def test_missing_and_corrupt_runs_are_reported(tmp_path):
    missing = tmp_path / "runs" / "ppo-none-seed0"
    missing.mkdir(parents=True)
    settings = {"settings": {"algo": "ppo", "aid": "none", "seed": 0, "env_id": "TerrainFollow-v0"},
                "hyperparams": {}}
    (missing / "settings.json").write_text(json.dumps(settings))
    corrupt = tmp_path / "runs" / "sac-none-seed1"
    corrupt.mkdir()
    settings["settings"].update(algo="sac", seed=1)
    (corrupt / "settings.json").write_text(json.dumps(settings))
    (corrupt / "done.json").write_text("{}")
    (corrupt / "model.zip").write_bytes(b"garbage")
    records = evaluate(["classical"], [missing, corrupt], scenarios="paper")
    status = {(r["policy"], r["seed"]): r["status"] for r in records}
    assert status[("ppo", 0)] == "missing"
    assert status[("sac", 1)] == "broken"
    assert "corrupt" in next(r["error"] for r in records if r["policy"] == "sac")
    assert status[("classical", 0)] == "ok"


def test_test_split_scenarios():
    cases = scenario_set("test", 2)
    assert [label for label, _ in cases] == ["test-0000", "test-0001"]
    assert cases[0][1]["terrain"] != cases[1][1]["terrain"]


@pytest.mark.parametrize("argv, message", [
    (["--scenarios", "moon"], "unknown track"),
    (["--tracks", "test,moon"], "unknown track"),
    (["--policies", "genius"], "unknown policy"),
    (["--tracks", "test", "--n-test", "0"], "--n-test must be an integer in [1, "),
    (["--tracks", "train", "--n-train", "100000000"], "--n-train must be an integer in [1, "),
])
def test_bad_input(tmp_path, capsys, argv, message):
    assert main(["evaluate", *argv, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_solution_cache_key_changes_with_the_solver(monkeypatch):
    import gymnasium as gym

    from baselines.evaluation.evaluate import solution_key
    from optimal import cases

    env = gym.make("TerrainFollow-v0")
    before = solution_key(env)
    assert solution_key(gym.make("TerrainFollow-v0")) == before
    assert solution_key(gym.make("TerrainFollow-v0", length_scale_ft=1.0)) != before
    assert solution_key(gym.make("TerrainFollow-v0", terminal_weight=20.0)) != before
    monkeypatch.setattr(cases, "problem_fingerprint", lambda: "a-changed-solver")
    assert solution_key(env) != before


def test_an_arrival_that_misses_the_terminal_conditions_is_priced_with_its_penalty():
    import dataclasses

    import gymnasium as gym

    from baselines.policies.classical import ClassicalController
    from baselines.rollout.episode import rollout
    from baselines.scoring.metrics import episode_metrics

    env = gym.make("TerrainFollow-v0")
    trajectory = rollout(env, ClassicalController(), seed=0)
    clean = episode_metrics(trajectory, env, optimal_cost=30.0)
    assert clean["normalized_score"] == pytest.approx(30.0 / trajectory.cost)
    missed = dataclasses.replace(trajectory, terminal_penalty=100.0)
    priced = episode_metrics(missed, env, optimal_cost=30.0)
    assert priced["normalized_score"] == pytest.approx(30.0 / (trajectory.cost + 100.0))


def test_the_experts_optimum_is_the_evaluations_smooth_optimum_in_one_cache(tmp_path, monkeypatch):
    # baselines.training.demos.terrain_solution (the demonstrations' and DAgger's expert) asks the one
    # store (optimal.store) through baselines.scoring.solutions, as the evaluation does: one smooth
    # optimum per terrain, one cache layout
    import numpy as np

    from baselines.cli import UserError
    from baselines.scoring import solutions, tracks
    from baselines.training import demos
    from optimal import optima, store

    solved = optima.shipped_optimum("test-0000")  # a real OptimalResult, no solver run
    calls = []

    def fake_solve(scenario, phi=None, length_scale_ft=None, cost_model=None):
        calls.append((scenario.terrain.name, float(cost_model.phi), float(cost_model.length_scale_ft)))
        return solved

    monkeypatch.setattr(store, "solve_smooth_optimum", fake_solve)
    monkeypatch.setattr(store, "_MEMORY", {})
    expert = demos.terrain_solution("train", 7, tmp_path)
    terrain = tracks.case_of("train-0007").terrain()
    assert calls == [(terrain.name, 0.5, 30.0)]
    env = tracks.case_of("train-0007").env()
    key = solutions.solution_key(env, chattering=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"train-0007.smooth.{key}.json",
                                                          f"train-0007.smooth.{key}.npz"]
    monkeypatch.setattr(store, "_MEMORY", {})  # a new process: read back from the disk
    again = solutions.optimal_solution(env, tmp_path, chattering=False)
    assert len(calls) == 1
    np.testing.assert_array_equal(again.node_deviation_ft, expert.node_deviation_ft)

    failed = dataclasses.replace(solved, success=False, message="no luck")
    monkeypatch.setattr(store, "solve_smooth_optimum", lambda *args, **kwargs: failed)
    with pytest.raises(UserError, match="train-0008: .*no luck"):
        demos.terrain_solution("train", 8, tmp_path)


def test_rollout_records_the_transitions_it_flew():
    # the one episode loop (baselines.rollout): record=True keeps what a dataset stores, and the
    # recorded steps replay to the same flight
    import gymnasium as gym
    import numpy as np

    from baselines.policies.classical import ClassicalController
    from baselines.rollout.episode import rollout

    env = gym.make("TerrainFollow-v0", scenario="paper-3")
    plain = rollout(env, ClassicalController(), seed=0)
    flight = rollout(env, ClassicalController(), seed=0, record=True)
    assert plain.transitions is None and flight.steps == plain.steps
    t = flight.transitions
    assert t["observations"].shape == (flight.steps + 1, env.observation_space.shape[0])
    assert t["actions"].shape == (flight.steps, 2) and t["actions"].dtype == np.float32
    assert t["rewards"].sum() == pytest.approx(flight.episode_return, rel=1e-12)
    assert t["terminations"][-1] and not t["terminations"][:-1].any() and not t["truncations"].any()
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, t["observations"][0])
    for k, action in enumerate(t["actions"]):
        obs, reward, *_ = env.step(action)
        assert reward == t["rewards"][k]
    np.testing.assert_array_equal(obs, t["observations"][-1])


def test_an_expert_terminal_margin_solves_the_experts_optimum_over_a_tightened_box(tmp_path, monkeypatch):
    # DAgger's expert_terminal_margin: the expert's optimum is priced with the env's terminal
    # tolerances times 1 - margin, and stored under a key of its own beside the plain expert's
    from baselines.training import demos
    from baselines.training.imitation import imitation_params
    from optimal import optima, store
    from tfenv.cost import CostModel

    solved = optima.shipped_optimum("test-0000")
    seen = []

    def fake_solve(scenario, phi=None, length_scale_ft=None, cost_model=None):
        seen.append(cost_model)
        return solved

    monkeypatch.setattr(store, "solve_smooth_optimum", fake_solve)
    monkeypatch.setattr(store, "_MEMORY", {})
    demos.terrain_solution("train", 7, tmp_path)
    demos.terrain_solution("train", 7, tmp_path, terminal_margin=0.5)
    env_box = CostModel()
    assert seen[0] == env_box
    assert seen[1].terminal_tolerance_mach == pytest.approx(0.5 * env_box.terminal_tolerance_mach)
    assert seen[1].terminal_tolerance_gamma_deg == pytest.approx(0.5 * env_box.terminal_tolerance_gamma_deg)
    assert seen[1].terminal_tolerance_altitude_ft == pytest.approx(
        0.5 * env_box.terminal_tolerance_altitude_ft)
    assert seen[1].phi == env_box.phi and seen[1].terminal_weight == env_box.terminal_weight
    assert len(list(tmp_path.glob("train-0007.smooth.*.npz"))) == 2  # two keys
    assert imitation_params({})["expert_terminal_margin"] == 0.0
    for bad in (1.0, -0.1, "half", True):
        with pytest.raises(ValueError, match="expert_terminal_margin must be a number in \\[0, 1\\)"):
            imitation_params({"expert_terminal_margin": bad})
