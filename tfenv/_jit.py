"""Just-in-time compilation of the physics kernels.

The kernels of :mod:`tfenv.aircraft`, :mod:`tfenv.terrain`, :mod:`tfenv.dynamics`,
:mod:`tfenv.cost`, :mod:`tfenv.observation`, :mod:`tfenv.stepper`, :mod:`tfenv.vector` (and
those of any package that compiles with :func:`njit`, such as the optimizer) are plain Python on
floats and small numpy arrays, written so that Numba can compile them. Compiled, one
environment step costs a few microseconds instead of a few hundred; the same source serves the
single environment, the batched vector environment and the optimizer.

Set ``NUMBA_DISABLE_JIT=1`` to run the very same source as plain Python (slow, but steppable in
a debugger).

Numba's on-disk cache keys a compiled function on its own file only: a kernel that calls a
kernel of another module keeps the stale machine code when only the callee's file changes.
:func:`_drop_stale_cache` therefore fingerprints the source of every module of a package that
holds kernels (with tfenv's own, which every kernel may call) and clears the cached machine code
of the package when any one changed. tfenv checks itself on import; a package downstream (the
optimizer's) is checked when :func:`njit` first decorates one of its functions, so tfenv need
not know it.

Numba's parallel kernels (``parallel=True``: the opt-in threaded vector step, the optimizer's
batched alpha solve) run on a threading layer other than OpenMP unless the user names one
(``NUMBA_THREADING_LAYER``): on Numba's default, OpenMP, each parallel launch sets the
process's OpenMP thread count to Numba's, and PyTorch reads its own thread count from that same
setting, so a training run at ``torch.set_num_threads(1)`` went on with two OpenMP threads after
its first optimizer solve. On two busy cores those threads spin-wait on each other: a PPO
actor's gradient step took 31-33 ms instead of ~5 ms (benchmarks/torch_threads.py, two copies
at once), and the quick benchmark's DAgger runs,
which solve their experts' optima before fitting, took 821-831 s instead of ~95 s
(tests/test_jit.py::test_parallel_kernels_leave_torch_threads_alone).
"""

from __future__ import annotations

import hashlib
import os
import types
from pathlib import Path

import numpy as np
from numba import njit as _numba_njit

__all__ = ["njit", "entry_point"]

_TFENV = Path(__file__).resolve().parent

#: Numba's threading layers in order of preference when the user sets none: OpenMP last (see the
#: module docstring), and Numba's own "workqueue" before "tbb": TBB's workers answer a launch
#: without workqueue's ~60 us wake-up, which gives the batched env on two threads 1.8x its
#: serial loop, but they spin between launches, so that two processes each launching parallel
#: kernels on two cores (``tfbench run --jobs 2``, two trainings side by side) slowed an
#: optimizer solve from ~3 s to ~13 s (docs/performance.md, "Threads"). TBB is therefore opt-in:
#: ``NUMBA_THREADING_LAYER=tbb`` (the ``tbb`` extra brings the library; :func:`_load_pip_tbb`).
THREADING_LAYER_PRIORITY = ["workqueue", "tbb", "omp"]
#: The values of ``NUMBA_THREADING_LAYER`` that select TBB.
_TBB_CHOICES = ("tbb", "safe")


def _tbb_requested() -> bool:
    """Whether the user asked Numba for TBB (``NUMBA_THREADING_LAYER``)."""
    return os.environ.get("NUMBA_THREADING_LAYER", "default") in _TBB_CHOICES


def _threading_layer_off_openmp() -> None:
    import numba

    if "NUMBA_THREADING_LAYER" not in os.environ and numba.config.THREADING_LAYER == "default":
        numba.config.THREADING_LAYER_PRIORITY = list(THREADING_LAYER_PRIORITY)


#: The TBB runtime as the ``tbb`` wheel installs it: into the environment's ``lib/`` (pip's data
#: directory), which is not on the dynamic loader's path of a virtual environment.
_TBB_LIBRARY = "libtbb.so.12"


def _tbb_library_candidates() -> list[Path]:
    import site
    import sys

    prefixes = [sys.prefix, sys.base_prefix, getattr(site, "USER_BASE", None) or ""]
    return [Path(prefix) / "lib" / _TBB_LIBRARY for prefix in dict.fromkeys(prefixes) if prefix]


def _load_pip_tbb() -> str | None:
    """Make a pip-installed TBB loadable by Numba's TBB threading layer; the path, or None.

    Numba's ``tbbpool`` extension links ``libtbb.so.12`` by name, and a virtual environment's
    ``lib/`` (where ``pip install tbb`` puts it) is not searched, so Numba silently falls back to
    its ``workqueue`` layer (numba/numba#7148, #9740). Loading the library first, globally, lets
    ``tbbpool`` find it. Only on Linux and only when the user asks for TBB
    (``NUMBA_THREADING_LAYER=tbb`` or ``safe``); a missing or unloadable library changes nothing
    (Numba then says that no TBB layer can be loaded).
    """
    import sys

    if not (sys.platform.startswith("linux") and _tbb_requested()):
        return None
    import ctypes

    for path in _tbb_library_candidates():
        if path.is_file():
            try:
                ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
            except OSError:
                return None
            return str(path)
    return None


_threading_layer_off_openmp()
#: The TBB runtime loaded for Numba's threading layer (None: not asked for, or not installed).
TBB_LIBRARY = _load_pip_tbb()


def tbb_threads() -> bool:
    """Whether Numba's parallel kernels run on TBB here: the user asked for it
    (``NUMBA_THREADING_LAYER=tbb``) and the library loads. The batched env threads its step by
    default only then (``parallel="auto"``): on workqueue a threaded step measured no faster
    than the serial loop on the 2-core machine (docs/performance.md)."""
    if not _tbb_requested():
        return False
    if TBB_LIBRARY is not None:
        return True
    try:  # a TBB on the loader's path (a system or conda install)
        import numba.np.ufunc.tbbpool  # noqa: F401
    except ImportError:
        return False
    return True
_STAMP = "numba_sources.sha256"
_checked: set[Path] = set()


def _fingerprint(directories) -> str:
    digest = hashlib.sha256()
    for directory in directories:
        for path in sorted(directory.glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _drop_stale_cache(package: Path = _TFENV, tfenv: Path = _TFENV) -> None:
    """Delete the cached kernels (``*.nbi``, ``*.nbc``) of ``package`` if one of its source
    files or one of tfenv's changed since the stamp in its ``__pycache__`` was written."""
    package = Path(package)
    tfenv = Path(tfenv)
    sources = [tfenv] if package == tfenv else [tfenv, package]
    fingerprint = _fingerprint(sources)
    stamp = package / "__pycache__" / _STAMP
    try:
        if stamp.read_text() == fingerprint:
            return
    except OSError:
        pass
    try:
        for cached in (package / "__pycache__").glob("*.nb[ic]"):
            try:
                cached.unlink()
            except FileNotFoundError:  # another process got there first
                pass
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(fingerprint)
        os.replace(tmp, stamp)
    except OSError:  # a read-only installation: numba then caches elsewhere or not at all
        pass


def _check_package_of(function) -> None:
    """:func:`_drop_stale_cache` for the package of ``function``, once per process."""
    package = Path(function.__code__.co_filename).resolve().parent
    if package not in _checked:
        _checked.add(package)
        _drop_stale_cache(package)


_checked.add(_TFENV)
_drop_stale_cache()


def njit(*args, nrt: bool = True, **kwargs):
    """``numba.njit`` with the project's defaults (cached to disk, fastmath off, no GIL needed).

    ``fastmath`` stays off so that results are bit-for-bit reproducible and IEEE-conformant.
    ``error_model="numpy"``: a division by zero gives inf or nan as in numpy instead of raising,
    which spares a branch per division on the hot path; the kernels never divide by zero on
    admissible states (speeds are > 0: the flight ends at the stall limit).

    ``nrt=False`` compiles without Numba's reference-counted runtime (Numba's ``_nrt`` flag).
    The environment's kernels (:mod:`tfenv.aircraft`, :mod:`tfenv.terrain`,
    :mod:`tfenv.dynamics`, :mod:`tfenv.observation`, :mod:`tfenv.stepper`, :mod:`tfenv.vector`)
    use it: they only read and write arrays that their caller owns and never allocate one, so
    reference counts buy nothing there, and with them every call of a kernel that takes arrays
    (an ``ac`` tuple alone is six) did an atomic increment and decrement per array: a third of
    the step's ``perf`` samples; without them the step ran 1.7-1.9x faster
    (docs/performance.md). A kernel that allocates or returns a new array needs the runtime
    (Numba refuses to compile it with ``nrt=False``).
    """
    kwargs.setdefault("cache", True)
    kwargs.setdefault("nogil", True)
    kwargs.setdefault("error_model", "numpy")
    kwargs.setdefault("_nrt", bool(nrt))
    if args and callable(args[0]) and len(args) == 1:
        _check_package_of(args[0])
        return _numba_njit(**kwargs)(_cache_variant(args[0], kwargs))
    decorate = _numba_njit(*args, **kwargs)

    def checked(function):
        _check_package_of(function)
        return decorate(_cache_variant(function, kwargs))

    return checked


def _cache_variant(function, options: dict):
    """``function`` itself, or for ``parallel=True`` a copy named ``<qualname>__parallel``.

    Numba's disk cache finds a compiled function by its module, qualified name and first line,
    and its index by the signature and the bytecode, not by the compile options: the serial and
    the parallel compilation of one source (:data:`tfenv.batch.batch_step` and
    :data:`tfenv.batch.batch_step_parallel`) shared one cache entry, and whichever was compiled
    first was loaded for both, so the "parallel" batched step ran the serial loop on one
    thread (tests/test_jit.py::test_the_parallel_and_serial_kernels_of_one_source_are_cached_apart).
    The copy has the same code, globals and defaults, so it computes the same numbers.
    """
    if not options.get("parallel"):
        return function
    copy = types.FunctionType(function.__code__, function.__globals__, function.__name__,
                              function.__defaults__, function.__closure__)
    copy.__qualname__ = f"{function.__qualname__}__parallel"
    copy.__module__ = function.__module__
    copy.__doc__ = function.__doc__
    copy.__kwdefaults__ = function.__kwdefaults__
    return copy


_ENTRIES: dict = {}


def _layout(value):
    """What Numba's type of ``value`` depends on: an array's dtype, dimension, layout flags and
    writeability; a tuple's items'; a scalar's Python type (floats here; an int is int64)."""
    if isinstance(value, np.ndarray):
        flags = value.flags
        return (value.dtype.str, value.ndim, flags.c_contiguous, flags.f_contiguous,
                flags.writeable, flags.aligned)
    if type(value) is tuple:
        return tuple(_layout(item) for item in value)
    return type(value)


def entry_point(kernel, args: tuple):
    """The compiled machine code of ``kernel`` for the types of ``args``, callable without
    Numba's dispatch.

    A call of a Numba function first works out the Numba type of every argument to pick the
    compiled version: about 0.2 us per array and several us for a NamedTuple of arrays, most of
    a single environment's step (docs/performance.md). The entry point returned here skips
    that: it is ``kernel.compile(signature)`` (Numba's own method; loaded from the disk cache
    when there) for the signature of ``args``, kept per layout of the arguments, so that
    asking again for arguments of the same layout costs microseconds.

    Parameters
    ----------
    kernel : numba dispatcher
        A function decorated with :func:`njit` (with ``NUMBA_DISABLE_JIT=1`` the plain Python
        function, returned as it is).
    args : tuple
        Example arguments: the very arrays (or arrays of the same dtype, dimension, layout and
        writeability) and scalar kinds of every later call.

    Returns
    -------
    callable
        The entry point. Its callers must pass arguments of exactly these types: it converts
        them without checking (an array of another dtype or dimension would be misread), so it
        is for buffers that the caller owns, not for user input.
    """
    if not hasattr(kernel, "compile"):  # NUMBA_DISABLE_JIT: the Python function itself
        return kernel
    key = (kernel, _layout(args))
    entry = _ENTRIES.get(key)
    if entry is None:
        from numba import typeof

        entry = _ENTRIES[key] = kernel.compile(tuple(typeof(arg) for arg in args))
    return entry
