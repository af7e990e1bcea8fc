"""Plants: what the simulator flies. A Protocol at the door, like ``Controller``.

The simulator hands a plant, once per controller sample, the rotor speeds the
flight computer commands (rad/s, before the motors saturate), the wind and the
disturbance of that sample, and takes back the state, the rotor speeds
spinning at the end and the inputs the rotors produced. Built in:

- ``quadmpc`` (:class:`~quadmpc.plants.rigid_body.RigidBodyPlant`): eq 1-16, with
  first-order motor dynamics and RotorPy-style rotor aerodynamics as options;
- ``rotorpy`` (:class:`~quadmpc.plants.rotorpy_backend.RotorPyPlant`): RotorPy's
  ``Multirotor`` (``pip install "quadmpc[rotorpy]"``).

A scenario names one in ``[plant] kind``; ``simulate(..., plant=...)`` flies any
object with this interface (docs/model.md has a complete example).
"""

from __future__ import annotations

from .interface import (PLANT_KINDS, AirWrenchPlant, Airframe, CompiledPlant, MotorOptions, Plant,
                        PlantSettings, PlantStep, RecordingPlant, require_rotorpy)

__all__ = ["PLANT_KINDS", "AirWrenchPlant", "Airframe", "CompiledPlant", "MotorOptions", "Plant",
           "PlantSettings", "PlantStep", "RecordingPlant", "make_plant", "require_rotorpy"]


def make_plant(settings: PlantSettings, params, plant_step: float, efficiency=None,
               drag=None) -> Plant:
    """The plant ``settings.kind`` for the true parameters ``params``."""
    if settings.kind == "rotorpy":
        from .rotorpy_backend import RotorPyPlant

        return RotorPyPlant(params, settings, efficiency, drag)
    from .rigid_body import RigidBodyPlant

    return RigidBodyPlant(params, settings, plant_step, efficiency, drag)
