"""Each flight's configuration as the report shows it: the sections of the controller that
flew it only (its registry entry's), with that controller's settings as the registry built
them."""

from __future__ import annotations

import html
import json
from pathlib import Path

from .._callable import lazy_names


def controller_sections() -> dict[str, tuple[str, ...]]:
    """The settings sections each registered controller reads (its registry entry's);
    another controller's are left out of its configuration (a controller that names none
    keeps every section)."""
    from ..controllers.registry import CONTROLLERS

    return {name: CONTROLLERS.entry(name).section_names for name in CONTROLLERS}


def own_sections(config: dict) -> dict:
    """A flight's configuration without the sections of controllers it did not fly."""
    sections = controller_sections()
    mine = sections.get(config.get("controller")) or None
    if mine is None:
        return config
    others = {s for names in sections.values() for s in names} - set(mine)
    return {k: v for k, v in config.items() if k not in others}


def built_cheaply() -> tuple[str, ...]:
    """The registry's ``built-cheaply`` list (a Riccati solve at most), read now: the
    controllers the report builds to show the settings they flew."""
    from ..controllers.registry import controllers_in

    return controllers_in("built-cheaply")


lazy_names(__name__, {"BUILT_CHEAPLY": built_cheaply, "CONTROLLER_SECTIONS": controller_sections})


def flown_sections(config: dict) -> dict:
    """:func:`own_sections`, the controller's section as the registry flew it.

    The controllers of :func:`built_cheaply` are built from the configuration by the
    registry and their ``settings`` shown, which may differ from the scenario's section (the
    registry flies ``lqr-i`` with ``integral = true``); any other keeps the configuration's
    own section.
    """
    config = own_sections(config)
    name = config.get("controller")
    if name not in built_cheaply():
        return config
    from ..config import as_table
    from ..controllers.registry import CONTROLLERS
    from ..scenarios import scenario_from_table
    from ..validation import ConfigError

    try:
        scenario = scenario_from_table({k: v for k, v in config.items() if k != "seed"})
        settings = CONTROLLERS.entry(name).factory(scenario).settings
    except (ConfigError, KeyError, AttributeError, ValueError, TypeError):  # as written
        return config
    (section,) = controller_sections()[name]
    return {**config, section: as_table(settings)}


def configuration_html(out: Path) -> str:
    """The report's last part: each flight's exact configuration in ``out/flights``, with the
    sections of its own controller only, as it flew them."""
    configs = sorted((out / "flights").glob("*.config.json")) if (out / "flights").is_dir() \
        else []
    if not configs:
        return "<p>No flight configuration in this folder.</p>"
    parts = [f"<p>{len(configs)} flights; the exact configuration of each, with the "
             f"settings of its own controller only, as it flew them:</p>"]
    for path in configs:
        config = flown_sections(json.loads(path.read_text()))
        name = path.name.removesuffix(".config.json")
        title = f"{name} ({config.get('controller')}, seed {config.get('seed')})"
        parts.append(f"<details><summary>{html.escape(title)}</summary>"
                     f"<pre>{html.escape(json.dumps(config, indent=2))}</pre></details>")
    return "\n".join(parts)
