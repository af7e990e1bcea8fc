"""Where results go: the output folder, checked before any flight, and safe file names.

Every file a command writes lies inside its ``--out`` folder. Names that come
from user input (a scenario's or campaign's ``name``) become file names only
through :func:`safe_stem`, so ``name = "../../x"`` cannot write elsewhere.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

from ..validation import ConfigError

MAX_STEM = 80
"""Longest file-name stem made from a user's name (characters)."""

_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")


def safe_stem(name: str, fallback: str = "flight") -> str:
    """``name`` as a file-name stem: letters, digits and ``._+-`` only, no leading dot,
    at most :data:`MAX_STEM` characters; ``fallback`` when nothing is left."""
    stem = _UNSAFE.sub("-", name).strip("-.")
    return stem[:MAX_STEM].rstrip("-.") or fallback


def prepare_out(path: str | Path, option: str = "--out") -> Path:
    """Create the output folder ``path`` (with parents) and prove it is writable.

    Raises
    ------
    ConfigError
        Naming ``option``: an empty path, a file where a folder is needed, or a
        folder that cannot be created or written.
    """
    if str(path).strip() == "":
        raise ConfigError(f"{option}: must name a folder, got an empty string")
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{option}: {out} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"{option}: cannot write into {out}: "
                          f"{exc.strerror or exc}") from None
    return out
