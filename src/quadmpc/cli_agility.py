"""``quadmpc agility SCENARIO --controllers a,b [--threshold 0.05] [--frequencies ...]
[--json] [--out DIR]``: its arguments and what it runs (:mod:`quadmpc.experiments.agility`).

Every argument is checked, and every cell's flight sized, before anything flies or the output
folder is made: a bad one is one line and exit 2 (:class:`~quadmpc.validation.ConfigError`)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from .cli_arguments import add_json, add_out, add_quiet, positive_float
from .experiments.agility import (AgilitySettings, agility, agility_markdown, check,
                                  path_checks, within, write_agility)
from ._callable import lazy_names
from .validation import ConfigError, one_of, repeated


def _default_controllers() -> tuple[str, ...]:
    """``DEFAULT_CONTROLLERS`` (a public name): the registry's ``agility`` list, when asked."""
    from .controllers.registry import controllers_in

    return controllers_in("agility")


lazy_names(__name__, {"DEFAULT_CONTROLLERS": _default_controllers})


def frequency_list(text: str) -> tuple[float, ...]:
    """An argparse ``type``: comma-separated lap frequencies (Hz), each > 0."""
    return tuple(positive_float(part) for part in text.split(",") if part.strip()) or (0.0,)


def add_agility_command(sub) -> None:
    """Register ``agility`` on the ``quadmpc`` sub-command parser ``sub``."""
    default, controllers = AgilitySettings(), _default_controllers()
    p = sub.add_parser("agility", help="fly a path faster and faster: each tracker's agility "
                       "envelope (peak speed and acceleration within an RMSE threshold)")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file "
                   "(a circle, helix or lemniscate path)")
    p.add_argument("--controllers", default=",".join(controllers),
                   help=f"comma-separated (default: {','.join(controllers)})")
    p.add_argument("--threshold", type=positive_float, default=default.threshold,
                   help=f"largest per-axis RMSE (m) that counts as tracking "
                        f"(default: {default.threshold:g})")
    p.add_argument("--frequencies", type=frequency_list, default=default.frequencies,
                   help="comma-separated lap frequencies (Hz) of the grid (default: "
                        f"{','.join(f'{f:g}' for f in default.frequencies)})")
    p.add_argument("--every-cell", action="store_true",
                   help="fly the whole grid, also past the first cell outside the threshold")
    add_json(p, "agility.json")
    add_out(p, "quadmpc-out/agility")
    add_quiet(p)
    p.set_defaults(func=cmd_agility)


def controller_names(text: str) -> list[str]:
    """The ``--controllers`` list: known, distinct, at least one."""
    from .controllers.registry import CONTROLLERS

    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ConfigError(f"--controllers: name at least one of {', '.join(CONTROLLERS)}")
    for name in names:
        one_of(name, CONTROLLERS, "--controllers")
    if repeated(names):
        raise ConfigError(f"--controllers: {', '.join(repeated(names))} named more than once")
    return names


def cmd_agility(args) -> int:
    from .outputs.folders import prepare_out
    from .outputs.report_html import write_report
    from .scenarios import builtin, load_scenario
    from .experiments.execution import progress
    from .experiments.feasibility import warn

    scenario = (load_scenario(args.scenario) if args.scenario.endswith(".toml")
                or Path(args.scenario).is_file() else builtin(args.scenario))
    controllers = controller_names(args.controllers)
    settings = AgilitySettings(frequencies=args.frequencies, threshold=args.threshold,
                               every_cell=args.every_cell)
    check(scenario, controllers, settings)
    checks = path_checks(scenario, settings)  # once per cell: its warning and its demands
    cells = (replace(found, label=f"{scenario.name} at {f:g} Hz") for f, found in checks.items())
    warn((), checks={cell.label: cell for cell in cells})  # a warning line per cell
    out = prepare_out(args.out)
    n = len(settings.frequencies)
    with progress(None, len(controllers) * n, "flight", "agility") as bar:
        done = {c: 0 for c in controllers}

        def advance(controller: str, cell: dict) -> None:
            done[controller] += 1
            bar.update(1)
            last = done[controller] == n or not (settings.every_cell
                                                 or within(cell, settings.threshold))
            if last:  # the cells this tracker no longer flies
                bar.update(n - done[controller])
                done[controller] = n

        report = agility(scenario, controllers, settings, advance, Path(args.scenario).stem,
                         checks)
    paths = write_agility(out, report)
    write_report(out)
    print(json.dumps(report, indent=2) if args.json else agility_markdown(report))
    if not args.json:
        print(f"wrote {', '.join(str(p) for p in paths)}, {out}/report.html")
    return 0
