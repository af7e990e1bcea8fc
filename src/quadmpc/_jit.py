"""Optional numba compilation of the hot kernels.

``jit`` compiles with numba (results cached on disk, so only the very first
run pays the compile time) when numba is installed and ``QUADMPC_JIT`` is not
``0``; otherwise it leaves the function as plain Python. Either way the same
source runs, and ``tests/test_kernels.py`` checks compiled against plain.
"""

from __future__ import annotations

import os

import numpy as np

try:
    if os.environ.get("QUADMPC_JIT", "1") == "0":
        raise ImportError("disabled by QUADMPC_JIT=0")
    import numba

    ENABLED = True
except ImportError:
    numba = None
    ENABLED = False


def jit(func=None, *, inline: bool = False):
    """Compile ``func`` in nopython mode with an on-disk cache, or return it unchanged.

    ``inline=True`` inlines a small helper into its compiled callers (numba IR level):
    array arguments then cost nothing to pass, which matters in the per-stage helpers
    of the plant kernels.
    """
    if func is None:
        return lambda f: jit(f, inline=inline)
    if not ENABLED:
        func.py_func = func
        return func
    return numba.njit(cache=True, nogil=True, inline="always" if inline else "never")(func)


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
