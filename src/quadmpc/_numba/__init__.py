"""Private numba plumbing: the jit decorator, small linear algebra, the compile
cache and the build-time compile."""
