"""The paper's ``lpv-mpc`` pinned bit for bit: SHA-256 of every log column of two flights.

    python tests/paper_pins.py        # rewrites tests/data/paper_lpv_mpc.json

``tests/controllers/test_agile.py`` flies the same flights and compares every column's hash with the
stored one (and flies them again with every agile setting changed: the paper's cascade
reads none). Regenerate only for a change that is meant to move the paper's flights (the
plant's physics, a corrected constant: say so in CHANGELOG.md); an optimisation or a
refactor must leave every hash as it is. The hashes are of the compiled flight on the
machine that wrote them (x86-64 Linux, numba's and libm's rounding): a platform whose
``sin``/``exp`` round differently in the last bit would need its own.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

PINS = Path(__file__).resolve().parent / "data" / "paper_lpv_mpc.json"
SEED = 0
SECONDS = 10.0
NAMES = ("circle", "helix-disturbed")
TIMINGS = ("solve_us", "step_us")
"""Log columns that measure the host, not the flight: left out."""


def pinned_flights() -> dict:
    """The pinned flights: the paper's cascade on each of :data:`NAMES`, 10 s."""
    from quadmpc.scenarios import builtin

    return {name: builtin(name).with_(controller="lpv-mpc", duration=SECONDS)
            for name in NAMES}


def column_hashes(result) -> dict[str, str]:
    """SHA-256 of each log column (dtype, shape and bytes), and of the flight's end."""
    out = {}
    for field in dataclasses.fields(result.log):
        if field.name in TIMINGS:
            continue
        column = np.ascontiguousarray(getattr(result.log, field.name))
        digest = hashlib.sha256(f"{column.dtype.str}{column.shape}".encode())
        digest.update(column.tobytes())
        out[field.name] = digest.hexdigest()
    out["status"] = f"{result.status}: {result.reason}"
    return out


def main() -> int:
    from quadmpc.scenarios import simulate

    pins = {name: column_hashes(simulate(scenario, seed=SEED))
            for name, scenario in pinned_flights().items()}
    PINS.write_text(json.dumps(pins, indent=1, sort_keys=True) + "\n")
    print(f"wrote {PINS} ({', '.join(f'{n}: {len(h)} columns' for n, h in pins.items())})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
