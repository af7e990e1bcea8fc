"""The one validation layer: TOML/JSON tables into the frozen settings dataclasses.

Every key is checked against the dataclass's fields, every value against the
field's type, and every numeric field against the range it *declares*
(``x: float = bounded(1.0, gt=0, le=100)``), so a typo, a wrong type or a value
out of range gets one message that names the field (``section.key: problem``)
instead of a traceback deep inside a run. The same declared ranges are checked
when a settings object is built from Python (:func:`validate` in
``__post_init__``), so a new field is validated by declaring it.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path

from .validation import (ConfigError, bounded, check_field, unknown_setting,  # noqa: F401
                         validate)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def convert(value, annotation, where: str):
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(annotation)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return convert(value, option, where)
            except ConfigError as exc:
                errors.append(str(exc).split(": ", 1)[-1])
        raise ConfigError(f"{where}: " + " or ".join(errors))
    if annotation is float:
        if not _is_number(value) or not math.isfinite(value):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if annotation is int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{where}: expected a whole number, got {value!r}")
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(annotation)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            args = (args[0],) * len(value)
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    raise ConfigError(f"{where}: unsupported setting type {annotation!r}")


def as_dict(table, section: str) -> dict:
    """``table`` if it is a table of settings (None is an empty one), else a ConfigError."""
    if table is None:
        return {}
    if not isinstance(table, dict):
        raise ConfigError(f"{section}: expected a table of settings, got {_short(table)}")
    return table


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def build(cls, table, section: str, elsewhere: dict | None = None, **fixed):
    """An instance of dataclass ``cls`` from ``table``; unknown keys are refused.

    Parameters
    ----------
    table : dict or None
        Field values; missing fields keep their defaults.
    section : str
        Name used in error messages (``"params"``, ``"mpc"``, ...).
    elsewhere : dict, optional
        ``{other section: its keys}``: an unknown key one of them has is pointed there.
    fixed : dict
        Values that are not read from ``table``.
    """
    table = as_dict(table, section)
    hints = typing.get_type_hints(cls)
    names = setting_names(cls)
    unknown = sorted(set(table) - names)
    if unknown:
        raise unknown_setting(f"{section}.{unknown[0]}", unknown[0], names, elsewhere)
    values = {k: convert(v, hints[k], f"{section}.{k}") for k, v in table.items()}
    values.update(fixed)
    for f in dataclasses.fields(cls):
        if f.name in values:
            check_field(f, values[f.name], f"{section}.{f.name}")
    try:
        return cls(**values)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{section}: {exc}") from None


def setting_names(cls) -> set[str]:
    """The keys a table of dataclass ``cls`` may hold."""
    return {f.name for f in dataclasses.fields(cls) if f.init and not f.name.startswith("_")}


def as_table(instance) -> dict:
    """The JSON/TOML-ready table of a settings dataclass (inverse of :func:`build`)."""
    out = {}
    for f in dataclasses.fields(instance):
        if not f.init or f.name.startswith("_"):
            continue
        value = getattr(instance, f.name)
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def read_toml(path: str | Path) -> dict:
    """The table of a TOML file; an unreadable or malformed file is a :class:`ConfigError`."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ConfigError(f"{path}: larger than {MAX_FILE_BYTES // 1024} KiB; "
                              f"a scenario or campaign file is a few lines")
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}); "
                          f"TOML files must be UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid TOML: values nested too deeply") from None


MAX_FILE_BYTES = 1024 * 1024
"""Largest scenario or campaign file read (bytes)."""
