"""The divergence envelope a flight must stay inside: tilt, distance from the reference at any
instant, and the tracking bound a flight may exceed only briefly (else it is ``lost``).

The checks themselves are compiled kernels
(:func:`~quadmpc.simulation._flight_kernel.envelope_verdict`)
that both loops of :func:`quadmpc.simulation.flight.fly` call; this module holds the settings and
turns a verdict into the reason a flight records.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._flight_kernel import INSIDE, LOST, NOT_FINITE, TOO_TILTED, outside_envelope
from ..model.state import PHI, THETA, X, Z
from ..validation import bounded, validate


@dataclass(frozen=True)
class Envelope:
    """Divergence guard: a flight outside it stops and is recorded as failed, or as lost
    when it stays too far from its reference for too long.

    Attributes
    ----------
    max_tilt_deg : float
        Largest |roll| or |pitch| (deg).
    max_position_error : float
        Largest distance from the reference (m) at any instant.
    max_tracking_error : float
        Distance from the reference (m) a flight may exceed for at most
        ``max_tracking_time``; longer, it stops with status ``"lost"``. The default is
        larger than any error of a tracker that follows the paper's paths (their RMSE is
        centimetres) and the helix take-off's catch-up falls below it within 1.9 s.
    max_tracking_time : float
        Longest time (s) the position error may stay above ``max_tracking_error``: the
        flight is lost at the first sample with more than ``max_tracking_time / ts``
        samples in a row beyond it (ts the controller's sample time).
    """

    max_tilt_deg: float = bounded(80.0, gt=0.0, le=180.0)
    max_position_error: float = bounded(50.0, gt=0.0, le=1e6)
    max_tracking_error: float = bounded(2.0, gt=0.0, le=1e6)
    max_tracking_time: float = bounded(3.0, ge=0.0, le=1e6)

    def __post_init__(self) -> None:
        validate(self, "envelope")

    def as_array(self, sample_time: float) -> np.ndarray:
        """The kernels' envelope (4,) for a loop of ``sample_time`` s
        (:data:`quadmpc.simulation._flight_kernel.TILT` .. ``TRACKING_SAMPLES``)."""
        samples = math.floor(self.max_tracking_time / sample_time + 1e-9)
        return np.array([self.max_tilt_deg, self.max_position_error, self.max_tracking_error,
                         samples], float)


def envelope_violation(envelope: Envelope, state: np.ndarray,
                       reference_position: np.ndarray, verdict: int | None = None) -> str | None:
    """Why ``state`` is outside ``envelope``, or None when it is inside; ``verdict`` is the
    kernels' (:func:`~quadmpc.simulation._flight_kernel.envelope_verdict`) when known, else the
    instantaneous bounds are checked."""
    if verdict is None:
        verdict = outside_envelope(state, reference_position, envelope.max_tilt_deg,
                                   envelope.max_position_error)
    if verdict == INSIDE:
        return None
    if verdict == NOT_FINITE:
        return "state is not finite"
    if verdict == TOO_TILTED:
        tilt = math.degrees(max(abs(state[PHI]), abs(state[THETA])))
        return f"tilt {tilt:.1f} deg exceeds {envelope.max_tilt_deg:g} deg"
    error = float(np.linalg.norm(state[X:Z + 1] - reference_position))
    if verdict == LOST:
        return (f"lost: position error {error:.2f} m, above {envelope.max_tracking_error:g} m "
                f"for more than {envelope.max_tracking_time:g} s")
    return f"position error {error:.3g} m exceeds {envelope.max_position_error:g} m"
