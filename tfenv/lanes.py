"""``asinh`` of sixteen values at once, for the observation's signed logarithmic scale.

The observation (:mod:`tfenv.observation`) takes ``asinh`` of 14 values a step (6 fixed
features and 8 preview points by default). The C library's ``asinh`` is a call per value that
the compiler cannot vectorize: 16-17 ns each on the development machine, about a third of the
compiled step. :func:`asinh` here is written in plain arithmetic (no calls, no branches: the
special cases are selects), so that LLVM turns the loop of :func:`asinh_lanes` over a stack
buffer of :data:`LANES` values into vector instructions: 2.7-3 ns a value on the same machine
(the observation went from ~360 to ~180 ns per aircraft-step: docs/performance.md, "The
compiled step, per aircraft").

Accuracy: within 1 ulp of the C library's ``asinh`` in double precision (it is fdlibm's
``log1p`` on glibc's argument reduction, see :func:`asinh`); 96 % of the values are equal bit for
bit and the observation rounds them to float32, where 1 value in about 4 million differs by one
float32 ulp (``tests/test_lanes.py`` counts both). Special values as ``math.asinh``: +-0 keep
their sign, +-inf give +-inf, nan gives nan.

With ``NUMBA_DISABLE_JIT=1`` the same source runs as Python: the bit casts go through numpy and
the stack buffer is a numpy array, with the same numbers.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from tfenv._jit import njit

__all__ = ["LANES", "asinh", "asinh_lanes", "lane_buffer"]

#: Values per :func:`asinh_lanes` call: the observation's 14 of the default settings in one
#: pass (two AVX-512 registers of doubles, four of AVX2).
LANES = 16

# fdlibm's log (e_log.c, Sun Microsystems 1993, the code glibc and musl derive from): ln 2 split
# in a high part with 32 trailing zero bits and the rest, and the minimax coefficients of
# R(z) ~ log((1 + s) / (1 - s)) - 2 s on |s| < 0.1716 (error < 2**-58.45).
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_LN2 = 0.6931471805599453
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01
#: Above this |x|, x * x would overflow: asinh(x) = log(x) + ln 2 to double precision there.
_BIG = 1e150

if numba.config.DISABLE_JIT:  # the same operations in Python

    def _bits(x):
        return int(np.float64(x).view(np.int64))

    def _double(bits):
        return float(np.int64(bits).view(np.float64))

    def lane_buffer():
        """A scratch array of :data:`LANES` float64 (compiled: on the stack)."""
        return np.zeros(LANES)

else:
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic
    from numba.np.arrayobj import populate_array

    @intrinsic
    def _bits_of(typingctx, x):
        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], ir.IntType(64))

        return types.int64(types.float64), codegen

    @intrinsic
    def _double_of(typingctx, bits):
        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], ir.DoubleType())

        return types.float64(types.int64), codegen

    @intrinsic
    def lane_buffer(typingctx):
        """A scratch array of :data:`LANES` float64 on the caller's stack (no allocation, no
        reference count: usable in the ``nrt=False`` kernels)."""
        array_type = types.Array(types.float64, 1, "C")

        def codegen(context, builder, signature, args):
            data = cgutils.alloca_once(builder, ir.DoubleType(), size=LANES)
            array = context.make_array(array_type)(context, builder)
            itemsize = context.get_constant(types.intp, 8)
            populate_array(array, data=data,
                           shape=cgutils.pack_array(builder, [context.get_constant(types.intp, LANES)]),
                           strides=cgutils.pack_array(builder, [itemsize]), itemsize=itemsize,
                           meminfo=None)
            return array._getvalue()

        return array_type(), codegen

    @njit(nrt=False, inline="always")
    def _bits(x):
        return _bits_of(x)

    @njit(nrt=False, inline="always")
    def _double(bits):
        return _double_of(bits)


@njit(nrt=False, inline="always")
def _log1p(u):
    """log(1 + u) for 0 <= u < inf: fdlibm's log of w = 1 + u, plus the rounding error of w."""
    w = 1.0 + u
    c = (u - (w - 1.0)) / w  # log(1 + u) = log(w) + c to first order
    bits = _bits(w)
    high = (bits >> 32) + (0x3FF00000 - 0x3FE6A09E)  # w = 2**k (1 + f), sqrt(2)/2 <= 1 + f < sqrt(2)
    k = (high >> 20) - 0x3FF
    high = (high & 0x000FFFFF) + 0x3FE6A09E
    f = _double((high << 32) | (bits & 0xFFFFFFFF)) - 1.0
    hfsq = 0.5 * f * f
    s = f / (2.0 + f)
    z = s * s
    z2 = z * z
    r = z * (_LG1 + z2 * (_LG3 + z2 * (_LG5 + z2 * _LG7))) + z2 * (_LG2 + z2 * (_LG4 + z2 * _LG6))
    dk = float(k)
    return dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + (dk * _LN2_LO + c))) - f)


@njit(nrt=False, inline="always")
def asinh(x):
    """asinh(x) in plain arithmetic, vectorizable: log1p(|x| + x**2 / (1 + sqrt(1 + x**2)))
    with the sign of x (glibc's reduction), log(|x|) + ln 2 beyond 1e150, x itself for +-inf
    and nan."""
    a = abs(x)
    finite = a < math.inf
    small = a < _BIG
    b = a if small else 1.0
    u = b + b * b / (1.0 + math.sqrt(1.0 + b * b))
    u = u if small else a - 1.0
    u = u if finite else 1.0
    r = _log1p(u)
    r = r if small else r + _LN2
    r = r if finite else a
    return math.copysign(r, x)


@njit(nrt=False, inline="always")
def asinh_lanes(buffer):
    """``buffer[j] = asinh(buffer[j])`` for the :data:`LANES` values of ``buffer`` (a
    :func:`lane_buffer`): one pass of vector instructions."""
    for j in range(LANES):
        buffer[j] = asinh(buffer[j])
