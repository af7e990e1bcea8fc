"""The sub-commands of ``quadmpc`` and their flags (the commands themselves live in
``cli.py``; the flags every command shares are defined once, in ``cli_arguments.py``)."""

from __future__ import annotations

from .cli_arguments import (WORKERS, add_controller, add_json, add_out, add_quiet, add_seed,
                            scheduler_address, whole_number)

MAX_SEEDS = 10_000
"""Most seeds ``quadmpc compare`` flies per scenario and controller."""


def add_flight_commands(sub, cli) -> None:
    """reproduce, run, margins, compare."""
    p = sub.add_parser("reproduce",
                       help="fly the paper's four scenarios, write figures and Table 3")
    add_out(p, "quadmpc-out")
    add_seed(p, 0)
    p.add_argument("--workers", type=WORKERS, default=2,
                   help="processes writing logs and figures while one more flies; 1: all in "
                        "this one (default: 2)")
    add_quiet(p)
    add_json(p, "every scenario's summary")
    p.set_defaults(func=cli.cmd_reproduce)

    p = sub.add_parser("run", help="fly one scenario (built-in name or TOML file)")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file")
    add_out(p, "quadmpc-out/run", "output folder; flights of earlier runs into it stay in "
            "its summary.json")
    add_seed(p)
    add_controller(p)
    add_quiet(p)
    add_json(p, "the flight's summary")
    p.set_defaults(func=cli.cmd_run)

    p = sub.add_parser("margins", help="stability margins at the scenario's hover trim, "
                       "loop broken at the plant input")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file")
    add_controller(p)
    add_quiet(p)
    add_json(p, "the margins, a key per loop,")
    p.set_defaults(func=cli.cmd_margins)

    from .controllers.registry import controllers_in

    defaults = controllers_in("compare")  # now: a controller registered before main() counts
    p = sub.add_parser("compare", help="fly several controllers on the same scenarios and seeds")
    p.add_argument("scenario", nargs="*", help="built-in names or .toml files "
                   "(default: the paper's four)")
    p.add_argument("--controllers", default=",".join(defaults),
                   help=f"comma-separated (default: {','.join(defaults)})")
    p.add_argument("--estimators", default=None,
                   help="comma-separated feedback to fly each scenario on (truth, ekf, raw; "
                        "default: the scenario's own, truth for the built-ins)")
    p.add_argument("--plants", default=None,
                   help="comma-separated plants to fly each scenario on (quadmpc, rotorpy; "
                        "default: the scenario's own, quadmpc for the built-ins)")
    p.add_argument("--seeds", "--n-seeds", dest="seeds", type=whole_number(1, MAX_SEEDS),
                   default=1, metavar="N", help="how many seeds each scenario flies (a count: "
                   "--seed, --seed + 1, ...; default: 1)")
    add_seed(p, what="the first seed")
    p.add_argument("--workers", type=WORKERS, default=2, help="processes (default: 2)")
    add_out(p, "quadmpc-out/compare")
    add_quiet(p)
    add_json(p, "the summary per scenario and controller")
    p.set_defaults(func=cli.cmd_compare)

    from .experiments.feasibility import add_check_command

    add_check_command(sub, cli._scenario)
    from .cli_agility import add_agility_command

    add_agility_command(sub)


def add_campaign_and_output_commands(sub, cli) -> None:
    """sweep, animate, report, scenarios, controllers."""
    from .experiments.store import StoreSettings  # standard library only: cheap

    p = sub.add_parser("sweep", help="run a Monte Carlo campaign (resumable; local or Dask)")
    p.add_argument("campaign", help="campaign TOML file")
    add_out(p, None, "output folder (default: quadmpc-out/sweep-NAME)")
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
    add_quiet(p)
    add_json(p, "the campaign summary")
    p.set_defaults(func=cli.cmd_sweep)

    p = sub.add_parser("animate", help="render a flight (or a comparison) as MP4 or GIF")
    p.add_argument("source", help="a flight log (.parquet), a scenario name or .toml, "
                   "or with --compare the scenario label to pick")
    p.add_argument("--controller", default=None, help="for a scenario: which controller flies; "
                   "with --compare: which of the folder's controllers to show (comma-separated)")
    p.add_argument("--compare", default=None, help="an output folder of compare/reproduce: "
                   "every controller's flight of SOURCE, side by side")
    add_out(p, None, "video file, .mp4 or .gif (default: quadmpc-out/animation.mp4, .gif "
            "without ffmpeg)")
    add_seed(p, what="for a scenario: the seed it flies")
    p.add_argument("--fps", type=float, default=20.0, help="frames per second (default: 20)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="flight seconds per video second (default: 1)")
    p.add_argument("--start", type=float, default=0.0, help="first flight second (default: 0)")
    p.add_argument("--end", type=float, default=None, help="last flight second (default: end)")
    add_quiet(p)
    p.set_defaults(func=cli.cmd_animate)

    p = sub.add_parser("report", help="write report.html for an output folder")
    p.add_argument("folder", help="a folder written by reproduce, compare, run or sweep")
    add_quiet(p)
    p.set_defaults(func=cli.cmd_report)

    p = sub.add_parser("scenarios", help="list the built-in scenarios, one line each")
    add_quiet(p)
    add_json(p, "the list")
    p.set_defaults(func=cli.cmd_scenarios)

    p = sub.add_parser("controllers", help="list the controllers a scenario can name, one "
                       "line each")
    add_quiet(p)
    add_json(p, "the list")
    p.set_defaults(func=cli.cmd_controllers)
