"""Certified flights: the yardstick's upper bounds that anyone can re-fly (optimal/flights.py).

Each shipped flight re-flies to its recorded J + P exactly; the evaluation's yardstick is the
lower of J* and that flight; bad actions and environments are refused by name; the descent
never returns a worse flight.
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines.evaluation import evaluate as ev
from baselines.policies.classical import ClassicalController
from baselines.rollout.episode import rollout
from baselines.scoring import metrics
from baselines.scoring.tracks import track_cases
from optimal import flights
from optimal.bundle import SHIPPED_IDS, check_shipped
from optimal.cases import scenario_for
from tfenv.env import TerrainFollowEnv

SHIPPED = flights.shipped_flights()


def _env(terrain, **kwargs):
    return TerrainFollowEnv(terrain=scenario_for(terrain).terrain, **kwargs)


def test_flights_are_shipped_for_the_extreme_terrains_j_star_does_not_bound():
    assert SHIPPED, "optimal/data/flights.json holds no flight"
    assert set(SHIPPED) <= set(SHIPPED_IDS)
    summaries = check_shipped()["summaries"]
    unsolved = {t for t, s in summaries.items() if not s["success"]}
    assert unsolved <= set(SHIPPED), f"no yardstick at all for {sorted(unsolved - set(SHIPPED))}"
    assert all(t.startswith("extreme-test-") for t in unsolved)


@pytest.mark.parametrize("terrain", sorted(SHIPPED))
def test_every_shipped_flight_re_flies_to_its_cost(terrain):
    flight = SHIPPED[terrain]
    flown = flights.fly_actions(_env(terrain), flight.actions)
    assert flown.event == "arrived"
    assert flown.cost == pytest.approx(flight.priced_cost_s, rel=1e-12)
    summary = check_shipped()["summaries"][terrain]
    if summary["success"]:  # shipped because it lies below J*
        assert flown.cost < summary["priced_cost"]


def test_the_yardstick_is_the_lower_of_j_star_and_the_certified_flight():
    below = min((t for t in SHIPPED if check_shipped()["summaries"][t]["success"]),
                key=lambda t: SHIPPED[t].priced_cost_s / check_shipped()["summaries"][t]["priced_cost"])
    unsolved = sorted(t for t in SHIPPED if not check_shipped()["summaries"][t]["success"])[0]
    cases = [c for c in track_cases("extreme", 100)
             if c.scenario in (below, unsolved, "extreme-test-0000")]
    envs = [c.env(phi=0.5, length_scale_ft=30.0) for c in cases]
    out = ev._optima(cases, envs, None)
    result, source, j_star = out[below]
    assert source == flights.SOURCE and j_star == pytest.approx(SHIPPED[below].priced_cost_s, rel=1e-12)
    assert j_star < result.priced_cost
    result, error, j_star = out[unsolved]
    assert result is None and "failed" in error
    assert j_star == pytest.approx(SHIPPED[unsolved].priced_cost_s, rel=1e-12)
    assert ev._optimum_fields(out[unsolved])["optimum_source"] == flights.SOURCE
    assert "extreme-test-0000" not in SHIPPED and out["extreme-test-0000"][1] == "shipped"


def test_a_flight_bound_is_re_flown_in_the_env_scored_and_only_weakens():
    terrain = sorted(SHIPPED)[0]
    default = flights.certified_cost(_env(terrain), terrain)
    assert default == pytest.approx(SHIPPED[terrain].priced_cost_s, rel=1e-12)
    # another time weight: the same actions, priced by that environment
    other = flights.certified_cost(_env(terrain, phi=0.9), terrain)
    assert other is not None and other != pytest.approx(default, rel=1e-6)
    assert flights.certified_cost(_env(terrain, decision_interval_s=0.5), terrain) is None
    assert flights.certified_cost(_env("test-0000"), "test-0000") is None


def test_classical_on_the_certified_terrains_never_beats_their_yardstick():
    cases = [c for c in track_cases("extreme", 100) if c.scenario in SHIPPED]
    envs = [c.env(phi=0.5, length_scale_ft=30.0) for c in cases]
    yardstick = ev._optima(cases, envs, None)
    for case, env in zip(cases, envs):
        base = env.unwrapped
        policy = ClassicalController(aircraft=base.aircraft,
                                     final_speed_fps=base.scenario.final_speed_fps)
        flight = rollout(env, policy)
        if flight.event == "arrived":
            score = yardstick[case.scenario][2] / (flight.cost + flight.terminal_penalty)
            assert score <= 1.0 + metrics.score_tolerance(), case.scenario


def test_descent_never_returns_a_worse_flight_and_improves_a_perturbed_one():
    terrain = sorted(SHIPPED)[0]
    env = _env(terrain)
    start = np.clip(SHIPPED[terrain].actions + np.array([0.0, 0.1]), -1, 1)  # more throttle: off the plan
    start_cost = flights.fly_actions(env, start).cost
    assert start_cost is not None and start_cost > SHIPPED[terrain].priced_cost_s
    refined, cost, nit = flights.refine_actions(env, start, iterations=2)
    assert nit >= 1 and cost < start_cost
    assert flights.fly_actions(env, refined).cost == pytest.approx(cost, rel=1e-12)


@pytest.mark.parametrize("actions, match", [
    (np.zeros(4), r"K x 2"),
    (np.full((3, 2), np.nan), r"finite"),
    (np.full((3, 2), 1.5), r"\[-1, 1\]"),
])
def test_bad_actions_are_refused(actions, match):
    with pytest.raises(ValueError, match=match):
        flights.fly_actions(_env("extreme-test-0000"), actions)


def test_a_flight_that_does_not_arrive_has_no_cost_and_is_not_refined():
    env = _env("extreme-test-0000")
    crash = np.tile([-1.0, -1.0], (50, 1))  # nose down, idle: into the ground
    flown = flights.fly_actions(env, crash)
    assert flown.cost is None and flown.event in ("ground_strike", "stall")
    with pytest.raises(ValueError, match="do not arrive"):
        flights.refine_actions(env, crash, iterations=1)
    with pytest.raises(ValueError, match="decisions every 0.5 s"):
        flights.fly_actions(_env("extreme-test-0000", decision_interval_s=0.5), crash)


def test_flights_files_round_trip_and_bad_files_are_named(tmp_path):
    terrain = sorted(SHIPPED)[0]
    path = flights.write_flights({terrain: SHIPPED[terrain]}, tmp_path / "f.json")
    again = flights.load_flights(path)[terrain]
    assert np.array_equal(again.actions, SHIPPED[terrain].actions)
    assert again.priced_cost_s == SHIPPED[terrain].priced_cost_s
    assert flights.load_flights(tmp_path / "none.json") == {}
    (tmp_path / "bad.json").write_text('{"format": 99, "flights": {}}')
    with pytest.raises(ValueError, match="bad.json.*format 99"):
        flights.load_flights(tmp_path / "bad.json")


def test_prune_drops_the_flights_at_or_above_a_shipped_j_star(tmp_path):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "refine_flight", Path(__file__).resolve().parents[1] / "benchmarks" / "refine_flight.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    summaries = check_shipped()["summaries"]
    accepted = sorted(t for t in SHIPPED if summaries[t]["success"])
    refused = sorted(t for t in SHIPPED if not summaries[t]["success"])
    assert accepted and refused
    above, below = accepted[0], accepted[1:]
    kept = {t: SHIPPED[t] for t in below + refused}
    # a flight that no longer lies below its J* (as after a re-ship that lowered J*)
    kept[above] = flights.CertifiedFlight(above, SHIPPED[above].actions,
                                          summaries[above]["priced_cost"] + 0.5, "a test")
    path = flights.write_flights(kept, tmp_path / "flights.json")
    assert module.prune(path) == [above]
    assert set(flights.load_flights(path)) == set(below + refused)  # a refused J* keeps its flight
    assert module.prune(path) == []
