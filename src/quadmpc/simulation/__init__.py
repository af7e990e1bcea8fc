"""The multi-rate closed loop, its results and metrics.

:func:`quadmpc.simulation.flight.fly` flies any controller on any plant sample by sample;
when both sides offer a compiled twin (:class:`~quadmpc.controllers.interface.CompiledController`
and :class:`CompiledPlantSide`) the whole flight is one compiled call
(:mod:`quadmpc.simulation._flight_kernel`), with the same numbers.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class CompiledPlantSide(Protocol):
    """What the compiled flight needs of the plant side (actuators, plant, environment):
    :class:`~quadmpc.simulation.flight.PlantSide` offers it for the built-in rigid body
    (its motors and rotor aerodynamics included) on the true state, and for the paper's
    rigid body on the built-in sensors and estimators too."""

    def kernel_arguments(self, n_steps: int) -> tuple | None:
        """The plant side's arrays for ``n_steps`` samples, a
        :class:`quadmpc.simulation._flight_kernel.PlantArguments`; None when some block of it
        only runs in Python."""
