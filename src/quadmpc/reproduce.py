"""``quadmpc reproduce``: the paper's four scenarios, figures, Table 3, logs, comparison."""

from __future__ import annotations

from pathlib import Path

from . import report
from .compare import run_comparison, write_comparison
from .execution import fly_all, workers_pool
from .plots import paper_figure_jobs, render
from .scenarios import PAPER_SCENARIOS, builtin

REPRODUCE_CONTROLLERS = ("lpv-mpc", "lpv-mpc-of", "lqr", "lqr-i", "se3")


def _write_flight_job(job) -> dict:
    out, scenario, result, seed = job
    return report.write_flight(out, scenario, result, seed)


def reproduce(out: Path, seed: int = 0, workers: int = 2,
              controllers=REPRODUCE_CONTROLLERS) -> list[dict]:
    """Fly SPEC section 7's four scenarios and write every promised file into ``out``.

    The paper's controller gives the logs, figures and Table 3; the baselines fly
    the same scenarios with the same seed for ``compare.*``. Flights, log files
    and figures are spread over ``workers`` processes.

    Returns
    -------
    list of dict
        The ``summary.json`` entries, one per scenario.
    """
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    scenarios = [builtin(name) for name in PAPER_SCENARIOS]
    # The two controllers with kernels of their own go first, so that on a cold compile
    # cache the two workers compile different kernels at once (then share them on disk).
    compile_first = {"lpv-mpc": 0, "se3": 1}
    jobs = sorted(((s.with_(controller=c), seed) for s in scenarios for c in controllers),
                  key=lambda job: (job[0].label, compile_first.get(job[0].controller, 2)))
    with workers_pool(workers) as pool:
        known = {(job.label, job.controller, seed): r
                 for (job, _), r in zip(jobs, fly_all(jobs, workers, pool))}
        results = [known[(s.label, "lpv-mpc", seed)] for s in scenarios]
        rows, flights = run_comparison(scenarios, controllers, (seed,), workers, known, pool)
        entries = list(pool.map(_write_flight_job,
                                [(out, s, r, seed) for s, r in zip(scenarios, results)]))
        figure_jobs = []
        for name in ("circle", "helix"):
            pair = {("with disturbance" if s.disturbed else "without disturbance"): r
                    for s, r in zip(scenarios, results) if s.name == name}
            figure_jobs += paper_figure_jobs(pair, out / "figures", name)
        list(pool.map(render, figure_jobs))
        write_comparison(out, rows, flights, (seed,), pool,
                         [s for s in scenarios])
    report.write_summary(out, entries, seed)
    report.write_table3(out, entries)
    from .report_html import write_report

    write_report(out)
    return entries
