"""``quadmpc reproduce``: the paper's four scenarios, figures, Table 3, logs, comparison.

The work is pipelined over processes so that neither core idles: one child process,
forked before matplotlib is imported, flies every scenario's flights in turn; meanwhile
this process imports matplotlib and builds each figure's canvas on flat data
(:func:`quadmpc.outputs.plots.warm_up`), then forks the ``workers`` that write each
scenario's logs and draw its figures as soon as its flights arrive, each worker starting
with the warm fonts and canvases. So ``workers`` counts the processes that write; the
flights fly in one more (``docs/decisions.md``).
"""

from __future__ import annotations

from pathlib import Path

from ..outputs import files as report
from ..outputs.report_html import interactive_logs, interactive_paths, write_report
from ..controllers.registry import controllers_in
from ..scenarios import PAPER_SCENARIOS, Scenario, builtin
from ..validation import repeated
from . import compare
from .execution import background_map, fly_job, progress, workers_pool

REPRODUCE_CONTROLLERS = controllers_in("reproduce")
"""The controllers ``reproduce`` flies by default: the registry's ``reproduce`` list."""
WARM_UP = {"path3d": 1, "error": 1, "disturbance": 1, "position": 1, "attitude": 2,
           "inputs": 1}
"""The figures (and their number of flights) whose canvases reproduce draws on: the
comparison's three per scenario and the paper's five (the rotor figure shares the inputs'
canvas)."""


def reproduce(out: Path, seed: int = 0, workers: int = 2,
              controllers=REPRODUCE_CONTROLLERS) -> list[dict]:
    """Fly SPEC section 7's four scenarios and write every promised file into ``out``.

    The paper's controller gives the logs, figures and Table 3; the baselines fly
    the same scenarios with the same seed for ``compare.*``. With ``workers`` > 1 the
    flights fly in a child process while ``workers`` processes write the logs and figures
    (module docstring); with 1, everything runs here, in the same order.

    Returns
    -------
    list of dict
        The ``summary.json`` entries, one per scenario.
    """
    controllers = tuple(controllers)
    if "lpv-mpc" not in controllers or repeated(list(controllers)):
        raise ValueError(f"reproduce flies lpv-mpc (the paper's) and each controller once, "
                         f"not {controllers}")
    (out / "figures").mkdir(parents=True, exist_ok=True)
    scenarios = [builtin(name) for name in PAPER_SCENARIOS]
    jobs = [(s, controllers, seed) for s in scenarios]
    with background_map(fly_scenario, jobs, background=workers > 1) as flown:
        from ..outputs import plots  # matplotlib: after the flights' process is forked

        flown = progress(flown, len(jobs), "scenario", "flying")
        if workers > 1:
            plots.warm_up(WARM_UP)
        with workers_pool(workers) as pool:
            outputs, figures, interactive = _submit_outputs(pool, out, scenarios,
                                                            controllers, seed, flown)
            rows_entries = [future.result() for future in outputs]
            for future in figures:
                future.result()  # raises what the worker raised
            interactive = interactive.result()
    rows = [row for rows, _ in rows_entries for row in rows]
    compare.write_tables(out, rows, (seed,))
    entries = [entry for _, entry in rows_entries]
    report.write_summary_json(out, entries, seed)
    report.write_table3(out, entries)
    write_report(out, interactive)
    return entries


def fly_scenario(job: tuple) -> dict:
    """``{controller: FlightResult}`` of one ``(scenario, controllers, seed)``."""
    scenario, controllers, seed = job
    return {c: fly_job((scenario.with_(controller=c), seed)) for c in controllers}


def scenario_outputs(out: Path, scenario: Scenario, flights: dict, seed: int
                     ) -> tuple[list[dict], dict]:
    """Write one scenario's flight logs and overlay figures, ``{controller: FlightResult}``
    flown on it (a pool job); returns its comparison rows and the ``summary.json`` entry
    of its ``lpv-mpc`` flight."""
    from ..outputs.plots import render_batch

    for controller, result in flights.items():
        report.write_flight(out, scenario.with_(controller=controller), result, seed)
    render_batch(compare.figure_jobs(flights, scenario.label, out / "figures"))
    rows = [compare.flight_row(scenario, c, seed, r) for c, r in flights.items()]
    return rows, report.flight_entry(scenario, flights["lpv-mpc"])


def _submit_outputs(pool, out: Path, scenarios: list[Scenario], controllers, seed, flown):
    """Submit each scenario's outputs as its flights arrive, each trajectory's paper
    figures once both its scenarios have flown, the report's interactive section once its
    flights have; returns the futures of the outputs, of the figures and of the section."""
    from ..outputs.plots import paper_figure_jobs, render_batch

    names = _interactive_logs(scenarios, controllers)
    logs, interactive = {}, None
    pairs = {s.name: {} for s in scenarios}
    outputs, figures = [], []
    for scenario, flights in zip(scenarios, flown):
        pair = pairs[scenario.name]
        pair["with disturbance" if scenario.disturbed else "without disturbance"] = \
            flights["lpv-mpc"]
        if len(pair) == sum(s.name == scenario.name for s in scenarios):
            # the longest jobs first, in two halves: the last flight's work spreads evenly
            jobs = paper_figure_jobs(pair, out / "figures", scenario.name)
            figures += [pool.submit(render_batch, half) for half in (jobs[:2], jobs[2:])]
        outputs.append(pool.submit(scenario_outputs, out, scenario, flights, seed))
        logs.update({name: flights[c].log for c in controllers
                     if (name := report.scenario_key(scenario.with_(controller=c))) in names})
        if interactive is None and len(logs) == len(names):
            flown_paths = {name: logs[name].state[:, 6:9].T for name in names}
            interactive = pool.submit(interactive_paths, logs[names[0]].ref_position.T,
                                      flown_paths)
    return outputs, figures, interactive


def _interactive_logs(scenarios: list[Scenario], controllers) -> list[str]:
    """The log names (without ``.parquet``) of the report's interactive 3-D section, as
    :func:`write_report` would choose them from the folder."""
    names = [report.scenario_key(s.with_(controller=c)) + ".parquet"
             for s in scenarios for c in controllers]
    return [name.removesuffix(".parquet") for name in interactive_logs(names)]
