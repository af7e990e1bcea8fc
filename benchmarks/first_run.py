"""The README's quick start from a fresh clone and venv, timed: install, first and warm
``quadmpc reproduce``; with the build-time compile and without it (``QUADMPC_PRECOMPILE=0``,
numba compiling on first use), alternating.

    python benchmarks/first_run.py [--runs 3] [--ref HEAD]

Clones ``--ref`` of this checkout into a temporary folder per run (so uncommitted changes
are not measured), makes a venv, ``pip install .``, then runs ``quadmpc reproduce`` twice in
a new folder. pip's download cache is used as it would be on a second install; each run
prints its figures, and the medians per mode come last.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODES = {"compiled at build": "1", "compiled on first use": "0"}


def timed(command: list[str], cwd: Path, env: dict) -> float:
    """Run ``command``, fail loudly if it fails; its wall time (s)."""
    start = time.perf_counter()
    subprocess.run(command, cwd=cwd, env=env, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def quick_start(ref: str, precompile: str) -> dict[str, float]:
    """One fresh clone, venv and install of ``ref``; the phases' wall times (s)."""
    with tempfile.TemporaryDirectory(prefix="quadmpc-first-run-") as tmp:
        clone = Path(tmp) / "quadmpc"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        subprocess.run(["git", "checkout", "-q", ref], cwd=clone, check=True)
        env = dict(os.environ, QUADMPC_PRECOMPILE=precompile)
        env.pop("NUMBA_CACHE_DIR", None)
        timed([sys.executable, "-m", "venv", ".venv"], clone, env)
        python = str(clone / ".venv" / "bin" / "python")
        install = timed([python, "-m", "pip", "install", "-q", "."], clone, env)
        quadmpc = [str(clone / ".venv" / "bin" / "quadmpc"), "reproduce", "--quiet"]
        run_dir = Path(tmp) / "run"
        run_dir.mkdir()
        first = timed(quadmpc, run_dir, env)
        warm = timed(quadmpc, run_dir, env)
    return {"install": install, "first reproduce": first, "install + first": install + first,
            "warm reproduce": warm}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--ref", default="HEAD")
    args = parser.parse_args()
    ref = subprocess.run(["git", "rev-parse", "--short", args.ref], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    figures = {mode: [] for mode in MODES}
    for run in range(args.runs):
        for mode, precompile in MODES.items():
            figures[mode].append(quick_start(ref, precompile))
            print(f"run {run + 1}, {mode}: " + ", ".join(
                f"{k} {v:.1f} s" for k, v in figures[mode][-1].items()), flush=True)
    print(f"\n## Quick start from a fresh clone of {ref} (medians of {args.runs} runs, s)\n")
    phases = list(next(iter(figures.values()))[0])
    print("| mode | " + " | ".join(phases) + " |\n|---|" + "---|" * len(phases))
    for mode, runs in figures.items():
        print(f"| {mode} | " + " | ".join(
            f"{statistics.median(r[p] for r in runs):.1f}" for p in phases) + " |")


if __name__ == "__main__":
    main()
