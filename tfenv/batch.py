"""The batch kernel of :class:`tfenv.vector.TerrainFollowVectorEnv`: every aircraft of the
batch stepped (or reset) by the single environment's own compiled step, in one call.

:func:`run_batch` runs it on Numba's threads (:data:`batch_step_parallel`) or as one loop
(:data:`batch_step`); the rows are computed each on its own, so both give the same numbers on
any number of threads.
"""

from __future__ import annotations

import threading

from numba import prange

from tfenv import stepper
from tfenv._jit import njit
from tfenv.dynamics import EVENT_NONE

__all__ = ["batch_step", "batch_step_parallel", "run_batch", "RESET", "MODE_STEP", "MODE_RESET",
           "MODE_SKIP", "PARALLEL_MIN_ENVS"]

#: Event code that :func:`batch_step` writes for a sub-environment it reset instead of stepping.
RESET = -2
#: What :func:`batch_step` does with a row.
MODE_STEP = 0
MODE_RESET = 1
MODE_SKIP = 2


def _batch_step(ac, cp, knots, coeffs, n_knots, clearance, ep, s, previous_action, actions, low,
                high, obs, out, mode, x0, y0, v0, gamma0, ground0, events, table, elapsed, limits,
                terminated, truncated):
    """Step (or reset) every aircraft of the batch, write its info and its episode's flags.

    Row i flies with the terrain ``(knots[i, :n_knots[i]], coeffs[i, :n_knots[i] - 1],
    clearance[i])``, the episode vector ``ep[i]``, the state ``s[i]`` and the previous action
    ``previous_action[i]``, by ``mode[i]``: ``MODE_STEP``, :func:`tfenv.stepper.env_step` flies
    ``actions[i]`` and ``events[i]`` is its event code; ``MODE_RESET``, the row is reset to
    (x0[i], y0[i], v0[i], gamma0[i]) as :meth:`TerrainFollowEnv.reset` does it and
    ``events[i] = RESET``; ``MODE_SKIP``, the row is left alone (and so is column i of
    ``table``). Column i of ``table`` (N_INFO, N) receives the row's info
    (:func:`tfenv.stepper.write_info`). The episode's bookkeeping, as the vector env's
    ``step`` and ``reset`` define it: a reset row gets ``elapsed[i] = 0`` and both flags False;
    a stepped row ``elapsed[i] += 1``, ``terminated[i] = events[i] > EVENT_NONE`` and
    ``truncated[i] = elapsed[i] >= limits[i]`` (both may hold). Every row is computed on its
    own, so the results are the same on any number of threads.
    """
    n = s.shape[0]
    for i in prange(n):
        if mode[i] == MODE_SKIP:
            continue
        m = n_knots[i]
        ta = (knots[i, :m], coeffs[i, :m - 1], clearance[i])
        if mode[i] == MODE_RESET:
            stepper.reset_episode(ac, ta, ep[i], s[i], previous_action[i], low, high, obs[i],
                                  out[i], x0[i], y0[i], v0[i], gamma0[i], ground0[i])
            events[i] = RESET
            elapsed[i] = 0
            terminated[i] = False
            truncated[i] = False
        else:
            event = stepper.env_step(ac, ta, cp, ep[i], s[i], previous_action[i], actions[i],
                                     low, high, obs[i], out[i])
            events[i] = event
            count = elapsed[i] + 1
            elapsed[i] = count
            terminated[i] = event > EVENT_NONE
            truncated[i] = count >= limits[i]
        stepper.write_info(ac, clearance[i], cp, s[i], out[i], table, i)


#: The batch kernel, a plain loop over the rows.
batch_step = njit(nrt=False)(_batch_step)
#: The same source compiled with ``parallel=True``: ``prange`` spreads the rows over Numba's
#: threads (the default from :data:`PARALLEL_MIN_ENVS` rows on when Numba runs on TBB;
#: docs/performance.md).
batch_step_parallel = njit(parallel=True, nrt=False)(_batch_step)
#: The fewest rows for which ``parallel="auto"`` steps on Numba's threads: below, waking the
#: threads costs more than they save.
PARALLEL_MIN_ENVS = 256
#: Held by the vector env that runs :data:`batch_step_parallel`: Numba's workqueue threading
#: layer aborts the process on two parallel launches at once, so a vector env stepped from a
#: second Python thread meanwhile runs the serial kernel (the same numbers). (TBB would take
#: both; the lock keeps one rule for every layer.)
_PARALLEL_LAUNCH = threading.Lock()



def run_batch(parallel: bool, *args) -> None:
    """:data:`batch_step_parallel` (``parallel``) or :data:`batch_step` of ``args``; the serial
    loop while another Python thread's parallel launch is under way."""
    if parallel and _PARALLEL_LAUNCH.acquire(blocking=False):
        try:
            batch_step_parallel(*args)
        finally:
            _PARALLEL_LAUNCH.release()
    else:
        batch_step(*args)
