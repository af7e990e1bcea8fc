"""What the cascade's observer and the EKF's disturbance channel share.

Both estimate a force and a moment disturbance that is constant between samples, acting
on an integrator: per axis, over a step ``b``, ``y+ = y + b (a_known + d)``, ``d+ = d``,
with ``y`` measured (an earth velocity, or a body rate with ``b`` divided by the axis's
inertia). A current-form Luenberger observer of that 2-state model has the error dynamics
``e+ = (I - L C) A e``; :func:`observer_gains` places their eigenvalues, and
:class:`DisturbanceEstimate` is what either estimator hands the controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def observer_gains(z_state: float, z_disturbance: float, b: float) -> tuple[float, float]:
    """(L1, L2) putting the error eigenvalues of the model above at ``z_state``, ``z_disturbance``.
    """
    return 1.0 - z_state * z_disturbance, (1.0 - z_state) * (1.0 - z_disturbance) / b


@dataclass(frozen=True)
class DisturbanceEstimate:
    """What the observer believes acts on the vehicle now.

    Attributes
    ----------
    acceleration : ndarray (3,)
        Force disturbance as an acceleration (m/s^2, earth frame).
    moment : ndarray (3,)
        Moment disturbance (N m, body frame).
    """

    acceleration: np.ndarray
    moment: np.ndarray
