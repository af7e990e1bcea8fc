"""Every script in ``benchmarks/`` runs, at its smallest size, and prints what parses.

The README and docs cite these scripts for their figures; nothing else runs them, so a
change of the package's interfaces could leave one broken (``capture.py`` once fell behind
the MPC step's signature). Each runs in its own process, as a reader would run it, with
the smallest arguments it takes; its Markdown tables must be whole (a header, the
separator, rows of the header's width). ``first_run.py`` clones, makes two venvs and
installs the package twice (minutes even at ``--runs 1``): its own steps run here on one
stand-in command each, the report from them must parse.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"

SMALLEST = {
    "actuators.py": ["--flights", "1", "--qps", "0", "--seconds", "10"],
    "agile_grid.py": ["--controllers", "lpv-mpc-of", "--frequencies", "0.1", "--presets",
                      "crazyflie", "--plants", "ideal", "--duration", "6"],
    "agile_regression.py": ["--seeds", "1", "--duration", "6", "--only", "crazyflie-real"],
    "agile_sweep.py": ["--seeds", "1", "--cells", "1", "--duration", "6", "--workers", "1"],
    "certify.py": ["--samples", "2000", "--between", "20", "--centre-only"],
    "cold_flight.py": ["--rounds", "1", "--keep-cache", "--seconds", "1", "--flights", "1"],
    "ekf.py": ["--processes", "1", "--repeats", "1"],
    "export_flops.py": ["--scale", "0.05"],
    "figures.py": ["--rounds", "1", "--figures", "7"],
    "flight_hashes.py": ["--only", "hover/lqr"],
    "fresh.py": ["--processes", "1", "--flights", "1", "--plain", "0"],
    "peers.py": ["--duration", "1", "--no-compile-model"],
    "qp_solvers.py": ["--qps", "40", "--repeats", "1"],
    "realtime.py": ["--flights", "1", "--workers", "1"],
    "record_kinds.py": ["--runs", "1", "--variants", "b"],
    "run.py": ["--repeats", "1", "--campaign-flights", "2", "--campaign-workers", "1",
               "--rotorpy-seconds", "2", "--seconds", "2", "--no-cold", "--reproduce-runs", "0"],
    "store.py": ["--flights", "4", "--workers", "1", "--duration", "1", "--summaries", "1",
                 "--no-warm"],
}
"""The arguments of each script's smallest run (``first_run.py``: see the module doc)."""

HELPERS = {"capture.py"}  # imported by fresh.py and run.py, not run on its own


def markdown_tables(text: str) -> list[list[list[str]]]:
    """The Markdown tables in ``text``, each as its rows of cells (separator left out);
    asserts each is whole."""
    tables, block = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            block.append([cell.strip() for cell in line.strip().strip("|").split("|")])
            continue
        if block:
            assert len(block) >= 3, f"a table without rows: {block}"
            assert all(re.fullmatch(r":?-+:?", cell) for cell in block[1]), block[1]
            assert all(len(row) == len(block[0]) for row in block), block
            tables.append([block[0], *block[2:]])
            block = []
    return tables


def checkout_caches(package: Path) -> set[Path]:
    """numba's cache files in the checkout's ``src``, when the package imported is another
    (installed); an empty set otherwise."""
    src = BENCHMARKS.parent / "src" / "quadmpc"
    return set() if package == src.resolve() else set(src.rglob("*.nb[ic]"))


def test_every_script_has_a_smallest_run():
    scripts = {p.name for p in BENCHMARKS.glob("*.py")} - HELPERS
    assert scripts == set(SMALLEST) | {"first_run.py"}


@pytest.mark.slow
@pytest.mark.parametrize("script", sorted(SMALLEST))
def test_benchmark_runs_at_its_smallest_size(script, tmp_path):
    package = Path(__import__("quadmpc").__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(package.parent), *filter(None, [os.environ.get("PYTHONPATH")])])}
    before = checkout_caches(package)
    done = subprocess.run([sys.executable, str(BENCHMARKS / script), *SMALLEST[script]],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    # run on an installed package, the script (and what it starts) flies that package: the
    # checkout's own sources, never compiled there, would compile every kernel cold
    assert checkout_caches(package) <= before, "the script compiled the checkout's sources"
    tables = markdown_tables(done.stdout)
    if script == "export_flops.py":  # prints counts, one per line
        assert re.search(r"worst case at cap \d+: [\d,]+", done.stdout), done.stdout
    elif script == "store.py":  # prints its figures, one per line
        assert re.search(r"values equal to the uninterrupted run .*: True", done.stdout), \
            done.stdout
    else:
        assert tables and any(re.search(r"\d", cell) for t in tables for r in t[1:]
                              for cell in r), done.stdout


def test_first_run_reports_its_phases(monkeypatch, capsys, tmp_path):
    sys.path.insert(0, str(BENCHMARKS))
    try:
        import first_run
    finally:
        sys.path.remove(str(BENCHMARKS))

    def quick_start(ref, precompile):  # its timing helper on a stand-in for each phase
        command = [sys.executable, "-c", "pass"]
        return {phase: first_run.timed(command, tmp_path, dict(os.environ))
                for phase in ("install", "first reproduce", "warm reproduce")}

    monkeypatch.setattr(first_run, "quick_start", quick_start)
    monkeypatch.setattr(sys, "argv", ["first_run.py", "--runs", "1"])
    first_run.main()
    (table,) = markdown_tables(capsys.readouterr().out)
    assert [row[0] for row in table[1:]] == list(first_run.MODES)
    assert all(float(cell) >= 0.0 for row in table[1:] for cell in row[1:])
