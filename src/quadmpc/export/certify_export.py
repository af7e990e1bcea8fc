"""``quadmpc export --certificate FILE``: the export takes a certified bound as its QP cap.

``FILE`` is what ``quadmpc certify SCENARIO --json`` printed. The export checks that it
certifies this scenario's QP (the fingerprint of the package's arrays and the box), that the
partition was complete with every region stopping optimal, and takes ``bound + 1`` (the
bound's iterations and the scan that stops the solve) as its cap when that cap's worst case
fits half of a 500 Hz loop at 168 MHz; otherwise the scenario's cap stays and the README says
by how much the certified one misses.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from quadmpc.export.certify import all_optimal, budget_figures, fingerprint
from quadmpc.export.certify_box import SCHEDULE_KEYS, Box
from quadmpc.export.certify_problem import builder
from quadmpc.validation import ConfigError


def read_certificate(path: str | Path, scenario, sizes: dict) -> dict:
    """The certificate at ``path`` checked against ``scenario``, with
    :func:`quadmpc.export.certify.budget_figures` for ``sizes`` (the export's).

    Raises
    ------
    ConfigError
        Unreadable, incomplete, with a region not stopping optimal, or for another QP or
        box.
    """
    try:
        cert = json.loads(Path(path).read_text(encoding="utf-8"))
        bounds = {g: (np.array(lo, float), np.array(hi, float))
                  for g, (lo, hi) in cert["box"]["bounds"].items()}
        box = Box(bounds, tuple(tuple(cert["box"]["schedule"][k]) for k in SCHEDULE_KEYS))
        complete, bound = bool(cert["complete"]), int(cert["bound"])
        optimal, grid_points = all_optimal(cert), len(cert["points"])
    except (OSError, ValueError, KeyError, TypeError):
        raise ConfigError(f"--certificate: {path} is not a certificate written by "
                          f"'quadmpc certify --json'") from None
    if not complete:
        raise ConfigError(f"--certificate: {path} is not complete (no bound was certified)")
    if not optimal:   # the budget figures take every QP in the box to stop optimal
        raise ConfigError(f"--certificate: {path} has regions that do not stop optimal "
                          f"(infeasible or at the iteration limit); no cap is certified")
    if cert.get("fingerprint") != fingerprint(builder(scenario), box):
        raise ConfigError(f"--certificate: {path} certifies another QP or box than this "
                          f"scenario's; certify it again")
    return {"bound": bound, "box": cert["box"], "regions": cert.get("regions"),
            "grid_points": grid_points,
            **budget_figures(sizes, bound)}


def certificate_sentence(cert: dict | None, cap: int) -> str:
    """What the README says of a certificate ('' without one)."""
    if cert is None:
        return ""
    head = (f"`quadmpc certify` proved at most {cert['bound']} QP iterations at the box's "
            f"{cert['grid_points']} scheduling grid points (sampled between them; "
            f"{cert['regions']:,} regions; the box and what it covers: docs/export.md, "
            f"\"Certified worst case\"), so cap {cert['cap']} lets every QP at those points "
            f"stop optimal: at most {cert['in_box_flops']:,} operations a step there")
    if cert["fits"] and cap == cert["cap"]:
        return head + (f"; the export takes {cap} as its cap ({cert['cap_flops']:,} "
                       f"operations at most on any input, within half of a 500 Hz loop at "
                       f"168 MHz).")
    if not cert["fits"]:
        over = cert["cap_flops"] - cert["budget_flops"]
        return head + (f"; that cap does not fit half of a 500 Hz loop at 168 MHz "
                       f"({cert['cap_flops']:,} operations, {over:,.0f} over), so the cap "
                       f"stays {cap}.")
    return head + f"; --max-iterations set the cap to {cap} instead."
