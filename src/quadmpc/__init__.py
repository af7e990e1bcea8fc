"""quadmpc: quadrotor trajectory tracking with an LPV-MPC attitude loop.

Reproduces Singh & Kumar, "Model predictive control using LPV approach for
trajectory tracking of quadrotor UAV with external disturbances", and goes
beyond it. Quick use::

    from quadmpc import builtin, simulate
    result = simulate(builtin("circle-disturbed"), seed=1)
    result.rmse(), result.to_dataframe()
"""

__version__ = "0.1.0"

_LAZY = {
    "BUILTINS": "scenarios", "Scenario": "scenarios", "builtin": "scenarios",
    "load_scenario": "scenarios", "simulate": "scenarios",
    "ConfigError": "model.params", "QuadrotorParams": "model.params",
}
_MODULES = {"plots": "outputs.plots"}
"""Public modules that live in a block's folder: ``from quadmpc import plots``."""
__all__ = sorted(_LAZY) + sorted(_MODULES) + ["__version__"]


def __getattr__(name):
    # Lazy, so that `quadmpc.cli` can configure BLAS threads before numpy loads.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    if name in _MODULES:
        import importlib

        return importlib.import_module(f".{_MODULES[name]}", __name__)
    raise AttributeError(f"module 'quadmpc' has no attribute {name!r}")
