"""Command line: ``quadmpc reproduce | run | compare | check | margins | sweep | animate | report |
scenarios | controllers | export | sil``.

The shared flags (``--quiet``, ``--out``, ``--json``, ``--seed``, ``--controller``) are
defined once, in ``cli_arguments.py``, and mean the same on every command that has them.

Configuration problems print one line ``quadmpc: error: <field>: <problem>``
and exit with status 2; they never show a traceback. Every option is checked
by its argparse ``type`` (``cli_arguments.py``) and the output folder is checked before
anything is flown, so nothing is written when the command is refused.
"""

from __future__ import annotations

import os

# The matrices here are tiny: BLAS threads only add stalls on a shared 2-core
# machine (SPEC section 10). Must be set before numpy loads; pool workers inherit it.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import atexit  # noqa: E402
import ctypes  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from .outputs.folders import prepare_out, safe_stem  # noqa: E402
from .cli_arguments import distinct_names, whole_number  # noqa: E402
from .validation import ConfigError  # noqa: E402

EXIT_CONFIG = 2


def _scenario(arg: str):
    from .scenarios import builtin, load_scenario

    if arg.endswith(".toml") or Path(arg).is_file():
        return load_scenario(arg)
    return builtin(arg)


def _print_json(data) -> None:
    import json

    from .outputs.files import _clean

    print(json.dumps(_clean(data), indent=2))


def _print_listing(listed: dict[str, str], as_json: bool) -> int:
    """``{name: line}`` as JSON, or one aligned line per name."""
    if as_json:
        _print_json(listed)
        return 0
    width = max(map(len, listed)) + 2
    for name, line in listed.items():
        print(f"{name:<{width}}{line}")
    return 0


def cmd_scenarios(args) -> int:
    from .catalog import scenarios

    return _print_listing(scenarios(), args.json)


def cmd_controllers(args) -> int:
    from .catalog import controllers

    return _print_listing(controllers(), args.json)


def cmd_run(args) -> int:
    from .outputs import files as report
    from .scenarios import simulate

    scenario = _scenario(args.scenario)
    if args.controller:
        scenario = scenario.with_(controller=args.controller)
    from .experiments.execution import warm_up
    from .experiments.feasibility import warn

    feasibility = warn([scenario])[scenario.label].as_json()
    seed = scenario.seed if args.seed is None else args.seed
    out = prepare_out(args.out)
    warm_up(scenario)
    result = simulate(scenario, seed=seed)
    entry = {**report.write_flight(out, scenario, result, seed), "feasibility": feasibility}
    entries = report.merge_summary(out, entry, seed)  # earlier runs into this --out stay
    from .outputs.plots import render, save_paper_figures
    from .outputs.report_html import write_report

    key = report.scenario_key(scenario)
    save_paper_figures({key: result}, out / "figures", key)
    render(("speed3d", {key: result}, key, out / "figures" / f"{key}_speed3d.png"))
    write_report(out)
    if args.json:
        _print_json(entries[-1])  # with its seed
        return 0
    print(report.console_table(entries))
    if result.status != "ok":
        print(f"flight {result.status} at t = {result.failed_at:.1f} s: {result.reason}")
    flights = f"{len(entries)} flight" + ("s" if len(entries) != 1 else "")
    print(f"wrote {out}/summary.json ({flights}), report.html, flights/, figures/")
    return 0


def cmd_margins(args) -> int:
    from .experiments.margins import UNDECAYED, TrimFailed, as_json, margins, margins_table

    scenario = _scenario(args.scenario)
    if args.controller:
        scenario = scenario.with_(controller=args.controller)
    try:
        result, ident = margins(scenario)
    except TrimFailed as exc:
        print(f"quadmpc: {exc}", file=sys.stderr)
        return 1
    if ident.tail > UNDECAYED:
        print(f"quadmpc: warning: the loop's response still reaches {ident.tail:.0%} of its "
              f"peak at the end of the record: (nearly) unstable or slow; these margins are "
              f"only an estimate", file=sys.stderr)
    if args.json:
        _print_json(as_json(result))
        return 0
    from .experiments.margins import margins_reading

    multirate = (f", worst of {ident.phases} pulse phases in its {ident.outer_period:g} s loop"
                 if ident.outer_period > ident.sample_time * 1.0001 else "")
    print(f"{scenario.controller} at hover trim of {scenario.label} (loop broken at the plant "
          f"input, sampled at {ident.sample_time:g} s{multirate}; response tail "
          f"{ident.tail:.1e} of its peak)")
    print(margins_table(result))
    print(margins_reading(result, ident.sample_time))
    return 0


def cmd_reproduce(args) -> int:
    from .experiments.reproduce import reproduce

    start = time.perf_counter()
    out = prepare_out(args.out)
    entries = reproduce(out, seed=args.seed, workers=args.workers)
    if args.json:
        _print_json(entries)
        return 0
    from .outputs.files import console_table

    print(console_table(entries))
    print(f"\nwrote {out}/: report.html, summary.json, table3.md, table3.csv, compare.md, "
          f"figures/*.png, "
          f"flights/ "
          f"({time.perf_counter() - start:.1f} s)")
    return 0


def cmd_compare(args) -> int:
    from dataclasses import replace

    from .experiments.compare import run_comparison, write_comparison
    from .experiments.feasibility import warn
    from .estimation import ESTIMATORS
    from .plants import PLANT_KINDS
    from .controllers.registry import CONTROLLERS
    from .scenarios import PAPER_SCENARIOS

    controllers = distinct_names(args.controllers, "--controllers", CONTROLLERS)
    scenarios = [_scenario(a) for a in (args.scenario or PAPER_SCENARIOS)]
    for first in {s.seed for s in scenarios} if args.seed is None else {args.seed}:
        if first + args.seeds > 2**63:
            raise ConfigError(f"--seed: seeds {first}.. must stay below 2**63")
    if args.plants is not None:  # else each scenario's own plant and feedback
        plants = distinct_names(args.plants, "--plants", PLANT_KINDS)
        scenarios = [s.with_(plant=replace(s.plant, kind=kind)) for s in scenarios
                     for kind in plants]
    if args.estimators is not None:
        feedback = distinct_names(args.estimators, "--estimators", ESTIMATORS)
        scenarios = [s.with_(estimator=replace(s.estimator, kind=kind)) for s in scenarios
                     for kind in feedback]
    labels = [s.label for s in scenarios]
    if len(set(labels)) < len(labels):
        raise ConfigError(f"scenario: the same scenario named twice ({', '.join(labels)})")
    # each scenario's own seed first unless --seed says where to start
    seeds = {s.label: tuple(range(first, first + args.seeds)) for s in scenarios
             for first in [s.seed if args.seed is None else args.seed]}
    out = prepare_out(args.out)
    warn(scenarios, out / "feasibility.json")
    rows, results = run_comparison(scenarios, controllers, seeds, args.workers)
    write_comparison(out, rows, results, seeds, scenarios=scenarios)
    from .outputs.report_html import write_report

    write_report(out)
    if args.json:
        import json

        _print_json(json.loads((out / "compare.json").read_text())["summary"])
        return 0
    print((out / "compare.md").read_text())
    print(f"wrote {out}/{_listing(out)}")
    return 0


def _listing(out: Path) -> str:
    """What ``out`` holds, files first then folders (``name/``), for the "wrote" line."""
    inside = sorted(out.iterdir(), key=lambda p: (p.is_dir(), p.name))
    return ", ".join(p.name + ("/" if p.is_dir() else "") for p in inside)


REPORTED = ("compare.json", "summary.csv", "summary.json", "table3.csv")
"""The files a report is written from (compare, sweep, run, reproduce)."""


def cmd_report(args) -> int:
    from .outputs.report_html import write_report

    out = Path(args.folder)
    if not out.is_dir():
        raise ConfigError(f"folder: {out} is not a folder")
    if not any((out / name).is_file() for name in REPORTED):
        raise ConfigError(f"folder: {out} holds no outputs of reproduce, compare, run or "
                          f"sweep (none of {', '.join(REPORTED)})")
    print(f"wrote {write_report(out)}")
    return 0


def cmd_animate(args) -> int:
    from .outputs.animation import (AnimationSettings, animate, default_video_name,
                                    load_logged_flight)

    settings = AnimationSettings(fps=args.fps, speed=args.speed, start=args.start, end=args.end)
    if args.compare:
        folder = Path(args.compare) / "flights"
        stem = safe_stem(args.source)
        logs = sorted(p for p in folder.glob("*.parquet")
                      if p.stem == stem or p.stem.startswith(stem + "-")) if folder.is_dir() else []
        logs = [p for p in logs if not p.name.startswith("part-")]
        if not logs:
            raise ConfigError(f"--compare: no flight logs of {args.source!r} in {folder}")
        wanted = set(args.controller.split(",")) if args.controller else None
        flights = {}
        for p in logs:
            log, params, label = load_logged_flight(p)
            if wanted is None or label.rsplit(" / ", 1)[-1] in wanted:
                flights[label] = (log, params)
        if not flights:
            raise ConfigError(f"--controller: none of {args.controller!r} in {folder}")
    elif args.source.endswith(".parquet"):
        log, params, label = load_logged_flight(Path(args.source))
        flights = {label: (log, params)}
    else:
        from .scenarios import simulate

        scenario = _scenario(args.source)
        if args.controller:
            scenario = scenario.with_(controller=args.controller)
        flights = {f"{scenario.label} / {scenario.controller}":
                   (simulate(scenario, seed=args.seed).log, scenario.params)}
    out = Path(args.out or f"quadmpc-out/{default_video_name()}")
    prepare_out(out.parent, "--out")
    path, frames = animate(flights, out, settings, progress=not args.quiet)
    print(f"wrote {path} ({frames} frames)")
    return 0


def cmd_sweep(args) -> int:
    from .experiments.campaign import load_campaign
    from .experiments.feasibility import warn
    from .experiments.store import StoreSettings
    from .experiments.sweep import sweep

    campaign = load_campaign(args.campaign)
    settings = StoreSettings(batch_rows=args.batch_rows, batch_age_s=args.batch_seconds)
    out = prepare_out(args.out if args.out is not None
                      else f"quadmpc-out/sweep-{safe_stem(campaign.name, 'campaign')}")
    start = time.perf_counter()
    warn((job.scenario for job in campaign.jobs), out / "feasibility.json")
    result = sweep(campaign, out, workers=args.workers, scheduler=args.scheduler,
                   limit=args.limit, progress=not args.quiet, store=settings,
                   compact=True if args.compact else None)
    if args.json:
        _print_json(result.summary.to_dict("records") if result.stored else [])
        return 0
    print((out / "summary.md").read_text() if result.stored else "no flight finished")
    print(f"{result.stored}/{len(campaign.jobs)} flights stored ({result.failed} failed) in "
          f"{out}/flights ({len(result.store.files())} files); summary.md, summary.csv, "
          f"figures/ ({time.perf_counter() - start:.1f} s)")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line (``quadmpc: error: ...``) and exit 2."""

    def error(self, message: str):
        self.exit(EXIT_CONFIG, f"quadmpc: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="quadmpc", description="Quadrotor LPV-MPC trajectory tracking (Singh & Kumar).")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"quadmpc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    from . import cli_parsers

    cli_parsers.add_flight_commands(sub, sys.modules[__name__])
    cli_parsers.add_campaign_and_output_commands(sub, sys.modules[__name__])
    from .export.commands import add_export_commands

    add_export_commands(sub, whole_number)
    from .cli_arguments import add_json, add_quiet, add_seed

    for name in ("export", "sil", "check", "certify"):  # commands defined elsewhere take it too
        add_quiet(sub.choices[name])
    add_json(sub.choices["certify"], "the certificate")
    add_seed(sub.choices["certify"], 0, "seed of the sample points that spare the LPs")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a bad argument (already printed)
        return exc.code if isinstance(exc.code, int) else EXIT_CONFIG
    from .experiments.execution import PROGRESS

    PROGRESS[0] = not getattr(args, "quiet", False)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"quadmpc: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:
        print("quadmpc: interrupted", file=sys.stderr)
        return 130


EXIT_SIGPIPE = 141
"""128 + SIGPIPE: the status a shell reports for ``yes | head -1``'s ``yes``."""


def _reader_gone() -> int:
    """stdout's reader closed the pipe: what is still buffered goes to the null device (so
    the last flush cannot fail again) and the command reports SIGPIPE's status."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    return EXIT_SIGPIPE


def console() -> None:
    """The ``quadmpc`` command: :func:`main`, then a fast exit.

    The exit handlers run and every stream is flushed, Python's and C's; then the process
    ends without freeing each module and numba's compiled code, which took 0.4 s after
    ``reproduce``. A reader that leaves early (``quadmpc scenarios | head -1``) ends the
    command quietly with status 141, what the shell reports for a tool SIGPIPE stopped.
    """
    try:
        code = main()
        sys.stdout.flush()
    except BrokenPipeError:
        code = _reader_gone()
    atexit._run_exitfuncs()  # e.g. the nmpc peer's build folder is removed
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, ValueError):  # the reader is gone (``| head``), or closed
            pass
    try:  # what a C extension printed through stdio
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library to ask (not POSIX)
        pass
    os._exit(code)


if __name__ == "__main__":
    console()
