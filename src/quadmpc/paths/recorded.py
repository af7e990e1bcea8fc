"""``[trajectory] kind = "file"``: a recorded path (motion capture, a planner's output).

::

    [trajectory]
    kind = "file"
    path = "run.csv"        # CSV with a header, or Parquet: columns t, x, y, z[, yaw]
    smoothing = 1e-5        # m: RMS distance from the samples; set it to the noise
    yaw = "heading"         # or an angle (rad), or "file": the file's yaw column

The samples (s, m, rad) are resampled by a smoothing spline of degree 5 per coordinate
(scipy's ``make_splrep``), so position to snap are the spline's own derivatives, continuous
to jerk. Time starts at the first sample. The file is read once, when the scenario is
built; its SHA-256 is kept in ``sha256`` (and so in every ``config.json``): a scenario
table that names a digest refuses a file whose content has changed. A relative ``path``
in a scenario file is resolved against that file's folder (:func:`resolve_path`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import BSpline, splrep

from .reference import MAX_EXTENT, MAX_YAW
from ..validation import ConfigError, bounded
from .curve import CurvePath
from .piecewise import PiecewisePolynomial

MAX_FILE_BYTES = 64 * 1024 * 1024
"""Largest path file read (bytes): an hour of 100 Hz samples in CSV is ~25 MB."""
MAX_ROWS = 200_000
"""Most samples of one recorded path (33 min at 100 Hz; the spline fit grows with it)."""
SPLINE_DEGREE = 5
"""Degree of the smoothing spline: continuous to jerk, snap piecewise smooth."""
COLUMNS = ("t", "x", "y", "z")
"""The columns a path file must have; ``yaw`` is optional."""


def resolve_path(table: dict, folder: Path) -> dict:
    """``table`` (a scenario's) with a relative ``[trajectory] path`` of a ``kind = "file"``
    trajectory made absolute against ``folder`` (the scenario file's)."""
    trajectory = table.get("trajectory")
    if not (isinstance(trajectory, dict) and trajectory.get("kind") == "file"
            and isinstance(trajectory.get("path"), str)):
        return table
    path = Path(trajectory["path"]).expanduser()
    if not path.is_absolute():
        path = Path(folder) / path
    return {**table, "trajectory": {**trajectory, "path": str(path.resolve())}}


def read_path_file(path: str) -> tuple[dict[str, np.ndarray], str]:
    """The columns of a CSV or Parquet path file and the SHA-256 of its content.

    Raises
    ------
    ConfigError
        Missing, a folder, unreadable, empty, larger than :data:`MAX_FILE_BYTES`, not CSV
        or Parquet, the wrong columns, or values that are not finite numbers.
    """
    where = "trajectory.path"
    p = Path(path)
    try:
        if p.is_dir():
            raise ConfigError(f"{where}: {p} is a folder, not a path file")
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ConfigError(f"{where}: {p} is larger than {MAX_FILE_BYTES // 2**20} MiB")
        content = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read {p}: {exc.strerror or exc}") from None
    if not content.strip():
        raise ConfigError(f"{where}: {p} is empty")
    columns = _parquet(content, p) if content[:4] == b"PAR1" else _csv(content, p)
    return _checked(columns, p), hashlib.sha256(content).hexdigest()


def _parquet(content: bytes, p: Path) -> dict:
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(io.BytesIO(content))
    except Exception as exc:  # pyarrow raises its own types for every kind of damage
        raise ConfigError(f"trajectory.path: {p} is not a readable Parquet file "
                          f"({type(exc).__name__})") from None
    out = {}
    for name in table.column_names:
        try:
            out[name] = table.column(name).to_numpy(zero_copy_only=False).astype(float)
        except (TypeError, ValueError):
            raise ConfigError(f"trajectory.path: {p}: column {name!r} is not numbers") from None
    return out


def _csv(content: bytes, p: Path) -> dict:
    try:
        text = content.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"trajectory.path: {p} is neither Parquet nor UTF-8 CSV text "
                          f"(byte {exc.start})") from None
    rows = [r for r in csv.reader(io.StringIO(text)) if r and any(c.strip() for c in r)]
    header = [c.strip() for c in rows[0]]
    values = []
    for line, row in enumerate(rows[1:MAX_ROWS + 2], start=2):
        if len(row) != len(header):
            raise ConfigError(f"trajectory.path: {p} line {line}: {len(row)} values for "
                              f"{len(header)} columns")
        try:
            values.append([float(c) for c in row])
        except ValueError:
            raise ConfigError(f"trajectory.path: {p} line {line}: not numbers: "
                              f"{','.join(row)[:60]!r}") from None
    if len(set(header)) < len(header):
        raise ConfigError(f"trajectory.path: {p}: columns {', '.join(header)}: a column is "
                          f"named twice; expected t, x, y, z and optionally yaw")
    data = np.array(values, float).reshape(-1, len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


def _checked(columns: dict, p: Path) -> dict:
    where = f"trajectory.path: {p}"
    names = list(columns)
    missing = [c for c in COLUMNS if c not in columns]
    extra = [c for c in names if c not in COLUMNS + ("yaw",)]
    if missing or extra or len(set(names)) < len(names):
        raise ConfigError(f"{where}: columns {', '.join(names)}; expected t, x, y, z "
                          f"and optionally yaw")
    n = columns["t"].size
    if n > MAX_ROWS:
        raise ConfigError(f"{where}: more than {MAX_ROWS:,} samples")
    if n <= SPLINE_DEGREE:
        raise ConfigError(f"{where}: {n} samples; a path needs at least {SPLINE_DEGREE + 1}")
    for name, v in columns.items():
        bad = ~np.isfinite(v)
        if bad.any():
            raise ConfigError(f"{where}: {name} of sample {int(np.argmax(bad)) + 1} is not a "
                              f"finite number")
    t = columns["t"]
    steps = np.diff(t)
    if not steps.min() > 0.0:
        i = int(np.argmin(steps)) + 2
        raise ConfigError(f"{where}: t of sample {i} ({t[i - 1]:g} s) is not after the one "
                          f"before; times must increase")
    if t[-1] - t[0] > 1e6:
        raise ConfigError(f"{where}: the recording spans more than 1e6 s")
    if max(np.abs(columns[c]).max() for c in "xyz") > MAX_EXTENT:
        raise ConfigError(f"{where}: coordinates must be within +-{MAX_EXTENT:g} m")
    if "yaw" in columns and np.abs(columns["yaw"]).max() > MAX_YAW:
        raise ConfigError(f"{where}: yaw must be within +-{MAX_YAW:g} rad")
    return columns


def smoothing_spline(t: np.ndarray, values: np.ndarray, rms: float) -> PiecewisePolynomial:
    """Degree-5 smoothing splines through each column of ``values`` (n, dim) at ``t`` (s),
    each keeping an RMS distance of at most ``rms`` from its samples, on one set of breaks
    (every column's pieces re-expanded at the union of the knots, by its own derivatives)."""
    # FITPACK's splrep: compiled, and its knot search is fast even below the noise level.
    # When it stops at its iteration cap ("s too small") the fit is still the closest it
    # found; its multi-line warning would only break the one-line output.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "The maximal number of iterations", RuntimeWarning)
        splines = [BSpline(*splrep(t, values[:, i], k=SPLINE_DEGREE, s=t.size * rms**2))
                   for i in range(values.shape[1])]
    breaks = np.unique(np.concatenate([s.t[SPLINE_DEGREE:-SPLINE_DEGREE] for s in splines]))
    starts = breaks[:-1]
    coefficients = np.stack(
        [np.stack([s(starts, nu=k) / math.factorial(k) for k in range(SPLINE_DEGREE + 1)],
                  axis=1) for s in splines], axis=2)
    return PiecewisePolynomial(breaks, coefficients)


@dataclass(frozen=True, eq=False)
class RecordedPath(CurvePath):
    """A path from a file of samples (:mod:`quadmpc.paths.recorded`).

    Attributes
    ----------
    path : str
        CSV (with a header) or Parquet file with columns t (s), x, y, z (m) and optionally
        yaw (rad).
    smoothing : float
        RMS distance (m) the position spline may keep from the samples: about the
        recording's noise (the default, 10 um, suits a planner's or a simulator's output;
        motion capture needs its noise, ~1e-4 m); 0 interpolates every sample.
    yaw_smoothing : float
        The same for the yaw column (rad), which is unwrapped first.
    sha256 : str or None
        The file's SHA-256; filled in when the file is read, refused if it differs.
    yaw : float or str
        ``"heading"``, an angle (rad) or ``"file"`` (the file's yaw column).
    """

    GIVEN_YAW = "file"

    path: str = ""
    smoothing: float = bounded(1e-5, ge=0.0, le=1.0)
    yaw_smoothing: float = bounded(1e-3, ge=0.0, le=1.0)
    sha256: str | None = None
    yaw: float | str = bounded("heading", ge=-MAX_YAW, le=MAX_YAW)

    def _build(self) -> None:
        if not self.path:
            raise ConfigError("trajectory.path: name the CSV or Parquet file of the path")
        columns, digest = read_path_file(self.path)
        if self.sha256 is not None and self.sha256 != digest:
            raise ConfigError(f"trajectory.sha256: {self.path} has changed since this "
                              f"configuration was written (its SHA-256 is now {digest[:12]}..)")
        if self.yaw == self.GIVEN_YAW and "yaw" not in columns:
            raise ConfigError(f"trajectory.yaw: \"file\" needs a yaw column in {self.path}")
        t = columns["t"] - columns["t"][0]
        curve = smoothing_spline(t, np.column_stack([columns[c] for c in "xyz"]),
                                 self.smoothing)
        yaw = None if self.yaw != self.GIVEN_YAW else smoothing_spline(
            t, np.unwrap(columns["yaw"])[:, None], self.yaw_smoothing)
        self._set(sha256=digest, _curve=curve, _yaw_curve=yaw)
