"""The argument checks of the ``quadmpc`` command line: argparse ``type`` functions, which
refuse a bad value with one line naming it (argparse then exits 2, no traceback), and the
comma-separated name lists, refused as a :class:`~quadmpc.validation.ConfigError`."""

from __future__ import annotations

import argparse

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
