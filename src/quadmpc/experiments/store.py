"""The result store of a sweep: batches of rows in Parquet files, each id stored once.

Layout of ``OUT/flights/``::

    part-b-<uuid>.parquet   a batch: the rows the driver flushed together (one row group)
    part-c-<uuid>.parquet   a compacted file: many batches merged (row groups of 65,536 rows);
                            its footer names the files it replaced (key ``quadmpc.replaces``)
    part-<id>-<cfg>.parquet a store written before batching: one row per file, still read
    .<name>.tmp             a file being written (a killed writer leaves one; cleared on open)
    .lock                   held (flock) by the one process writing the store

**Exactly once.** One process writes: the sweep's driver, holding ``.lock``. It adds a
row only for a flight id not stored when it opened the store and not added since, so an id
is never written twice (a flight a cluster runs twice, or one re-flown after a resume,
reaches the store once). A file appears whole or not at all: it is written under a hidden
temporary name and renamed (``os.replace``, atomic on POSIX). Compaction writes the merged
file the same way, its footer naming the files it replaces, and deletes those after the
rename; a kill between the two leaves both, and every read through this class skips the
replaced ones (the next writer deletes them). A kill loses at most the rows not yet
flushed: fewer than ``batch_rows``, none older than ``batch_age_s``; a resume flies them
again.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from ..validation import ConfigError

BATCH_PREFIX = "part-b-"
COMPACT_PREFIX = "part-c-"
REPLACES_KEY = b"quadmpc.replaces"
ROW_GROUP = 65_536
"""Rows per row group of a compacted file (a reader's unit of parallel work)."""
KEY_COLUMNS = ("flight_id", "config_hash")
ROW_METRICS = ("status", "reason", "failed_at", "rmse_x", "rmse_y", "rmse_z", "rmse_yaw_deg",
               "rmse_3d", "steady_3d", "max_position_error", "rotor_margin_rpm",
               "saturation_time_s", "qp_fallbacks", "step_us_median")
"""The :func:`quadmpc.simulation.metrics.flat_metrics` columns a campaign row keeps
(defined here, with the row's schema; the store is read without importing the flights)."""
_STRINGS = ("flight_id", "config_hash", "scenario", "controller", "wind", "fault", "status",
            "reason")
_INTEGERS = ("seed", "qp_fallbacks")


def row_schema():
    """The pyarrow schema of a campaign row (every column of ``fly_campaign_job``)."""
    import pyarrow as pa

    names = (*KEY_COLUMNS, "scenario", "controller", "wind", "fault", "seed", *ROW_METRICS,
             "wall_time_s")
    return pa.schema([(n, pa.string() if n in _STRINGS else
                       pa.int64() if n in _INTEGERS else pa.float64()) for n in names])


@dataclass(frozen=True)
class StoreSettings:
    """When the driver flushes its rows, and how large a compacted file grows.

    Attributes
    ----------
    batch_rows : int
        Flush once this many rows wait (a kill loses fewer than this many flights).
    batch_age_s : float
        Flush once the oldest waiting row is this old (s), checked at least every 0.25 s
        on a local pool, as rows arrive otherwise.
    file_rows : int
        Rows per compacted file at most (10^6 flights: four or five files).
    """

    batch_rows: int = 2000
    batch_age_s: float = 60.0
    file_rows: int = 250_000

    def __post_init__(self):
        if not 1 <= self.batch_rows <= 10_000_000:
            raise ConfigError(f"batch_rows: must be in 1..10,000,000, got {self.batch_rows}")
        if not 0.0 < self.batch_age_s < 1e9:
            raise ConfigError(f"batch_age_s: must be > 0 s, got {self.batch_age_s}")
        if not 2 <= self.file_rows <= 100_000_000:
            raise ConfigError(f"file_rows: must be in 2..100,000,000, got {self.file_rows}")


def release_read_memory() -> None:
    """Hand back to the system what pyarrow's memory pool kept from the store's reads
    (the resume's id listing): a worker forked after it would otherwise inherit it
    (about 40 MiB at 100,000 stored ids)."""
    import sys

    if "pyarrow" in sys.modules:
        sys.modules["pyarrow"].default_memory_pool().release_unused()


def _replaced_by(path: Path) -> list[str]:
    """Names of the files a compacted file replaced (read from its footer only)."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta.get(REPLACES_KEY, b"[]"))


class ResultStore:
    """The Parquet dataset of a sweep (see the module docstring).

    Reading needs no lock; :meth:`open` (or ``with``) makes this the writer.
    """

    def __init__(self, out: Path, settings: StoreSettings = StoreSettings()):
        self.dir = Path(out) / "flights"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.settings = settings
        self._lock = None
        self._buffer: list[dict] = []
        self._oldest = 0.0
        self._added: set[str] = set()
        self.written_files = 0

    # ---- reading -------------------------------------------------------------------
    def files(self) -> list[Path]:
        """The data files of the store, without those a compaction replaced."""
        paths = sorted(self.dir.glob("part-*.parquet"))
        replaced = set()
        for path in paths:
            if path.name.startswith(COMPACT_PREFIX):
                replaced.update(_replaced_by(path))
        return [p for p in paths if p.name not in replaced]

    def dataset(self):
        """The store as one ``pyarrow.dataset.Dataset`` (typed by :func:`row_schema`)."""
        import pyarrow.dataset as ds

        return ds.dataset([str(p) for p in self.files()], schema=row_schema(),
                          format="parquet")

    def keys(self):
        """``flight_id`` and ``config_hash`` of every stored row (those two columns only)."""
        return self.dataset().to_table(columns=list(KEY_COLUMNS))

    def done(self) -> set[tuple[str, str]]:
        """``(flight_id, config_hash)`` of every stored row."""
        keys = self.keys()
        return set(zip(keys["flight_id"].to_pylist(), keys["config_hash"].to_pylist()))

    def count(self) -> int:
        """Rows stored (from the files' footers)."""
        return self.dataset().count_rows()

    def read(self, filter=None, columns=None):
        """The stored rows (all, or those matching the pyarrow ``filter``) as one
        DataFrame sorted by flight id: for small stores and tests; summaries stream."""
        import pandas as pd

        table = self.dataset().to_table(filter=filter, columns=columns)
        if table.num_rows == 0:
            return pd.DataFrame(columns=table.column_names)
        return table.to_pandas().sort_values("flight_id", ignore_index=True)

    # ---- writing -------------------------------------------------------------------
    def open(self) -> ResultStore:
        """Become the store's only writer: lock, clear temporary files, finish a compaction
        a kill interrupted. A second writer gets a :class:`ConfigError`."""
        try:
            import fcntl
        except ImportError:  # no flock (Windows): one writer is the user's to ensure
            fcntl = None
        self._lock = open(self.dir / ".lock", "a")
        if fcntl is not None:
            try:
                fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                self._lock.close()
                self._lock = None
                raise ConfigError(f"--out: another quadmpc sweep is writing {self.dir}") from None
        for stale in self.dir.glob(".*.tmp"):  # left by a writer killed mid-write
            stale.unlink(missing_ok=True)
        for path in sorted(self.dir.glob(f"{COMPACT_PREFIX}*.parquet")):
            if path.exists():
                self._unlink(self.dir / name for name in _replaced_by(path))
        return self

    def close(self) -> None:
        """Flush the waiting rows and release the lock."""
        try:
            if self._lock is not None:
                self.flush()
        finally:
            if self._lock is not None:
                self._lock.close()
                self._lock = None

    def __enter__(self) -> ResultStore:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_writer(self) -> None:
        if self._lock is None:
            raise RuntimeError("ResultStore: open() the store before writing")

    def add(self, row: dict) -> bool:
        """Queue ``row``; False (and nothing queued) if its flight id was added before."""
        self._check_writer()
        if row["flight_id"] in self._added:
            return False
        self._added.add(row["flight_id"])
        if not self._buffer:
            self._oldest = time.monotonic()
        self._buffer.append(row)
        return True

    def flush_if_due(self) -> bool:
        """Flush if the waiting rows reached the count or the age bound."""
        s = self.settings
        if self._buffer and (len(self._buffer) >= s.batch_rows
                             or time.monotonic() - self._oldest >= s.batch_age_s):
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Write the waiting rows as one batch file (atomically)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        self._check_writer()
        if not self._buffer:
            return
        table = pa.Table.from_pylist(self._buffer, schema=row_schema())
        self._write_atomic(f"{BATCH_PREFIX}{uuid.uuid4().hex}.parquet",
                           lambda tmp: pq.write_table(table, tmp, row_group_size=ROW_GROUP))
        self._buffer = []

    def _write_atomic(self, name: str, write) -> Path:
        tmp = self.dir / f".{name}.{os.getpid()}.tmp"
        try:
            write(tmp)
            os.replace(tmp, self.dir / name)
        except BaseException:  # interrupted mid-write: leave no half file behind
            tmp.unlink(missing_ok=True)
            raise
        self.written_files += 1
        return self.dir / name

    @staticmethod
    def _unlink(paths) -> None:
        for path in paths:
            path.unlink(missing_ok=True)

    def replace(self, sources: list[Path], drop_ids=None) -> Path | None:
        """Merge ``sources`` into one new file (without the rows whose flight id is in
        ``drop_ids``), then delete them; kill-safe (see the module docstring)."""
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.dataset as ds
        import pyarrow.parquet as pq

        self._check_writer()
        schema = row_schema().with_metadata(
            {REPLACES_KEY: json.dumps([p.name for p in sources]).encode()})
        drop = pa.array(sorted(drop_ids), pa.string()) if drop_ids else None
        source = ds.dataset([str(p) for p in sources], schema=row_schema(), format="parquet")
        rows = [0]

        def write(tmp):
            with pq.ParquetWriter(tmp, schema) as writer:
                waiting: list = []
                for batch in source.to_batches(batch_size=ROW_GROUP):
                    if drop is not None:
                        batch = batch.filter(pc.invert(pc.is_in(batch["flight_id"], drop)))
                    waiting.append(batch)
                    if sum(len(b) for b in waiting) >= ROW_GROUP:
                        rows[0] += self._write_group(writer, waiting)
                        waiting = []
                rows[0] += self._write_group(writer, waiting)

        name = f"{COMPACT_PREFIX}{uuid.uuid4().hex}.parquet"
        path = self._write_atomic(name, write)
        self._unlink(sources)
        if rows[0] == 0:  # every row dropped: the file replaced them by nothing
            path.unlink()
            return None
        return path

    @staticmethod
    def _write_group(writer, batches) -> int:
        import pyarrow as pa

        if not batches:
            return 0
        table = pa.Table.from_batches(batches)
        if table.num_rows == 0:
            return 0
        writer.write_table(table, row_group_size=ROW_GROUP)
        return table.num_rows

    def compact(self) -> int:
        """Merge the small files (under half of ``file_rows`` rows) into files of at most
        ``file_rows``; returns how many files it merged. Idempotent: afterwards at most one
        small file is left, so a second call merges nothing."""
        import pyarrow.parquet as pq

        self._check_writer()
        self.flush()
        limit = self.settings.file_rows
        small = [(p, pq.read_metadata(p).num_rows) for p in self.files()]
        small = [(p, n) for p, n in small if n < limit / 2]
        groups, group, rows = [], [], 0
        for path, n in small:
            if group and rows + n > limit:
                groups.append(group)
                group, rows = [], 0
            group.append(path)
            rows += n
        groups.append(group)
        merged = 0
        for group in groups:
            if len(group) > 1:
                self.replace(group)
                merged += len(group)
        return merged

    def remove_stale(self, jobs) -> int:
        """Delete stored rows that have a job's flight id but not its configuration hash
        (settings changed since they were flown); returns how many (flown again)."""
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        self._check_writer()
        ids = pa.array([j.flight_id for j in jobs], pa.string())
        keys = pa.array([f"{j.flight_id}|{j.config_hash}" for j in jobs], pa.string())
        removed = 0
        for path in self.files():
            table = pq.read_table(path, columns=list(KEY_COLUMNS))
            flight_id, config_hash = (table[c].cast(pa.string()) for c in KEY_COLUMNS)
            key = pc.binary_join_element_wise(flight_id, config_hash, "|")
            stale = pc.and_(pc.is_in(flight_id, ids), pc.invert(pc.is_in(key, keys)))
            stale_ids = flight_id.filter(stale).to_pylist()
            if stale_ids:
                self.replace([path], drop_ids=set(stale_ids))
                removed += len(stale_ids)
        return removed
