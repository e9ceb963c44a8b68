"""The yardstick J*: the relaxed TF optimum by multi-start, and the smooth optimum.

:func:`solve_optimum` is the optimum every score divides (the shipped optima, the store's
``optimal`` kind); :func:`solve_smooth_optimum` the optimum without the chattering brake (the
store's ``smooth`` kind, the imitation learners' expert). Both solve over the environment's
terminal set (``terminal="env"``) and price the arrival with the given cost model (default
``CostModel()``, TerrainFollow-v0's). This module is part of the problem fingerprint
(:func:`optimal.cases.problem_fingerprint`): a change of the starts, tolerances or rounds moves
the key of every stored optimum.
"""

from __future__ import annotations

import dataclasses
import time

from optimal.result import OptimalResult
from optimal.solver import solve
from tfenv.cost import CostModel
from tfenv.generator import terrain_difficulty
from tfenv.scenarios import Scenario

__all__ = ["cost_model_of", "solve_optimum", "solve_smooth_optimum", "priced_cost", "terminal_penalty",
           "solve_options", "BEYOND_BOUNDS_RATIO", "BEYOND_BOUNDS_NODE_SUBDIVISIONS", "SOLVE_OPTIONS",
           "PRIMARY_STARTS", "ESCALATION_STARTS", "RETRY_THROTTLE_NODES", "COLLOCATION_START"]

#: The options of every solve of the yardstick: the environment's terminal set.
SOLVE_OPTIONS = {"terminal": "env"}
#: Beyond the flyability bounds the optimum leaves F on arcs at the g-limits that the default
#: node grid (2 per terrain-knot interval) cannot shape: on a terrain whose curvature exceeds
#: :func:`tfenv.generator.flyability_bounds` by more than BEYOND_BOUNDS_RATIO, every solve of the
#: yardstick uses BEYOND_BOUNDS_NODE_SUBDIVISIONS (:func:`solve_options`). Measured, one
#: ``auto`` solve, J + P_f [s] at 2 / 4 / 6 / 8 / 12 subdivisions: extreme-test-0002 41.05 /
#: 35.50 / 34.39 / 33.71 / 33.30 (12: not converged); extreme-test-0001 193.28 (the 2-node basin
#: dives to the ground floor at full throttle) / 31.39 / 31.05 / 31.03 / 31.00; single solves of
#: 3-12 s at 6. The paper terrain (curvature ratio 1.05) and the default tiers (<= 0.98) keep
#: the default grid, so their J* do not move.
BEYOND_BOUNDS_RATIO = 1.5
BEYOND_BOUNDS_NODE_SUBDIVISIONS = 6
#: Beyond the bounds the primary starts also include :data:`COLLOCATION_START`: the trapezoidal
#: collocation of :func:`optimal.collocation.solve_collocation` on COLLOCATION_INTERVALS
#: intervals from its own start (z = F, a speed ramp: nothing of the SQP), then ``optimal.solve``
#: started from its altitude profile and throttle. The collocation's basin is another one than
#: the SQP's starts find on g-limit-riding terrain: the cross-check of the extreme tier's first
#: shipped optima (``benchmarks/crosscheck.py --tier extreme``, all 100) found this polish accepted
#: and below the multi-start's J* by more than 0.05 % on 14 terrains (6.8 % on
#: extreme-test-0057, 4.5 % on -0035), and accepted on two whose multi-start the judge refused
#: (0008, 0060). About 16 s of one core per terrain (collocation median 8.7 s, polish 7.5 s).
COLLOCATION_INTERVALS = 60
COLLOCATION_MAXITER = 1000
COLLOCATION_START = {"collocation": COLLOCATION_INTERVALS}
#: Finer throttle-node counts among :data:`ESCALATION_STARTS` (test-0024 needs 24).
RETRY_THROTTLE_NODES = (24, 32)
#: The starts of :func:`solve_optimum`'s multi-start, as :func:`optimal.solve` keywords. The
#: primary ones always run: ``auto`` (the piecewise-linear stage finds the switching structure)
#: and ``bang-bang`` straight from the initial path with one full-to-zero switch (about half the
#: cost of ``auto``: no structure stage). When one fails, or they disagree by more than
#: :data:`BASIN_RTOL` of J* (two basins, not a stall), :data:`ESCALATION_STARTS` run too: finer
#: piecewise-linear throttle grids (test-0024 once needed 24 nodes) and the smooth-alpha homotopy
#: (the optimum without the chattering brake, then the brake switched on from it).
PRIMARY_STARTS = ({}, {"throttle": "bang-bang"})
ESCALATION_STARTS = tuple({"throttle_nodes": n} for n in RETRY_THROTTLE_NODES) + ({"homotopy": "smooth"},)
#: Relative disagreement of the primary starts' J* that counts as two basins.
BASIN_RTOL = 1e-3
#: The cheap indicator of a local optimum: with time in J (phi > 0) the optimum arrives as fast
#: as the terminal set lets it, on the box's upper Mach edge (102 of the 103 optima shipped
#: before the multi-start arrived at Mach error +0.0100 .. +0.0101 of the 0.01 tolerance). An
#: arrival below MACH_EDGE_SHARE of the tolerance escalates: test-0080 arrived at +0.0051 with
#: J* = 30.3420 s; the escalation's starts arrive at +0.0100 with 30.3171 s (-0.082 %).
MACH_EDGE_SHARE = 0.98
#: The best start is then polished: SLSQP restarted (``bang-bang``, a fresh BFGS Hessian) from
#: it, again while a restart lowers J* by more than POLISH_RTOL (relative), at most
#: POLISH_ROUNDS times. The stagnation stop (:class:`optimal.problem._Stagnation`) can fire in a
#: flat valley of the switch point: test-0024, ``auto`` stops at J* = 33.8824 s, a restart from
#: there reaches 33.8783 s (-0.012 %) in 30 iterations, the next one moves it by 4e-8.
POLISH_RTOL = 1e-5
POLISH_ROUNDS = 3


def cost_model_of(phi=None, length_scale_ft=None, cost_model: CostModel | None = None) -> CostModel:
    """``cost_model`` (default ``CostModel()``, the environment's) with phi and ell where given.

    Raises
    ------
    ValueError
        ``cost_model`` is not a :class:`tfenv.cost.CostModel`, or phi or ell out of range.
    """
    if cost_model is not None and not isinstance(cost_model, CostModel):
        raise ValueError(f"cost_model must be a tfenv.cost.CostModel, got {type(cost_model).__name__}")
    changes = {name: value for name, value in (("phi", phi), ("length_scale_ft", length_scale_ft))
               if value is not None}
    return dataclasses.replace(cost_model or CostModel(), **changes)


def solve_options(scenario: Scenario) -> dict:
    """:data:`SOLVE_OPTIONS` for ``scenario``: with the finer node grid of
    :data:`BEYOND_BOUNDS_NODE_SUBDIVISIONS` on a terrain beyond the flyability bounds."""
    if terrain_difficulty(scenario.terrain).max_curvature_ratio > BEYOND_BOUNDS_RATIO:
        return {**SOLVE_OPTIONS, "node_subdivisions": BEYOND_BOUNDS_NODE_SUBDIVISIONS}
    return dict(SOLVE_OPTIONS)


def _solve_start(scenario: Scenario, start: dict, pricing: CostModel, initial=None) -> OptimalResult:
    """One start of the multi-start (see :data:`PRIMARY_STARTS`)."""
    kwargs = dict(phi=pricing.phi, length_scale_ft=pricing.length_scale_ft, cost_model=pricing,
                  **solve_options(scenario))
    options = dict(start)
    intervals = options.pop("collocation", None)
    if intervals is not None:
        from optimal.collocation import solve_collocation

        t = time.perf_counter()
        plan = solve_collocation(scenario, int(intervals), COLLOCATION_MAXITER, initial="reference",
                                 objective="tf", phi=pricing.phi,
                                 length_scale_ft=pricing.length_scale_ft, terminal="env",
                                 cost_model=pricing)
        elapsed = time.perf_counter() - t
        result = solve(scenario, "tf", initial=plan, **kwargs, **options)
        result.solve_time_s += elapsed
        return result
    if options.pop("homotopy", None) == "smooth":
        smooth = solve(scenario, "tf", chattering=False, verify=False, **kwargs)
        result = solve(scenario, "tf", initial=smooth, **kwargs, **options)
        result.solve_time_s += smooth.solve_time_s
        return result
    return solve(scenario, "tf", initial=initial, **kwargs, **options)


def _below_mach_edge(result, pricing: CostModel) -> bool:
    """The indicator of :data:`MACH_EDGE_SHARE`: an env-terminal arrival inside the box's Mach edge."""
    if result is None or pricing.phi <= 0.0 or getattr(result, "terminal", "exact") != "env":
        return False
    return float(result.terminal_mach_error) < MACH_EDGE_SHARE * pricing.terminal_tolerance_mach


def solve_optimum(scenario: Scenario, phi: float | None = None, length_scale_ft: float | None = None,
                  cost_model: CostModel | None = None) -> OptimalResult:
    """The TF optimum of ``scenario`` over the environment's terminal set, by multi-start.

    Runs :data:`PRIMARY_STARTS`; where one fails, they disagree by more than
    :data:`BASIN_RTOL` or the best arrives inside the Mach edge (:data:`MACH_EDGE_SHARE`),
    :data:`ESCALATION_STARTS` as well; beyond the flyability bounds also
    :data:`COLLOCATION_START`; then polishes the best successful
    start (:data:`POLISH_RTOL`). Returns the successful run with the lowest priced J*
    (``solve_time_s`` summed over every run; ``starts`` lists each run's options, success and
    priced J*), else the first failure. ``cost_model`` (default ``CostModel()``) prices the
    arrival; ``phi`` and ``length_scale_ft``, where given, replace its own.
    """
    pricing = cost_model_of(phi, length_scale_ft, cost_model)
    runs = []

    def run(start, initial=None):
        result = _solve_start(scenario, start, pricing, initial)
        runs.append((dict(start, **({"polish": True} if initial is not None else {})), result))
        return result

    def best():
        ok = [r for _, r in runs if r.success]
        return min(ok, key=priced_cost) if ok else None

    primary = [run(start) for start in PRIMARY_STARTS]
    costs = [priced_cost(r) for r in primary if r.success]
    if (len(costs) < len(primary) or max(costs) - min(costs) > BASIN_RTOL * abs(min(costs))
            or _below_mach_edge(best(), pricing)):
        for start in ESCALATION_STARTS:
            run(start)
    if "node_subdivisions" in solve_options(scenario):  # beyond the bounds: the collocation's basin
        run(COLLOCATION_START)

    for _ in range(POLISH_ROUNDS):
        current = best()
        if current is None:
            break
        polished = run({"throttle": "bang-bang"}, initial=current)
        if not (polished.success and priced_cost(polished)
                < priced_cost(current) - POLISH_RTOL * abs(priced_cost(current))):
            break
    chosen = best() or runs[0][1]
    chosen.solve_time_s = float(sum(r.solve_time_s for _, r in runs))
    chosen.starts = [{"options": s, "success": bool(r.success), "priced_cost": priced_cost(r)}
                     for s, r in runs]
    return chosen


def solve_smooth_optimum(scenario: Scenario, phi: float | None = None,
                         length_scale_ft: float | None = None,
                         cost_model: CostModel | None = None) -> OptimalResult:
    """The smooth TF optimum of ``scenario`` over the environment's terminal set.

    ``chattering=False``: no chattering speed brake, the optimum a deterministic policy of the
    observation can imitate (the imitation learners' expert, ``tfbench evaluate``'s
    ``optimal-smooth``). One solve; where it fails, retried on the finer throttle grids of
    :data:`RETRY_THROTTLE_NODES`. Returns the first success, else the first failure.
    ``cost_model`` prices the arrival (default ``CostModel()``, the environment's).
    """
    pricing = cost_model_of(phi, length_scale_ft, cost_model)
    kwargs = dict(objective="tf", phi=pricing.phi, length_scale_ft=pricing.length_scale_ft,
                  cost_model=pricing, chattering=False, **solve_options(scenario))
    first = solve(scenario, **kwargs)
    for nodes in () if first.success else RETRY_THROTTLE_NODES:
        retry = solve(scenario, throttle_nodes=nodes, **kwargs)
        if retry.success:
            return retry
    return first


def terminal_penalty(result: OptimalResult) -> float:
    """The environment's terminal penalty of the optimum's arrival [s] (0 for exact terminals)."""
    try:
        return float(result.terminal_penalty)
    except AttributeError:  # a result without terminal="env": the terminal state is exact
        return 0.0


def priced_cost(result: OptimalResult) -> float:
    """J* as the environment prices it: J + the terminal penalty [s] (what every score divides)."""
    try:
        return float(result.priced_cost)
    except AttributeError:  # a result without terminal="env"
        return float(result.cost) + terminal_penalty(result)
