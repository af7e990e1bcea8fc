"""Compile the built-in flights ahead of the first run, into numba's on-disk cache.

``pip install .`` runs this on the freshly built package (``setup.py``'s ``build_py``), so
the machine code ships inside the wheel, next to the sources, in ``__pycache__``: the first
``quadmpc reproduce`` then loads it instead of compiling. numba (>= 0.68) keys a cache
entry on the source file's contents, the function's bytecode, the numba version, the Python
version and the CPU it was compiled for; where any of those differ from the machine that
built the wheel, numba compiles on first use as it would without this step.

``python -m quadmpc._precompile`` runs it by hand (e.g. after installing a wheel built on
another machine); ``QUADMPC_PRECOMPILE=0`` skips it at build time.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor

from ._jit import ENABLED

GROUPS = (("lpv-mpc", "lpv-mpc-of"), ("lqr", "lqr-i", "se3"))
"""Controllers compiled together; the two groups share no flight kernel, so two processes
compile them side by side (the cascades' kernel alone is most of the time)."""

SECONDS = 1.0
"""Length of each compiling flight (s): the kernels' types do not depend on it."""


def compile_group(controllers: tuple[str, ...]) -> float:
    """Fly ``SECONDS`` of each of the paper's four scenarios with each of ``controllers``
    (compiling or loading every kernel those flights use); returns the wall time (s)."""
    from .scenarios import PAPER_SCENARIOS, builtin, simulate

    start = time.perf_counter()
    for controller in controllers:
        for name in PAPER_SCENARIOS:
            scenario = builtin(name).with_(controller=controller, duration=SECONDS,
                                           steady_from=None)
            simulate(scenario, seed=0)
    return time.perf_counter() - start


def precompile(workers: int = 2) -> list[float]:
    """Compile every group of :data:`GROUPS` on up to ``workers`` processes; returns each
    group's wall time (s). Does nothing (returns ``[]``) when numba is off."""
    if not ENABLED:
        return []
    if workers <= 1:
        return [compile_group(group) for group in GROUPS]
    with ProcessPoolExecutor(max_workers=min(workers, len(GROUPS))) as pool:
        return list(pool.map(compile_group, GROUPS))


def main() -> int:
    """Entry point of ``python -m quadmpc._precompile``: compile, print the times."""
    start = time.perf_counter()
    times = precompile()
    if not times:
        print("quadmpc: numba is off (QUADMPC_JIT=0 or not installed); nothing compiled")
        return 0
    groups = ", ".join(f"{'/'.join(g)} {t:.1f} s" for g, t in zip(GROUPS, times))
    print(f"quadmpc: compiled the built-in flights in {time.perf_counter() - start:.1f} s "
          f"({groups})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
