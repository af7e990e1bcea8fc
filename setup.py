"""Build hook: compile the built-in flights into the wheel (see src/quadmpc/precompile.py).

Everything else about the package is declared in pyproject.toml.
"""

import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

_RUN_PRECOMPILE = ("import sys; sys.path.insert(0, sys.argv[1]); "
                   "from quadmpc.precompile import main; sys.exit(main())")


class BuildPyPrecompiled(build_py):
    """``build_py`` that then flies the built package once, so numba's cache of its
    kernels lands in the build tree and ships in the wheel. A failure only costs the
    first run its compile time: it is reported, never fatal."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False) or os.environ.get("QUADMPC_PRECOMPILE") == "0":
            return
        for stale in Path(self.build_lib, "quadmpc").rglob("*.nb[ic]"):
            stale.unlink()  # a build tree kept from an earlier build: ship only today's code
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        env.pop("NUMBA_CACHE_DIR", None)  # the cache must land next to the built sources
        done = subprocess.run([sys.executable, "-c", _RUN_PRECOMPILE,
                               os.path.abspath(self.build_lib)], env=env, check=False)
        if done.returncode != 0:
            print("quadmpc: compiling ahead failed; the first run will compile instead",
                  file=sys.stderr)


setup(cmdclass={"build_py": BuildPyPrecompiled})
