"""numba's on-disk cache kept consistent with the package's sources as a whole.

numba keys a kernel's cache entry on its own source file and bytecode, not on the kernels it
calls from other files: after an edit of ``position.py`` (or an upgrade that changes it),
``_flight_kernel.fly_cascade``'s cached machine code, with the old position law inlined in
it, would still load. So on import the package compares a digest of its sources (all but the
command line, experiments, export and outputs, which no kernel can reach) with the one its
caches were written for and, when they differ, deletes every cache file that may
be stale: all of them, except those the build compiled from exactly these sources (listed in
the manifest the wheel ships, :func:`write_manifest`).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]
SEEN = "numba-sources.sha256"
"""In the package's ``__pycache__``: the digest of the sources the caches there belong to
(written at run time, never shipped)."""
MANIFEST = "numba-shipped.txt"
"""In the package's ``__pycache__``: the digest the build compiled from, then the cache files
it wrote (shipped in the wheel)."""


KERNEL_FREE = ("cli.py", "cli_arguments.py", "cli_parsers.py", "cli_agility.py", "experiments",
               "export", "outputs")
"""The package's files and folders that no compiled kernel can depend on, left out of the
digest (editing a figure does not throw every cache away): none of them uses numba, and no
module outside them imports them (data flows one way; ``tests/test_layering.py`` checks
both), but for the package's lazy ``quadmpc.plots`` attribute, which no kernel touches."""


def digested_sources(root: Path = PACKAGE) -> list[Path]:
    """Every ``.py`` file of the package outside :data:`KERNEL_FREE`, in a fixed order."""
    return sorted(p for p in root.rglob("*.py")
                  if p.relative_to(root).parts[0] not in KERNEL_FREE)


def source_digest(root: Path = PACKAGE) -> str:
    """SHA-256 over every file of :func:`digested_sources`, with its relative path."""
    digest = hashlib.sha256()
    for path in digested_sources(root):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()


def cache_files(root: Path = PACKAGE) -> list[Path]:
    """numba's index and data files anywhere in the package."""
    return sorted(p for pattern in ("*.nbi", "*.nbc") for p in root.rglob(pattern))


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError):
        return ""


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}")
    partial.write_text(text)
    os.replace(partial, path)  # atomic: a process starting now reads all of it or nothing


def drop_stale(root: Path = PACKAGE) -> int:
    """Delete the cache files that may not match the sources now; returns how many.

    Nothing happens when the caches were written for these very sources. Where the package
    cannot be written to (numba then caches in the user's folder), nothing either.
    """
    pycache = root / "__pycache__"
    try:
        digest = source_digest(root)
        if _read(pycache / SEEN) == digest:
            return 0
        manifest = _read(pycache / MANIFEST).splitlines()
        keep = set(manifest[1:]) if manifest and manifest[0] == digest else set()
        stale = [p for p in cache_files(root) if p.relative_to(root).as_posix() not in keep]
        for path in stale:
            path.unlink(missing_ok=True)
        _write(pycache / SEEN, digest)
    except OSError:
        return 0
    return len(stale)


def write_manifest(root: Path = PACKAGE) -> int:
    """Record the cache files now in the package as compiled from its current sources (the
    build does this after compiling); returns how many. The run-time digest is removed so
    that it does not ship: the first import after an install then sorts out whatever an
    earlier version left."""
    files = [p.relative_to(root).as_posix() for p in cache_files(root)]
    _write(root / "__pycache__" / MANIFEST, "\n".join([source_digest(root), *files]) + "\n")
    (root / "__pycache__" / SEEN).unlink(missing_ok=True)
    return len(files)
