"""The figures of ``quadmpc reproduce``, drawn in one process: the render path as it is
(kept canvases, PNG zlib level 1, fixed axes titles) against the path before it (a new
figure each time, zlib level 6, matplotlib's automatic title placement), alternating.

    python benchmarks/figures.py [--rounds 4] [--figures 22]

Flies the paper's four scenarios with the five controllers of ``reproduce`` (seed 0), then
draws its 22 figures (the paper's five per trajectory and the comparison's three per
scenario) once to warm up and ``--rounds`` times per path, alternating, and prints the CPU
time per pass (``time.process_time``), the medians and their ratio, and the PNG sizes.
``--figures N`` draws N of the 22, one of each kind first (the suite's smoke run: 7, one per
kind; a pass's time is then that of those N).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

if os.environ.get("OPENBLAS_NUM_THREADS") != "1":  # one BLAS thread, as the other benchmarks
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    os.execv(sys.executable, [sys.executable, *sys.argv])

from quadmpc.experiments import compare  # noqa: E402
from quadmpc.experiments.reproduce import REPRODUCE_CONTROLLERS  # noqa: E402
from quadmpc.outputs import canvas, plots  # noqa: E402
from quadmpc.scenarios import PAPER_SCENARIOS, builtin, simulate  # noqa: E402
from quadmpc.cli_arguments import whole_number  # noqa: E402

PATHS = {"now": (plots.PNG_COMPRESS_LEVEL, plots.FIXED_TITLES, canvas.reusing),
         "before": (6, {}, contextlib.nullcontext)}
"""Per path: the PNG level, the rc parameters and the canvas context render uses."""


def figure_jobs(out: Path) -> list[tuple]:
    """The 22 :func:`~quadmpc.outputs.plots.render` jobs of ``reproduce``."""
    scenarios = [builtin(name) for name in PAPER_SCENARIOS]
    flights = {s.label: {c: simulate(s.with_(controller=c), seed=0)
                         for c in REPRODUCE_CONTROLLERS} for s in scenarios}
    jobs = [job for s in scenarios for job in compare.figure_jobs(flights[s.label], s.label, out)]
    for prefix in ("circle", "helix"):
        pair = {label: flights[label]["lpv-mpc"] for label in flights
                if label.startswith(prefix)}
        jobs += plots.paper_figure_jobs(pair, out, prefix)
    return jobs


def some_of(jobs: list[tuple], n: int) -> list[tuple]:
    """``n`` of ``jobs`` in their order (reproduce's): the first of each kind of figure
    (``job[0]``) chosen first, then the others."""
    first = {}
    for index, job in enumerate(jobs):
        first.setdefault(job[0], index)
    chosen = sorted(range(len(jobs)), key=lambda i: (i not in first.values(), i))[:n]
    return [jobs[i] for i in sorted(chosen)]


def one_pass(jobs: list[tuple], path: str) -> float:
    """CPU seconds to draw every job along ``path``."""
    plots.PNG_COMPRESS_LEVEL, plots.FIXED_TITLES, plots.canvas.reusing = PATHS[path]
    canvas.forget()
    start = time.process_time()
    for job in jobs:
        plots.render(job)
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--figures", type=whole_number(1), default=None,
                        help="draw this many of the figures, one of each kind first")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        jobs = figure_jobs(Path(tmp))
        every = len(jobs)
        jobs = some_of(jobs, every if args.figures is None else args.figures)
        times = {path: [] for path in PATHS}
        sizes = {}
        for path in PATHS:
            one_pass(jobs, path)  # warm: fonts, caches
        for _ in range(args.rounds):
            for path in PATHS:
                times[path].append(one_pass(jobs, path))
                sizes[path] = sum(job[3].stat().st_size for job in jobs)
    drawn = f"{len(jobs)} of the {every}" if len(jobs) < every else f"{every}"
    print(f"## {drawn} figures of reproduce, one process, {args.rounds} rounds alternating\n")
    print("| path | CPU per pass (s), median (range) | PNG bytes |\n|---|---|---|")
    for path, t in times.items():
        print(f"| {path} | {statistics.median(t):.2f} ({min(t):.2f}-{max(t):.2f}) | "
              f"{sizes[path]:,} |")
    ratio = statistics.median(times["now"]) / statistics.median(times["before"])
    print(f"\nnow / before: {ratio:.2f}")


if __name__ == "__main__":
    main()
