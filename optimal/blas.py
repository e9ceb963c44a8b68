"""One BLAS thread while a solver runs (a measured 3-6x speedup on a busy machine).

SciPy's SLSQP solves its QP subproblem with BLAS/LAPACK on matrices of a few hundred rows at
most. OpenBLAS threads them anyway, and on a machine whose cores are busy with other jobs the
threads spin-wait on each other: measured on the 2-core development machine at load average
~10 (`python /tmp/sqpt.py`-style timing of ``optimal.optima.solve_optimum``), test-0002 solved in
38.6 s with OpenBLAS's default threads and 6.2 s with one; one trapezoidal collocation
iteration (20 intervals) took 1.2 s against 0.0055 s. :func:`single_blas_thread` sets every
loaded OpenBLAS to one thread for the duration of a ``with`` block and restores the previous
counts after it (the count is process-wide; the solver is not thread-safe anyway).

Linux only (it finds the loaded OpenBLAS libraries in ``/proc/self/maps``); elsewhere, or where
no OpenBLAS is loaded, it does nothing. ``OPENBLAS_NUM_THREADS=1`` in the environment before
NumPy is imported has the same effect.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools

_GET = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
        "openblas_get_num_threads64_", "openblas_get_num_threads")
_SET = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
        "openblas_set_num_threads64_", "openblas_set_num_threads")


def _first(lib, names):
    for name in names:
        fn = getattr(lib, name, None)
        if fn is not None:
            return fn
    return None


@functools.lru_cache(maxsize=1)
def _controls() -> tuple:
    """((get, set), ...) of every OpenBLAS loaded in this process (cached after the first call)."""
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            names = (line.split()[-1] for line in fh if line.strip())
            paths = sorted({p for p in names if "openblas" in p.lower() and ".so" in p})
    except OSError:
        return ()
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        get, set_ = _first(lib, _GET), _first(lib, _SET)
        if get is not None and set_ is not None:
            get.restype = ctypes.c_int
            set_.argtypes = [ctypes.c_int]
            out.append((get, set_))
    return tuple(out)


def blas_threads() -> list[int]:
    """The thread count of each loaded OpenBLAS (empty where none is found)."""
    return [int(get()) for get, _ in _controls()]


@contextlib.contextmanager
def single_blas_thread():
    """Run the block with every loaded OpenBLAS on one thread; restore the counts after it."""
    import numpy  # noqa: F401  (load NumPy's and SciPy's BLAS before looking for them)
    import scipy.linalg  # noqa: F401

    controls = _controls()
    before = [int(get()) for get, _ in controls]
    for _, set_ in controls:
        set_(1)
    try:
        yield
    finally:
        for (_, set_), n in zip(controls, before):
            set_(n)
