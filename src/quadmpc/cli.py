"""Command line: ``quadmpc reproduce | run | compare | margins | sweep | scenarios | export | sil``.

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
from .cli_arguments import SEED, WORKERS, distinct_names, scheduler_address, whole_number  # noqa: E402
from .validation import ConfigError  # noqa: E402

EXIT_CONFIG = 2
MAX_SEEDS = 10_000
"""Most seeds ``quadmpc compare`` flies per scenario and controller."""


def _scenario(arg: str):
    from .scenarios import builtin, load_scenario

    if arg.endswith(".toml") or Path(arg).is_file():
        return load_scenario(arg)
    return builtin(arg)


def cmd_scenarios(args) -> int:
    from .scenarios import BUILTINS, PAPER_SCENARIOS

    for name, s in BUILTINS.items():
        tag = " (paper)" if name in PAPER_SCENARIOS else ""
        print(f"{name:<22}{type(s.trajectory).__name__.lower():<12}"
              f"{'disturbed' if s.disturbed else 'clean':<11}{s.start:<10}{s.duration:g} s{tag}")
    return 0


def cmd_run(args) -> int:
    from .outputs import files as report
    from .scenarios import simulate

    scenario = _scenario(args.scenario)
    if args.controller:
        scenario = scenario.with_(controller=args.controller)
    from .experiments.execution import warm_up

    seed = scenario.seed if args.seed is None else args.seed
    out = prepare_out(args.out)
    warm_up(scenario)
    result = simulate(scenario, seed=seed)
    entry = report.write_flight(out, scenario, result, seed)
    report.write_summary_json(out, [entry], seed)
    from .outputs.plots import save_paper_figures

    save_paper_figures({report.scenario_key(scenario): result}, out / "figures",
                       report.scenario_key(scenario))
    print(report.console_table([entry]))
    if result.status != "ok":
        print(f"flight {result.status} at t = {result.failed_at:.1f} s: {result.reason}")
    print(f"wrote {out}/summary.json, flights/, figures/")
    return 0


def cmd_margins(args) -> int:
    import json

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
        print(json.dumps(as_json(result), indent=2))
        return 0
    multirate = (f", worst of {ident.phases} pulse phases in its {ident.outer_period:g} s loop"
                 if ident.outer_period > ident.sample_time * 1.0001 else "")
    print(f"{scenario.controller} at hover trim of {scenario.label} (loop broken at the plant "
          f"input, sampled at {ident.sample_time:g} s{multirate}; response tail "
          f"{ident.tail:.1e} of its peak)")
    print(margins_table(result))
    return 0


def cmd_reproduce(args) -> int:
    from .experiments.reproduce import reproduce

    start = time.perf_counter()
    out = prepare_out(args.out)
    entries = reproduce(out, seed=args.seed, workers=args.workers)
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
    from .estimation import ESTIMATORS
    from .plants import PLANT_KINDS
    from .controllers.registry import CONTROLLERS
    from .scenarios import PAPER_SCENARIOS

    controllers = distinct_names(args.controllers, "--controllers", CONTROLLERS)
    if args.seed + args.seeds > 2**63:
        raise ConfigError(f"--seed: seeds {args.seed}.. must stay below 2**63")
    scenarios = [_scenario(a) for a in (args.scenario or PAPER_SCENARIOS)]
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
    seeds = tuple(range(args.seed, args.seed + args.seeds))
    out = prepare_out(args.out)
    rows, results = run_comparison(scenarios, controllers, seeds, args.workers)
    write_comparison(out, rows, results, seeds, scenarios=scenarios)
    from .outputs.report_html import write_report

    write_report(out)
    print((out / "compare.md").read_text())
    print(f"wrote {out}/compare.json, compare.csv, compare.md, figures/")
    return 0


def cmd_report(args) -> int:
    from .outputs.report_html import write_report

    out = Path(args.folder)
    if not out.is_dir():
        raise ConfigError(f"folder: {out} is not a folder")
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
                   (simulate(scenario).log, scenario.params)}
    out = Path(args.out or f"quadmpc-out/{default_video_name()}")
    prepare_out(out.parent, "--out")
    path, frames = animate(flights, out, settings, progress=not args.quiet)
    print(f"wrote {path} ({frames} frames)")
    return 0


def cmd_sweep(args) -> int:
    from .experiments.campaign import load_campaign
    from .experiments.store import StoreSettings
    from .experiments.sweep import sweep

    campaign = load_campaign(args.campaign)
    settings = StoreSettings(batch_rows=args.batch_rows, batch_age_s=args.batch_seconds)
    out = prepare_out(args.out if args.out is not None
                      else f"quadmpc-out/sweep-{safe_stem(campaign.name, 'campaign')}")
    start = time.perf_counter()
    result = sweep(campaign, out, workers=args.workers, scheduler=args.scheduler,
                   limit=args.limit, progress=not args.quiet, store=settings,
                   compact=True if args.compact else None)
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

    _add_flight_commands(sub)
    _add_campaign_and_output_commands(sub)
    from .experiments.agility_cli import add_agility_command
    add_agility_command(sub)
    from .export.commands import add_export_commands

    add_export_commands(sub, whole_number)
    return parser


def _add_flight_commands(sub) -> None:
    """reproduce, run, compare."""
    p = sub.add_parser("reproduce",
                       help="fly the paper's four scenarios, write figures and Table 3")
    p.add_argument("--out", default="quadmpc-out", help="output folder (default: quadmpc-out)")
    p.add_argument("--seed", type=SEED, default=0, help="disturbance seed (default: 0)")
    p.add_argument("--workers", type=WORKERS, default=2,
                   help="processes writing logs and figures while one more flies; 1: all in "
                        "this one (default: 2)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("run", help="fly one scenario (built-in name or TOML file)")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file")
    p.add_argument("--out", default="quadmpc-out/run", help="output folder")
    p.add_argument("--seed", type=SEED, default=None, help="overrides the scenario's seed")
    p.add_argument("--controller", default=None, help="overrides the scenario's controller")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("margins", help="stability margins at the scenario's hover trim, "
                       "loop broken at the plant input")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file")
    p.add_argument("--controller", default=None, help="overrides the scenario's controller")
    p.add_argument("--json", action="store_true", help="one JSON object, a key per loop")
    p.set_defaults(func=cmd_margins)

    from .experiments.compare import DEFAULT_CONTROLLERS

    p = sub.add_parser("compare", help="fly several controllers on the same scenarios and seeds")
    p.add_argument("scenario", nargs="*", help="built-in names or .toml files "
                   "(default: the paper's four)")
    p.add_argument("--controllers", default=",".join(DEFAULT_CONTROLLERS),
                   help=f"comma-separated (default: {','.join(DEFAULT_CONTROLLERS)})")
    p.add_argument("--estimators", default=None,
                   help="comma-separated feedback to fly each scenario on (truth, ekf, raw; "
                        "default: the scenario's own, truth for the built-ins)")
    p.add_argument("--plants", default=None,
                   help="comma-separated plants to fly each scenario on (quadmpc, rotorpy; "
                        "default: the scenario's own, quadmpc for the built-ins)")
    p.add_argument("--seeds", type=whole_number(1, MAX_SEEDS), default=1,
                   help="number of seeds (default: 1)")
    p.add_argument("--seed", type=SEED, default=0, help="first seed (default: 0)")
    p.add_argument("--workers", type=WORKERS, default=2, help="processes (default: 2)")
    p.add_argument("--out", default="quadmpc-out/compare", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_compare)


def _add_campaign_and_output_commands(sub) -> None:
    from .experiments.store import StoreSettings  # standard library only: cheap

    """sweep, animate, report, scenarios."""
    p = sub.add_parser("sweep", help="run a Monte Carlo campaign (resumable; local or Dask)")
    p.add_argument("campaign", help="campaign TOML file")
    p.add_argument("--out", default=None, help="output folder (default: quadmpc-out/sweep-NAME)")
    p.add_argument("--workers", type=WORKERS, default=None,
                   help="local processes (default: all cores)")
    p.add_argument("--scheduler", type=scheduler_address, default=None,
                   help="Dask scheduler address, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--limit", type=whole_number(0), default=None,
                   help="fly at most this many new flights now (0: only summarise)")
    p.add_argument("--compact", action="store_true",
                   help="merge the store's batch files now, even if the campaign is not "
                        "complete (a complete one is compacted anyway)")
    # ranges checked once, by StoreSettings (a ConfigError, one line, exit 2)
    p.add_argument("--batch-rows", type=int, default=StoreSettings.batch_rows,
                   help="flush rows to the store in batches of this many (default: %(default)s)")
    p.add_argument("--batch-seconds", type=float, default=StoreSettings.batch_age_s,
                   help="... or once the oldest waiting row is this old (s, default: "
                        "%(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("animate", help="render a flight (or a comparison) as MP4 or GIF")
    p.add_argument("source", help="a flight log (.parquet), a scenario name or .toml, "
                   "or with --compare the scenario label to pick")
    p.add_argument("--controller", default=None, help="for a scenario: which controller flies; "
                   "with --compare: which of the folder's controllers to show (comma-separated)")
    p.add_argument("--compare", default=None, help="an output folder of compare/reproduce: "
                   "every controller's flight of SOURCE, side by side")
    p.add_argument("--out", default=None, help="video file, .mp4 or .gif "
                   "(default: quadmpc-out/animation.mp4, .gif without ffmpeg)")
    p.add_argument("--fps", type=float, default=20.0, help="frames per second (default: 20)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="flight seconds per video second (default: 1)")
    p.add_argument("--start", type=float, default=0.0, help="first flight second (default: 0)")
    p.add_argument("--end", type=float, default=None, help="last flight second (default: end)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_animate)

    p = sub.add_parser("report", help="write report.html for an output folder")
    p.add_argument("folder", help="a folder written by reproduce, compare, run or sweep")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=cmd_scenarios)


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


def console() -> None:
    """The ``quadmpc`` command: :func:`main`, then a fast exit.

    The exit handlers run and every stream is flushed, Python's and C's; then the process
    ends without freeing each module and numba's compiled code, which took 0.4 s after
    ``reproduce``.
    """
    code = main()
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
