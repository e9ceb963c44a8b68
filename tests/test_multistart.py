"""The multi-start of optimal.optima.solve_optimum: J* is the best of several starts, not the first.

On test-0008 the ``auto`` start (piecewise-linear structure stage, then bang-bang) stops in a
local optimum that arrives inside the terminal box (Mach error -0.0004 of the 0.01 tolerance)
with J + P_f = 29.108 s; the bang-bang start from the initial path arrives on the box's Mach
edge with 29.058 s (0.17 % lower, the shipped J* before the multi-start). With one BLAS thread
(optimal.blas, which every solve uses) the SQP's path is deterministic.
"""

from __future__ import annotations

import numpy as np
import pytest

from optimal import multistart, optima, solve
from optimal.blas import blas_threads, single_blas_thread


def test_multistart_beats_the_local_optimum_of_the_single_auto_start(monkeypatch):
    # the escalation starts are not needed for this: keep the test quick
    monkeypatch.setattr(multistart, "ESCALATION_STARTS", ())
    sc = optima.scenario_for("test-0008")
    best = optima.solve_optimum(sc)
    assert best.success, best.message
    auto = best.starts[0]
    assert auto["options"] == {} and auto["success"]
    j_best = optima.priced_cost(best)
    # the single start lands > 0.1 % above the multi-start's answer (measured: 0.17 %)
    assert auto["priced_cost"] > j_best * (1.0 + 1e-3)
    assert j_best == min(s["priced_cost"] for s in best.starts if s["success"])
    # the better optimum arrives on the box's upper Mach edge, the local one inside it
    assert best.terminal_mach_error > optima.MACH_EDGE_SHARE * 0.01


def test_the_mach_edge_indicator():
    from tfenv.cost import CostModel

    class R:
        terminal = "env"
        terminal_mach_error = 0.005

    env = CostModel()
    assert multistart._below_mach_edge(R(), env)
    R.terminal_mach_error = 0.01002
    assert not multistart._below_mach_edge(R(), env)
    R.terminal_mach_error = 0.0
    assert not multistart._below_mach_edge(R(), CostModel(phi=0.0))  # no time in J: no hurry
    R.terminal = "exact"
    assert not multistart._below_mach_edge(R(), env)
    assert not multistart._below_mach_edge(None, env)


def test_the_mach_edge_is_the_cost_models_own():
    # a tighter tolerance box moves the edge: an arrival at +0.005 is on the edge of a 0.005 box
    from tfenv.cost import CostModel

    class R:
        terminal = "env"
        terminal_mach_error = 0.005

    assert multistart._below_mach_edge(R(), CostModel())
    assert not multistart._below_mach_edge(R(), CostModel(terminal_tolerance_mach=0.005))


def test_initial_guess_is_used_and_checked():
    sc = optima.scenario_for("test-0003")
    x = np.linspace(0.0, sc.final_downrange_ft, 200)
    guess = {"x_ft": x, "altitude_ft": sc.terrain.reference(x) + 50.0,
             "throttle": (x < 0.7 * x[-1]).astype(float)}
    r = solve(sc, "tf", throttle="bang-bang", initial=guess, maxiter=1, verify=False)
    # one iteration from the guess: the switch is still near the guess's, not the default's
    assert abs(r.switch_points_ft[0] - 0.7 * x[-1]) < 0.05 * x[-1]
    with pytest.raises(ValueError, match="initial"):
        solve(sc, "tf", initial={"x_ft": x})
    with pytest.raises(ValueError, match="increasing"):
        solve(sc, "tf", initial={"x_ft": x[::-1], "altitude_ft": x, "throttle": x})


def test_single_blas_thread_restores_the_counts():
    before = blas_threads()
    with single_blas_thread():
        assert all(n == 1 for n in blas_threads())
    assert blas_threads() == before


class _Run:
    """A stand-in for one start's OptimalResult (what solve_optimum reads of it)."""

    terminal = "env"
    terminal_mach_error = 0.0101

    def __init__(self, cost, success=True):
        self.priced_cost, self.success, self.solve_time_s = cost, success, 1.0


def _fake_starts(monkeypatch, costs):
    """solve_optimum with each start's priced J* taken from ``costs`` (by its options)."""
    calls = []

    def fake(scenario, start, pricing, initial=None):
        calls.append(dict(start))
        if initial is not None:  # a polish round: no better than its start
            return _Run(initial.priced_cost)
        key = next(iter(start), "auto")
        return _Run(*costs.get(key, (50.0, False)))

    monkeypatch.setattr(multistart, "_solve_start", fake)
    return calls


def test_beyond_the_bounds_the_collocation_start_runs_and_its_basin_can_win(monkeypatch):
    # extreme-test-0057: every SQP start was refused (the shipped J* before this start); the
    # collocation's basin is accepted (measured: 34.98 s, then polished to 34.97 s)
    calls = _fake_starts(monkeypatch, {"auto": (50.07, False), "throttle": (51.76, False),
                                       "collocation": (34.98, True)})
    best = optima.solve_optimum(optima.scenario_for("extreme-test-0057"))
    assert {"collocation": multistart.COLLOCATION_INTERVALS} in calls
    assert best.success and best.priced_cost == 34.98
    assert best.starts[-1]["options"].get("polish")


def test_within_the_bounds_no_collocation_start_runs(monkeypatch):
    calls = _fake_starts(monkeypatch, {"auto": (34.29, True), "throttle": (34.29, True)})
    best = optima.solve_optimum(optima.scenario_for("test-0002"))
    assert best.success and not any("collocation" in c for c in calls)


def test_the_collocation_start_solves_from_the_collocations_own_start(monkeypatch):
    from optimal import collocation
    from tfenv.cost import CostModel

    seen = {}

    def fake_collocation(scenario, intervals, maxiter, initial=None, **kw):
        seen.update(intervals=intervals, initial=initial, **kw)
        return {"plan": "collocation"}

    def fake_solve(scenario, objective, initial=None, **kw):
        seen.update(solve_initial=initial, node_subdivisions=kw.get("node_subdivisions"))
        return _Run(35.0)

    monkeypatch.setattr(collocation, "solve_collocation", fake_collocation)
    monkeypatch.setattr(multistart, "solve", fake_solve)
    sc = optima.scenario_for("extreme-test-0057")
    result = multistart._solve_start(sc, multistart.COLLOCATION_START, CostModel())
    assert seen["initial"] == "reference" and seen["intervals"] == multistart.COLLOCATION_INTERVALS
    assert seen["terminal"] == "env" and seen["objective"] == "tf"
    assert seen["solve_initial"] == {"plan": "collocation"}  # nothing of the SQP's starts
    assert seen["node_subdivisions"] == multistart.BEYOND_BOUNDS_NODE_SUBDIVISIONS
    assert result.solve_time_s >= 1.0
