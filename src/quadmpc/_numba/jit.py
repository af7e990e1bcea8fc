"""Optional numba compilation of the hot kernels.

``jit`` compiles with numba (results cached on disk, so only the very first
run pays the compile time) when numba is installed and ``QUADMPC_JIT`` is not
``0``; otherwise it leaves the function as plain Python. Either way the same
source runs, and ``tests/controllers/test_kernels.py`` checks compiled against plain.
"""

from __future__ import annotations

import ctypes
import os
import time
import types as _types

import numpy as np

try:
    if os.environ.get("QUADMPC_JIT", "1") == "0":
        raise ImportError("disabled by QUADMPC_JIT=0")
    import numba

    ENABLED = True
    from .cache import drop_stale

    drop_stale()  # before any kernel loads: caches left by other sources of this package
except ImportError:
    numba = None
    ENABLED = False


def jit(func=None, *, inline: bool = False):
    """Compile ``func`` in nopython mode with an on-disk cache, or return it unchanged.

    ``inline=True`` inlines a function into its compiled callers (numba IR level): array
    arguments then cost nothing to pass, which matters in the per-stage helpers of the
    plant kernels; and the stages of a compiled flight (the cascade sample, the MPC step,
    the plant side) compile as one unit instead of libraries linked and optimised again at
    every level: the flight ran 10 % faster (7.2 -> 6.5 ms) and its first compile took 1-3 s
    less (docs/performance.md). Called from Python, such a function is compiled on its own.
    """
    if func is None:
        return lambda f: jit(f, inline=inline)
    if not ENABLED:
        func.py_func = func
        return func
    return numba.njit(cache=True, nogil=True, inline="always" if inline else "never")(func)


def plain(func):
    """The plain-Python function behind a :func:`jit` kernel, its jitted callees plain too.

    A symbolic backend (casadi's SX/MX scalars) can then evaluate the very source the
    compiled kernels run: :func:`quadmpc.model.dynamics.model_derivative` builds the nonlinear
    MPC's model this way, so the plant's equations are written once.
    """
    f = getattr(func, "py_func", func)
    scope = dict(f.__globals__)
    for name in f.__code__.co_names:
        callee = scope.get(name)
        if callee is not func and hasattr(callee, "py_func"):
            scope[name] = plain(callee)
    return _types.FunctionType(f.__code__, scope, f.__name__, f.__defaults__, f.__closure__)


@jit
def matmul(a, b):
    """a @ b for small dense blocks; plain loops compile several times faster than
    numba's BLAS-backed ``@`` and run faster at these sizes (3x3 to 12x12)."""
    n, k, m = a.shape[0], a.shape[1], b.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(k):
            aij = a[i, j]
            if aij != 0.0:
                for c in range(m):
                    out[i, c] += aij * b[j, c]
    return out


HAS_CLOCK = (ENABLED and os.name == "posix" and hasattr(time, "CLOCK_MONOTONIC")
             and ctypes.sizeof(ctypes.c_long) == 8)
"""Whether :func:`clock_us` works here: compiled, on 64-bit POSIX (libc's ``clock_gettime``,
the clock behind ``time.perf_counter``, whose ``timespec`` is two int64 there). Compiled
flights need it for their timings."""

if not HAS_CLOCK:
    def clock_us(buffer):
        """The monotonic clock (us); plain Python here (no compiled flights)."""
        return time.perf_counter() * 1e6
else:
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    # bound by symbol name, not by address, so the compiled callers stay cacheable
    _clock_gettime = types.ExternalFunction("clock_gettime",
                                            types.int32(types.int32, types.voidptr))
    _CLOCK_ID = time.CLOCK_MONOTONIC

    @intrinsic
    def _data_pointer(typingctx, array):
        def codegen(context, builder, signature, args):
            data = context.make_array(array)(context, builder, args[0]).data
            return builder.bitcast(data, cgutils.voidptr_t)
        return types.voidptr(array), codegen

    @jit(inline=True)
    def clock_us(buffer):
        """The monotonic clock (us), from compiled code; ``buffer`` is an int64 (2,) work
        array (C's ``timespec``). About 18 ns a call (measured in a compiled loop)."""
        _clock_gettime(_CLOCK_ID, _data_pointer(buffer))
        return buffer[0] * 1e6 + buffer[1] * 1e-3
