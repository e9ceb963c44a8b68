"""MPCPolicy (baselines/policies/mpc.py) and the regret along a flight (baselines/evaluation/regret.py).

Measured on test-0000 (the shipped optimum; docs/baselines.md, "Model-predictive control"): the
optimum re-flown by OptimalPolicy scores 0.9973, MPCPolicy re-solving every 10 decisions 0.9962
(the test flies every 20, the default, to halve its re-solves). The regret of the optimal
policy's own flight grows from 0 to its re-flight loss, 0.083 s (2.7e-3 of J*), and the
classical controller's from 0 to 1.22 s, never decreasing (stride 10 s). The bounds below
leave about twice those.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from baselines.evaluation import regret as rg
from baselines.policies.classical import ClassicalController
from baselines.policies.mpc import MPCPolicy
from baselines.policies.optimal import OptimalPolicy
from baselines.rollout.episode import rollout
from optimal import cases, resolve, store

CASE = "test-0000"
#: the MPC's score may fall this far below the re-flown optimum's (measured: 0.0011 at k = 10)
SCORE_SLACK = 0.005
#: the optimal policy's own regret, relative to J*, stays below this (measured 2.7e-3)
OPTIMAL_REGRET_RTOL = 5e-3
#: regret may go below zero or down between states by this much [s] (the re-solves' resolution,
#: ~1e-3 of the cost to go near Xf: docs/optimal.md)
REGRET_ATOL_S = 0.03


@pytest.fixture(scope="module")
def case():
    import gymnasium as gym

    sc = cases.scenario_for(CASE)
    env = gym.make("TerrainFollow-v0", scenario=cases.TERRAIN_START, terrain=sc.terrain)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        optimum, _ = store.solution(sc, env.unwrapped.cost_model)
    return sc, env, optimum


def _score(flight, optimum) -> float:
    assert flight.event == "arrived"
    return optimum.priced_cost / (flight.cost + flight.terminal_penalty)


def test_mpc_flies_a_test_terrain_near_the_optimum(case):
    sc, env, optimum = case
    reflown = _score(rollout(env, OptimalPolicy(optimum, scenario=sc), seed=0), optimum)
    policy = MPCPolicy(optimum, scenario=sc, every=20, cost_model=env.unwrapped.cost_model)
    flight = rollout(env, policy, seed=0)
    stats = policy.statistics()
    assert _score(flight, optimum) > reflown - SCORE_SLACK
    assert flight.terminal_penalty == 0.0
    assert stats["resolves"] >= 10 and stats["failures"] == 0 and stats["fallback_decisions"] == 0
    assert stats["decisions"] == flight.steps
    assert stats["solve_s_median"] <= stats["solve_s_p95"] <= stats["solve_s_max"]
    assert stats["real_time_factor"] == pytest.approx(
        sum(policy._solve_s) / (flight.steps * policy.dt))


def test_without_a_resolve_it_is_the_optimal_policy(case):
    """every > the flight's decisions: the first plan flown to the end, as OptimalPolicy flies it."""
    sc, env, optimum = case
    mpc = rollout(env, MPCPolicy(optimum, scenario=sc, every=10**6), seed=0)
    optimal = rollout(env, OptimalPolicy(optimum, scenario=sc), seed=0)
    np.testing.assert_array_equal(mpc["altitude_ft"], optimal["altitude_ft"])
    assert mpc.cost == optimal.cost


def test_a_failing_solver_falls_back_to_the_classical_controller(case, monkeypatch):
    sc, env, optimum = case

    def broken(*args, **kwargs):
        raise RuntimeError("solver down")

    monkeypatch.setattr(resolve, "solve_from", broken)
    policy = MPCPolicy(optimum, scenario=sc, every=10)
    flight = rollout(env, policy, seed=0, record=True)
    stats = policy.statistics()
    assert flight.event == "arrived"  # the classical controller flew it
    assert stats["failures"] == stats["resolves"] >= 1
    assert stats["fallback_decisions"] == flight.steps - 10  # all but the first plan's decisions
    assert "solver down" in stats["last_error"]
    # from the first failure on, every action is the classical controller's
    classical = ClassicalController(aircraft=sc.aircraft, final_speed_fps=sc.final_speed_fps)
    steps = flight.transitions
    for k in (10, 11, flight.steps // 2, flight.steps - 1):
        np.testing.assert_array_equal(steps["actions"][k], classical.act(steps["observations"][k]))


@pytest.mark.parametrize("setting, value, words", [
    ("every", 0, "every must be an integer >= 1"),
    ("every", 2.5, "every must be an integer"),
    ("every", True, "every must be an integer"),
    ("dt_s", 0.0, "dt_s must be a number > 0"),
    ("dt_s", math.nan, "dt_s must be"),
    ("final_ft", 10.0, "final_ft must be a number >= 1000"),
    ("terminal_margin", 1.0, "terminal_margin must be in [0, 1)"),
    ("terminal_margin", -0.1, "terminal_margin must be"),
    ("solve_options", "fast", "solve_options must be a dict"),
])
def test_bad_settings_are_refused_by_name(case, setting, value, words):
    sc, _, optimum = case
    with pytest.raises(ValueError) as info:
        MPCPolicy(optimum, scenario=sc, **{setting: value})
    assert words in str(info.value)


def test_a_batch_of_rows_is_refused(case):
    sc, env, optimum = case
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="one episode at a time"):
        MPCPolicy(optimum, scenario=sc).predict(np.stack([obs, obs]))


def test_evaluate_mpc_writes_its_statistics_and_survives_a_failing_solver(tmp_path, monkeypatch):
    import argparse
    import json

    from baselines.evaluation import evaluate as ev

    monkeypatch.setattr(resolve, "solve_from", lambda *a, **k: 1 / 0)  # every re-solve fails
    args = argparse.Namespace(policies="optimal,mpc", runs=None, tracks="test", scenarios=None,
                              n_test=1, n_train=1, out=str(tmp_path), cache=None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert ev.run(args) == 0
    records = {r["policy"]: r for r in json.loads((tmp_path / "metrics.json").read_text())}
    mpc = records["mpc"]
    assert mpc["status"] == "ok" and mpc["arrived"]
    assert mpc["mpc_resolves"] == mpc["mpc_failures"] >= 1
    assert "ZeroDivisionError" in mpc["mpc_last_error"]
    assert {f"mpc_{name}" for name in ("every", "solve_s_median", "real_time_factor")} <= set(mpc)
    assert not any(key.startswith("mpc_") for key in records["optimal"])  # others unchanged


def test_mpc_flies_a_terrain_whose_optimum_was_refused_from_that_plan(tmp_path, monkeypatch):
    # extreme-test-0009: the judge refused its J* (shipped with success False); mpc starts from
    # the refused plan, optimal does not fly it; the yardstick there is the certified flight
    import argparse
    import json

    from baselines.evaluation import evaluate as ev
    from optimal.bundle import check_shipped

    assert not check_shipped()["summaries"]["extreme-test-0009"]["success"]
    monkeypatch.setattr(resolve, "solve_from", lambda *a, **k: 1 / 0)  # quick: no re-solve succeeds
    args = argparse.Namespace(policies="optimal,mpc", runs=None, tracks="extreme", scenarios=None,
                              n_test=10, n_train=1, out=str(tmp_path), cache=None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ev.run(args)  # 1: optimal's episode on 0009 is broken (no optimum)
    records = {(r["policy"], r["scenario"]): r for r in json.loads((tmp_path / "metrics.json").read_text())}
    mpc, optimal = records[("mpc", "extreme-test-0009")], records[("optimal", "extreme-test-0009")]
    assert mpc["status"] == "ok" and mpc["mpc_first_plan"] == "refused optimum"
    assert mpc["optimum_source"] == "certified flight" and 0.0 <= mpc["normalized_score"] <= 1.0 + 1e-4
    assert optimal["status"] == "broken" and "no optimum" in optimal["error"]
    assert records[("mpc", "extreme-test-0000")]["mpc_first_plan"] == "optimum"


# ---------------------------------------------------------------- regret
@pytest.fixture(scope="module")
def regrets(case):
    sc, env, optimum = case
    cm = env.unwrapped.cost_model
    out = {}
    for name, policy in (("optimal", OptimalPolicy(optimum, scenario=sc)),
                         ("classical", ClassicalController(aircraft=sc.aircraft,
                                                           final_speed_fps=sc.final_speed_fps))):
        flight = rollout(env, policy, seed=0)
        out[name] = (rg.regret_along(flight.arrays, sc, optimum, cm, stride_s=15.0,
                                     final_priced_cost=flight.cost + flight.terminal_penalty),
                     flight)
    return optimum, out


def test_the_optimal_policys_own_regret_is_about_zero(regrets):
    optimum, out = regrets
    regret, flight = out["optimal"]
    loss = np.array(regret["loss"], dtype=float)
    assert regret["failures"] == 0 and len(loss) >= 4
    assert loss[0] == pytest.approx(0.0, abs=1e-6)  # the start is the optimum's
    assert np.all(np.abs(loss) <= OPTIMAL_REGRET_RTOL * optimum.priced_cost)
    assert loss[-1] == pytest.approx(flight.cost + flight.terminal_penalty - optimum.priced_cost)


def test_the_classical_controllers_regret_is_non_negative_and_non_decreasing(regrets):
    optimum, out = regrets
    regret, flight = out["classical"]
    loss = np.array(regret["loss"], dtype=float)
    assert regret["failures"] == 0
    assert np.all(loss >= -REGRET_ATOL_S)
    assert np.all(np.diff(loss) >= -REGRET_ATOL_S)
    assert loss[-1] > 10 * REGRET_ATOL_S  # it loses something (score 0.962)
    worst = rg.largest_losses(regret, 2)
    assert worst[0]["loss_s"] >= worst[1]["loss_s"] > 0.0


def test_regret_refuses_a_bad_stride(regrets):
    optimum, out = regrets
    with pytest.raises(ValueError, match="stride_s must be a number > 0"):
        rg.regret_along(out["optimal"][1].arrays, cases.scenario_for(CASE), optimum, stride_s=0)
