"""The build compiles the built-in flights into the package, and that machine code loads
from wherever the package is installed, with other file times, without compiling again;
on import, cache files that may not match the package's sources are dropped."""

import ast
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadmpc._numba.jit import ENABLED

PROJECT = Path(__file__).resolve().parents[2]

# Flies what the build compiled, from the tree in argv[1], then counts per kernel called
# from Python how many signatures it loaded from the cache and how many it compiled.
PROBE = """
import sys
sys.path.insert(0, sys.argv[1])
import quadmpc
assert quadmpc.__file__.startswith(sys.argv[1]), quadmpc.__file__
from numba.core.registry import CPUDispatcher
from quadmpc.precompile import GROUPS, compile_group
for group in GROUPS:
    compile_group(group)
hits = misses = 0
for name, module in list(sys.modules.items()):
    if name.startswith("quadmpc"):
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher):
                hits += sum(value.stats.cache_hits.values())
                misses += sum(value.stats.cache_misses.values())
print(hits, misses)
"""


def _installed_wheel(into: Path) -> Path | None:
    """The wheel pip installed, unpacked again into ``into``, when the package imported is
    pip's build of this very checkout (the README's ``pip install ".[test]"``): what the build
    compiled is then checked where the install already paid for it, instead of compiling
    every built-in flight a second time. ``None`` otherwise (an editable install, sources
    edited since the install, numba's cache elsewhere): then the test builds a copy
    (:func:`_seeded_build`)."""
    import importlib.metadata

    import quadmpc
    from quadmpc._numba.cache import MANIFEST, source_digest

    package = Path(quadmpc.__file__).resolve().parent
    manifest = package / "__pycache__" / MANIFEST
    if package == PROJECT / "src" / "quadmpc" or not manifest.exists():
        return None
    if manifest.read_text().split()[:1] != [source_digest(PROJECT / "src" / "quadmpc")]:
        return None
    try:
        dist = importlib.metadata.distribution("quadmpc")
    except importlib.metadata.PackageNotFoundError:
        return None
    if Path(dist.locate_file("quadmpc/__init__.py")).resolve() != package / "__init__.py":
        return None  # another quadmpc is installed than the one imported
    shipped = [f for f in dist.files or () if f.parts[0] == "quadmpc" and f.suffix != ".pyc"]
    for file in shipped:  # the wheel's files as listed in its RECORD, nothing written since
        target = into / file
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(dist.locate_file(file), target)
    return into


def _hook_command() -> str:
    """The code ``setup.py``'s build hook runs on the build tree (its ``_RUN_PRECOMPILE``)."""
    tree = ast.parse((PROJECT / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == \
                "_RUN_PRECOMPILE":
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py has no _RUN_PRECOMPILE")


def _seeded_build(tmp_path: Path, env: dict) -> Path:
    """What the build hook does (``setup.py``: fly the built-in flights in the build tree,
    then write the manifest), on a copy of the checkout's package seeded with the
    checkout's own compile cache: where that cache was written for these very sources
    (``_numba/cache.py`` checks the digest on import, and drops every file otherwise),
    the build loads what earlier runs here compiled instead of compiling every built-in
    flight again (2-3 min on 2 cores); whatever is missing, it compiles. The checkout
    stays untouched."""
    built = tmp_path / "built"
    shutil.copytree(PROJECT / "src" / "quadmpc", built / "quadmpc",
                    ignore=shutil.ignore_patterns("*.pyc", "*.egg-info"))
    subprocess.run([sys.executable, "-c", _hook_command(), str(built)],
                   env=dict(env, PYTHONDONTWRITEBYTECODE="1"), check=True, capture_output=True)
    return built


@pytest.mark.skipif(not ENABLED, reason="numba is off: nothing is compiled ahead")
@pytest.mark.slow
def test_build_ships_machine_code_that_loads_after_a_move(tmp_path):
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "QUADMPC_PRECOMPILE", "QUADMPC_JIT")}
    built = _installed_wheel(tmp_path / "wheel") or _seeded_build(tmp_path, env)
    shipped = {p.name.split("-")[0] for p in (built / "quadmpc").rglob("*.nbi")}
    assert {"_flight_kernel.fly_cascade", "_flight_kernel.fly_se3",
            "_flight_kernel.fly_lqr"} <= shipped
    from quadmpc._numba.cache import MANIFEST, SEEN

    listed = (built / "quadmpc" / "__pycache__" / MANIFEST).read_text().split()[1:]
    assert len(listed) == len(list((built / "quadmpc").rglob("*.nb[ic]")))
    assert not (built / "quadmpc" / "__pycache__" / SEEN).exists()  # decided after install

    installed = tmp_path / "site-packages"  # as pip unpacks a wheel: new files, new times
    shutil.copytree(built, installed, copy_function=shutil.copy)
    later = time.time() + 3600.0
    for source in installed.rglob("*.py"):
        os.utime(source, (later, later))
    probe = subprocess.run([sys.executable, "-c", PROBE, str(installed)], env=env,
                           check=True, capture_output=True, text=True)
    hits, misses = map(int, probe.stdout.split())
    assert hits >= 3  # at least the three flight kernels came from the cache
    assert misses == 0  # and nothing the paper's flights call had to be compiled


def test_caches_that_may_be_stale_are_dropped_on_import(tmp_path):
    from quadmpc._numba.cache import drop_stale, write_manifest

    package = tmp_path / "quadmpc"
    shutil.copytree(PROJECT / "src" / "quadmpc", package,
                    ignore=shutil.ignore_patterns("__pycache__"))
    pycache = package / "__pycache__"
    pycache.mkdir()

    def cache_file(name: str) -> Path:
        (pycache / name).write_bytes(b"machine code")
        return pycache / name

    leftover = cache_file("position.position_law-160.py311.nbi")  # from unknown sources
    assert drop_stale(package) == 1 and not leftover.exists()
    fresh = cache_file("_flight_kernel.fly_cascade-142.py311.1.nbc")  # compiled since
    assert drop_stale(package) == 0 and fresh.exists()
    # an edit of a callee's file makes every cache suspect, the caller's unchanged file's too
    position = package / "controllers" / "lpv_mpc" / "position.py"
    position.write_text(position.read_text() + "\n# edited\n")
    assert drop_stale(package) == 1 and not fresh.exists()
    # what the build compiled survives the first import after install; what an earlier
    # version compiled at run time, in the same folder, does not
    shipped = cache_file("_flight_kernel.fly_cascade-142.py311.2.nbc")
    assert write_manifest(package) == 1
    earlier = cache_file("_flight_kernel.fly_se3-200.py311.1.nbc")
    assert drop_stale(package) == 1 and shipped.exists() and not earlier.exists()
    assert drop_stale(package) == 0 and shipped.exists()
    # no kernel can reach the figures: editing them keeps every cache
    plots = package / "outputs" / "plots.py"
    plots.write_text(plots.read_text() + "\n# edited\n")
    assert drop_stale(package) == 0 and shipped.exists()


def test_what_the_build_calls_needs_only_the_build_requirements():
    """The build hook runs in pip's isolated build environment, which holds pyproject's
    build-system requirements only: the package's other dependencies must stay unimported
    (a group that imported a QP back-end failed there, unseen under ``pip -q``, and the wheel
    shipped no manifest, so the first import dropped every cache it shipped). Checked on
    the group that calls kernels instead of flying, plain Python (numba off: seconds)."""
    import re
    import tomllib

    project = tomllib.loads((PROJECT / "pyproject.toml").read_text())

    def names(requirements):
        return {re.split(r"[<>=;\[ ]", r)[0].lower().replace("-", "_") for r in requirements}

    absent = sorted(names(project["project"]["dependencies"])
                    - names(project["build-system"]["requires"]))
    assert "daqp" in absent
    code = ("import sys\n"
            f"for name in {absent!r}:\n    sys.modules[name] = None  # not importable\n"
            "from quadmpc.precompile import GROUPS, KernelCalls, compile_group\n"
            "called = [compile_group(g) for g in GROUPS if isinstance(g, KernelCalls)]\n"
            "assert called, 'no group calls kernels'\n")
    done = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, QUADMPC_JIT="0"),
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
