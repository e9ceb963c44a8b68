"""The baselines' door to the one store of optima, :mod:`optimal.store`, for an environment.

:func:`optimum` (and :func:`optimal_solution`, its result alone) asks the store for the optimum
of an environment's scenario under its cost model: the evaluation's J*, the learning curves',
the smooth optimum of ``optimal-smooth``, the demonstrations' and DAgger's expert
(:func:`baselines.training.demos.terrain_solution`). The store finds it in memory, among the shipped
optima, in ``cache_dir`` (``<label>.<kind>.<key>.npz/.json``), or solves it; this module turns a
failed solve or a broken install into a :class:`baselines.common.errors.UserError`.
"""

from __future__ import annotations

from baselines.common.errors import UserError

__all__ = ["optimum", "optimal_solution", "solution_key"]


def _store():
    try:
        from optimal import store
    except Exception as exc:  # a broken install: say so instead of a traceback per policy
        raise UserError(f"package 'optimal' cannot be imported ({type(exc).__name__}: {exc})") from None
    return store


def _kind(chattering: bool) -> str:
    return "optimal" if chattering else "smooth"


def solution_key(env, chattering: bool = True) -> str:
    """The store's key of ``env``'s optimum (:func:`optimal.cases.solution_key`)."""
    from optimal.cases import solution_key as key

    base = env.unwrapped
    return key(base.scenario, base.cost_model, _kind(chattering))


def optimum(env, cache_dir=None, chattering: bool = True, flown: bool = False, cost_model=None):
    """``(result, source)``: the optimum of ``env``'s scenario and cost model, from the store.

    ``source`` is ``shipped``, ``cached`` or ``solved`` (:data:`optimal.store.SOURCES`);
    ``chattering=False`` is the smooth optimum (no chattering speed brake). ``flown=True``: the
    optimum of the scenario as flown since the last reset (``env.unwrapped.flown_scenario``:
    the realized gust field and aircraft), the hindsight optimum of a disturbed flight
    (docs/disturbances.md), cached in ``cache_dir`` under the realized scenario's key.
    ``cost_model``: price the arrival with this :class:`tfenv.cost.CostModel` instead of the
    env's (an expert aiming inside the box; the store keys it apart).

    Raises
    ------
    UserError
        ``optimal`` is unavailable or the solve failed.
    """
    base = env.unwrapped
    scenario = base.flown_scenario if flown else base.scenario
    pricing = base.cost_model if cost_model is None else cost_model
    result, source = _store().solution(scenario, pricing, _kind(chattering), cache_dir)
    if not getattr(result, "success", True):
        from optimal.cases import case_label

        raise UserError(f"the optimizer failed on {case_label(scenario)}"
                        f"{' (as flown, disturbed)' if flown else ''}: "
                        f"{getattr(result, 'message', 'no message')}")
    return result, source


def optimal_solution(env, cache_dir=None, chattering: bool = True, cost_model=None):
    """The optimum of ``env`` (:func:`optimum` without its source)."""
    return optimum(env, cache_dir, chattering, cost_model=cost_model)[0]
