"""optimal: the exact reference optimum of the terrain-following problem (SPEC section 7).

Inverse dynamics along downrange (the altitude profile is the unknown, alpha follows from
Eq. (37)) and SQP over the spline nodes and the throttle schedule, on the very model and cost of
:mod:`tfenv`. ``solve(scenario, objective)`` returns an :class:`OptimalResult`;
:class:`OptimalPolicy` flies a solution in ``TerrainFollow-v0``.
"""

from __future__ import annotations

from optimal.result import OptimalResult, load_result
from optimal.solver import OBJECTIVES, THROTTLE_MODES, Tolerances, solve

__all__ = ["solve", "OptimalResult", "load_result", "OptimalPolicy", "OBJECTIVES",
           "THROTTLE_MODES", "Tolerances"]


def __getattr__(name):
    if name == "OptimalPolicy":
        from optimal.policy import OptimalPolicy

        return OptimalPolicy
    raise AttributeError(name)
