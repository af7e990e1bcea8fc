"""One scenario flown: the controller, estimator and plant its settings name, wired by
:func:`~quadmpc.simulation.flight.fly` (``quadmpc.simulate``)."""

from __future__ import annotations

from ..controllers.registry import check_controller_settings, make_controller
from ..estimation import make_estimator
from .flight import fly


def simulate(scenario, seed: int | None = None, controller=None, plant=None, estimator=None):
    """Fly ``scenario`` (a :class:`~quadmpc.scenarios.Scenario`) and return its
    :class:`~quadmpc.simulation.results.FlightResult`.

    Parameters
    ----------
    seed : int, optional
        Overrides ``scenario.seed``.
    controller : str or Controller, optional
        A name from :data:`quadmpc.controllers.registry.CONTROLLERS` to fly instead of
        ``scenario.controller`` (an unknown name is the command line's one-line
        :class:`~quadmpc.validation.ConfigError`), or a controller object to fly as it is.
    plant : Plant, optional
        Fly this plant object instead of the one ``scenario.plant`` names.
    estimator : Estimator, optional
        Fly on this estimator instead of the one ``scenario.estimator`` names.
    """
    if isinstance(controller, str):  # by name, as on the command line: the same checks
        scenario = scenario.with_(controller=controller)
        check_controller_settings(scenario)
        controller = None
    ctrl = controller if controller is not None else make_controller(scenario)
    return fly(scenario.params, scenario.trajectory, ctrl, scenario.initial_state(),
               scenario.duration, plant_step=scenario.plant_step,
               rotor_speeds=scenario.initial_rotor_speeds(),
               disturbance=scenario.disturbance, wind=scenario.wind, faults=scenario.faults,
               seed=scenario.seed if seed is None else seed, envelope=scenario.envelope,
               plant=plant, plant_settings=scenario.plant, sensors=scenario.sensors,
               estimator=estimator if estimator is not None
               else make_estimator(scenario.estimator))
