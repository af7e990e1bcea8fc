"""Declared ranges for settings fields, and the error every bad value becomes.

A numeric settings field declares its range where it is defined::

    radius: float = bounded(2.0, gt=0.0, le=1e3)

and :func:`validate` (called from each settings class's ``__post_init__``) and
:func:`quadmpc.config.build` (for TOML/JSON tables, with the table's own field
path in the message) check it, element by element for tuples. Cross-field
rules (``rotor_max_rpm > rotor_min_rpm``) stay in the class that owns them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from dataclasses import dataclass


class ConfigError(ValueError):
    """A configuration value a user can fix; the message names the field.

    The message is always one line: control characters a user's key or value
    may carry (a newline in a TOML key) are shown escaped.
    """

    def __init__(self, message: str):
        super().__init__("".join(c if c.isprintable() else repr(c)[1:-1] for c in str(message)))


@dataclass(frozen=True)
class Bounds:
    """An interval of allowed values; ``None`` leaves that side open to infinity."""

    low: float | None = None
    high: float | None = None
    low_inclusive: bool = True
    high_inclusive: bool = True

    def contains(self, v: float) -> bool:
        """Whether ``v`` lies in the interval."""
        if self.low is not None and (v < self.low or (v == self.low and not self.low_inclusive)):
            return False
        return self.high is None or v < self.high or (v == self.high and self.high_inclusive)

    def describe(self) -> str:
        """The interval in words, e.g. ``> 0 and <= 1000``."""
        parts = []
        if self.low is not None:
            parts.append(f"{'>=' if self.low_inclusive else '>'} {self.low:g}")
        if self.high is not None:
            parts.append(f"{'<=' if self.high_inclusive else '<'} {self.high:g}")
        return " and ".join(parts) or "finite"


def bounded(default, *, gt=None, ge=None, lt=None, le=None, **field_kwargs):
    """A dataclass field with ``default`` whose values must lie in the given range."""
    bounds = Bounds(low=ge if gt is None else gt, high=le if lt is None else lt,
                    low_inclusive=gt is None, high_inclusive=lt is None)
    return dataclasses.field(default=default, metadata={"bounds": bounds}, **field_kwargs)


def one_of(value, choices, field: str) -> None:
    """Refuse ``value`` unless it is one of ``choices``: one line naming ``field``."""
    if value not in choices:
        import difflib

        close = difflib.get_close_matches(value, list(choices), n=1, cutoff=0.6) \
            if isinstance(value, str) else []
        hint = f"; did you mean {close[0]}?" if close else ""
        raise ConfigError(f"{field}: {value!r} is not one of {', '.join(choices)}{hint}")


def unknown_setting(where: str, key: str, known, elsewhere: dict | None = None) -> ConfigError:
    """The error for an unknown ``key`` at ``where`` (``section.key`` or ``key``): a close
    spelling of one of ``known`` if there is one (``did you mean duration?``), else the
    section of ``elsewhere`` ({section: its keys}) that has that key, else every known key.
    """
    import difflib

    known = sorted(known)
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.75)
    homes = [section for section, keys in (elsewhere or {}).items() if key in keys]
    if homes:
        return ConfigError(f"{where}: unknown setting here; {key} belongs in "
                           f"[{homes[0]}] ({homes[0]}.{key})")
    if close:
        return ConfigError(f"{where}: unknown setting; did you mean {close[0]}?")
    for section, keys in (elsewhere or {}).items():  # a misspelling in another section
        near = difflib.get_close_matches(key, sorted(keys), n=1, cutoff=0.8)
        if near:
            return ConfigError(f"{where}: unknown setting; did you mean [{section}] {near[0]}?")
    return ConfigError(f"{where}: unknown setting; known: {', '.join(known)}")


def repeated(names: list) -> list:
    """The names that occur more than once in ``names``, sorted."""
    return sorted({n for n in names if names.count(n) > 1})


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_field(f: dataclasses.Field, value, where: str) -> None:
    """Raise a :class:`ConfigError` naming ``where`` if ``value`` is outside ``f``'s range.

    Strings (``yaw = "heading"``) and ``None`` (an optional setting left unset)
    are not numbers and are left to the field's own checks.
    """
    bounds = f.metadata.get("bounds")
    if bounds is None or value is None or isinstance(value, str):
        return
    items = value if isinstance(value, tuple) else (value,)
    for i, v in enumerate(items):
        at = f"{where}[{i}]" if isinstance(value, tuple) else where
        if not _is_number(v):
            raise ConfigError(f"{at}: expected a number, got {v!r}")
        if not (math.isfinite(v) and bounds.contains(v)):
            raise ConfigError(f"{at}: must be {bounds.describe()}, got {v!r}")


def validate(instance, section: str) -> None:
    """Check every declared range of the dataclass ``instance``, and that each field
    annotated as a fixed-length tuple holds one of that length.

    Messages say ``section.field``, or ``field`` for an empty ``section``.
    """
    shapes = tuple_shapes(type(instance))
    for f in dataclasses.fields(instance):
        value, where = getattr(instance, f.name), f"{section}.{f.name}" if section else f.name
        if f.name in shapes:
            n, optional = shapes[f.name]
            if not (isinstance(value, tuple) and len(value) == n or optional and value is None):
                raise ConfigError(f"{where}: need a tuple of {n} numbers, got {value!r}")
        check_field(f, value, where)


@functools.cache
def tuple_shapes(cls) -> dict[str, tuple[int, bool]]:
    """The fields of dataclass ``cls`` annotated ``tuple[float, ...n]`` (or that or None):
    their length and whether None is allowed. Settings passed from Python then get the same
    one-line error for a wrong shape as a TOML file gets (:mod:`quadmpc.config`)."""
    shapes = {}
    for name, hint in typing.get_type_hints(cls).items():
        union = typing.get_origin(hint) in (typing.Union, types.UnionType)
        options = typing.get_args(hint) if union else (hint,)
        for option in options:
            args = typing.get_args(option)
            if typing.get_origin(option) is tuple and args and set(args) <= {float, int}:
                shapes[name] = (len(args), type(None) in options)
    return shapes
