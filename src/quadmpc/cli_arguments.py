"""The argument checks of the ``quadmpc`` command line: argparse ``type`` functions, which
refuse a bad value with one line naming it (argparse then exits 2, no traceback), and the
comma-separated name lists, refused as a :class:`~quadmpc.validation.ConfigError`."""

from __future__ import annotations

import argparse
import math

from .validation import ConfigError, one_of, repeated


def whole_number(low: int, high: int | None = None, bound: str | None = None):
    """An argparse ``type``: a whole number in [low, high] (``bound`` says it in words)."""
    bound = bound or (f">= {low}" if high is None else f"in {low}..{high}")

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"must be {bound}, got {value}")
        return value
    parse.__name__ = "whole number"
    return parse


def positive_float(text: str) -> float:
    """An argparse ``type``: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


SEED = whole_number(0, 2**63 - 1, ">= 0 (and below 2**63)")
WORKERS = whole_number(1, 256)


def scheduler_address(text: str) -> str:
    """An argparse ``type``: a Dask scheduler address such as ``tcp://host:8786``."""
    scheme, sep, rest = text.partition("://")
    if not sep or scheme not in ("tcp", "tls", "ws", "wss", "ucx", "inproc") or not rest \
            or any(c.isspace() for c in rest):
        raise argparse.ArgumentTypeError(
            f"expected an address like tcp://host:8786, got {text!r}")
    return text


def distinct_names(text: str, option: str, known) -> list[str]:
    """A comma-separated list of distinct names from ``known`` (a ConfigError otherwise)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ConfigError(f"{option}: name at least one of {', '.join(known)}")
    for n in names:
        one_of(n, known, option)
    twice = repeated(names)
    if twice:
        raise ConfigError(f"{option}: {', '.join(twice)} named more than once")
    return names


# The flags every command spells and means alike. A command adds the ones it has with these
# functions (never its own ``add_argument`` for them), so a new command gets the same name,
# type and meaning; the table "The command line's shared flags" in docs/outputs.md
# lists them, and which command lacks which flag and why.

def add_quiet(parser: argparse.ArgumentParser) -> None:
    """``--quiet``: no progress bar (results are still printed)."""
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar on stderr (results are still printed)")


def add_out(parser: argparse.ArgumentParser, default: str | None, what: str = "output folder",
            **kwargs) -> None:
    """``--out``: where the command writes (a folder unless ``what`` says otherwise)."""
    shown = f" (default: {default})" if default is not None else ""
    parser.add_argument("--out", default=default, help=f"{what}{shown}", **kwargs)


def add_json(parser: argparse.ArgumentParser, what: str) -> None:
    """``--json``: print ``what`` as one JSON document on stdout instead of the text."""
    parser.add_argument("--json", action="store_true",
                        help=f"print {what} as one JSON document instead of text")


def add_seed(parser: argparse.ArgumentParser, default: int | None = None,
             what: str = "seed of every random draw") -> None:
    """``--seed``: the seed of every random draw; by default the scenario's own ``seed``."""
    shown = "the scenario's own seed" if default is None else str(default)
    parser.add_argument("--seed", type=SEED, default=default, help=f"{what} (default: {shown})")


def add_controller(parser: argparse.ArgumentParser) -> None:
    """``--controller``: fly this controller instead of the scenario's."""
    parser.add_argument("--controller", default=None,
                        help="overrides the scenario's controller (see 'quadmpc controllers')")
