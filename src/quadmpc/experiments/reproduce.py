"""``quadmpc reproduce``: the paper's four scenarios, figures, Table 3, logs, comparison."""

from __future__ import annotations

from pathlib import Path

from ..outputs import files as report
from .compare import comparison_jobs, run_comparison
from .execution import fly_all, run_task, workers_pool
from ..outputs.plots import batched_renders, paper_figure_jobs, render
from ..outputs.report_html import INTERACTIVE_LOGS, interactive_paths_job, write_report
from ..scenarios import PAPER_SCENARIOS, builtin

REPRODUCE_CONTROLLERS = ("lpv-mpc", "lpv-mpc-of", "lqr", "lqr-i", "se3")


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
    # On a cold compile cache one worker compiles the cascades' compiled flight (lpv-mpc)
    # while the other compiles the baselines' (se3, lqr, lqr-i); lpv-mpc-of, the cascades'
    # flight again, comes last, by when it is on disk.
    compile_first = {"lpv-mpc": 0, "se3": 1, "lqr": 2, "lqr-i": 3}
    jobs = sorted(((s.with_(controller=c), seed) for s in scenarios for c in controllers),
                  key=lambda job: (job[0].label, compile_first.get(job[0].controller, 4)))
    with workers_pool(workers) as pool:
        known = {(job.label, job.controller, seed): r
                 for (job, _), r in zip(jobs, fly_all(jobs, workers, pool))}
        results = [known[(s.label, "lpv-mpc", seed)] for s in scenarios]
        rows, flights = run_comparison(scenarios, controllers, (seed,), workers, known, pool)
        # logs included; the margins (40 identification flights, 3 s here) are compare's
        _, jobs = comparison_jobs(out, rows, flights, (seed,), scenarios, margins=False)
        for name in ("circle", "helix"):
            pair = {("with disturbance" if s.disturbed else "without disturbance"): r
                    for s, r in zip(scenarios, results) if s.name == name}
            jobs[:0] = [(render, job) for job in paper_figure_jobs(pair, out / "figures", name)]
        jobs = batched_renders(jobs)
        jobs.insert(0, _interactive_job(jobs))
        interactive = list(pool.map(run_task, jobs))[0]  # one pass: no worker idles between
    entries = [report.flight_entry(s, r) for s, r in zip(scenarios, results)]
    report.write_summary_json(out, entries, seed)
    report.write_table3(out, entries)
    write_report(out, interactive)
    return entries


def _interactive_job(jobs: list[tuple]) -> tuple:
    """The report's interactive 3-D section as a pool job, drawn from the flights the log
    jobs write: the same first logs by file name that :func:`write_report` would read."""
    logs = sorted(((report.scenario_key(argument[1]) + ".parquet", argument[2])
                   for function, argument in jobs if function is report.write_flight_job),
                  key=lambda log: log[0])[:INTERACTIVE_LOGS]
    flown = {name.removesuffix(".parquet"): result.log.state[:, 6:9].T for name, result in logs}
    return interactive_paths_job, (logs[0][1].log.ref_position.T, flown)
