"""Just-in-time compilation of the physics kernels.

The kernels of :mod:`tfenv.aircraft`, :mod:`tfenv.terrain`, :mod:`tfenv.dynamics` and
:mod:`tfenv.cost` are plain Python on floats and small numpy arrays, written so that Numba can
compile them. Compiled, one environment step costs a few microseconds instead of a hundred; the
same source serves the single environment, the batched vector environment and the optimizer.

Set ``NUMBA_DISABLE_JIT=1`` to run the very same source as plain Python (slow, but steppable in
a debugger).
"""

from __future__ import annotations

from numba import njit as _numba_njit

__all__ = ["njit"]


def njit(*args, **kwargs):
    """``numba.njit`` with the project's defaults (cached to disk, fastmath off, no GIL needed).

    ``fastmath`` stays off so that results are bit-for-bit reproducible and IEEE-conformant.
    ``error_model="numpy"``: a division by zero gives inf or nan as in numpy instead of raising,
    which spares a branch per division on the hot path; the kernels never divide by zero on
    admissible states (speeds are > 0: the flight ends at the stall limit).
    """
    kwargs.setdefault("cache", True)
    kwargs.setdefault("nogil", True)
    kwargs.setdefault("error_model", "numpy")
    if args and callable(args[0]) and len(args) == 1:
        return _numba_njit(**kwargs)(args[0])
    return _numba_njit(*args, **kwargs)
