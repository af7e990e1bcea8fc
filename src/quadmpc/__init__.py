"""quadmpc: quadrotor trajectory tracking with an LPV-MPC attitude loop.

Reproduces Singh & Kumar, "Model predictive control using LPV approach for
trajectory tracking of quadrotor UAV with external disturbances", and goes
beyond it. Quick use::

    import quadmpc
    quadmpc.scenarios(), quadmpc.controllers()      # what exists, one line each
    s = quadmpc.builtin("circle-disturbed").with_(duration=20.0, params={"mass": 0.8})
    result = quadmpc.simulate(s.with_(controller="lqr"), seed=1)
    result.rmse(), result.to_dataframe(), result.plot()

``dir(quadmpc)`` lists the public names; each is imported when first used, so
``import quadmpc`` stays cheap.
"""

__version__ = "0.1.0"

_LAZY = {
    "BUILTINS": "scenarios", "Scenario": "scenarios", "builtin": "scenarios",
    "load_scenario": "scenarios", "simulate": "scenarios",
    "ConfigError": "model.params", "QuadrotorParams": "model.params",
    "FlightResult": "simulation.results", "CONTROLLERS": "controllers.registry",
}
_MODULES = {"plots": "outputs.plots", "scenarios": "scenarios",
            "controllers": "controllers"}
"""Public modules: ``from quadmpc import plots``; ``scenarios`` and ``controllers`` are
also called, ``quadmpc.scenarios()``, to list what exists (:mod:`quadmpc.catalog`)."""
__all__ = sorted(_LAZY) + sorted(_MODULES) + ["__version__"]


def __dir__():
    return sorted(__all__)


def __getattr__(name):
    # Lazy, so that `quadmpc.cli` can configure BLAS threads before numpy loads.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    if name in _MODULES:
        import importlib

        return importlib.import_module(f".{_MODULES[name]}", __name__)
    raise AttributeError(f"module 'quadmpc' has no attribute {name!r}")
